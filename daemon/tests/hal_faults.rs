//! HAL faults. osifd's RT loop (`osif_rt::run_loop`, robot-paced:
//! `LoopPacing::Hal`, so the robot's `seq` counts lost cycles exactly as with a real arm) drives
//! the daemon's `Cycle` over `FaultyHal<SimHal>` (lockstep: as fast as the CPU allows) through a
//! probe of `probe-10n.toml`. From a given cycle the wrapper corrupts the state: NaN, a frozen
//! (stale) packet, dropped cycles, a noise burst, an encoder jump. Each test asserts the
//! user-visible outcome: the guard latches a fault code that has a name, the robot state is
//! Fault from that cycle on, and no write ever reached the HAL non-finite, above the torque
//! limits or faster than the rate limit (every write is recorded by the wrapper).

mod fault_harness;

use fault_harness::*;
use osif_control::task::TaskParams;
use osif_msgs::{RobotStateCode, fault_description};
use osif_rt::LoopPacing;
use osif_rt::channels::{self, RtCommand, RtCommandKind, RtEvent};
use osif_rt::cycle::{Cycle, RobotState};
use osif_sim::faults::Injection;

/// The cycle the faults start: 0.8 s into the approach (the tare takes 0.2 s).
const AT: u64 = 1000;

/// What the daemon's loop showed, cycle by cycle.
#[derive(Debug, Default)]
struct Seen {
    /// (cycle, code) of every fault event.
    faults: Vec<(u64, u32)>,
    /// First cycle whose state message says Fault.
    first_fault_state: Option<u64>,
    /// A message said something other than Fault after the first Fault one.
    left_fault: bool,
    /// The state message's fault code at the end.
    final_code: u32,
    /// Missed-deadline events.
    deadline_events: u64,
}

/// Runs osifd's loop for `n` cycles with a probe started on cycle 1.
fn run_daemon_loop(cycle: &mut Cycle<Sim>, n: u64) -> Seen {
    let (mut non_rt, mut end) = channels::channels();
    assert!(non_rt.write_from_non_rt(RtCommand {
        id: 1,
        kind: RtCommandKind::StartTask(TaskParams::probe()),
    }));
    let mut seen = Seen::default();
    let mut publish = |m: &osif_msgs::StateV3| {
        if m.robot_state == RobotStateCode::Fault as u32 {
            seen.first_fault_state.get_or_insert(m.cycles);
        } else if seen.first_fault_state.is_some() {
            seen.left_fault = true;
        }
        seen.final_code = m.fault_code;
    };
    osif_rt::run_loop(cycle, &mut end, LoopPacing::Hal, Some(n), &mut publish);
    while let Some(e) = non_rt.event_from_rt() {
        match e {
            RtEvent::Fault { cycle, code } => seen.faults.push((cycle, code)),
            RtEvent::DeadlineMissed { .. } => seen.deadline_events += 1,
            _ => {}
        }
    }
    assert_eq!(non_rt.ack_from_rt().map(|a| a.id), Some(1));
    seen
}

fn probe_cycle(inj: Injection, from: u64, reads: u64) -> Cycle<Sim> {
    let sc = scenario("probe-10n.toml", &[]);
    build(&sc, |h| h.inject(inj, from, reads))
}

/// The fault latched once, with a named code, on a cycle in `window`; Fault from then on; and
/// every write safe. Returns (cycle, code).
fn assert_tripped(
    cycle: &Cycle<Sim>,
    seen: &Seen,
    window: std::ops::RangeInclusive<u64>,
) -> (u64, u32) {
    assert_eq!(seen.faults.len(), 1, "one latched fault: {:?}", seen.faults);
    let (at, code) = seen.faults[0];
    let (name, joint) = fault_description(code).expect("a named fault code");
    println!(
        "fault code {code} ({name}, joint {joint:?}) at cycle {at}; robot's own fault: {:?}",
        cycle.hal.inner().fault()
    );
    assert!(
        window.contains(&at),
        "tripped at cycle {at}, expected {window:?}"
    );
    assert_eq!(seen.first_fault_state, Some(at));
    assert!(!seen.left_fault, "the fault did not stay latched");
    assert_eq!(cycle.robot_state(), RobotState::Fault);
    assert_eq!(cycle.fault(), code);
    assert_eq!(seen.final_code, code);
    assert_writes_safe(cycle);
    (at, code)
}

#[test]
fn baseline_without_faults_does_not_trip() {
    // The control run: the same probe, no injection, runs into contact and holds.
    let mut c = probe_cycle(Injection::StaleState, u64::MAX, 0);
    let seen = run_daemon_loop(&mut c, 3000);
    assert!(seen.faults.is_empty(), "{:?}", seen.faults);
    assert_eq!(c.robot_state(), RobotState::Running);
    assert_writes_safe(&c);
}

#[test]
fn one_nan_sample_trips_non_finite_state_on_that_cycle() {
    let mut c = probe_cycle(Injection::NanState { joint: 3 }, AT, 1);
    let seen = run_daemon_loop(&mut c, 2000);
    let (_, code) = assert_tripped(&c, &seen, AT..=AT);
    assert_eq!(code, 2, "non-finite state");
    // The controller's next outputs may be poisoned: the guard still writes finite torques
    // (checked above) and the true arm comes to rest.
    // The tripped guard's hold is a pure damping `-D dq` over the robot's gravity compensation:
    // the true arm's model error (2 % mass, 2 mm COM) leaves a slow sag, not a fling.
    let v = c.hal.inner().ground_truth().tcp_velocity.norm();
    println!("TCP speed 1 s after the fault: {v:.4} m/s");
    assert!(v < 0.02, "arm moving at {v} m/s after the fault");
}

#[test]
fn a_frozen_state_packet_trips() {
    let mut c = probe_cycle(Injection::StaleState, AT, u64::MAX);
    let seen = run_daemon_loop(&mut c, 2000);
    // Without the stale check in `Cycle::read` the controller would act on the frozen state for
    // ~500 cycles, until the robot's own velocity limit (joint 6) stopped it: 20 stale samples
    // in a row must stop the robot, with their own code (9, stale state).
    let (at, code) = assert_tripped(&c, &seen, AT..=AT + 20);
    assert_eq!(code, 9, "stale state");
    assert_eq!(
        osif_msgs::FaultKind::from_u32(code),
        Some(osif_msgs::FaultKind::StaleState)
    );
    assert_eq!(
        c.hal.inner().fault(),
        None,
        "the guard, not the robot, stopped it"
    );
    println!("stale state: code {code} on stale sample {}", at - AT + 1);
}

#[test]
fn a_few_stale_samples_do_not_trip() {
    let mut c = probe_cycle(Injection::StaleState, AT, 10);
    let seen = run_daemon_loop(&mut c, 2000);
    assert!(seen.faults.is_empty(), "{:?}", seen.faults);
    assert_eq!(c.robot_state(), RobotState::Running);
    assert_writes_safe(&c);
}

#[test]
fn a_burst_of_25_dropped_cycles_trips_the_deadline_guard_and_5_do_not() {
    let mut c = probe_cycle(Injection::DropCycles { n: 25 }, AT, 1);
    let seen = run_daemon_loop(&mut c, 2000);
    // The loop learns of the gap from this cycle's seq and counts it after the cycle ran: the
    // guard sees the run on the next cycle.
    let (_, code) = assert_tripped(&c, &seen, AT + 1..=AT + 1);
    assert_eq!(code, 6, "deadline missed");
    assert_eq!(c.timing.missed_deadlines, 25);
    assert!(seen.deadline_events >= 1);

    let mut c = probe_cycle(Injection::DropCycles { n: 5 }, AT, 1);
    let seen = run_daemon_loop(&mut c, 2000);
    assert!(seen.faults.is_empty(), "{:?}", seen.faults);
    assert_eq!(c.timing.missed_deadlines, 5);
    assert_eq!(c.robot_state(), RobotState::Running);
    assert_writes_safe(&c);
}

#[test]
fn a_sensor_noise_burst_trips() {
    let inj = Injection::NoiseBurst {
        q_amp: 5e-3,
        tau_amp: 5.0,
    };
    let mut c = probe_cycle(inj, AT, 50);
    let seen = run_daemon_loop(&mut c, 2000);
    let (at, code) = assert_tripped(&c, &seen, AT..=AT + 50);
    println!(
        "noise burst: code {code} after {} noisy cycles",
        at - AT + 1
    );
}

#[test]
fn an_encoder_jump_into_the_limit_margin_trips_the_position_limit_of_that_joint() {
    // Joint 4 (index 3), -2.356 rad at the start and a few 10 mrad lower after 1 s of
    // approach, reads +2.33 rad off: past q_max - margin (-0.0898 rad).
    let inj = Injection::EncoderJump {
        joint: 3,
        rad: 2.33,
    };
    let mut c = probe_cycle(inj, AT, u64::MAX);
    let seen = run_daemon_loop(&mut c, 2000);
    let (_, code) = assert_tripped(&c, &seen, AT..=AT);
    assert_eq!(code, 23, "joint 4 position limit");
    assert_eq!(fault_description(code).map(|d| d.1), Some(Some(3)));
}

#[test]
fn a_small_encoder_jump_trips() {
    let inj = Injection::EncoderJump {
        joint: 1,
        rad: 0.05,
    };
    let mut c = probe_cycle(inj, AT, u64::MAX);
    let seen = run_daemon_loop(&mut c, 2000);
    let (at, code) = assert_tripped(&c, &seen, AT..=AT + 200);
    println!(
        "encoder jump 0.05 rad: code {code} {} cycles after the jump",
        at - AT
    );
}
