//! `osif move` as processes against osifd (issue 17 item 1): a 0.3 m straight move and a joint
//! move reach their targets (exit 0, the state's TCP within 1 mm); a joint target beyond a limit
//! and an unreachable pose are refused by the daemon with `unreachable` and the target's field
//! (exit 3) and nothing moves; a bad quaternion is a usage error (exit 2); a move down into a
//! soft surface stops on the contact and holds (exit 4, `unexpected-contact`).

mod common;

use common::*;
use osif_msgs::RobotStateCode;
use osif_testkit::{Watchdog, unique_prefix};
use std::process::{Command, Output};
use std::time::Duration;

fn osif(prefix: &str, args: &[&str]) -> Output {
    Command::new(osif_bin())
        .current_dir(std::env::temp_dir())
        .args(["--service-prefix", prefix])
        .args(args)
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn moves_reach_their_targets_and_unreachable_ones_are_refused() {
    let _w = Watchdog::arm("cli_move", Duration::from_secs(300));
    let prefix = unique_prefix("move");
    let mut d = Daemon::start(&prefix, "free", 0.0);
    let mut observer = RawClient::connect(&prefix, 97);
    let s0 = observer.wait_for_state(Duration::from_secs(30)).unwrap();
    let p0 = s0.o_p_tcp;

    // Usage: not a unit quaternion (nothing reaches the daemon).
    let o = osif(&prefix, &["move", "--to", "0.4,0,0.4", "--quat", "1,1,0,0"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));

    // Beyond J4's upper limit (-0.0698 rad): refused by the daemon, naming the field.
    let o = osif(
        &prefix,
        &["move", "--joints", "0,-0.785,0,0.5,0,1.571,0.785"],
    );
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("unreachable") && t.contains("move-joints"),
        "{t}"
    );
    // Out of reach (1.5 m from the base).
    let o = osif(&prefix, &["move", "--to", "1.5,0,0.3"]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("unreachable") && t.contains("move-position"),
        "{t}"
    );
    let s = observer.wait_for_state(Duration::from_secs(5)).unwrap();
    assert_ne!(s.robot_state, RobotStateCode::Moving as u32);

    // 0.3 m along a straight line, keeping the orientation.
    let target = [p0[0] + 0.1, p0[1] + 0.2, p0[2] - 0.2];
    let to = format!("{},{},{}", target[0], target[1], target[2]);
    let o = osif(
        &prefix,
        &["move", "--to", &to, "--interpolation", "cartesian"],
    );
    let t = text(&o);
    assert_eq!(o.status.code(), Some(0), "{t}");
    assert!(t.contains("completed") && t.contains("error"), "{t}");
    let s = observer.wait_for_state(Duration::from_secs(5)).unwrap();
    let e = (0..3)
        .map(|i| (s.o_p_tcp[i] - target[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(e <= 1e-3, "TCP {:?} vs {target:?}: {e} m", s.o_p_tcp);
    assert_eq!(s.robot_state, RobotStateCode::Holding as u32);

    // Back to the ready pose in joint space.
    let o = osif(
        &prefix,
        &[
            "move",
            "--joints",
            "0,-0.7854,0,-2.3562,0,1.5708,0.7854",
            "--speed",
            "0.8",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let s = observer.wait_for_state(Duration::from_secs(5)).unwrap();
    let e = (0..3)
        .map(|i| (s.o_p_tcp[i] - p0[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(e <= 2e-3, "back at {:?} vs {p0:?}: {e} m", s.o_p_tcp);
    assert_eq!(d.terminate(), Some(0));
}

#[test]
fn a_move_into_a_surface_stops_on_the_contact_and_holds() {
    let _w = Watchdog::arm("cli_move_contact", Duration::from_secs(300));
    let prefix = unique_prefix("move-contact");
    // The soft surface (5 kN/m) 3 cm below the TCP.
    let mut d = Daemon::start(&prefix, "probe-soft", 0.0);
    let mut observer = RawClient::connect(&prefix, 96);
    let s0 = observer.wait_for_state(Duration::from_secs(30)).unwrap();
    let p0 = s0.o_p_tcp;
    let to = format!("{},{},{}", p0[0], p0[1], p0[2] - 0.1);
    let o = osif(&prefix, &["move", "--to", &to, "--speed", "0.1"]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(4), "{t}");
    assert!(t.contains("unexpected-contact"), "{t}");
    // It holds near the surface (z = 0.4569), not pressing.
    let s = observer.wait_for_state(Duration::from_secs(5)).unwrap();
    assert_eq!(s.robot_state, RobotStateCode::Holding as u32);
    assert!(
        (s.o_p_tcp[2] - 0.4569).abs() < 5e-3,
        "TCP at {:?}",
        s.o_p_tcp
    );
    assert!(s.has_ground_truth);
    let f = s.f_ext_true_o[..3]
        .iter()
        .map(|x| x * x)
        .sum::<f64>()
        .sqrt();
    assert!(f <= 15.0, "holding with {f} N");
    assert_eq!(d.terminate(), Some(0));
}
