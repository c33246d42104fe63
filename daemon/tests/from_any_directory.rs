//! Installed binaries work without a checkout: osifd, `osif demo` and `osif experiment` run from
//! a directory outside the repository (the built-in configuration, scenarios and Panda), a
//! scenario file kept there works, and the built-in files can be printed to copy them.

mod common;

use common::osif_bin;
use osif_testkit::paths::{reference_config, repo};
use osif_testkit::watchdog::kill_on_abort;
use osif_testkit::{Watchdog, unique_prefix};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// An empty directory outside the repository, the current directory of the commands.
fn elsewhere(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("osif-anywhere-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    assert!(!dir.starts_with(repo()));
    dir
}

fn run(bin: &Path, dir: &Path, args: &[&str]) -> Output {
    let o = Command::new(bin)
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap();
    println!(
        "$ {} {}\n{}{}",
        bin.display(),
        args.join(" "),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn osifd() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_osifd"))
}

#[test]
fn osif_demo_and_experiment_run_outside_the_repository() {
    let _w = Watchdog::arm(
        "osif_demo_and_experiment_run_outside_the_repository",
        Duration::from_secs(600),
    );
    let dir = elsewhere("demo");
    let prefix = unique_prefix("anywhere-demo");
    // osifd is found next to osif, as `cargo install` and the package place them.
    let demo = run(
        &osif_bin(),
        &dir,
        &["--service-prefix", &prefix, "demo", "--speed", "0"],
    );
    assert_eq!(demo.status.code(), Some(0), "demo exit code");
    let said = String::from_utf8_lossy(&demo.stdout);
    assert!(
        said.contains("--scenario probe-10n --clock"),
        "the built-in scenario"
    );
    for f in ["probe.csv", "probe.svg", "assemble.csv", "assemble.svg"] {
        let m = std::fs::metadata(dir.join("osif-out").join(f)).unwrap();
        assert!(m.len() > 100, "{f} written");
    }
    let exp = run(
        &osif_bin(),
        &dir,
        &[
            "experiment",
            "--scenario",
            "probe-10n",
            "--task",
            "probe",
            "--out",
            "exp",
        ],
    );
    assert_eq!(exp.status.code(), Some(0), "experiment exit code");
    let metrics = std::fs::read_to_string(dir.join("exp/metrics.json")).unwrap();
    assert!(metrics.contains("\"task_completed\": true"), "{metrics}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn osifd_runs_a_scenario_file_kept_outside_the_repository() {
    let _w = Watchdog::arm(
        "osifd_runs_a_scenario_file_kept_outside_the_repository",
        Duration::from_secs(600),
    );
    let dir = elsewhere("own-world");
    // A user's copy of a built-in scenario (no robot.urdf: the built-in Panda).
    let shown = run(&osif_bin(), &dir, &["builtin", "show", "probe-10n"]);
    assert_eq!(shown.status.code(), Some(0));
    std::fs::write(dir.join("my-world.toml"), &shown.stdout).unwrap();
    let prefix = unique_prefix("anywhere-osifd");
    let mut daemon = Command::new(osifd())
        .current_dir(&dir)
        .args(["--scenario", "my-world.toml", "--clock", "lockstep"])
        .args(["--speed", "0", "--prefix", &prefix])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let _kill = kill_on_abort(daemon.id());
    // A command reply can miss the CLI's timeout on a loaded machine: osif probe waits for the
    // daemon's services to appear, then is retried a few times (exit 7: no daemon yet).
    let mut code = None;
    for _ in 0..60 {
        assert!(daemon.try_wait().unwrap().is_none(), "osifd exited early");
        let probe = run(
            &osif_bin(),
            &dir,
            &["--service-prefix", &prefix, "probe", "--timeout", "120"],
        );
        code = probe.status.code();
        if code != Some(7) {
            break;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    assert_eq!(code, Some(0), "osif probe on the user's scenario file");
    let _ = Command::new("kill")
        .args(["-TERM", &daemon.id().to_string()])
        .status();
    assert_eq!(
        daemon.wait().unwrap().code(),
        Some(0),
        "osifd after SIGTERM"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn osifd_prints_its_built_in_configuration_and_names_an_unknown_scenario() {
    let _w = Watchdog::arm(
        "osifd_prints_its_built_in_configuration_and_names_an_unknown_scenario",
        Duration::from_secs(300),
    );
    let dir = elsewhere("print-config");
    let printed = run(&osifd(), &dir, &["--print-config"]);
    assert_eq!(printed.status.code(), Some(0));
    let reference = std::fs::read_to_string(reference_config()).unwrap();
    assert_eq!(String::from_utf8_lossy(&printed.stdout), reference);
    assert_eq!(
        run(&osif_bin(), &dir, &["builtin", "show", "osifd.toml"]).stdout,
        printed.stdout
    );
    // The printed file configures osifd from here (its scenario is a built-in name).
    std::fs::write(dir.join("osifd.toml"), &printed.stdout).unwrap();
    let ok = run(
        &osifd(),
        &dir,
        &["--config", "osifd.toml", "--check-config"],
    );
    assert_eq!(ok.status.code(), Some(0), "the printed config checks");
    let bad = run(
        &osifd(),
        &dir,
        &["--scenario", "probe-11n", "--check-config"],
    );
    assert_eq!(
        bad.status.code(),
        Some(2),
        "an unknown scenario is a usage error"
    );
    let msg = String::from_utf8_lossy(&bad.stderr);
    for part in [
        "probe-11n",
        &dir.display().to_string(),
        "probe-10n",
        "osif builtin list",
    ] {
        assert!(msg.contains(part), "`{part}` not in: {msg}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
