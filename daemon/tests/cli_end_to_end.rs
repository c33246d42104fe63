//! The `osif` CLI against a real osifd, as users run them: `osif demo` (probe and assembly with
//! pre-collision, through osifd as a child process), the lease holder (`osif probe`) killed
//! with SIGKILL mid-task → the arm holds, and osifd killed with SIGKILL and restarted under a
//! running `osif probe` → the CLI says so (exit 8) and `osif status` shows the new daemon.

mod common;

use common::*;
use osif_msgs::{RobotStateCode, TaskPhaseCode};
use osif_testkit::paths::repo;
use osif_testkit::{Watchdog, unique_prefix};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Starts `osif probe` (the lease holder) and returns it once the state `observer` sees
/// satisfies `started`. On a loaded machine a command reply can miss the CLI's 500 ms timeout
/// (exit 7); then it is started again (at most 3 times), its output shown.
fn start_cli_probe(
    prefix: &str,
    observer: &mut RawClient,
    started: impl Fn(&osif_msgs::StateV3) -> bool,
) -> std::process::Child {
    for attempt in 1..=3 {
        let mut child = Command::new(osif_bin())
            .current_dir(repo())
            .args(["--service-prefix", prefix, "probe", "--timeout", "120"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let start = Instant::now();
        loop {
            if let Ok(Some(status)) = child.try_wait() {
                let mut err = String::new();
                use std::io::Read;
                let _ = child.stderr.take().unwrap().read_to_string(&mut err);
                eprintln!("attempt {attempt}: osif probe exited early ({status}): {err}");
                break;
            }
            let s = observer.wait_for_state(Duration::from_secs(5)).unwrap();
            if started(&s) {
                return child;
            }
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "the probe starts"
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    panic!("osif probe did not start its task in 3 attempts");
}

#[test]
fn osif_demo_runs_a_probe_and_an_assembly_end_to_end() {
    let _w = Watchdog::arm(
        "osif_demo_runs_a_probe_and_an_assembly_end_to_end",
        Duration::from_secs(600),
    );
    let out = std::env::temp_dir().join(format!("osif-demo-{}", std::process::id()));
    let prefix = unique_prefix("demo");
    let o = Command::new(osif_bin())
        .current_dir(repo())
        .args(["--service-prefix", &prefix, "demo", "--speed", "0", "--out"])
        .arg(&out)
        // The files on disk (from any other directory it runs the built-in scenarios).
        .args(["--scenarios", "config/scenarios"])
        .args(["--osifd", env!("CARGO_BIN_EXE_osifd")])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    println!("{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.status.code(), Some(0), "demo exit code");
    assert!(stdout.contains("--scenario config/scenarios/assemble-precollision.toml"));
    for f in ["probe.csv", "probe.svg", "assemble.csv", "assemble.svg"] {
        let m = std::fs::metadata(out.join(f)).unwrap();
        assert!(m.len() > 100, "{f} written");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_lease_holder_killed_mid_task_leaves_the_arm_holding() {
    let _w = Watchdog::arm(
        "the_lease_holder_killed_mid_task_leaves_the_arm_holding",
        Duration::from_secs(300),
    );
    let prefix = unique_prefix("kill-client");
    let mut d = Daemon::start(&prefix, "probe-10n", 1.0);
    let mut observer = RawClient::connect(&prefix, 99);
    assert!(observer.wait_for_state(Duration::from_secs(30)).is_some());
    let mut probe = start_cli_probe(&prefix, &mut observer, |s| {
        s.robot_state == RobotStateCode::Running as u32 && s.lease_holder_id != 0
    });
    // Let it run a little, then kill the client without a chance to clean up.
    std::thread::sleep(Duration::from_millis(300));
    probe.kill().unwrap();
    let _ = probe.wait();
    let killed = Instant::now();
    let s = loop {
        let s = observer.wait_for_state(Duration::from_secs(5)).unwrap();
        if s.robot_state != RobotStateCode::Running as u32
            || killed.elapsed() > Duration::from_secs(10)
        {
            break s;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!(s.robot_state, RobotStateCode::Holding as u32, "{s:?}");
    assert_eq!(s.lease_holder_id, 0);
    assert_eq!(d.terminate(), Some(0));
}

#[test]
fn the_cli_mid_probe_reports_the_restart_and_status_shows_the_new_daemon() {
    let _w = Watchdog::arm(
        "the_cli_mid_probe_reports_the_restart_and_status_shows_the_new_daemon",
        Duration::from_secs(300),
    );
    let prefix = unique_prefix("restart-cli");
    let mut d = Daemon::start(&prefix, "probe-10n", 1.0);
    let mut watcher = RawClient::connect(&prefix, 61);
    let old = watcher.wait_for_state(Duration::from_secs(30)).unwrap();
    // Kill osifd once the CLI's probe is approaching, and start a new one at once.
    let probe = start_cli_probe(&prefix, &mut watcher, |s| {
        s.task_phase == TaskPhaseCode::Approach.as_u32()
    });
    d.kill9();
    let mut d = Daemon::start(&prefix, "probe-10n", 1.0);
    let out = probe.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("osif probe: {}", stderr.trim());
    assert_eq!(out.status.code(), Some(8), "exit code; stderr: {stderr}");
    // Restarted (a new instance id) or lost (no state for 1 s), depending on how fast the new
    // daemon came up; either way the CLI says what happened to the task.
    assert!(
        stderr.contains("osifd restarted") || stderr.contains("DaemonLost"),
        "{stderr}"
    );
    assert!(
        stderr.contains("any task and lease of this client are gone"),
        "{stderr}"
    );
    // `osif status` (again, up to 3 times, if the new daemon is not serving yet or a reply
    // missed the CLI's timeout on a loaded machine).
    let mut text = String::new();
    for attempt in 1..=3 {
        let status = Command::new(osif_bin())
            .args(["--service-prefix", &prefix, "status"])
            .output()
            .unwrap();
        text = String::from_utf8_lossy(&status.stdout).into_owned();
        if status.status.success() {
            break;
        }
        eprintln!(
            "attempt {attempt}: osif status: {}{}",
            text,
            String::from_utf8_lossy(&status.stderr)
        );
        assert!(attempt < 3, "osif status failed 3 times");
        std::thread::sleep(Duration::from_millis(500));
    }
    assert!(
        !text.contains(&format!("{:#018x}", old.daemon_instance_id)),
        "status shows the old daemon: {text}"
    );
    assert!(text.contains("lease       free"), "{text}");
    assert_eq!(d.terminate(), Some(0));
}
