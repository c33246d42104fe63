//! A setpoint flood through osifd as a real process (simulated Panda at
//! real-time speed, probe in its force hold): the lease holder publishes setpoints at 10 kHz,
//! each followed by a wake notification, one in ten of them invalid (NaN f_ref).
//!
//! What must hold (none of it is a timing assertion: the RT loop's jitter under the flood is
//! measured by `jitter --flood-hz`: docs/reliability.md, bench/README.md):
//! * the RT thread applies at most one setpoint per control cycle (the service thread's
//!   mailbox: at most one setpoint in the RT queue at a time);
//! * every invalid sample that reached the daemon is counted as refused, with the reason and
//!   field of the last one in the state stream; received ≥ applied + refused;
//! * the last value wins: after the flood the force settles at the last setpoint's f_ref;
//! * a `Stop` from another client gets through during the flood (the queue is never full);
//! * every torque the daemon reports is finite; the state stream keeps flowing.

mod common;

use common::*;
use osif_msgs::*;
use osif_testkit::{Watchdog, unique_prefix};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

const FLOOD_HZ: f64 = 10_000.0;

/// What the flood thread sent.
#[derive(Debug, Default, Clone, Copy)]
struct Sent {
    valid: u64,
    invalid: u64,
    last_seq: u64,
}

/// Publishes setpoints at `FLOOD_HZ` until `stop` (absolute schedule: a late thread catches
/// up in a burst); every tenth has a NaN f_ref. Seqs start at `first_seq`.
fn flood(prefix: &str, token: u64, first_seq: u64, stop: &AtomicBool) -> Sent {
    let node = osif_msgs::ipc::node("osif-test-flood").unwrap();
    let publisher = osif_msgs::ipc::setpoint_publisher(&node, prefix).unwrap();
    let notifier = osif_msgs::ipc::wake_notifier(&node, prefix).unwrap();
    let start = Instant::now();
    let mut sent = Sent::default();
    let mut n = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let due = (start.elapsed().as_secs_f64() * FLOOD_HZ) as u64;
        while n < due {
            n += 1;
            let seq = first_seq + n;
            let s = if n.is_multiple_of(10) {
                sent.invalid += 1;
                SetpointV1::new(token, seq, Some(10.0), Some(f64::NAN))
            } else {
                sent.valid += 1;
                SetpointV1::new(
                    token,
                    seq,
                    Some(10.0),
                    Some(if n.is_multiple_of(2) { 28.0 } else { 32.0 }),
                )
            };
            publisher.send_copy(s).unwrap();
            let _ = notifier.notify();
            sent.last_seq = seq;
        }
        std::thread::sleep(Duration::from_micros(100));
    }
    sent
}

/// Renews the lease (at most 50 ms after `last_renew`, which carries across calls) and feeds
/// every state sample to `f` for `d`.
fn watch_for(
    c: &mut RawClient,
    last_renew: &mut Instant,
    d: Duration,
    mut f: impl FnMut(&StateV3),
) {
    let start = Instant::now();
    while start.elapsed() < d {
        if last_renew.elapsed() >= Duration::from_millis(50) {
            c.simple(CommandKind::RenewLease);
            *last_renew = Instant::now();
        }
        c.drain(&mut f);
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn a_10khz_setpoint_flood_costs_the_rt_loop_at_most_one_setpoint_per_cycle() {
    let _w = Watchdog::arm(
        "a_10khz_setpoint_flood_costs_the_rt_loop_at_most_one_setpoint_per_cycle",
        Duration::from_secs(120),
    );
    let prefix = unique_prefix("flood");
    // The lease's expiry is lease_loss.rs's subject; here a host that starves the test's
    // renewals for 250 ms (a busy 2-core CI machine) must not end the lease mid-flood and turn
    // every later setpoint into a NoLease refusal.
    let mut d =
        Daemon::start_with_config(&prefix, "probe-10n", 1.0, "[lease]\ntimeout-ms = 3000\n");
    let mut c = RawClient::connect(&prefix, 0xF1);
    assert!(c.wait_for_state(Duration::from_secs(30)).is_some());
    assert!(c.simple(CommandKind::AcquireLease).unwrap().accepted);
    let mut renewed = Instant::now();
    let mut params = probe_params(10.0, 30.0);
    params.hold_s = 30.0;
    assert!(c.command(CommandKind::StartProbe, params).unwrap().accepted);
    // Into the force hold.
    let t0 = Instant::now();
    let mut in_hold = false;
    let mut seen = (0, 0, 0);
    while !in_hold {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "no force hold: (robot state, phase, outcome) {seen:?}"
        );
        watch_for(&mut c, &mut renewed, Duration::from_millis(20), |s| {
            in_hold |= s.task_phase == TaskPhaseCode::Hold as u32;
            seen = (s.robot_state, s.task_phase, s.task_outcome);
        });
    }
    let before = c
        .latest()
        .unwrap_or_else(|| c.wait_for_state(Duration::from_secs(2)).unwrap());

    // The flood, 2 s.
    let stop = Arc::new(AtomicBool::new(false));
    let token = c.token;
    let flood_thread = {
        let (prefix, stop) = (prefix.clone(), stop.clone());
        std::thread::spawn(move || flood(&prefix, token, 0, &stop))
    };
    let mut non_finite = 0u64;
    let mut samples = 0u64;
    watch_for(&mut c, &mut renewed, Duration::from_secs(2), |s| {
        samples += 1;
        non_finite += u64::from(s.tau_cmd.iter().any(|t| !t.is_finite()));
    });
    stop.store(true, Ordering::Relaxed);
    let sent = flood_thread.join().unwrap();
    // The last sample the flood sent may have been invalid: end on a known valid value.
    let last = SetpointV1::new(token, sent.last_seq + 1, None, Some(20.0));
    {
        let node = osif_msgs::ipc::node("osif-test-flood-last").unwrap();
        let p = osif_msgs::ipc::setpoint_publisher(&node, &prefix).unwrap();
        let w = osif_msgs::ipc::wake_notifier(&node, &prefix).unwrap();
        p.send_copy(last).unwrap();
        let _ = w.notify();
        // Keep the ports until the daemon has taken the sample.
        std::thread::sleep(Duration::from_millis(50));
    }
    // Settle at the last value.
    let mut tail = Vec::new();
    let settle = Instant::now();
    watch_for(&mut c, &mut renewed, Duration::from_millis(2500), |s| {
        if settle.elapsed() > Duration::from_millis(1500) {
            tail.push(s.f_ext_true_o[2]);
        }
    });
    let after = c
        .latest()
        .unwrap_or_else(|| c.wait_for_state(Duration::from_secs(2)).unwrap());
    let cycles = after.cycles - before.cycles;
    let applied = u64::from(after.setpoints_applied - before.setpoints_applied);
    let received = u64::from(after.setpoints_received - before.setpoints_received);
    let refused = u64::from(after.setpoints_refused - before.setpoints_refused);
    eprintln!(
        "flood: sent {} valid + {} invalid; daemon received {received}, applied {applied}, \
         refused {refused} over {cycles} cycles; missed deadlines {} -> {}",
        sent.valid, sent.invalid, before.missed_deadlines, after.missed_deadlines
    );
    assert!(
        sent.valid + sent.invalid > 15_000,
        "the flood did not flood: {sent:?}"
    );
    // The flood reached the daemon faster than the RT loop could take it (more samples than
    // cycles), so the mailbox had to supersede. Not more: how many of the 10 kHz survive
    // iceoryx2's subscriber buffer depends on how often the loaded service thread runs (18 914
    // quiet, 9 241 with a core busy: last value wins either way).
    assert!(
        received > cycles,
        "the daemon saw only {received} samples in {cycles} cycles"
    );
    assert!(applied >= 100, "hardly any setpoint applied: {applied}");
    assert!(
        applied <= cycles + 1,
        "{applied} setpoints applied in {cycles} cycles"
    );
    assert!(
        received >= applied + refused,
        "{received} < {applied} + {refused}"
    );
    assert!(
        refused <= sent.invalid,
        "valid setpoints refused: {refused} > {}",
        sent.invalid
    );
    assert!(refused > 0, "no invalid setpoint was refused");
    assert_eq!(
        after.last_setpoint_refusal(),
        Some((RefusalReason::NotFinite, FieldId::FRef))
    );
    assert_eq!(non_finite, 0, "non-finite torques reported");
    assert!(
        samples > 1000,
        "the state stream stalled: {samples} samples in 2 s"
    );
    assert_eq!(after.robot_state, RobotStateCode::Running as u32);
    // Last value wins: the hold settles at the final setpoint's 20 N (not 28 / 32 N).
    let mean = tail.iter().sum::<f64>() / tail.len().max(1) as f64;
    assert!(
        tail.len() > 100,
        "too few samples at the end: {}",
        tail.len()
    );
    assert!(
        (mean - 20.0).abs() < 3.0,
        "force after the flood {mean:.2} N, want 20 N"
    );

    // A Stop from another client gets through while the flood runs.
    let stop = Arc::new(AtomicBool::new(false));
    let stop_latency_us = Arc::new(AtomicU64::new(0));
    let flood_thread = {
        let (prefix, stop) = (prefix.clone(), stop.clone());
        std::thread::spawn(move || flood(&prefix, token, last.seq, &stop))
    };
    watch_for(&mut c, &mut renewed, Duration::from_millis(300), |_| {});
    let mut other = RawClient::connect(&prefix, 0xB2);
    let t = Instant::now();
    let r = other
        .simple(CommandKind::Stop)
        .expect("no reply to Stop during the flood");
    stop_latency_us.store(t.elapsed().as_micros() as u64, Ordering::Relaxed);
    assert!(r.accepted, "Stop refused during the flood: {r:?}");
    stop.store(true, Ordering::Relaxed);
    flood_thread.join().unwrap();
    eprintln!(
        "Stop during the flood: accepted after {} µs",
        stop_latency_us.load(Ordering::Relaxed)
    );
    d.terminate();
}
