//! `osif probe --direction` and `--clear` as processes against osifd (issue 17 item 2, issue 16
//! `--clear`): a wall probed along -x completes; a direction that is not a unit vector is a
//! usage error (exit 2) and nothing reaches the daemon; a clearance beyond the travel is refused
//! by the daemon with its field (exit 3) and nothing starts.

mod common;

use common::*;
use osif_msgs::RobotStateCode;
use osif_testkit::{Watchdog, unique_prefix};
use std::time::Duration;

/// The shipped probe scenario with the surface turned into a wall 3 cm in front of the TCP
/// along -x (normal +x; the ready pose's TCP is at x = 0.3069 m).
fn wall_scenario() -> std::path::PathBuf {
    plane_scenario("wall", [1.0, 0.0, 0.0], 0.2769)
}

fn osif(prefix: &str, args: &[&str]) -> std::process::Output {
    osif_cli(prefix, args)
}

#[test]
fn a_wall_is_probed_along_minus_x_and_bad_directions_and_clearances_are_refused() {
    let _w = Watchdog::arm("cli_direction", Duration::from_secs(300));
    let prefix = unique_prefix("direction");
    let wall = wall_scenario();
    let mut d = Daemon::start(&prefix, wall.to_str().unwrap(), 0.0);
    let mut observer = RawClient::connect(&prefix, 98);
    assert!(observer.wait_for_state(Duration::from_secs(30)).is_some());

    // Not a unit vector: clap refuses it before any command is sent.
    let o = osif(&prefix, &["probe", "--direction", "1,1,0"]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("unit vector"),
        "{o:?}"
    );

    // A clearance as long as the travel: the daemon refuses it, naming the field.
    let o = osif(
        &prefix,
        &[
            "probe",
            "--direction",
            "-1,0,0",
            "--clear",
            "0.1",
            "--max-travel",
            "0.1",
        ],
    );
    assert_eq!(o.status.code(), Some(3), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("clear-m") && err.contains("out-of-range"),
        "{err}"
    );
    let s = observer.wait_for_state(Duration::from_secs(5)).unwrap();
    assert_ne!(s.robot_state, RobotStateCode::Running as u32);

    // The wall along -x with 1 cm declared free.
    let o = osif(
        &prefix,
        &[
            "probe",
            "--direction",
            "-1,0,0",
            "--clear",
            "0.01",
            "--hold",
            "0.5",
            "--f-ref",
            "20",
        ],
    );
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("completed"), "{out}");
    let s = observer.wait_for_state(Duration::from_secs(5)).unwrap();
    assert_eq!(s.task_direction_o, [-1.0, 0.0, 0.0]);
    let p = s.contact_point().expect("the contact point is latched");
    assert!((p[0] - 0.2769).abs() < 3e-3, "contact point {p:?}");
    assert_eq!(d.terminate(), Some(0));
    let _ = std::fs::remove_file(wall);
}
