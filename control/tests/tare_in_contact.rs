//! A tare taken in contact (defence in depth): the free-space tare of spec §3 absorbs whatever
//! force the arm carries when a task starts; started while the arm already presses on the
//! surface, the task would believe it is in free space and press `f_ref` on top (a soak once
//! ended at a guard stop at 86 N this way). [`WrenchTare`] rejects an average that looks like
//! contact (the absolute check `|f| > max_force_n`, the relative check against the last
//! accepted tare `|f - f_accepted| > max_shift_n`) and the task aborts with
//! [`AbortReason::TareInContact`] without moving towards the surface.
//!
//! On the simulated Panda in lockstep, through osifd's cycle (`osif_rt::Cycle`: controller →
//! safety guard → write, its commands and state machine), with the simulator's ground truth: the surface is raised under the TCP until it presses with a
//! chosen force, then a probe starts. And the other side: free-space tares at the shipped
//! scenarios and at random reachable poses, with the sim's model errors, are never rejected.
//! `measure_free_space_tares` (ignored) prints the measurements behind the defaults.

use nalgebra::{Vector3, Vector6};
use osif_control::controller::{Controller, ControllerConfig, EstimatorKind};
use osif_control::safety::SafetyLimits;
use osif_control::task::{AbortReason, TaskInput, TaskOutcome, TaskParams, TaskPhase, TaskRunner};
use osif_control::wrench::{
    DEFAULT_TARE_MAX_FORCE_N, DEFAULT_TARE_MAX_SHIFT_N, TareLimits, TarePhase, TareRejection,
    WrenchTare,
};
use osif_hal::{Hal, JointState, JointVector};
use osif_sim::scenario::{EnvironmentConfig, Scenario};
use osif_sim::{ContactMaterial, EnvironmentKind, SimHal, SimPacing, Surface};
use osif_testkit::alloc::CountingAllocator;
use osif_testkit::closed_loop::{Rig, RobotState};
use osif_testkit::paths::scenario;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

// =============================================================================================
// The closed loop: osifd's cycle on the simulated Panda (`osif_testkit::closed_loop::Rig`)
// =============================================================================================

/// A tare-only task: starts a probe, runs until its tare phase ends, then stops it (in the
/// first approach cycle: the arm has not moved). The tare's force when accepted, `None` when
/// rejected.
fn tare(r: &mut Rig) -> Option<Vector3<f64>> {
    r.start_task(TaskParams::probe());
    for _ in 0..1000 {
        r.step();
        if r.output().task_phase != Some(TaskPhase::Tare) {
            break;
        }
    }
    let accepted = r.output().task_phase == Some(TaskPhase::Approach);
    let f = r.output().tare.fixed_rows::<3>(0).into_owned();
    r.stop();
    r.step();
    accepted.then_some(f)
}

/// Runs a whole task; its outcome, and whether its tare was accepted.
fn task(r: &mut Rig, p: TaskParams, max_cycles: usize) -> (TaskOutcome, bool) {
    r.start_task(p);
    let mut approached = false;
    for _ in 0..max_cycles {
        r.step();
        approached |= r.output().task_phase == Some(TaskPhase::Approach);
        if r.output().task_phase == Some(TaskPhase::Finished) {
            break;
        }
    }
    (r.outcome().unwrap(), approached)
}

/// Raises a 10 kN/m surface under the TCP at 2 mm/s until it presses with `target_n` (true
/// force), keeps it there and lets the arm settle for 2 s; again while the settled force is
/// below 93 % of the target (a compliant hold yields, the force relaxes). The settled true
/// force.
fn press(r: &mut Rig, target_n: f64) -> f64 {
    let material = ContactMaterial::new(1e4, 0.5, 0.3);
    let mut height = r.truth().tcp_position.z - 1e-3;
    for _ in 0..5 {
        let mut reached = false;
        for _ in 0..20_000 {
            r.cycle
                .hal
                .set_environment(EnvironmentKind::Surface(Surface {
                    normal: Vector3::z(),
                    height,
                    material,
                }));
            if r.step_truth().contact_wrench[2] >= target_n {
                reached = true;
                break;
            }
            height += 2e-6;
        }
        assert!(reached, "the surface never pressed with {target_n} N");
        let f = r.run(2000).contact_wrench[2];
        if f >= 0.93 * target_n {
            return f;
        }
    }
    panic!("the force never settled near {target_n} N");
}

/// The ready-pose scenario `name` with the environment removed (the tests place their own).
fn free_scenario(name: &str) -> Scenario {
    Scenario {
        environment: EnvironmentConfig::None,
        ..scenario(name)
    }
}

// =============================================================================================
// In contact: rejected, and nothing presses harder
// =============================================================================================

/// How the pressing case is set up.
#[derive(Debug, Clone, Copy)]
struct PressCase {
    scenario: &'static str,
    estimator: EstimatorKind,
    /// True force the surface presses with at the task start (about), N.
    press_n: f64,
    /// A free-space tare was accepted before the surface came (the relative check is armed).
    history: bool,
    /// Which check must catch it: true = the absolute one.
    expect_force_check: bool,
}

/// Runs one case: press, start a probe, follow it until 2 s after it finished, twice (a
/// second task started in the same contact is rejected too).
fn pressing_probe_is_rejected(case: PressCase) {
    let mut r = Rig::with_estimator(&free_scenario(case.scenario), case.estimator);
    r.run(50);
    if case.history {
        assert!(
            tare(&mut r).is_some(),
            "{case:?}: the free-space tare was rejected"
        );
        r.run(300);
    }
    press(&mut r, case.press_n);
    for attempt in 0..2 {
        let truth = r.truth();
        let (f_start, z_start) = (truth.contact_wrench[2], truth.tcp_position.z);
        let f_allowed = f_start + (0.1 * f_start).max(0.5);
        r.allocations = 0;
        r.start_task(TaskParams::probe());
        let (mut f_max, mut z_min) = (f_start, z_start);
        let mut finished_at = None;
        for k in 0..3000 {
            let t = r.step_truth();
            f_max = f_max.max(t.contact_wrench[2]);
            z_min = z_min.min(t.tcp_position.z);
            assert!(
                !matches!(
                    r.output().task_phase,
                    Some(TaskPhase::Approach | TaskPhase::Contact | TaskPhase::Hold)
                ),
                "{case:?}: the task approached (phase {:?})",
                r.output().task_phase
            );
            if finished_at.is_none() && r.output().task_phase == Some(TaskPhase::Finished) {
                finished_at = Some(k);
            }
            if finished_at.is_some_and(|f| k >= f + 2000) {
                break;
            }
        }
        let outcome = r.outcome().unwrap();
        let rejection = r.controller().wrench_tare().rejection();
        println!(
            "{} {} {:.1} N, history {}, attempt {attempt}: {outcome:?} ({rejection:?}) after \
             {:?} cycles; true force at start {f_start:.2} N, max {f_max:.2} N (allowed \
             {f_allowed:.2}); z min {:+.3} mm from the start",
            case.scenario,
            case.estimator.as_str(),
            case.press_n,
            case.history,
            finished_at,
            (z_min - z_start) * 1e3
        );
        assert_eq!(
            outcome,
            TaskOutcome::Aborted(AbortReason::TareInContact),
            "{case:?}"
        );
        // The tare completes after the 100 + 100 cycles and the task ends in that cycle.
        assert_eq!(finished_at, Some(199), "{case:?}");
        match (case.expect_force_check, rejection) {
            (true, Some(TareRejection::Force { force_n })) => {
                assert!(force_n > DEFAULT_TARE_MAX_FORCE_N)
            }
            // The relative check runs after the absolute one passed: |f| <= max_force_n.
            (false, Some(TareRejection::Shift { shift_n })) => {
                assert!(shift_n > DEFAULT_TARE_MAX_SHIFT_N)
            }
            (_, other) => panic!("{case:?}: rejected by {other:?}"),
        }
        assert_eq!(r.controller().wrench_tare().phase(), TarePhase::Rejected);
        assert_eq!(
            r.output().tare,
            Vector6::zeros(),
            "a rejected tare stays zero"
        );
        assert!(
            f_max <= f_allowed,
            "{case:?}: the true force rose from {f_start:.2} N to {f_max:.2} N"
        );
        assert!(
            z_min >= z_start - 1e-3,
            "{case:?}: the TCP went {:.3} mm below its start",
            (z_start - z_min) * 1e3
        );
        assert!(!r.faulted(), "{case:?}: fault {:?}", r.guard_fault());
        assert_eq!(r.allocations, 0, "{case:?}: the cycle allocated");
    }
}

#[test]
fn a_probe_started_pressing_20n_is_rejected_by_the_absolute_check() {
    // Without history (the first task after start-up) and with.
    for history in [false, true] {
        pressing_probe_is_rejected(PressCase {
            scenario: "probe-10n",
            estimator: EstimatorKind::Ekf,
            press_n: 20.0,
            history,
            expect_force_check: true,
        });
    }
}

#[test]
fn a_probe_started_pressing_3n_or_8n_is_rejected_by_the_relative_check() {
    // |f| stays below max_force_n (the absolute check alone would accept both and press f_ref
    // on top); the change from the free-space tare before gives them away.
    for (scenario, estimator, press_n) in [
        ("probe-10n", EstimatorKind::Ekf, 3.0),
        ("probe-10n", EstimatorKind::Ekf, 8.0),
        ("probe-10n", EstimatorKind::Observer, 8.0),
        // The undeclared 0.5 kg part biases f_z by -6 N: 8 N of contact leaves |f| ~2 N.
        ("assemble-aligned", EstimatorKind::Ekf, 8.0),
    ] {
        pressing_probe_is_rejected(PressCase {
            scenario,
            estimator,
            press_n,
            history: true,
            expect_force_check: false,
        });
    }
}

#[test]
fn reset_to_and_forget_tare_clear_the_relative_check_and_an_infinite_max_shift_disables_it() {
    let pressing = |cfg: ControllerConfig| {
        let mut r = Rig::new(&free_scenario("probe-10n"), cfg);
        r.run(50);
        assert!(tare(&mut r).is_some());
        assert!(r.controller().wrench_tare().accepted_force().is_some());
        r.run(300);
        press(&mut r, 3.0);
        r
    };
    // Armed: rejected; after a fault and `recover` (which resets the controller at the
    // measured state: `Controller::reset_to`) the history is gone and the 3 N, below the
    // absolute limit, is accepted. The fault: a run of missed deadlines, a stalled loop.
    let mut r = pressing(ControllerConfig::default());
    assert_eq!(tare(&mut r), None);
    assert!(matches!(
        r.controller().wrench_tare().rejection(),
        Some(TareRejection::Shift { .. })
    ));
    assert_eq!(
        r.outcome(),
        Some(TaskOutcome::Aborted(AbortReason::TareInContact))
    );
    r.step_after_missed(SafetyLimits::default().max_missed_run);
    assert_eq!(r.robot_state(), RobotState::Fault);
    r.recover();
    assert_eq!(r.robot_state(), RobotState::Idle);
    assert_eq!(r.controller().wrench_tare().accepted_force(), None);
    assert_eq!(r.controller().wrench_tare().phase(), TarePhase::Settling);
    r.run(50);
    let absorbed = tare(&mut r).expect("accepted after reset_to");
    println!("after reset_to: accepted {absorbed:?} (what the arm carries after the recover)");
    assert!(absorbed.norm() < DEFAULT_TARE_MAX_FORCE_N);
    // `recover` while not faulted (`Controller::forget_tare`: a deliberate payload change)
    // forgets the history the same way, without a reset.
    let mut r = pressing(ControllerConfig::default());
    assert_eq!(tare(&mut r), None);
    assert_eq!(r.robot_state(), RobotState::Holding);
    r.recover();
    assert_eq!(r.controller().wrench_tare().accepted_force(), None);
    assert!(tare(&mut r).is_some(), "still rejected after forget_tare");
    // With max_shift_n = inf the same contact is accepted.
    let mut r = pressing(ControllerConfig {
        tare_max_shift_n: f64::INFINITY,
        ..ControllerConfig::default()
    });
    assert!(tare(&mut r).is_some(), "max_shift_n = inf still rejected");
}

#[test]
fn the_limits_are_validated_when_the_controller_is_built() {
    let sc = free_scenario("free");
    let sim = SimHal::from_scenario(&sc, SimPacing::Lockstep).unwrap();
    let state = JointState::at_rest(sc.q0);
    for (force, shift, ok) in [
        (10.0, 2.0, true),
        (f64::INFINITY, f64::INFINITY, true),
        (0.0, 2.0, false),
        (10.0, -1.0, false),
        (f64::NAN, 2.0, false),
        (10.0, f64::NAN, false),
        (f64::NEG_INFINITY, 2.0, false),
    ] {
        let cfg = ControllerConfig {
            tare_max_force_n: force,
            tare_max_shift_n: shift,
            ..ControllerConfig::default()
        };
        let built = Controller::new(
            cfg,
            sim.nominal_model().clone(),
            &sim.capabilities(),
            &state,
        );
        assert_eq!(built.is_ok(), ok, "({force}, {shift}): {:?}", built.err());
    }
}

// =============================================================================================
// Free space: never rejected
// =============================================================================================

/// The free-space tare forces and tare-to-tare changes seen.
#[derive(Debug, Clone, Copy)]
struct Seen {
    min_force_n: f64,
    force_n: f64,
    shift_n: f64,
    tares: usize,
}

impl Default for Seen {
    fn default() -> Self {
        Self {
            min_force_n: f64::INFINITY,
            force_n: 0.0,
            shift_n: 0.0,
            tares: 0,
        }
    }
}

impl Seen {
    fn add(&mut self, f: &Vector3<f64>, previous: Option<&Vector3<f64>>) {
        self.min_force_n = self.min_force_n.min(f.norm());
        self.force_n = self.force_n.max(f.norm());
        if let Some(p) = previous {
            self.shift_n = self.shift_n.max((f - p).norm());
        }
        self.tares += 1;
    }

    fn merge(&mut self, o: &Seen) {
        self.min_force_n = self.min_force_n.min(o.min_force_n);
        self.force_n = self.force_n.max(o.force_n);
        self.shift_n = self.shift_n.max(o.shift_n);
        self.tares += o.tares;
    }

    /// Fails when the margins to the defaults erode (before a real rejection would).
    fn assert_margins(&self, what: &str) {
        println!(
            "{what}: {} tares, max |f| {:.3} N (limit {DEFAULT_TARE_MAX_FORCE_N}), max change \
             {:.3} N (limit {DEFAULT_TARE_MAX_SHIFT_N})",
            self.tares, self.force_n, self.shift_n
        );
        assert!(self.force_n <= 0.8 * DEFAULT_TARE_MAX_FORCE_N, "{what}");
        assert!(self.shift_n <= 0.75 * DEFAULT_TARE_MAX_SHIFT_N, "{what}");
    }
}

const ESTIMATORS: [EstimatorKind; 3] = [
    EstimatorKind::Ekf,
    EstimatorKind::Observer,
    EstimatorKind::Sensor,
];

/// Every shipped scenario and estimator at the ready pose: three tares 0.3 s apart, the
/// scenario's own whole task (its tare included), and two tares after it.
/// A rig that settled 50 cycles, then three free-space tares 300 cycles apart (each must be
/// accepted): the rig, what they measured, and the last one's force.
fn three_free_tares(
    sc: &Scenario,
    est: EstimatorKind,
    what: &str,
) -> (Rig, Seen, Option<Vector3<f64>>) {
    let mut r = Rig::with_estimator(sc, est);
    r.run(50);
    let mut seen = Seen::default();
    let mut last: Option<Vector3<f64>> = None;
    for _ in 0..3 {
        accept_tare(&mut r, what, &mut seen, &mut last);
        r.run(300);
    }
    (r, seen, last)
}

/// One free-space tare, which must be accepted: added to `seen` (its change from `last`).
fn accept_tare(r: &mut Rig, what: &str, seen: &mut Seen, last: &mut Option<Vector3<f64>>) {
    let f = tare(r).unwrap_or_else(|| {
        panic!(
            "{what}: free-space tare rejected: {:?}",
            r.controller().wrench_tare().rejection()
        )
    });
    seen.add(&f, last.as_ref());
    *last = Some(f);
}

fn sweep_shipped_scenarios() -> Seen {
    let mut seen = Seen::default();
    for name in [
        "free",
        "probe-10n",
        "probe-20n",
        "probe-soft",
        "probe-stiff",
        "assemble-aligned",
        "assemble-precollision",
    ] {
        let sc = scenario(name);
        for est in ESTIMATORS {
            let what = format!("{name} {}", est.as_str());
            let (mut r, mut run_seen, mut last) = three_free_tares(&sc, est, &what);
            let (params, max_cycles) = match name {
                "free" => (
                    TaskParams {
                        max_travel_m: 0.05,
                        f_imp_max: 30.0,
                        ..TaskParams::probe()
                    },
                    20_000,
                ),
                n if n.starts_with("probe") => (
                    TaskParams {
                        hold_s: 0.5,
                        ..TaskParams::probe()
                    },
                    20_000,
                ),
                _ => (
                    TaskParams {
                        hold_s: 0.5,
                        timeout_s: 30.0,
                        ..TaskParams::assemble()
                    },
                    40_000,
                ),
            };
            let (outcome, approached) = task(&mut r, params, max_cycles);
            assert!(approached, "{what}: the task's tare was rejected");
            assert_ne!(
                outcome,
                TaskOutcome::Aborted(AbortReason::TareInContact),
                "{what}"
            );
            // Right after the task (the arm still settling), and 1 s later.
            accept_tare(&mut r, &what, &mut run_seen, &mut last);
            r.run(1000);
            accept_tare(&mut r, &what, &mut run_seen, &mut last);
            assert!(!r.faulted(), "{what}: fault {:?}", r.guard_fault());
            println!(
                "{what:30} (task {outcome:?}): |f| {:.3}..{:.3} N, change <= {:.3} N",
                run_seen.min_force_n, run_seen.force_n, run_seen.shift_n
            );
            seen.merge(&run_seen);
        }
    }
    seen
}

/// A seeded generator for the random poses (SplitMix64).
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `poses` random reachable poses per payload and estimator (joints 0.3 rad inside their
/// limits, TCP 0.15-0.9 m high, σ_min(J) ≥ 0.1, seeded) with the sim's model errors of
/// `assemble-aligned`, without and with its undeclared 0.5 kg part: three tares 0.3 s apart,
/// a probe that finds nothing within `travel_m` (the arm ends that far down), a tare there.
/// Poses where the descent runs into a joint limit (the guard trips) are skipped.
fn sweep_random_poses(poses: usize, estimators: &[EstimatorKind], travel_m: f64) -> Seen {
    let base = free_scenario("assemble-aligned");
    let limits = *SimHal::from_scenario(&base, SimPacing::Lockstep)
        .unwrap()
        .nominal_model()
        .limits();
    let mut rng = Rng(42);
    let mut all = Seen::default();
    for payload in [0.0, 0.5] {
        for &est in estimators {
            let mut seen = Seen::default();
            // The change at the same pose, and across the descent alone.
            let (mut same_n, mut moved_n): (f64, f64) = (0.0, 0.0);
            let (mut done, mut tries, mut skipped) = (0, 0u64, 0);
            while done < poses {
                tries += 1;
                assert!(tries < 50 * poses as u64, "no reachable poses");
                let q = JointVector::from_fn(|i, _| {
                    let (lo, hi) = (limits.lower[i] + 0.3, limits.upper[i] - 0.3);
                    lo + (hi - lo) * rng.uniform()
                });
                let sc = Scenario {
                    q0: q,
                    payload_mass: payload,
                    seed: 100 + tries,
                    ..base.clone()
                };
                let sim = SimHal::from_scenario(&sc, SimPacing::Lockstep).unwrap();
                let kin = sim.nominal_model().forward_kinematics(&q);
                let z = kin.tcp.translation.vector.z;
                let jac = sim.nominal_model().tcp_jacobian(&kin);
                let sigma_min = jac.svd(false, false).singular_values.min();
                if !(0.15..=0.9).contains(&z) || sigma_min < 0.1 {
                    continue;
                }
                let what = format!("pose {q:?} payload {payload} kg {}", est.as_str());
                let (mut r, mut pose_seen, last) = three_free_tares(&sc, est, &what);
                let (outcome, approached) = task(
                    &mut r,
                    TaskParams {
                        max_travel_m: travel_m,
                        f_imp_max: 30.0,
                        ..TaskParams::probe()
                    },
                    30_000,
                );
                r.run(500);
                if r.faulted() {
                    skipped += 1;
                    continue;
                }
                assert!(approached, "{what}: the probe's tare was rejected");
                assert_eq!(
                    outcome,
                    TaskOutcome::Aborted(AbortReason::NoContact),
                    "{what}"
                );
                same_n = same_n.max(pose_seen.shift_n);
                let f = tare(&mut r).unwrap_or_else(|| {
                    panic!(
                        "{what}: free-space tare rejected after the descent: {:?}",
                        r.controller().wrench_tare().rejection()
                    )
                });
                if let Some(before) = &last {
                    moved_n = moved_n.max((f - before).norm());
                }
                pose_seen.add(&f, last.as_ref());
                seen.merge(&pose_seen);
                done += 1;
            }
            println!(
                "random poses, payload {payload} kg, {}: {done} poses ({skipped} skipped: a \
                 joint limit on the way down), |f| {:.3}..{:.3} N, change at the same pose <= \
                 {same_n:.3} N, across the {} cm descent <= {moved_n:.3} N",
                est.as_str(),
                seen.min_force_n,
                seen.force_n,
                travel_m * 100.0
            );
            all.merge(&seen);
        }
    }
    all
}

#[test]
fn free_space_tares_at_the_shipped_scenarios_are_never_rejected() {
    sweep_shipped_scenarios().assert_margins("shipped scenarios");
}

#[test]
fn free_space_tares_at_random_reachable_poses_are_never_rejected() {
    sweep_random_poses(6, &[EstimatorKind::Ekf, EstimatorKind::Observer], 0.05)
        .assert_margins("random poses");
}

#[test]
#[ignore = "prints the measurements behind the default limits (~2 min)"]
fn measure_free_space_tares() {
    sweep_shipped_scenarios().assert_margins("shipped scenarios");
    sweep_random_poses(25, &ESTIMATORS, 0.1).assert_margins("25 random poses, 10 cm down");
}

// =============================================================================================
// WrenchTare and TaskRunner alone
// =============================================================================================

fn wrench(f: [f64; 3]) -> Vector6<f64> {
    Vector6::new(f[0], f[1], f[2], 0.0, 0.0, 0.0)
}

/// A one-sample tare (no settling, average of one: no rounding in the mean).
fn one_sample(limits: TareLimits) -> WrenchTare {
    WrenchTare::new(0, 1).unwrap().with_limits(limits).unwrap()
}

fn tare_once(t: &mut WrenchTare, f: [f64; 3]) -> TarePhase {
    t.reset();
    t.step(&wrench(f));
    t.phase()
}

#[test]
fn the_absolute_check_accepts_exactly_max_force_and_rejects_above() {
    let mut t = one_sample(TareLimits {
        max_force_n: 5.0,
        max_shift_n: f64::INFINITY,
    });
    // |(3, 4, 0)| is exactly 5.
    assert_eq!(tare_once(&mut t, [3.0, 4.0, 0.0]), TarePhase::Done);
    assert_eq!(t.tare(), &wrench([3.0, 4.0, 0.0]));
    assert_eq!(
        tare_once(&mut t, [3.0, 4.0_f64.next_up(), 0.0]),
        TarePhase::Rejected
    );
    assert!(matches!(
        t.rejection(),
        Some(TareRejection::Force { force_n }) if force_n > 5.0
    ));
    // Rejected: zero tare, the raw wrench passes through, until the next reset.
    assert_eq!(t.tare(), &Vector6::zeros());
    let raw = wrench([1.0, 2.0, 3.0]);
    assert_eq!(t.step(&raw), raw);
    assert_eq!(t.phase(), TarePhase::Rejected);
    // The moments are not checked.
    let mut w = wrench([0.0, 0.0, 1.0]);
    w.fixed_rows_mut::<3>(3).fill(1e3);
    t.reset();
    t.step(&w);
    assert_eq!(t.phase(), TarePhase::Done);
}

#[test]
fn the_relative_check_accepts_exactly_max_shift_and_rejects_above() {
    let mut t = one_sample(TareLimits {
        max_force_n: f64::INFINITY,
        max_shift_n: 5.0,
    });
    // No history: anything finite goes.
    assert_eq!(tare_once(&mut t, [1.0, 1.0, -6.0]), TarePhase::Done);
    // A change of exactly (3, 4, 0): accepted, and it becomes the reference.
    assert_eq!(tare_once(&mut t, [4.0, 5.0, -6.0]), TarePhase::Done);
    assert_eq!(t.accepted_force(), Some(&Vector3::new(4.0, 5.0, -6.0)));
    assert_eq!(
        tare_once(&mut t, [7.0, 9.0_f64.next_up(), -6.0]),
        TarePhase::Rejected
    );
    assert!(matches!(
        t.rejection(),
        Some(TareRejection::Shift { shift_n }) if shift_n > 5.0
    ));
    // A rejected tare does not move the reference; reset keeps it, clear_history drops it.
    assert_eq!(t.accepted_force(), Some(&Vector3::new(4.0, 5.0, -6.0)));
    assert_eq!(tare_once(&mut t, [20.0, 0.0, 0.0]), TarePhase::Rejected);
    t.clear_history();
    assert_eq!(tare_once(&mut t, [20.0, 0.0, 0.0]), TarePhase::Done);
    // Infinity disables the check.
    let mut t = one_sample(TareLimits {
        max_force_n: f64::INFINITY,
        max_shift_n: f64::INFINITY,
    });
    tare_once(&mut t, [0.0; 3]);
    assert_eq!(tare_once(&mut t, [1e6, 0.0, 0.0]), TarePhase::Done);
}

#[test]
fn a_non_finite_wrench_never_leads_to_acceptance() {
    let limits = TareLimits {
        max_force_n: f64::INFINITY,
        max_shift_n: f64::INFINITY,
    };
    let mut t = WrenchTare::new(2, 3).unwrap().with_limits(limits).unwrap();
    let nan = wrench([f64::NAN, 0.0, 0.0]);
    let inf = wrench([0.0, f64::INFINITY, 0.0]);
    // Settling passes anything through.
    assert!(t.step(&nan)[0].is_nan());
    t.step(&nan);
    assert_eq!(t.phase(), TarePhase::Averaging);
    // Non-finite samples are never averaged: the tare waits, forever if need be.
    for _ in 0..10_000 {
        t.step(&nan);
        t.step(&inf);
        t.step(&-inf);
    }
    assert_eq!(t.phase(), TarePhase::Averaging);
    assert_eq!(t.tare(), &Vector6::zeros());
    assert_eq!(t.accepted_force(), None);
    // Finite samples among them: the tare is their mean alone.
    let f = wrench([1.0, 2.0, 3.0]);
    for _ in 0..3 {
        t.step(&f);
        t.step(&nan);
    }
    assert_eq!(t.phase(), TarePhase::Done);
    assert!((t.tare() - f).norm() < 1e-12);
    // Finite samples whose sum overflows: rejected, never an infinite tare.
    let mut t = WrenchTare::new(0, 2).unwrap().with_limits(limits).unwrap();
    t.step(&wrench([f64::MAX, 0.0, 0.0]));
    t.step(&wrench([f64::MAX, 0.0, 0.0]));
    assert_eq!(t.phase(), TarePhase::Rejected);
    assert_eq!(t.rejection(), Some(TareRejection::NonFinite));
    assert_eq!(t.tare(), &Vector6::zeros());
    // NaN, zero, negative limits are refused; infinity is allowed.
    for bad in [f64::NAN, 0.0, -1.0, f64::NEG_INFINITY] {
        for limits in [
            TareLimits {
                max_force_n: bad,
                max_shift_n: 1.0,
            },
            TareLimits {
                max_force_n: 1.0,
                max_shift_n: bad,
            },
        ] {
            assert!(WrenchTare::new(1, 1).unwrap().with_limits(limits).is_err());
        }
    }
    // The defaults.
    let d = WrenchTare::new(1, 1).unwrap();
    assert_eq!(d.limits(), &TareLimits::default());
    assert_eq!(
        (d.limits().max_force_n, d.limits().max_shift_n),
        (10.0, 2.0)
    );
}

#[test]
fn a_rejected_tare_finishes_the_task_in_its_tare_phase_only() {
    let input = |tare_done| TaskInput {
        dt: 1e-3,
        z: 0.0,
        f_hat: 0.0,
        mode: osif_control::adapt::Mode::Impact,
        tare_done,
    };
    let mut t = TaskRunner::new(TaskParams::probe(), 0.0);
    t.step(&input(false));
    assert_eq!(t.phase(), TaskPhase::Tare);
    t.reject_tare(false);
    assert_eq!(t.phase(), TaskPhase::Finished);
    assert_eq!(
        t.outcome(),
        TaskOutcome::Aborted(AbortReason::TareInContact)
    );
    // Not retracted: the arm holds where it is.
    assert_eq!(t.hold_z(), None);
    let d = t.step(&input(true));
    assert!(!d.axis_active && d.retract_z.is_none());
    // Past the tare it changes nothing.
    let mut t = TaskRunner::new(TaskParams::probe(), 0.0);
    t.step(&input(true));
    assert_eq!(t.phase(), TaskPhase::Approach);
    t.reject_tare(false);
    assert_eq!(t.phase(), TaskPhase::Approach);
    assert_eq!(t.outcome(), TaskOutcome::Running);
    assert_eq!(
        AbortReason::TareInContact.as_str(),
        "the tare measured a contact force"
    );
}

/// After a rejected tare the arm holds stiffly where it was pushed, and the hold presses a
/// little harder for a while: the compliant reference was raised to the arm, but the joint
/// setpoint follows it at `K_pc` = 0.25 1/s (eq. 4), and until it arrives the PID integral
/// keeps winding towards the old setpoint inside the surface. Measured at 7.5 N (EKF): peak
/// 8.9 N (+19 %) at 15-25 s, 8.6 N at most over the last 10 s (+14 %), ~8.2 N at 60 s. This
/// bounds it: never above 125 % of the start force, below 120 % over the last 10 s (it does
/// not keep rising). 60 s of simulated time, 11 s in the dev profile.
#[test]
fn the_hold_after_a_rejected_tare_presses_at_most_25_percent_harder() {
    let mut r = Rig::with_estimator(&free_scenario("probe-10n"), EstimatorKind::Ekf);
    r.run(50);
    assert!(tare(&mut r).is_some(), "the free-space tare was rejected");
    r.run(300);
    let f0 = press(&mut r, 8.0);
    r.start_task(TaskParams::probe());
    let (mut f_max, mut f_max_late) = (f0, 0.0f64);
    for k in 0..60_000 {
        let f = r.step_truth().contact_wrench[2];
        f_max = f_max.max(f);
        if k >= 50_000 {
            f_max_late = f_max_late.max(f);
        }
    }
    assert_eq!(
        r.outcome(),
        Some(TaskOutcome::Aborted(AbortReason::TareInContact))
    );
    println!(
        "rejected tare at {f0:.2} N: max over 60 s {f_max:.2} N ({:+.0} %), max over the last \
         10 s {f_max_late:.2} N ({:+.0} %)",
        100.0 * (f_max / f0 - 1.0),
        100.0 * (f_max_late / f0 - 1.0)
    );
    assert!(
        f_max <= 1.25 * f0,
        "the hold pressed {f_max:.2} N (start {f0:.2} N)"
    );
    assert!(
        f_max_late <= 1.2 * f0,
        "the hold still pressed {f_max_late:.2} N after 50 s (start {f0:.2} N)"
    );
}
