//! The shipped systemd unit is valid, sets what osifd relies on, and names the files the
//! Debian package installs.

const UNIT: &str = include_str!("../../deploy/osifd.service");
const PACKAGE: &str = include_str!("../../cli/Cargo.toml");

/// The value of the unit's `KEY=` line.
fn unit_value(key: &str) -> &'static str {
    UNIT.lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix('='))
        .unwrap_or_else(|| panic!("the unit has no {key}="))
}

/// The package's assets as (source, destination) (`[package.metadata.deb] assets`).
fn package_assets() -> Vec<(String, String)> {
    let doc: toml::Table = toml::from_str(PACKAGE).unwrap();
    doc["package"]["metadata"]["deb"]["assets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            let a = a.as_array().unwrap();
            (a[0].as_str().unwrap().into(), a[1].as_str().unwrap().into())
        })
        .collect()
}

/// Whether the package installs the file `path` (an asset's destination, `dir/` or a name).
fn package_installs(path: &str) -> bool {
    let rel = path.trim_start_matches('/');
    package_assets().iter().any(|(src, dest)| {
        let name = src.rsplit('/').next().unwrap_or(src);
        dest == rel
            || dest
                .strip_suffix('/')
                .is_some_and(|d| format!("{d}/{name}") == rel)
    })
}

#[test]
fn the_unit_runs_the_binary_and_config_the_package_installs() {
    let exec: Vec<&str> = unit_value("ExecStart").split_whitespace().collect();
    assert!(
        package_installs(exec[0]),
        "ExecStart {} not packaged",
        exec[0]
    );
    let config = exec
        .iter()
        .position(|a| *a == "--config")
        .map(|i| exec[i + 1]);
    let config = config.expect("ExecStart passes --config");
    assert!(package_installs(config), "--config {config} not packaged");
    // The working directory is the osif user's home that postinst creates (and StateDirectory).
    let postinst = include_str!("../../deploy/debian/postinst");
    let home = unit_value("WorkingDirectory");
    assert!(postinst.contains(&format!("--home {home}")), "{home}");
    assert_eq!(format!("/var/lib/{}", unit_value("StateDirectory")), home);
    // postinst creates the user and group the unit runs as.
    let (user, group) = (unit_value("User"), unit_value("Group"));
    assert!(
        postinst.contains(&format!("getent passwd {user}")),
        "{user}"
    );
    assert!(
        postinst.contains(&format!("getent group {group}")),
        "{group}"
    );
}

#[test]
fn the_unit_sets_what_osifd_relies_on() {
    for line in [
        "Type=notify",
        "WatchdogSec=",
        "Restart=on-failure",
        "LimitRTPRIO=",
        "LimitMEMLOCK=infinity",
        "CPUAffinity=",
        "RemoveIPC=no",
        "User=osif",
    ] {
        assert!(
            UNIT.lines().any(|l| l.trim_start().starts_with(line)),
            "missing {line}"
        );
    }
}

#[test]
fn systemd_analyze_verifies_the_unit_when_present() {
    let _w = osif_testkit::Watchdog::arm(
        "systemd_analyze_verifies_the_unit_when_present",
        std::time::Duration::from_secs(120),
    );
    let Ok(out) = std::process::Command::new("systemd-analyze")
        .arg("--version")
        .output()
    else {
        eprintln!(
            "systemd-analyze not installed: skipping the verify step (the unit text is checked above)"
        );
        return;
    };
    if !out.status.success() {
        eprintln!("systemd-analyze unusable here: skipping");
        return;
    }
    // Verify a copy whose ExecStart points at a binary that exists (verify checks it).
    let dir = std::env::temp_dir().join(format!("osif-unit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let unit = UNIT
        .replace("/usr/bin/osifd", env!("CARGO_BIN_EXE_osifd"))
        .replace("WorkingDirectory=/var/lib/osif", "WorkingDirectory=/tmp");
    let path = dir.join("osifd.service");
    std::fs::write(&path, unit).unwrap();
    let out = std::process::Command::new("systemd-analyze")
        .args(["verify", "--man=no"])
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Lines about the host's own units or a missing user are not ours.
    let ours: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("osifd.service") && !l.contains("User") && !l.contains("Group"))
        .collect();
    assert!(ours.is_empty(), "systemd-analyze verify: {stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
