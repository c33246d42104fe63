//! osifd as a process with a raw wire-protocol client: a probe succeeds within the impact
//! limit, bad commands are refused with their reason and change nothing, a lost lease holds
//! the arm, and a daemon killed with SIGKILL comes back up.

mod common;

use common::*;
use osif_msgs::*;
use osif_testkit::{Watchdog, unique_prefix};
use std::time::Duration;

#[test]
fn a_probe_completes_within_the_impact_limit_and_settles_at_f_ref() {
    let _w = Watchdog::arm(
        "a_probe_completes_within_the_impact_limit_and_settles_at_f_ref",
        Duration::from_secs(300),
    );
    let prefix = unique_prefix("probe");
    let mut d = Daemon::start(&prefix, "probe-10n", 0.0);
    let mut c = RawClient::connect(&prefix, 11);
    assert!(
        c.wait_for_state(Duration::from_secs(30)).is_some(),
        "the daemon publishes"
    );
    let r = c.simple(CommandKind::AcquireLease).expect("reply");
    assert!(r.accepted, "{r:?}");
    let r = c
        .command(CommandKind::StartProbe, probe_params(10.0, 30.0))
        .unwrap();
    assert!(r.accepted, "{r:?}");
    let w = run_until_done(&mut c, Duration::from_secs(240));
    println!("{w:?}");
    assert_eq!(w.outcome, 1, "completed");
    assert!(w.peak_true_before_switch <= 10.0);
    assert!(
        (w.hold_true_mean - 30.0).abs() < 2.0,
        "hold {}",
        w.hold_true_mean
    );
    let last = w.last.unwrap();
    assert_eq!(last.robot_state, RobotStateCode::Holding as u32);
    assert_eq!(d.terminate(), Some(0), "clean shutdown");
}

#[test]
fn bad_commands_are_refused_with_their_reason_and_change_nothing() {
    let _w = Watchdog::arm(
        "bad_commands_are_refused_with_their_reason_and_change_nothing",
        Duration::from_secs(120),
    );
    let prefix = unique_prefix("refuse");
    let mut d = Daemon::start(&prefix, "probe-10n", 1.0);
    let mut a = RawClient::connect(&prefix, 21);
    let mut b = RawClient::connect(&prefix, 22);
    assert!(a.wait_for_state(Duration::from_secs(30)).is_some());
    // No lease.
    let r = a
        .command(CommandKind::StartProbe, probe_params(10.0, 30.0))
        .unwrap();
    assert_eq!(
        (r.accepted, r.reason),
        (false, RefusalReason::NoLease as u32)
    );
    assert!(a.simple(CommandKind::AcquireLease).unwrap().accepted);
    // Someone else holds it.
    let r = b.simple(CommandKind::AcquireLease).unwrap();
    assert_eq!(r.reason, RefusalReason::LeaseHeldByOther as u32);
    let r = b
        .command(CommandKind::StartProbe, probe_params(10.0, 30.0))
        .unwrap();
    assert_eq!(r.reason, RefusalReason::LeaseHeldByOther as u32);
    // Bad parameters, each naming its field.
    for (p, reason, field) in [
        (
            probe_params(10.0, f64::NAN),
            RefusalReason::NotFinite,
            FieldId::FRef,
        ),
        (
            probe_params(-1.0, 30.0),
            RefusalReason::OutOfRange,
            FieldId::FImpMax,
        ),
        (
            probe_params(10.0, 100.0),
            RefusalReason::OutOfRange,
            FieldId::FRef,
        ),
        (
            probe_params(10.0, 3.0),
            RefusalReason::OutOfRange,
            FieldId::FRef,
        ),
        (
            TaskParamsV2 {
                timeout_s: f64::INFINITY,
                ..probe_params(10.0, 30.0)
            },
            RefusalReason::NotFinite,
            FieldId::TimeoutS,
        ),
    ] {
        let r = a.command(CommandKind::StartProbe, p).unwrap();
        assert_eq!(
            (r.accepted, r.reason, r.field),
            (false, reason as u32, field as u32),
            "{p:?}"
        );
    }
    // Unknown kind, wrong version.
    a.simple(CommandKind::RenewLease);
    let mut bad = CommandV2::zeroed();
    bad.client_id = 21;
    bad.kind = 999;
    bad.wire_version = WIRE_VERSION;
    let reply = |c: &mut RawClient, cmd: CommandV2| {
        let p = c.client.send_copy(cmd).unwrap();
        let start = std::time::Instant::now();
        loop {
            if let Ok(Some(r)) = p.receive() {
                return *r.payload();
            }
            assert!(start.elapsed() < Duration::from_secs(2));
            std::thread::sleep(Duration::from_micros(200));
        }
    };
    assert_eq!(
        reply(&mut a, bad).reason,
        RefusalReason::UnknownCommand as u32
    );
    bad.kind = CommandKind::Status as u32;
    bad.wire_version = WIRE_VERSION + 1;
    assert_eq!(
        reply(&mut a, bad).reason,
        RefusalReason::VersionMismatch as u32
    );
    // Setpoint change without a task: wrong state.
    let r = a
        .command(CommandKind::SetSetpoint, probe_params(10.0, 20.0))
        .unwrap();
    assert_eq!(r.reason, RefusalReason::WrongState as u32);
    // Nothing changed: still idle, no task.
    std::thread::sleep(Duration::from_millis(50));
    let s = a
        .latest()
        .or_else(|| a.wait_for_state(Duration::from_secs(5)))
        .unwrap();
    assert_eq!(s.robot_state, RobotStateCode::Idle as u32);
    assert_eq!(s.task_id, 0);
    assert_eq!(d.terminate(), Some(0));
}

#[test]
fn a_lost_lease_during_a_task_holds_the_arm() {
    let _w = Watchdog::arm(
        "a_lost_lease_during_a_task_holds_the_arm",
        Duration::from_secs(120),
    );
    let prefix = unique_prefix("lease");
    let mut d = Daemon::start(&prefix, "probe-10n", 1.0);
    let mut c = RawClient::connect(&prefix, 31);
    assert!(c.wait_for_state(Duration::from_secs(30)).is_some());
    assert!(c.simple(CommandKind::AcquireLease).unwrap().accepted);
    assert!(
        c.command(CommandKind::StartProbe, probe_params(10.0, 30.0))
            .unwrap()
            .accepted
    );
    // Renew for a while, then stop renewing (a crashed client).
    let start = std::time::Instant::now();
    while start.elapsed() < Duration::from_millis(500) {
        c.simple(CommandKind::RenewLease);
        std::thread::sleep(Duration::from_millis(50));
    }
    let running = c.latest().unwrap();
    assert_eq!(running.robot_state, RobotStateCode::Running as u32);
    // The lease expires 250 ms after the last renewal; the arm then holds (bounded wait: the
    // machine may be loaded).
    let start = std::time::Instant::now();
    let s = loop {
        let s = c.wait_for_state(Duration::from_secs(5)).unwrap();
        if s.robot_state != RobotStateCode::Running as u32
            || start.elapsed() > Duration::from_secs(10)
        {
            break s;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!(s.robot_state, RobotStateCode::Holding as u32, "{s:?}");
    assert_eq!(s.lease_holder_id, 0);
    assert_eq!(s.task_outcome, 105, "stopped");
    assert_eq!(d.terminate(), Some(0));
}

#[test]
fn a_daemon_killed_with_sigkill_restarts_and_serves_again() {
    let _w = Watchdog::arm(
        "a_daemon_killed_with_sigkill_restarts_and_serves_again",
        Duration::from_secs(180),
    );
    let prefix = unique_prefix("restart");
    let mut d = Daemon::start(&prefix, "probe-10n", 1.0);
    let mut c = RawClient::connect(&prefix, 41);
    let first = c.wait_for_state(Duration::from_secs(30)).unwrap();
    d.kill9();
    drop(c);
    let mut d2 = Daemon::start(&prefix, "probe-10n", 1.0);
    let mut c = RawClient::connect(&prefix, 42);
    let start = std::time::Instant::now();
    let second = loop {
        let s = c.wait_for_state(Duration::from_secs(30)).unwrap();
        if s.daemon_instance_id != first.daemon_instance_id {
            break s;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the new daemon publishes"
        );
    };
    assert_ne!(second.daemon_instance_id, first.daemon_instance_id);
    let r = c.simple(CommandKind::AcquireLease).unwrap();
    assert!(r.accepted, "{r:?}");
    assert_eq!(r.daemon_instance_id, second.daemon_instance_id);
    assert_eq!(d2.terminate(), Some(0));
}
