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
use osif_control::controller::{ControllerConfig, TarePayload};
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
