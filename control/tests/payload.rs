//! An undeclared payload at the tare, on the simulated Panda in lockstep through osifd's cycle
//! (`osif_testkit::closed_loop::Rig`), with the simulator's ground truth:
//! * a rejected tare that is a weight hanging at the TCP in free space ends the task as
//!   `PayloadDetected` with the right mass (0.2-2 kg, COM up to 5 cm off the flange axis);
//!   one that is a contact (a surface pressing the TCP, a push with a horizontal part) still
//!   ends it as `TareInContact`;
//! * a declared payload (`[controller] payload-mass-kg`, `payload-com-m`) puts it into the
//!   model: the tare is accepted and a probe completes; with `tare-payload = "apply"` the
//!   diagnosed one does;
//! * `Controller::set_payload` changes the model in place, without allocating, to the true
//!   model's gravity torque.
//!
//! `measure_free_space_wrench_bias` (ignored) prints the estimator's free-space wrench bias
//! behind `PayloadCheck`'s defaults.

use nalgebra::{Vector3, Vector6};
use osif_control::controller::{ControllerConfig, EstimatorKind, TarePayload};
use osif_control::task::{AbortReason, TaskOutcome, TaskParams, TaskPhase};
use osif_control::wrench::{PayloadCheck, PayloadDiagnosis, diagnose_payload};
use osif_hal::JointVector;
use osif_hal::model::RigidInertia;
use osif_sim::push::{Push, PushProfile};
use osif_sim::scenario::{EnvironmentConfig, Scenario};
use osif_sim::{ContactMaterial, EnvironmentKind, SimHal, SimPacing, Surface};
use osif_testkit::alloc::CountingAllocator;
use osif_testkit::closed_loop::Rig;
use osif_testkit::paths::scenario;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// The ready-pose probe scenario without its surface, with the arm's model error
/// `mass_error_frac` (COM errors 2 mm) and an undeclared part of `mass` kg at `com` (flange).
fn free(mass_error: f64, mass: f64, com: [f64; 3], seed: u64) -> Scenario {
    Scenario {
        environment: EnvironmentConfig::None,
        mass_error_frac: mass_error,
        payload_mass: mass,
        payload_com: Vector3::from(com),
        seed,
        ..scenario("probe-10n")
    }
}

/// Starts a probe and runs it until its tare phase ends (accepted: the first approach cycle,
/// then stopped: the arm has not moved), or the task ends. The outcome (`None`: accepted).
fn tare(r: &mut Rig) -> Option<TaskOutcome> {
    r.start_task(TaskParams::probe());
    for _ in 0..3000 {
        r.step();
        if r.output().task_phase != Some(TaskPhase::Tare) {
            break;
        }
    }
    let phase = r.output().task_phase;
    if phase == Some(TaskPhase::Approach) {
        r.stop();
        r.step();
        return None;
    }
    assert_eq!(phase, Some(TaskPhase::Finished), "the tare never ended");
    r.outcome()
}

/// The average the tare took (the rig's tare limits are infinite: always accepted).
fn tare_average(r: &mut Rig) -> Vector6<f64> {
    assert_eq!(tare(r), None);
    r.output().tare
}

fn never_rejecting() -> ControllerConfig {
    ControllerConfig {
        tare_max_force_n: f64::INFINITY,
        tare_max_shift_n: f64::INFINITY,
        ..ControllerConfig::default()
    }
}

/// A seeded generator (SplitMix64).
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

/// `n` random reachable poses (joints 0.3 rad inside their limits, TCP 0.15-0.9 m high,
/// σ_min(J) ≥ 0.1), seeded, the ready pose first.
fn poses(n: usize, seed: u64) -> Vec<JointVector> {
    let base = free(0.0, 0.0, [0.0; 3], 1);
    let sim = SimHal::from_scenario(&base, SimPacing::Lockstep).unwrap();
    let model = sim.nominal_model();
    let limits = *model.limits();
    let mut rng = Rng(seed);
    let mut out = vec![base.q0];
    while out.len() < n {
        let q = JointVector::from_fn(|i, _| {
            let (lo, hi) = (limits.lower[i] + 0.3, limits.upper[i] - 0.3);
            lo + (hi - lo) * rng.uniform()
        });
        let kin = model.forward_kinematics(&q);
        let z = kin.tcp.translation.vector.z;
        let sigma_min = model
            .tcp_jacobian(&kin)
            .svd(false, false)
            .singular_values
            .min();
        if (0.15..=0.9).contains(&z) && sigma_min >= 0.1 {
            out.push(q);
        }
    }
    out
}

/// The free-space bias: (|f| max, force across gravity max, vertical moment max, |m| max).
fn bias_at(mass_error: f64, qs: &[JointVector]) -> [f64; 4] {
    let mut worst = [0.0f64; 4];
    for (i, q) in qs.iter().enumerate() {
        let sc = Scenario {
            q0: *q,
            ..free(mass_error, 0.0, [0.0; 3], 10 + i as u64)
        };
        let mut r = Rig::new(&sc, never_rejecting());
        r.run(50);
        for _ in 0..2 {
            let w = tare_average(&mut r);
            let f = w.fixed_rows::<3>(0).into_owned();
            let m = w.fixed_rows::<3>(3).into_owned();
            let seen = [f.norm(), f.xy().norm(), m.z.abs(), m.norm()];
            for k in 0..4 {
                worst[k] = worst[k].max(seen[k]);
            }
            r.run(300);
        }
    }
    worst
}

#[test]
#[ignore = "prints the free-space wrench bias behind PayloadCheck's defaults (~1 min)"]
fn measure_free_space_wrench_bias() {
    let qs = poses(30, 7);
    for mass_error in [0.02, 0.04, 0.06] {
        let [f, cross, mz, m] = bias_at(mass_error, &qs);
        println!(
            "mass error {:.0} %, {} poses x 2 tares: |f| <= {f:.3} N, across gravity <= \
             {cross:.3} N, vertical moment <= {mz:.3} N m, |m| <= {m:.3} N m",
            mass_error * 100.0,
            qs.len()
        );
    }
}

// =============================================================================================
// The diagnosis: a payload is a payload, a contact is a contact
// =============================================================================================

/// The true horizontal offset of the part's COM from the TCP (base frame) at the arm's true
/// pose, m.
fn true_offset(r: &Rig, com_flange: [f64; 3]) -> Vector3<f64> {
    let model = r.cycle.hal.nominal_model();
    let kin = model.forward_kinematics(&r.truth().q);
    let c_tcp = model
        .tcp_in_flange()
        .inverse_transform_point(&nalgebra::Point3::from(Vector3::from(com_flange)))
        .coords;
    let mut off = kin.tcp.rotation * c_tcp;
    off.z = 0.0;
    off
}

/// One payload case: (mass kg, COM in the flange frame m, arm mass error).
const PAYLOADS: [(f64, [f64; 3], f64); 8] = [
    (0.2, [0.05, 0.0, 0.02], 0.02),
    (0.2, [0.0, -0.035, 0.05], 0.06),
    (0.5, [0.035, 0.035, 0.0], 0.02),
    (0.8, [-0.05, 0.0, 0.05], 0.04),
    (1.2, [0.0, 0.0, 0.03], 0.02),
    (1.2, [0.03, -0.04, 0.04], 0.06),
    (2.0, [0.0, 0.05, 0.05], 0.02),
    (2.0, [-0.035, -0.035, 0.02], 0.04),
];

/// The diagnosis of a measured tare with the part, absolutely and against a tare taken at the
/// same pose before the part was picked up; the true offset.
fn diagnose_measured(
    mass: f64,
    com: [f64; 3],
    mass_error: f64,
) -> (
    Option<PayloadDiagnosis>,
    Option<PayloadDiagnosis>,
    Vector3<f64>,
) {
    let mut r = Rig::new(&free(mass_error, 0.0, [0.0; 3], 3), never_rejecting());
    r.run(50);
    let empty = tare_average(&mut r);
    r.cycle
        .hal
        .set_true_part(RigidInertia::point_mass(mass, Vector3::from(com)))
        .unwrap();
    r.run(1500);
    let loaded = tare_average(&mut r);
    let check = PayloadCheck::default();
    let absolute = diagnose_payload(&loaded, &check, false);
    let relative = diagnose_payload(&(loaded - empty), &check, true);
    (absolute, relative, true_offset(&r, com))
}

#[test]
fn measured_payloads_of_0_2_to_2_kg_are_diagnosed_with_their_mass_and_com_offset() {
    println!(
        "{:>5} {:>22} {:>5} | {:>9} {:>9} | {:>9} {:>9}",
        "kg", "COM flange (m)", "err", "abs dm kg", "abs dr mm", "rel dm kg", "rel dr mm"
    );
    for (mass, com, mass_error) in PAYLOADS {
        let (absolute, relative, offset) = diagnose_measured(mass, com, mass_error);
        let what = format!("{mass} kg at {com:?}, arm mass error {mass_error}");
        let rel = relative.unwrap_or_else(|| panic!("{what}: relative: not a payload"));
        let abs = absolute.unwrap_or_else(|| panic!("{what}: absolute: not a payload"));
        let dm = |d: &PayloadDiagnosis| d.mass_kg - mass;
        let dr = |d: &PayloadDiagnosis| (d.com_offset_m - offset).norm() * 1e3;
        println!(
            "{mass:5.1} {:>22} {:4.0}% | {:+9.3} {:9.1} | {:+9.4} {:9.1}",
            format!("{com:?}"),
            mass_error * 100.0,
            dm(&abs),
            dr(&abs),
            dm(&rel),
            dr(&rel)
        );
        // Against the empty-gripper tare the bias cancels: 5 % (or 10 g), 5 mm.
        assert!(dm(&rel).abs() <= (0.05 * mass).max(0.01), "{what}: {rel:?}");
        assert!(dr(&rel) <= 5.0, "{what}: {rel:?} vs {offset:?}");
        // Absolutely the free-space bias stays in (≤ 5 N at 6 % mass error).
        assert!(dm(&abs).abs() <= 0.55, "{what}: {abs:?}");
    }
}

/// Raises a 10 kN/m surface under the TCP at 2 mm/s until it presses with `target_n` (true
/// force), then lets the arm settle for 2 s. The settled true force.
fn press(r: &mut Rig, target_n: f64) -> f64 {
    let material = ContactMaterial::new(1e4, 0.5, 0.3);
    let mut height = r.truth().tcp_position.z - 1e-3;
    for _ in 0..20_000 {
        r.cycle
            .hal
            .set_environment(EnvironmentKind::Surface(Surface {
                normal: Vector3::z(),
                height,
                material,
            }));
        if r.step_truth().contact_wrench[2] >= target_n {
            return r.run(2000).contact_wrench[2];
        }
        height += 2e-6;
    }
    panic!("the surface never pressed with {target_n} N");
}

/// A constant push at the TCP (base frame, N) from the start on.
fn pushed(force: [f64; 3]) -> Scenario {
    Scenario {
        pushes: vec![Push {
            start_s: 0.0,
            duration_s: 1e3,
            force: Vector3::from(force),
            profile: PushProfile::Step,
            ramp_s: 0.0,
        }],
        ..free(0.02, 0.0, [0.0; 3], 5)
    }
}

#[test]
fn an_undeclared_payload_ends_the_task_as_payload_detected_with_its_mass() {
    // Absolutely (the first task: above the tare's 10 N), and against an accepted tare (a
    // part picked up since: above its 2 N shift).
    for (mass, com, mass_error) in PAYLOADS {
        let what = format!("{mass} kg at {com:?}, arm mass error {mass_error}");
        if mass >= 1.2 {
            let mut r = Rig::new(&free(mass_error, mass, com, 4), ControllerConfig::default());
            r.run(50);
            let outcome = tare(&mut r);
            assert_eq!(
                outcome,
                Some(TaskOutcome::Aborted(AbortReason::PayloadDetected)),
                "{what}, absolute"
            );
            let d = *r.controller().wrench_tare().payload_diagnosis().unwrap();
            assert!(!d.relative);
            // Reported once (osifd logs each new one), the task ended.
            r.run(100);
            let (last, count) = r.controller().tare_payload();
            assert_eq!((last.map(|l| l.1), count), (Some(false), 1), "{what}");
            assert!((d.mass_kg - mass).abs() <= 0.55, "{what}: {d:?}");
            println!("absolute {what}: {:.3} kg", d.mass_kg);
        }
        if mass >= 0.5 {
            let mut r = Rig::new(
                &free(mass_error, 0.0, [0.0; 3], 4),
                ControllerConfig::default(),
            );
            r.run(50);
            assert_eq!(tare(&mut r), None, "{what}: the empty tare");
            r.cycle
                .hal
                .set_true_part(RigidInertia::point_mass(mass, Vector3::from(com)))
                .unwrap();
            r.run(1500);
            let outcome = tare(&mut r);
            assert_eq!(
                outcome,
                Some(TaskOutcome::Aborted(AbortReason::PayloadDetected)),
                "{what}, relative"
            );
            let d = *r.controller().wrench_tare().payload_diagnosis().unwrap();
            assert!(d.relative);
            assert!((d.mass_kg - mass).abs() <= 0.05 * mass, "{what}: {d:?}");
            println!("relative {what}: {:.3} kg", d.mass_kg);
        }
    }
}

#[test]
fn a_contact_is_still_refused_as_a_contact() {
    let contact = Some(TaskOutcome::Aborted(AbortReason::TareInContact));
    // A surface pressing the TCP from below, absolutely and against an accepted tare.
    for (target, history) in [(20.0, false), (8.0, true), (4.0, true)] {
        let mut r = Rig::new(&free(0.02, 0.0, [0.0; 3], 6), ControllerConfig::default());
        r.run(50);
        if history {
            assert_eq!(tare(&mut r), None);
        }
        let f = press(&mut r, target);
        assert_eq!(
            tare(&mut r),
            contact,
            "pressing {f:.1} N (history {history})"
        );
        assert!(r.controller().wrench_tare().payload_diagnosis().is_none());
    }
    // Pushes with a horizontal part (30° and more from the vertical), also downwards.
    for force in [
        [8.0, 0.0, -12.0],
        [0.0, -10.0, -10.0],
        [6.0, 6.0, -12.0],
        [12.0, 0.0, 0.0],
    ] {
        let mut r = Rig::new(&pushed(force), ControllerConfig::default());
        r.run(500);
        assert_eq!(tare(&mut r), contact, "push {force:?}");
    }
    // The same pushes arriving after an accepted tare.
    for force in [[5.0, 0.0, -5.0], [0.0, 4.0, -3.0]] {
        let mut sc = pushed(force);
        sc.pushes[0].start_s = 1.0;
        let mut r = Rig::new(&sc, ControllerConfig::default());
        r.run(50);
        assert_eq!(tare(&mut r), None);
        r.run(1500);
        assert_eq!(tare(&mut r), contact, "push {force:?} after a tare");
    }
}

// =============================================================================================
// A declared or applied payload: the task runs
// =============================================================================================

/// A probe on `probe-10n` carrying the undeclared part: outcome, peak true impact force before
/// the first switch, the mean true force over the hold, and the controller's added payload.
fn probe_with_part(
    mass: f64,
    com: [f64; 3],
    cfg: ControllerConfig,
) -> (Option<TaskOutcome>, f64, f64, RigidInertia) {
    let sc = Scenario {
        payload_mass: mass,
        payload_com: Vector3::from(com),
        ..scenario("probe-10n")
    };
    let p = TaskParams {
        hold_s: 1.0,
        max_travel_m: 0.05,
        timeout_s: 20.0,
        ..TaskParams::probe()
    };
    let mut r = Rig::new(&sc, cfg);
    r.run(50);
    r.start_task(p);
    let (mut peak, mut hold_sum, mut hold_n) = (0.0f64, 0.0, 0u32);
    let mut switched = false;
    for _ in 0..25_000 {
        let t = r.step_truth();
        let out = r.output();
        switched |= out.task_phase == Some(TaskPhase::Contact);
        if !switched {
            peak = peak.max(t.contact_wrench[2]);
        }
        if out.task_phase == Some(TaskPhase::Hold) {
            hold_sum += t.contact_wrench[2];
            hold_n += 1;
        }
        if out.task_phase == Some(TaskPhase::Finished) {
            break;
        }
    }
    assert!(!r.faulted(), "fault {:?}", r.guard_fault());
    // The RT path allocates nothing, also where the tare applies a payload.
    assert_eq!(r.allocations, 0);
    let hold = hold_sum / f64::from(hold_n.max(1));
    (r.outcome(), peak, hold, *r.controller().added_payload())
}

#[test]
fn a_probe_carrying_1_2_kg_is_refused_undeclared_and_completes_declared_or_applied() {
    let (mass, com) = (1.2, [0.03, 0.0, 0.04]);
    let (outcome, ..) = probe_with_part(mass, com, ControllerConfig::default());
    assert_eq!(
        outcome,
        Some(TaskOutcome::Aborted(AbortReason::PayloadDetected))
    );
    let declared = ControllerConfig {
        payload_mass_kg: mass,
        payload_com_m: com,
        ..ControllerConfig::default()
    };
    let applied = ControllerConfig {
        tare_payload: TarePayload::Apply,
        ..ControllerConfig::default()
    };
    let cases = [
        EstimatorKind::Ekf,
        EstimatorKind::Observer,
        EstimatorKind::Sensor,
    ]
    .into_iter()
    .flat_map(|estimator| {
        [("declared", declared), ("applied", applied)]
            .map(|(what, cfg)| (what, ControllerConfig { estimator, ..cfg }))
    });
    for (what, cfg) in cases {
        let what = format!("{what} {}", cfg.estimator.as_str());
        let (outcome, peak, hold, added) = probe_with_part(mass, com, cfg);
        println!(
            "{what}: {outcome:?}, impact {peak:.2} N, hold {hold:.2} N, model carries {:.3} kg \
             at {:?}",
            added.mass, added.com
        );
        assert_eq!(outcome, Some(TaskOutcome::Completed), "{what}");
        assert!(peak <= 10.0, "{what}: impact {peak} N");
        assert!((hold - 30.0).abs() <= 1.5, "{what}: hold {hold} N");
        // The simulated torque sensors report the true contact torque only: they never see the
        // part, so there is nothing to apply.
        let seen = cfg.estimator != EstimatorKind::Sensor || what.starts_with("declared");
        let expected = if seen { mass } else { 0.0 };
        assert!((added.mass - expected).abs() <= 0.2, "{what}: {added:?}");
    }
}

#[test]
fn set_payload_gives_the_true_models_gravity_torque_in_place_without_allocating() {
    let (mass, com) = (1.5, Vector3::new(0.04, -0.03, 0.05));
    let sc = Scenario {
        mass_error_frac: 0.0,
        com_error_m: 0.0,
        payload_mass: mass,
        payload_com: com,
        ..free(0.0, 0.0, [0.0; 3], 1)
    };
    let truth = sc.true_model().unwrap();
    let mut r = Rig::new(&sc, ControllerConfig::default());
    r.run(5);
    let cfg = *r.controller().config();
    let sim = SimHal::from_scenario(&sc, SimPacing::Lockstep).unwrap();
    let nominal = sim.nominal_model().clone();
    let mut c = osif_control::controller::Controller::new(
        cfg,
        nominal.clone(),
        &osif_hal::Hal::capabilities(&sim),
        r.state(),
    )
    .unwrap();
    let part = RigidInertia::point_mass(mass, com);
    let allocations = osif_testkit::alloc::allocations_in(|| c.set_payload(part).unwrap());
    assert_eq!(allocations, 0);
    assert_eq!(c.added_payload(), &part);
    for q in poses(20, 3) {
        let kin = c.model().forward_kinematics(&q);
        let jac = c.model().tcp_jacobian(&kin);
        let g = c.model().gravity_torque(&q);
        let g_true = truth.gravity_torque(&q);
        assert!((g - g_true).norm() <= 1e-9, "model {g} vs true {g_true}");
        // What the controller compensates: the part's share alone.
        let g_part = c.added_payload_gravity(&kin, &jac);
        let g_nom = nominal.gravity_torque(&q);
        assert!(
            (g_part - (g_true - g_nom)).norm() <= 1e-9,
            "{g_part} vs {}",
            g_true - g_nom
        );
    }
    // Back to nothing.
    c.set_payload(RigidInertia::ZERO).unwrap();
    let q = sc.q0;
    assert!((c.model().gravity_torque(&q) - nominal.gravity_torque(&q)).norm() <= 1e-12);
    // A non-physical payload is refused and changes nothing.
    assert!(c.set_payload(RigidInertia::point_mass(-1.0, com)).is_err());
    assert_eq!(c.added_payload(), &RigidInertia::ZERO);
}

#[test]
fn a_part_picked_up_after_a_tare_is_applied_with_its_mass_and_the_task_proceeds() {
    let apply = ControllerConfig {
        tare_payload: TarePayload::Apply,
        ..ControllerConfig::default()
    };
    for (mass, com, mass_error) in PAYLOADS.into_iter().filter(|p| p.0 >= 0.5) {
        let what = format!("{mass} kg at {com:?}, arm mass error {mass_error}");
        let mut r = Rig::new(&free(mass_error, 0.0, [0.0; 3], 4), apply);
        r.run(50);
        assert_eq!(tare(&mut r), None, "{what}: the empty tare");
        r.cycle
            .hal
            .set_true_part(RigidInertia::point_mass(mass, Vector3::from(com)))
            .unwrap();
        r.run(1500);
        // Applied, tared again against the empty tare, accepted: the approach starts.
        assert_eq!(tare(&mut r), None, "{what}: the tare with the part");
        let added = *r.controller().added_payload();
        let (last, count) = r.controller().tare_payload();
        assert_eq!((last.map(|l| l.1), count), (Some(true), 1), "{what}");
        println!("{what}: applied {:.3} kg", added.mass);
        assert!(
            (added.mass - mass).abs() <= 0.05 * mass,
            "{what}: {added:?}"
        );
        assert_eq!(r.allocations, 0);
    }
}

#[test]
fn point_mass_payloads_are_accepted_without_a_hand_and_applied_twice() {
    // No hand: the HAL's model carries nothing; a point mass alone is the whole payload.
    let sc = Scenario {
        hand: false,
        ..free(0.02, 0.0, [0.0; 3], 2)
    };
    let sim = SimHal::from_scenario(&sc, SimPacing::Lockstep).unwrap();
    let mut c = osif_control::controller::Controller::new(
        ControllerConfig {
            payload_mass_kg: 1.2,
            payload_com_m: [0.013, -0.007, 0.031],
            ..ControllerConfig::default()
        },
        sim.nominal_model().clone(),
        &osif_hal::Hal::capabilities(&sim),
        &osif_hal::JointState::at_rest(sc.q0),
    )
    .expect("a declared point mass without a hand");
    assert_eq!(c.model().payload().mass, 1.2);
    for com in [[0.0, 0.0, 0.0], [0.031, 0.017, -0.02], [-0.05, 0.05, 0.1]] {
        let p = RigidInertia::point_mass(0.7, Vector3::from(com));
        c.set_payload(p).expect("a point mass");
        assert_eq!(c.model().payload(), &p);
    }
}
