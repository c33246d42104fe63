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

/// The CLI's stdout of a task that completed (exit 0, outcome `completed`).
fn completed_output(o: &std::process::Output) -> String {
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.contains("completed"), "{out}");
    out
}

/// The daemon refused the task as out of range naming `field` (exit 3), and nothing started.
fn assert_refused_and_idle(o: &std::process::Output, field: &str, observer: &mut RawClient) {
    assert_eq!(o.status.code(), Some(3), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(field) && err.contains("out-of-range"), "{err}");
    let s = observer.wait_for_state(Duration::from_secs(5)).unwrap();
    assert_ne!(s.robot_state, RobotStateCode::Running as u32);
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
    assert_refused_and_idle(&o, "clear-m", &mut observer);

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
    completed_output(&o);
    let s = observer.wait_for_state(Duration::from_secs(5)).unwrap();
    assert_eq!(s.task_direction_o, [-1.0, 0.0, 0.0]);
    let p = s.contact_point().expect("the contact point is latched");
    assert!((p[0] - 0.2769).abs() < 3e-3, "contact point {p:?}");
    assert_eq!(d.terminate(), Some(0));
    let _ = std::fs::remove_file(wall);
}

/// `--k-e-max` (issue 16 item 2: K_e,max as a CLI flag besides the config key): the shipped
/// probe's surface is 10 kN/m, 3 cm below; declaring it (instead of the default 50 kN/m) lets
/// the impact-model approach run faster (28 against 14.9 mm/s: √5 capped by the blocked-push
/// bound), so the same probe takes less daemon time (measured: 7.37 s against 8.37 s, tare,
/// approach, hold and retract); a value outside
/// 100 N/m .. 10 MN/m is refused by the daemon naming `k-e-max` and nothing starts; one that is
/// not a number never leaves the CLI.
#[test]
fn a_probe_declares_its_stiffest_surface_and_a_bad_one_is_refused() {
    let _w = Watchdog::arm("cli_k_e_max", Duration::from_secs(300));
    let prefix = unique_prefix("kemax");
    let mut d = Daemon::start(&prefix, "probe-10n", 0.0);
    let mut observer = RawClient::connect(&prefix, 97);
    assert!(observer.wait_for_state(Duration::from_secs(30)).is_some());

    let o = osif(&prefix, &["probe", "--k-e-max", "stiff"]);
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    for bad in ["50", "2e7"] {
        let o = osif(&prefix, &["probe", "--k-e-max", bad]);
        assert_refused_and_idle(&o, "k-e-max", &mut observer);
    }

    let duration = |extra: &[&str]| {
        let mut args = vec!["probe", "--hold", "0.5", "--f-ref", "20"];
        args.extend_from_slice(extra);
        let out = completed_output(&osif(&prefix, &args));
        // The summary's ground-truth metrics: the impact within the 10 N limit, one switch.
        let peak = numbers_after(&out, "impact peak", 1)[0];
        assert!(peak > 0.5 && peak <= 10.0, "{out}");
        assert!(out.contains("false switches 0"), "{out}");
        numbers_after(&out, "duration", 1)[0]
    };
    let default = duration(&[]);
    let declared = duration(&["--k-e-max", "1e4"]);
    println!("probe duration: default k-e-max {default:.3} s, --k-e-max 1e4 {declared:.3} s");
    assert!(declared < default - 0.5, "{declared} against {default}");
    assert_eq!(d.terminate(), Some(0));
}
