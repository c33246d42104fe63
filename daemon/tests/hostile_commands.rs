//! Hostile input through the daemon's own command handling: a real
//! `Service` with the real RT loop (`osif_rt::run_loop` around a `Cycle` on the simulated Panda,
//! 1 kHz lockstep) on a thread, a probe running under client A's lease.
//!
//! * `Service::handle` gets hostile commands (any kind code, version, client id, token and
//!   parameter bits): every one the rules refuse is refused with exactly the reason (and field)
//!   the rules give, and the daemon's state is unchanged: nothing reaches the RT thread, the
//!   lease (holder and token) and the RT side's robot state, running task and lease holder are
//!   as before. Commands without the lease (another client, a wrong token) are refused.
//! * `Service::handle_setpoint` gets hostile setpoints: none that is invalid, stale or without
//!   the lease is applied, and each is counted as refused with exactly the reason, field and
//!   seq the rules give (the state stream's `setpoints_*` fields). A burst of valid setpoints
//!   puts at most one per RT cycle into the RT queue.
//! * One lease holder at a time: a second client cannot take, renew, release or use the lease
//!   while it is held, and can once it is released.
//! * The daemon's parameter check (osif-msgs' validators with the config's limits) on 1e5
//!   hostile parameter sets against the same rules, and the controller's own check
//!   (`TaskParams::validate`) consistent with it.

#[path = "../../msgs/tests/strategy/mod.rs"]
mod strategy;
use osif_control::task::{TaskField, TaskKind, TaskLimits, TaskParamError, TaskParams};
use osif_daemon::svc::{Service, SvcSettings, task_params};
use osif_hal::Hal;
use osif_msgs::{
    CommandKind, CommandV2, FieldId, MoveParamsV1, PayloadV1, RefusalReason, RobotStateCode,
    SetpointV1, TaskParamsV2, WIRE_VERSION,
};
use osif_rt::channels::channels;
use osif_rt::{LoopPacing, cycle::Cycle, run_loop};
use osif_sim::{SimHal, SimPacing};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use std::cell::RefCell;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

const A: u64 = 0xA11CE;
const B: u64 = 0xB0B;
/// Hostile commands through `Service::handle`.
const SERVICE_CASES: u32 = 5_000;
/// Hostile setpoints through `Service::handle_setpoint`.
const SETPOINT_CASES: u32 = 5_000;
/// Hostile parameter sets through `TaskParams::validate`.
const PARAM_CASES: u32 = 100_000;

fn runner(cases: u32) -> TestRunner {
    TestRunner::new(Config {
        failure_persistence: None,
        ..Config::with_cases(cases)
    })
}

/// A Service whose RT loop runs the simulated Panda at 1 kHz on its own thread.
fn start_daemon() -> (Service, std::thread::JoinHandle<()>) {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let (non_rt, mut rt_end) = channels();
    let rt = std::thread::spawn(move || {
        let scenario = osif_testkit::paths::scenario("probe-20n");
        let mut hal = SimHal::from_scenario(&scenario, SimPacing::Lockstep).unwrap();
        let initial = hal.read().unwrap();
        let model = hal.nominal_model().clone();
        let mut cycle = Cycle::with_defaults(hal, model, initial, 7).unwrap();
        let pacing = LoopPacing::Lockstep {
            period_ns: 1_000_000,
            speed: 1.0,
        };
        run_loop(&mut cycle, &mut rt_end, pacing, None, &mut |_| {});
    });
    let svc = Service::new(
        SvcSettings {
            prefix: String::new(),
            node_name: "hostile".into(),
            // Long enough that the lease never expires during the test.
            lease_timeout: Duration::from_secs(600),
            state_event_hz: 0.0,
            task_limits: TaskLimits::default(),
            ack_timeout: Duration::from_secs(5),
            moves: None,
        },
        non_rt,
        7,
    );
    let t0 = Instant::now();
    while svc.shared().cycles_from_non_rt() < 10 {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "the RT loop does not run"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    (svc, rt)
}

/// Polls `cond` every millisecond for at most 5 s.
fn wait_for(mut cond: impl FnMut() -> bool, what: &str) {
    let t0 = Instant::now();
    while !cond() {
        assert!(t0.elapsed() < Duration::from_secs(5), "{what}");
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn cmd(kind: CommandKind, client: u64, token: u64, params: TaskParamsV2) -> CommandV2 {
    CommandV2::new(kind, client, token, 1).with_params(params)
}

/// A valid probe that keeps the robot Running for the whole test (60 s hold).
fn long_probe() -> TaskParamsV2 {
    TaskParamsV2 {
        f_imp_max: 10.0,
        f_ref: 20.0,
        hold_s: 60.0,
        max_travel_m: 0.3,
        timeout_s: 300.0,
        depth_m: 0.0,
        ..TaskParamsV2::base_down()
    }
}

/// Everything a command may not change when it is refused.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Snapshot {
    forwarded: u64,
    lease: Option<(u64, u64)>,
    lease_holder: u64,
    robot_state: u32,
    task_running: bool,
    last_setpoint_seq: u64,
}

fn snapshot(svc: &Service) -> Snapshot {
    let s = svc.shared();
    Snapshot {
        forwarded: svc.commands_forwarded(),
        lease: svc.lease(),
        lease_holder: s.lease_holder.load(Ordering::Relaxed),
        robot_state: s.robot_state_from_non_rt(),
        task_running: s.task_running.load(Ordering::Relaxed),
        last_setpoint_seq: svc.last_setpoint_seq(),
    }
}

// ---- the rules, written from the docs (svc/mod.rs, msgs CommandKind::needs_lease) ----

/// The parameter rules, from the controller's view of the parameters plus the wire's raw frame
/// code (the conversion reads an unknown code as the base frame).
fn rule_params(
    p: &TaskParams,
    frame_code: u32,
    l: &TaskLimits,
) -> Result<(), (RefusalReason, FieldId)> {
    let mut fields = vec![
        (p.f_imp_max, l.f_imp_max, FieldId::FImpMax),
        (p.f_ref, l.f_ref, FieldId::FRef),
        (p.hold_s, l.hold_s, FieldId::HoldS),
        (p.max_travel_m, l.max_travel_m, FieldId::MaxTravelM),
        (p.timeout_s, l.timeout_s, FieldId::TimeoutS),
    ];
    // A probe has no depth: exactly 0 (a non-zero one means the client mixed up the tasks).
    fields.push((
        p.depth_m,
        if p.kind == TaskKind::Assemble {
            l.depth_m
        } else {
            [0.0, 0.0]
        },
        FieldId::DepthM,
    ));
    for (v, [lo, hi], f) in fields {
        if v.is_nan() || v.is_infinite() {
            return Err((RefusalReason::NotFinite, f));
        }
        if v < lo || v > hi {
            return Err((RefusalReason::OutOfRange, f));
        }
    }
    // Then the axis: a unit direction (within 1e-3), a clearance in [0, max travel), a frame.
    if p.direction.iter().any(|v| !v.is_finite()) {
        return Err((RefusalReason::NotFinite, FieldId::Direction));
    }
    let norm = p.direction.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !(0.999..=1.001).contains(&norm) {
        return Err((RefusalReason::OutOfRange, FieldId::Direction));
    }
    if !p.clear_m.is_finite() {
        return Err((RefusalReason::NotFinite, FieldId::ClearM));
    }
    if !(0.0..p.max_travel_m).contains(&p.clear_m) {
        return Err((RefusalReason::OutOfRange, FieldId::ClearM));
    }
    if frame_code > 1 {
        return Err((RefusalReason::OutOfRange, FieldId::DirectionFrame));
    }
    // The stiffest expected surface: 0 (the configured one) or 100 N/m to 10 MN/m.
    if p.k_e_max != 0.0 && !(100.0..=1e7).contains(&p.k_e_max) {
        return Err((RefusalReason::OutOfRange, FieldId::KeMax));
    }
    Ok(())
}

#[derive(Debug, PartialEq)]
enum Expect {
    Refused(RefusalReason, FieldId),
    /// Accepted without touching the RT side or the lease (`Status`).
    AcceptedNoChange,
    /// A valid command that legitimately changes state: not sent.
    Skip,
}

fn rule_command(c: &CommandV2, token: u64, l: &TaskLimits) -> Expect {
    use Expect::*;
    if c.wire_version != WIRE_VERSION {
        return Refused(RefusalReason::VersionMismatch, FieldId::None);
    }
    let Some(kind) = CommandKind::from_u32(c.kind) else {
        return Refused(RefusalReason::UnknownCommand, FieldId::None);
    };
    let anyone = matches!(
        kind,
        CommandKind::AcquireLease | CommandKind::Stop | CommandKind::Hold | CommandKind::Status
    );
    if !anyone {
        if c.client_id != A {
            return Refused(RefusalReason::LeaseHeldByOther, FieldId::None);
        }
        if c.lease_token != token {
            return Refused(RefusalReason::BadLeaseToken, FieldId::None);
        }
    }
    match kind {
        CommandKind::AcquireLease if c.client_id != A => {
            Refused(RefusalReason::LeaseHeldByOther, FieldId::None)
        }
        CommandKind::Status => AcceptedNoChange,
        CommandKind::StartProbe | CommandKind::StartAssemble => {
            let k = if kind == CommandKind::StartProbe {
                TaskKind::Probe
            } else {
                TaskKind::Assemble
            };
            match rule_params(&task_params(k, &c.params), c.params.direction_frame, l) {
                Err((r, f)) => Refused(r, f),
                Ok(()) => Skip,
            }
        }
        CommandKind::SetSetpoint => {
            let mut p = task_params(TaskKind::Probe, &probe_v1());
            p.f_imp_max = c.params.f_imp_max;
            p.f_ref = c.params.f_ref;
            match rule_params(&p, 0, l) {
                Err((r, f)) => Refused(r, f),
                Ok(()) => Skip,
            }
        }
        _ => Skip,
    }
}

/// In-range values for the fields `SetSetpoint` ignores.
fn probe_v1() -> TaskParamsV2 {
    osif_daemon::svc::wire_params(&TaskParams::probe())
}

/// The daemon's verdict on a setpoint sample, from the docs (svc/mod.rs, `SetpointV1`): the
/// lease first (no lease, wrong token), then the content (wire version, a non-empty mask of
/// known bits, each masked field finite and in the config's range), then a newer `seq`.
fn setpoint_rule(
    s: &SetpointV1,
    token: u64,
    last_seq: u64,
    l: &TaskLimits,
) -> Result<(), (RefusalReason, FieldId)> {
    if s.lease_token != token {
        return Err((RefusalReason::BadLeaseToken, FieldId::None));
    }
    if s.wire_version != WIRE_VERSION {
        return Err((RefusalReason::VersionMismatch, FieldId::None));
    }
    if s.valid_mask == 0 || s.valid_mask & !SetpointV1::KNOWN_BITS != 0 {
        return Err((RefusalReason::OutOfRange, FieldId::ValidMask));
    }
    for (bit, v, [lo, hi], f) in [
        (
            SetpointV1::F_REF_IMP_VALID,
            s.f_ref_imp,
            l.f_imp_max,
            FieldId::FRefImp,
        ),
        (SetpointV1::F_REF_VALID, s.f_ref, l.f_ref, FieldId::FRef),
    ] {
        if s.valid_mask & bit == 0 {
            continue;
        }
        if !v.is_finite() {
            return Err((RefusalReason::NotFinite, f));
        }
        if v < lo || v > hi {
            return Err((RefusalReason::OutOfRange, f));
        }
    }
    if s.seq <= last_seq {
        return Err((RefusalReason::StaleSequence, FieldId::None));
    }
    Ok(())
}

// ---- hostile values ----

fn hostile_f64() -> impl Strategy<Value = f64> {
    let l = TaskLimits::default();
    let mut edges = vec![
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        0.0,
        -0.0,
        f64::MAX,
    ];
    for [lo, hi] in [
        l.f_imp_max,
        l.f_ref,
        l.hold_s,
        l.max_travel_m,
        l.timeout_s,
        l.depth_m,
    ] {
        for x in [lo, hi] {
            edges.extend([
                x,
                -x,
                f64::from_bits(x.to_bits().wrapping_add(1)),
                f64::from_bits(x.to_bits().wrapping_sub(1)),
            ]);
        }
    }
    prop_oneof![
        2 => prop::sample::select(edges),
        1 => any::<u64>().prop_map(f64::from_bits),
        1 => -10.0..700.0f64,
    ]
}

fn hostile_params() -> BoxedStrategy<TaskParamsV2> {
    strategy::hostile_params(|| hostile_f64().boxed())
}

fn hostile_command(token: u64) -> impl Strategy<Value = CommandV2> {
    (
        prop_oneof![2 => Just(A), 2 => Just(B), 1 => any::<u64>()],
        prop_oneof![2 => Just(token), 1 => Just(0u64), 1 => Just(token ^ 1), 1 => any::<u64>()],
        any::<u64>(),
        hostile_params(),
        prop_oneof![6 => 0u32..=11, 1 => any::<u32>()],
        prop_oneof![8 => Just(WIRE_VERSION), 1 => any::<u32>()],
    )
        .prop_map(
            |(client_id, lease_token, request_seq, params, kind, wire_version)| CommandV2 {
                client_id,
                lease_token,
                request_seq,
                params,
                motion: MoveParamsV1::zeroed(),
                payload: PayloadV1::zeroed(),
                kind,
                wire_version,
            },
        )
}

fn hostile_setpoint(token: u64) -> impl Strategy<Value = SetpointV1> {
    (
        prop_oneof![2 => Just(token), 1 => Just(0u64), 1 => any::<u64>()],
        prop_oneof![1 => Just(0u64), 2 => any::<u64>()],
        hostile_f64(),
        hostile_f64(),
        prop_oneof![4 => 0u32..=7, 1 => any::<u32>()],
        prop_oneof![8 => Just(WIRE_VERSION), 1 => any::<u32>()],
    )
        .prop_map(
            |(lease_token, seq, f_ref_imp, f_ref, valid_mask, wire_version)| SetpointV1 {
                lease_token,
                seq,
                f_ref_imp,
                f_ref,
                valid_mask,
                wire_version,
            },
        )
}

#[test]
fn hostile_commands_and_setpoints_change_nothing_and_one_lease_holder_at_a_time() {
    // It waits on the RT loop's thread.
    let _w = osif_testkit::Watchdog::arm(
        "hostile_commands_and_setpoints_change_nothing_and_one_lease_holder_at_a_time",
        Duration::from_secs(600),
    );
    let (mut svc, rt) = start_daemon();
    let limits = TaskLimits::default();

    // One lease holder at a time.
    let r = svc.handle(&cmd(
        CommandKind::AcquireLease,
        A,
        0,
        TaskParamsV2::zeroed(),
    ));
    assert!(r.accepted, "{r:?}");
    let token = r.lease_token;
    assert_ne!(token, 0);
    for kind in [
        CommandKind::AcquireLease,
        CommandKind::RenewLease,
        CommandKind::ReleaseLease,
        CommandKind::StartProbe,
        CommandKind::Recover,
        CommandKind::SetSetpoint,
    ] {
        let before = snapshot(&svc);
        // B, with no token and with A's token (stolen): refused, nothing changes.
        for t in [0, token] {
            let r = svc.handle(&cmd(kind, B, t, long_probe()));
            assert!(!r.accepted, "{kind:?} from B accepted");
            assert_eq!(
                r.reason().unwrap(),
                RefusalReason::LeaseHeldByOther,
                "{kind:?}"
            );
            assert_eq!(r.lease_token, 0, "B was told the token");
            assert_eq!(snapshot(&svc), before, "{kind:?} from B changed state");
        }
    }
    // A with a wrong token is refused too.
    let r = svc.handle(&cmd(CommandKind::RenewLease, A, token ^ 1, long_probe()));
    assert_eq!(r.reason().unwrap(), RefusalReason::BadLeaseToken);

    // The probe A runs during the hostile phase.
    let r = svc.handle(&cmd(CommandKind::StartProbe, A, token, long_probe()));
    assert!(r.accepted, "{r:?}");
    let t0 = Instant::now();
    while !svc.shared().task_running.load(Ordering::Relaxed) {
        assert!(t0.elapsed() < Duration::from_secs(5));
        std::thread::sleep(Duration::from_millis(1));
    }
    let start = snapshot(&svc);
    assert_eq!(start.robot_state, RobotStateCode::Running.as_u32());
    assert_eq!(start.lease, Some((A, token)));
    assert_eq!(start.lease_holder, A);

    // Hostile commands.
    let t = Instant::now();
    let svc_cell = RefCell::new(&mut svc);
    let counts = RefCell::new([0u32; 3]);
    runner(SERVICE_CASES)
        .run(&hostile_command(token), |c| {
            let mut svc = svc_cell.borrow_mut();
            let expect = rule_command(&c, token, &limits);
            let mut n = counts.borrow_mut();
            if expect == Expect::Skip {
                n[2] += 1;
                return Ok(());
            }
            let before = snapshot(&svc);
            let r = svc.handle(&c);
            prop_assert_eq!(r.request_seq, c.request_seq);
            prop_assert_eq!(r.wire_version, WIRE_VERSION);
            prop_assert_eq!(r.daemon_instance_id, 7);
            match expect {
                Expect::Refused(reason, field) => {
                    n[0] += 1;
                    prop_assert!(!r.accepted, "accepted: {:?}", c);
                    prop_assert_eq!(r.reason(), Ok(reason), "{:?}", c);
                    prop_assert_eq!(r.field(), Ok(field), "{:?}", c);
                }
                _ => {
                    n[1] += 1;
                    prop_assert!(r.accepted, "{:?}", c);
                }
            }
            // Only the holder is told the token.
            if c.client_id != A {
                prop_assert_eq!(r.lease_token, 0);
            }
            let after = snapshot(&svc);
            prop_assert_eq!(after, before, "state changed by {:?}", c);
            Ok(())
        })
        .unwrap();
    let n = *counts.borrow();
    eprintln!(
        "{SERVICE_CASES} hostile commands in {:.1} s: {} refused, {} status, {} valid (not sent)",
        t.elapsed().as_secs_f64(),
        n[0],
        n[1],
        n[2]
    );
    assert!(
        n[0] > SERVICE_CASES / 2,
        "too few refusals exercised: {n:?}"
    );

    // Hostile setpoints.
    let t = Instant::now();
    let skipped = RefCell::new(0u32);
    runner(SETPOINT_CASES)
        .run(&hostile_setpoint(token), |s| {
            let mut svc = svc_cell.borrow_mut();
            let before = snapshot(&svc);
            let Err((reason, field)) = setpoint_rule(&s, token, before.last_setpoint_seq, &limits)
            else {
                *skipped.borrow_mut() += 1;
                return Ok(());
            };
            let counts = svc.shared().setpoints.counts();
            svc.handle_setpoint(&s);
            svc.forward_setpoint();
            prop_assert_eq!(snapshot(&svc), before, "applied: {:?}", s);
            // Refused with the reason code the rules give, and counted.
            let after = svc.shared().setpoints.counts();
            prop_assert_eq!(after.received, counts.received + 1);
            prop_assert_eq!(after.refused, counts.refused + 1);
            prop_assert_eq!(after.applied, counts.applied);
            prop_assert_eq!(
                after.last_refusal,
                (reason.as_u32(), field.as_u32(), s.seq & ((1 << 48) - 1)),
                "{:?}",
                s
            );
            Ok(())
        })
        .unwrap();
    eprintln!(
        "{SETPOINT_CASES} hostile setpoints in {:.1} s ({} valid, not sent)",
        t.elapsed().as_secs_f64(),
        skipped.borrow()
    );
    let svc = svc_cell.into_inner();

    // A valid setpoint is still applied (the check above is not vacuous), then a replay of it
    // (same seq) is not.
    let s = SetpointV1::new(token, 5, Some(12.0), Some(25.0));
    let before = snapshot(svc);
    svc.handle_setpoint(&s);
    svc.forward_setpoint();
    assert_eq!(svc.commands_forwarded(), before.forwarded + 1);
    assert_eq!(svc.last_setpoint_seq(), 5);
    let before = snapshot(svc);
    svc.handle_setpoint(&s);
    assert_eq!(snapshot(svc), before);
    // A mask with an unknown bit is not applied, even with valid values.
    let mut s = SetpointV1::new(token, 6, Some(12.0), Some(25.0));
    s.valid_mask |= 1 << 7;
    svc.handle_setpoint(&s);
    assert_eq!(snapshot(svc), before);
    // The RT thread applies the valid one; a one-field setpoint is applied too (the other
    // field keeps the task's value).
    let applied = |svc: &Service| svc.shared().setpoints.counts().applied;
    wait_for(|| applied(svc) >= 1, "the valid setpoint was not applied");
    svc.handle_setpoint(&SetpointV1::new(token, 7, None, Some(22.0)));
    svc.forward_setpoint();
    wait_for(
        || applied(svc) >= 2,
        "the one-field setpoint was not applied",
    );

    // A burst of valid setpoints (a flood, far faster than 1 kHz): at most one is in the RT
    // queue at a time, so the RT thread takes at most one per cycle, and the last one lands.
    let (forwarded0, cycles0, applied0) = (
        svc.commands_forwarded(),
        svc.shared().cycles_from_non_rt(),
        applied(svc),
    );
    for i in 0..5_000u64 {
        let f = 10.0 + (i % 40) as f64;
        svc.handle_setpoint(&SetpointV1::new(token, 100 + i, Some(12.0), Some(f)));
        svc.forward_setpoint();
    }
    let sent = svc.commands_forwarded() - forwarded0;
    let cycles = svc.shared().cycles_from_non_rt() - cycles0;
    assert!(sent >= 1, "nothing forwarded");
    assert!(
        sent <= cycles + 1,
        "{sent} setpoints forwarded in {cycles} RT cycles"
    );
    let last = svc.commands_forwarded();
    wait_for(
        || {
            svc.forward_setpoint();
            svc.commands_forwarded() > last || svc.shared().setpoints.counts().applied > applied0
        },
        "the pending setpoint was never forwarded",
    );
    let c = svc.shared().setpoints.counts();
    assert!(c.received >= c.applied + c.refused, "{c:?}");

    // Still running, still A's.
    let end = snapshot(svc);
    assert_eq!(end.robot_state, RobotStateCode::Running.as_u32());
    assert!(end.task_running);
    assert_eq!(end.lease, Some((A, token)));

    // Released: now B may take it, and A's old token is worthless.
    let r = svc.handle(&cmd(
        CommandKind::ReleaseLease,
        A,
        token,
        TaskParamsV2::zeroed(),
    ));
    assert!(r.accepted);
    let r = svc.handle(&cmd(
        CommandKind::AcquireLease,
        B,
        0,
        TaskParamsV2::zeroed(),
    ));
    assert!(r.accepted, "{r:?}");
    let tb = r.lease_token;
    assert_ne!(tb, token);
    assert_eq!(svc.shared().lease_holder.load(Ordering::Relaxed), B);
    let r = svc.handle(&cmd(CommandKind::StartProbe, A, token, long_probe()));
    assert_eq!(r.reason().unwrap(), RefusalReason::LeaseHeldByOther);
    let r = svc.handle(&cmd(
        CommandKind::AcquireLease,
        A,
        token,
        TaskParamsV2::zeroed(),
    ));
    assert_eq!(r.reason().unwrap(), RefusalReason::LeaseHeldByOther);

    svc.shutdown(Duration::from_secs(5));
    rt.join().unwrap();
}

#[test]
fn the_daemons_parameter_check_refuses_every_hostile_set_with_its_field() {
    let limits = TaskLimits::default();
    let t = Instant::now();
    runner(PARAM_CASES)
        .run(&(hostile_params(), any::<bool>()), |(p, assemble)| {
            let kind = if assemble {
                TaskKind::Assemble
            } else {
                TaskKind::Probe
            };
            let tp = task_params(kind, &p);
            // What the service checks: the wire validator with the config's ranges.
            let got_wire = if assemble {
                p.validate_assemble(&limits)
            } else {
                p.validate_probe(&limits)
            };
            prop_assert_eq!(
                got_wire,
                rule_params(&tp, p.direction_frame, &limits),
                "{:?}",
                tp
            );
            // The controller's own check (defence in depth) checks the same fields in the same
            // order, except a probe's depth: it never refuses what the service accepted, and
            // when it refuses, the service refused the same field for the same reason.
            let got = match tp.validate(&limits) {
                Ok(()) => Ok(()),
                Err(TaskParamError::NotFinite(f)) => Err((RefusalReason::NotFinite, field(f))),
                Err(TaskParamError::OutOfRange {
                    field: f,
                    value,
                    min,
                    max,
                }) => {
                    prop_assert!(value < min || value > max);
                    Err((RefusalReason::OutOfRange, field(f)))
                }
            };
            if got_wire.is_ok() {
                prop_assert_eq!(got, Ok(()), "{:?}", tp);
            }
            if got.is_err() {
                // The same refusal, except that the service checks a probe's depth (exactly 0)
                // before the axis fields and the controller does not check it at all.
                let probe_depth = !assemble && got_wire.map_err(|e| e.1) == Err(FieldId::DepthM);
                if !probe_depth {
                    prop_assert_eq!(got, got_wire, "{:?}", tp);
                }
                prop_assert!(got_wire.is_err());
            }
            Ok(())
        })
        .unwrap();
    eprintln!(
        "{PARAM_CASES} hostile parameter sets in {:.1} s",
        t.elapsed().as_secs_f64()
    );
}

fn field(f: TaskField) -> FieldId {
    match f {
        TaskField::FImpMax => FieldId::FImpMax,
        TaskField::FRef => FieldId::FRef,
        TaskField::HoldS => FieldId::HoldS,
        TaskField::MaxTravelM => FieldId::MaxTravelM,
        TaskField::TimeoutS => FieldId::TimeoutS,
        TaskField::DepthM => FieldId::DepthM,
        TaskField::Direction => FieldId::Direction,
        TaskField::ClearM => FieldId::ClearM,
        TaskField::KeMax => FieldId::KeMax,
    }
}
