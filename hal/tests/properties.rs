//! Properties of the Panda model on random configurations: the identities that hold for every
//! rigid-body model (M symmetric positive definite, forward dynamics inverting inverse dynamics,
//! the Jacobian as the derivative of forward kinematics, g as the gradient of the potential,
//! energy balance along simulated motion).
//!
//! Random states: q uniform within the URDF position limits, dq within the velocity limits,
//! ddq within ±15 rad/s².

use nalgebra::{
    Cholesky, IsometryMatrix3, Matrix3, Rotation3, SMatrix, SVector, SymmetricEigen, Translation3,
    Vector3,
};
use osif_hal::model::{ModelConfig, PandaModel, RigidInertia};
use proptest::prelude::*;
use std::f64::consts::{FRAC_PI_4, TAU};
use std::sync::LazyLock;

type Vec7 = SVector<f64, 7>;
type Mat7 = SMatrix<f64, 7, 7>;

const PANDA_URDF: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../models/panda.urdf"));

/// Joint accelerations of the random states are within ±this, rad/s².
const DDQ_MAX: f64 = 15.0;

/// The plain URDF model.
static PANDA: LazyLock<PandaModel> =
    LazyLock::new(|| PandaModel::from_urdf_str(PANDA_URDF, &ModelConfig::default()).unwrap());

/// The payload of the loaded model: 1 kg, COM 5 cm along the flange z, a small inertia.
fn payload() -> RigidInertia {
    RigidInertia::new(
        1.0,
        Vector3::new(0.0, 0.0, 0.05),
        Matrix3::from_diagonal(&Vector3::new(1e-3, 1e-3, 1.2e-3)),
    )
}

/// The model with 0.1 kg m² armature per joint and the payload.
static LOADED: LazyLock<PandaModel> = LazyLock::new(|| {
    let config = ModelConfig {
        armature: vec![0.1; 7],
        payload: payload(),
        ..ModelConfig::default()
    };
    PandaModel::from_urdf_str(PANDA_URDF, &config).unwrap()
});

/// The Franka Hand TCP in the flange frame: Rz(-π/4), then 0.1034 m along z.
fn hand_tcp() -> IsometryMatrix3<f64> {
    IsometryMatrix3::from_parts(
        Translation3::new(0.0, 0.0, 0.1034),
        Rotation3::from_axis_angle(&Vector3::z_axis(), -FRAC_PI_4),
    )
}

/// The model with the hand TCP.
static WITH_HAND: LazyLock<PandaModel> = LazyLock::new(|| {
    let config = ModelConfig {
        tcp_offset: hand_tcp(),
        ..ModelConfig::default()
    };
    PandaModel::from_urdf_str(PANDA_URDF, &config).unwrap()
});

fn models() -> [(&'static str, &'static PandaModel); 2] {
    [("plain", &PANDA), ("armature + payload", &LOADED)]
}

// ------------------------------------------------------------------------------------------------
// Random states

fn unit7(lo: f64, hi: f64) -> impl Strategy<Value = Vec7> {
    prop::array::uniform7(lo..=hi).prop_map(Vec7::from)
}

/// q uniform within the position limits.
fn joint_positions() -> impl Strategy<Value = Vec7> {
    unit7(0.0, 1.0).prop_map(|u| {
        let l = PANDA.limits();
        l.lower + (l.upper - l.lower).component_mul(&u)
    })
}

/// dq within the velocity limits.
fn joint_velocities() -> impl Strategy<Value = Vec7> {
    unit7(-1.0, 1.0).prop_map(|u| PANDA.limits().velocity.component_mul(&u))
}

fn joint_accelerations() -> impl Strategy<Value = Vec7> {
    unit7(-DDQ_MAX, DDQ_MAX)
}

/// Torques within the effort limits.
fn joint_torques() -> impl Strategy<Value = Vec7> {
    unit7(-1.0, 1.0).prop_map(|u| PANDA.limits().effort.component_mul(&u))
}

fn max_abs<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> f64 {
    m.iter().fold(0.0, |acc, v| acc.max(v.abs()))
}

/// `|a - b|∞ / max(1, |b|∞)`.
fn rel_err<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>, b: &SMatrix<f64, R, C>) -> f64 {
    max_abs(&(a - b)) / max_abs(b).max(1.0)
}

/// The axial vector of the skew part of `m`.
fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    ) * 0.5
}

fn unit(i: usize) -> Vec7 {
    Vec7::from_fn(|r, _| if r == i { 1.0 } else { 0.0 })
}

// ------------------------------------------------------------------------------------------------
// Mass matrix and inverse/forward dynamics

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn mass_matrix_is_symmetric_positive_definite(q in joint_positions()) {
        for (name, model) in models() {
            let m: Mat7 = model.mass_matrix(&q);
            let asym = max_abs(&(m - m.transpose()));
            prop_assert!(asym <= 1e-12 * max_abs(&m), "{name}: asymmetry {asym:e}\n{m}");
            prop_assert!(Cholesky::new(m).is_some(), "{name}: Cholesky failed\n{m}");
            let eig = SymmetricEigen::new(m).eigenvalues;
            let min = eig.min();
            prop_assert!(min > 0.0, "{name}: smallest eigenvalue {min:e}");
            // The armature alone bounds the spectrum from below.
            if name != "plain" {
                prop_assert!(
                    min >= 0.1 * (1.0 - 1e-12),
                    "{name}: smallest eigenvalue {min:e} < armature"
                );
            }
            prop_assert_eq!(model.crba(&q), m);
        }
    }

    #[test]
    fn articulated_body_algorithm_inverts_inverse_dynamics(
        q in joint_positions(), dq in joint_velocities(), ddq in joint_accelerations()
    ) {
        for (name, model) in models() {
            let tau = model.rnea(&q, &dq, &ddq);
            let aba = model.aba(&q, &dq, &tau).unwrap();
            let err = rel_err(&aba, &ddq);
            prop_assert!(err < 1e-8, "{name}: ABA(RNEA) error {err:e}\n{aba}\nvs {ddq}");
        }
    }

    #[test]
    fn forward_dynamics_inverts_inverse_dynamics(
        q in joint_positions(), dq in joint_velocities(), ddq in joint_accelerations()
    ) {
        for (name, model) in models() {
            let tau = model.rnea(&q, &dq, &ddq);
            let fd = model.forward_dynamics(&q, &dq, &tau).unwrap();
            let err = rel_err(&fd, &ddq);
            prop_assert!(err < 1e-8, "{name}: FD(RNEA) error {err:e}\n{fd}\nvs {ddq}");
        }
    }

    #[test]
    fn articulated_body_algorithm_equals_cholesky_forward_dynamics(
        q in joint_positions(), dq in joint_velocities(), tau in joint_torques()
    ) {
        for (name, model) in models() {
            let aba = model.aba(&q, &dq, &tau).unwrap();
            let fd = model.forward_dynamics(&q, &dq, &tau).unwrap();
            let err = rel_err(&aba, &fd);
            prop_assert!(err < 1e-8, "{name}: ABA vs FD {err:e}\n{aba}\nvs {fd}");
        }
    }

    #[test]
    fn inverse_dynamics_is_mass_matrix_times_acceleration_plus_nonlinear_effects(
        q in joint_positions(), dq in joint_velocities(), ddq in joint_accelerations()
    ) {
        for (name, model) in models() {
            let tau = model.rnea(&q, &dq, &ddq);
            let m_ddq = model.crba(&q) * ddq;
            let nle = model.nonlinear_effects(&q, &dq);
            let scale = max_abs(&m_ddq).max(max_abs(&nle)).max(1.0);
            let err = max_abs(&(tau - (m_ddq + nle))) / scale;
            prop_assert!(err < 1e-12, "{name}: RNEA vs M ddq + h: {err:e}");
            // h = C dq + g, and each part is RNEA with the other terms zeroed.
            let split = model.coriolis_torque(&q, &dq) + model.gravity_torque(&q);
            prop_assert!(max_abs(&(nle - split)) / scale < 1e-12, "{name}: h != C dq + g");
            let zero = Vec7::zeros();
            let g = model.gravity_torque(&q);
            prop_assert!(max_abs(&(model.rnea(&q, &zero, &zero) - g)) < 1e-12);
            // Column j of M is RNEA without gravity and velocity for ddq = e_j.
            let m = model.crba(&q);
            for j in 0..7 {
                let col = model.rnea(&q, &zero, &unit(j)) - model.gravity_torque(&q);
                let err = max_abs(&(col - m.column(j)));
                prop_assert!(err < 1e-12 * max_abs(&m).max(1.0), "{name}: M column {j}: {err:e}");
            }
        }
    }

    #[test]
    fn coriolis_torque_is_quadratic_in_velocity(q in joint_positions(), dq in joint_velocities()) {
        for (name, model) in models() {
            let c = model.coriolis_torque(&q, &dq);
            let scale = max_abs(&c).max(1.0);
            let c2 = model.coriolis_torque(&q, &(dq * 2.0));
            let cm = model.coriolis_torque(&q, &(-dq));
            prop_assert!(
                max_abs(&(c2 - c * 4.0)) < 1e-12 * scale * 4.0,
                "{name}: C(2dq) != 4 C(dq)"
            );
            prop_assert!(max_abs(&(cm - c)) < 1e-12 * scale, "{name}: C(-dq) != C(dq)");
            prop_assert!(max_abs(&model.coriolis_torque(&q, &Vec7::zeros())) == 0.0);
        }
    }

    /// Lagrange: `C(q,dq) dq = dM/dt dq - ½ ∂(dqᵀ M dq)/∂q` (central differences).
    #[test]
    fn coriolis_torque_is_the_velocity_term_of_the_lagrangian(
        q in joint_positions(), dq in joint_velocities()
    ) {
        let h = 1e-6;
        for (name, model) in models() {
            let m_dot = (model.crba(&(q + dq * h)) - model.crba(&(q - dq * h))) / (2.0 * h);
            let grad = Vec7::from_fn(|k, _| {
                let e = unit(k) * h;
                let plus = dq.dot(&(model.crba(&(q + e)) * dq));
                let minus = dq.dot(&(model.crba(&(q - e)) * dq));
                (plus - minus) / (2.0 * h)
            });
            let expected = m_dot * dq - grad * 0.5;
            let c = model.coriolis_torque(&q, &dq);
            let err = max_abs(&(c - expected)) / max_abs(&expected).max(1.0);
            prop_assert!(err < 1e-7, "{name}: C dq vs Lagrangian {err:e}\n{c}\nvs {expected}");
            // Passivity: dqᵀ (dM/dt - 2C) dq = 0.
            let power = dq.dot(&(m_dot * dq)) - 2.0 * dq.dot(&c);
            let scale = dq.dot(&(m_dot * dq)).abs().max(1.0);
            prop_assert!(power.abs() < 1e-6 * scale, "{name}: dqᵀ (dM/dt - 2C) dq = {power:e}");
        }
    }

    #[test]
    fn gravity_torque_is_the_gradient_of_potential_energy(q in joint_positions()) {
        let h = 1e-6;
        for (name, model) in models() {
            let grad = Vec7::from_fn(|k, _| {
                let e = unit(k) * h;
                (model.potential_energy(&(q + e)) - model.potential_energy(&(q - e))) / (2.0 * h)
            });
            let g = model.gravity_torque(&q);
            let err = max_abs(&(g - grad)) / max_abs(&g).max(1.0);
            prop_assert!(err < 1e-7, "{name}: g vs dV/dq {err:e}\n{g}\nvs {grad}");
        }
    }

    #[test]
    fn kinetic_energy_is_half_the_mass_matrix_norm_of_the_velocity(
        q in joint_positions(), dq in joint_velocities()
    ) {
        for (name, model) in models() {
            let ke = model.kinetic_energy(&q, &dq);
            let expected = 0.5 * dq.dot(&(model.crba(&q) * dq));
            prop_assert!((ke - expected).abs() <= 1e-12 * expected.max(1.0), "{name}");
            prop_assert!(ke >= 0.0);
        }
    }

    #[test]
    fn tcp_jacobian_is_the_derivative_of_forward_kinematics(q in joint_positions()) {
        let model = &*WITH_HAND;
        let h = 1e-6;
        let kin = model.forward_kinematics(&q);
        let jac = model.tcp_jacobian(&kin);
        let flange_jac = model.flange_jacobian(&kin);
        for i in 0..7 {
            let e = unit(i) * h;
            let plus = model.forward_kinematics(&(q + e));
            let minus = model.forward_kinematics(&(q - e));
            for (what, j, a, b) in [
                ("tcp", &jac, &plus.tcp, &minus.tcp),
                ("flange", &flange_jac, &plus.flange, &minus.flange),
            ] {
                let v = (a.translation.vector - b.translation.vector) / (2.0 * h);
                let dr = (a.rotation.matrix() - b.rotation.matrix()) / (2.0 * h);
                let r = if what == "tcp" { kin.tcp.rotation } else { kin.flange.rotation };
                let w = vee(&(dr * r.matrix().transpose()));
                let jv: Vector3<f64> = j.fixed_view::<3, 1>(0, i).into_owned();
                let jw: Vector3<f64> = j.fixed_view::<3, 1>(3, i).into_owned();
                let (ev, ew) = (max_abs(&(jv - v)), max_abs(&(jw - w)));
                prop_assert!(ev < 1e-7, "{what} column {i} linear: {ev:e}\n{jv}\nvs {v}");
                prop_assert!(ew < 1e-7, "{what} column {i} angular: {ew:e}\n{jw}\nvs {w}");
            }
        }
    }
}

#[test]
fn non_finite_states_give_an_error_not_a_panic() {
    let zero = Vec7::zeros();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for i in 0..7 {
            let mut v = zero;
            v[i] = bad;
            for model in [&*PANDA, &*LOADED] {
                assert!(
                    model.forward_dynamics(&v, &zero, &zero).is_err(),
                    "q[{i}] = {bad}"
                );
                assert!(model.aba(&v, &zero, &zero).is_err(), "q[{i}] = {bad}");
                assert!(
                    model.forward_dynamics(&zero, &v, &zero).is_err(),
                    "dq[{i}] = {bad}"
                );
                assert!(model.aba(&zero, &v, &zero).is_err(), "dq[{i}] = {bad}");
                assert!(
                    model.forward_dynamics(&zero, &zero, &v).is_err(),
                    "tau[{i}] = {bad}"
                );
                assert!(model.aba(&zero, &zero, &v).is_err(), "tau[{i}] = {bad}");
            }
        }
    }
}

// ------------------------------------------------------------------------------------------------
// Energy along simulated motion

/// A joint torque profile: `bias + amp ∘ sin(2π f t + phase)` (constant when `amp` is zero).
#[derive(Debug, Clone, Copy)]
struct TorqueProfile {
    bias: Vec7,
    amp: Vec7,
    freq: Vec7,
    phase: Vec7,
}

impl TorqueProfile {
    fn zero() -> Self {
        Self {
            bias: Vec7::zeros(),
            amp: Vec7::zeros(),
            freq: Vec7::zeros(),
            phase: Vec7::zeros(),
        }
    }

    fn at(&self, t: f64) -> Vec7 {
        self.bias
            + Vec7::from_fn(|i, _| self.amp[i] * (TAU * self.freq[i] * t + self.phase[i]).sin())
    }
}

/// Holding torque at the start plus either a random constant or a random sinusoid, a few N m
/// (large enough to move the arm visibly in 0.3 s, small enough for dt = 1e-4 to resolve).
fn torque_profile(model: &'static PandaModel, q0: Vec7) -> impl Strategy<Value = TorqueProfile> {
    let scale = Vec7::from([8.0, 8.0, 6.0, 6.0, 1.5, 1.5, 1.0]);
    (
        any::<bool>(),
        unit7(-1.0, 1.0),
        unit7(0.5, 5.0),
        unit7(0.0, TAU),
    )
        .prop_map(move |(sinusoid, u, freq, phase)| {
            let hold = model.gravity_torque(&q0);
            let push = scale.component_mul(&u);
            if sinusoid {
                TorqueProfile {
                    bias: hold,
                    amp: push,
                    freq,
                    phase,
                }
            } else {
                TorqueProfile {
                    bias: hold + push,
                    amp: Vec7::zeros(),
                    freq,
                    phase,
                }
            }
        })
}

struct Trajectory {
    /// Total energy at the start and the end, J.
    e_start: f64,
    e_end: f64,
    /// ∫ dqᵀ tau dt (composite Simpson on the step points), J.
    work: f64,
    /// Energy actually exchanged: max kinetic + potential range + ∫|P| dt, J.
    scale: f64,
}

/// Integrates `M ddq + C dq + g = tau(t)` by classical RK4 from (q0, dq0) for `steps` steps of
/// `dt` (steps even, for Simpson).
fn simulate(
    model: &PandaModel,
    q0: Vec7,
    dq0: Vec7,
    tau: &TorqueProfile,
    dt: f64,
    steps: usize,
) -> Trajectory {
    assert!(steps.is_multiple_of(2), "Simpson needs an even step count");
    let energy = |q: &Vec7, dq: &Vec7| (model.kinetic_energy(q, dq), model.potential_energy(q));
    let accel = |q: &Vec7, dq: &Vec7, t: f64| model.forward_dynamics(q, dq, &tau.at(t)).unwrap();
    let (mut q, mut dq) = (q0, dq0);
    let (ke0, pe0) = energy(&q, &dq);
    let (mut ke_max, mut pe_min, mut pe_max) = (ke0, pe0, pe0);
    let power = |dq: &Vec7, t: f64| dq.dot(&tau.at(t));
    let mut simpson = power(&dq, 0.0);
    let mut abs_work = 0.0;
    let mut p_prev = simpson;
    for k in 0..steps {
        let t = k as f64 * dt;
        let k1v = dq;
        let k1a = accel(&q, &dq, t);
        let k2v = dq + k1a * (dt / 2.0);
        let k2a = accel(&(q + k1v * (dt / 2.0)), &k2v, t + dt / 2.0);
        let k3v = dq + k2a * (dt / 2.0);
        let k3a = accel(&(q + k2v * (dt / 2.0)), &k3v, t + dt / 2.0);
        let k4v = dq + k3a * dt;
        let k4a = accel(&(q + k3v * dt), &k4v, t + dt);
        q += (k1v + (k2v + k3v) * 2.0 + k4v) * (dt / 6.0);
        dq += (k1a + (k2a + k3a) * 2.0 + k4a) * (dt / 6.0);
        let p = power(&dq, t + dt);
        simpson += p * if k + 1 == steps {
            1.0
        } else if k % 2 == 0 {
            4.0
        } else {
            2.0
        };
        abs_work += 0.5 * (p.abs() + p_prev.abs()) * dt;
        p_prev = p;
        // The scale needs only a coarse sampling (the energies cost as much as a step).
        if k % 10 == 9 {
            let (ke, pe) = energy(&q, &dq);
            ke_max = ke_max.max(ke);
            pe_min = pe_min.min(pe);
            pe_max = pe_max.max(pe);
        }
    }
    let (ke1, pe1) = energy(&q, &dq);
    ke_max = ke_max.max(ke1);
    pe_min = pe_min.min(pe1);
    pe_max = pe_max.max(pe1);
    Trajectory {
        e_start: ke0 + pe0,
        e_end: ke1 + pe1,
        work: simpson * dt / 3.0,
        scale: ke_max + (pe_max - pe_min) + abs_work,
    }
}

// Each case below integrates thousands of RK4 steps (four forward dynamics each, ~0.12 ms in a
// debug build): few cases keep this file well under 30 s of `cargo test` on two slow cores.
proptest! {
    #![proptest_config(ProptestConfig {
        cases: 6,
        max_shrink_iters: 8,
        ..ProptestConfig::default()
    })]

    /// dE/dt = dqᵀ tau without friction, with E = kinetic + potential energy.
    #[test]
    fn energy_change_equals_the_work_of_the_joint_torques(
        (q0, dq0, loaded, tau) in (joint_positions(), joint_velocities(), any::<bool>())
            .prop_flat_map(|(q, dq, loaded)| {
                let model: &'static PandaModel = if loaded { &LOADED } else { &PANDA };
                (Just(q), Just(dq), Just(loaded), torque_profile(model, q))
            })
    ) {
        let model: &PandaModel = if loaded { &LOADED } else { &PANDA };
        let run = simulate(model, q0, dq0, &tau, 1e-4, 3000);
        let err = (run.e_end - run.e_start - run.work).abs();
        prop_assert!(
            err < 1e-5 * run.scale,
            "loaded {loaded}: ΔE = {:.9} J, work = {:.9} J, error {err:e}, scale {:.3} J",
            run.e_end - run.e_start, run.work, run.scale
        );
    }

}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 3,
        max_shrink_iters: 4,
        ..ProptestConfig::default()
    })]

    /// A released arm (tau = 0, gravity only) keeps its energy.
    #[test]
    fn released_arm_conserves_energy(
        q0 in joint_positions(), dq0 in joint_velocities(), loaded in any::<bool>()
    ) {
        let model: &PandaModel = if loaded { &LOADED } else { &PANDA };
        let run = simulate(model, q0, dq0, &TorqueProfile::zero(), 1e-4, 5000);
        prop_assert_eq!(run.work, 0.0);
        let drift = (run.e_end - run.e_start).abs();
        prop_assert!(
            drift < 1e-6 * run.scale,
            "loaded {loaded}: drift {drift:e} J over 0.5 s, scale {:.3} J", run.scale
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// The `*_with` dynamics, which reuse the sines and cosines of one forward kinematics, give
    /// exactly (bit for bit) what the `q`-taking methods give.
    #[test]
    fn dynamics_from_shared_kinematics_are_bit_identical(
        q in joint_positions(), dq in joint_velocities(), loaded in any::<bool>()
    ) {
        let model: &PandaModel = if loaded { &LOADED } else { &PANDA };
        let kin = model.forward_kinematics(&q);
        prop_assert_eq!(model.mass_matrix_with(&kin), model.mass_matrix(&q));
        prop_assert_eq!(model.coriolis_torque_with(&kin, &dq), model.coriolis_torque(&q, &dq));
        prop_assert_eq!(model.nonlinear_effects_with(&kin, &dq), model.nonlinear_effects(&q, &dq));
        prop_assert_eq!(model.gravity_torque_with(&kin), model.gravity_torque(&q));
    }
}
