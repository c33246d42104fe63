//! The shipped systemd unit is valid and sets what osifd relies on.

const UNIT: &str = include_str!("../../deploy/osifd.service");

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
        .replace("/usr/local/bin/osifd", env!("CARGO_BIN_EXE_osifd"))
        .replace("WorkingDirectory=/opt/osif", "WorkingDirectory=/tmp");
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
