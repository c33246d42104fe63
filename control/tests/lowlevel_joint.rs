//! The inner joint loop: eq. (4) joint reference with the damped pseudo-inverse, eq. (5) PID
//! with anti-windup and saturation, eq. (7) compensation per torque convention.

use nalgebra::{Rotation3, Vector3, Vector6};
use osif_control::joint::{
    DynamicsCompensation, JointConfig, JointFriction, JointPid, JointReference,
    JointReferenceInput, JointSetpoint, PidStepError, damped_pseudo_inverse,
    damped_pseudo_inverse_times,
};
use osif_hal::model::{ModelConfig, PandaModel};
use osif_hal::{JointVector, TorqueConvention};
use proptest::prelude::*;

fn panda() -> PandaModel {
    let urdf = osif_testkit::paths::panda_urdf();
    let cfg = ModelConfig {
        armature: vec![0.1; 7],
        ..ModelConfig::default()
    };
    PandaModel::from_urdf_file(urdf, &cfg).unwrap()
}

fn ready() -> JointVector {
    osif_hal::panda::ready_q()
}

fn setpoint(q_d: JointVector) -> JointSetpoint {
    JointSetpoint {
        q_d,
        dq_d: JointVector::zeros(),
        int_q_d: JointVector::zeros(),
    }
}

#[test]
fn anti_windup_clamp_holds_under_a_persistent_error() {
    let cfg = JointConfig::default();
    let mut pid = JointPid::new(cfg).unwrap();
    let q = JointVector::zeros();
    // A constant error for 100 s (small enough that K_p e + the clamp stays below tau_max):
    // unclamped, K_i ∫e would reach 45-120 N m.
    let sp = setpoint(JointVector::from_column_slice(&[
        0.03, 0.03, 0.03, 0.03, 0.01, 0.01, 0.01,
    ]));
    for _ in 0..100_000 {
        pid.step(&sp, &q, &JointVector::zeros(), &JointVector::zeros())
            .unwrap();
    }
    for i in 0..7 {
        let i_term = cfg.ki[i] * pid.integral()[i];
        assert!(
            i_term <= cfg.integral_limit[i] + 1e-12,
            "joint {i}: {i_term}"
        );
        assert!(
            i_term >= cfg.integral_limit[i] * 0.999,
            "joint {i} should sit at the clamp"
        );
    }
    let out = pid.output();
    assert!(
        out.tau_pid
            .iter()
            .zip(cfg.tau_max.iter())
            .all(|(t, m)| t.abs() <= *m)
    );
}

#[test]
fn saturation_stops_integration_and_reports_the_applied_torque() {
    let cfg = JointConfig::default();
    let mut pid = JointPid::new(cfg).unwrap();
    // 1 rad error: K_p e = 1000 N m, far beyond the 87 N m limit.
    let sp = setpoint(JointVector::from_element(1.0));
    let comp = JointVector::from_element(5.0);
    let out = *pid
        .step(&sp, &JointVector::zeros(), &JointVector::zeros(), &comp)
        .unwrap();
    assert_eq!(out.saturated, 0b111_1111);
    for i in 0..7 {
        assert_eq!(out.tau_cmd[i], cfg.tau_max[i]);
        assert_eq!(out.tau_pid[i], cfg.tau_max[i] - comp[i]);
    }
    assert_eq!(
        *pid.integral(),
        JointVector::zeros(),
        "no integration into saturation"
    );
}

#[test]
fn pid_refuses_non_finite_input_and_holds() {
    let mut pid = JointPid::new(JointConfig::default()).unwrap();
    let sp = setpoint(JointVector::from_element(1e-3));
    let good = *pid
        .step(
            &sp,
            &JointVector::zeros(),
            &JointVector::zeros(),
            &JointVector::zeros(),
        )
        .unwrap();
    let mut q = JointVector::zeros();
    q[2] = f64::NAN;
    assert_eq!(
        pid.step(&sp, &q, &JointVector::zeros(), &JointVector::zeros()),
        Err(PidStepError::NonFiniteInput)
    );
    assert_eq!(*pid.output(), good);
    assert!(
        JointPid::new(JointConfig {
            dt: -1.0,
            ..JointConfig::default()
        })
        .is_err()
    );
}

fn finite() -> impl Strategy<Value = f64> {
    prop_oneof![-1e300..1e300, -1e3..1e3f64, -1.0..1.0f64]
}

fn vec7() -> impl Strategy<Value = JointVector> {
    proptest::array::uniform7(finite()).prop_map(|a| JointVector::from_column_slice(&a))
}

proptest! {
    #[test]
    fn pid_torque_is_finite_and_within_limits_for_any_finite_input(
        q_d in vec7(), dq_d in vec7(), q in vec7(), dq in vec7(), comp in vec7(), steps in 1usize..20
    ) {
        let cfg = JointConfig::default();
        let mut pid = JointPid::new(cfg).unwrap();
        let sp = JointSetpoint { q_d, dq_d, int_q_d: JointVector::zeros() };
        for _ in 0..steps {
            let out = *pid.step(&sp, &q, &dq, &comp).unwrap();
            prop_assert!(out.tau_cmd.iter().all(|v| v.is_finite()));
            prop_assert!(out.tau_pid.iter().all(|v| v.is_finite()));
            for i in 0..7 {
                prop_assert!(out.tau_cmd[i].abs() <= cfg.tau_max[i]);
                prop_assert!((cfg.ki[i] * pid.integral()[i]).abs() <= cfg.integral_limit[i] * (1.0 + 1e-12));
            }
        }
    }
}

#[test]
fn dls_inverse_is_a_right_inverse_away_from_singularities_and_bounded_at_them() {
    let model = panda();
    let kin = model.forward_kinematics(&ready());
    let jac = model.tcp_jacobian(&kin);
    let jp = damped_pseudo_inverse(&jac, 0.01).unwrap();
    let jjp = jac * jp;
    // Bias of σ²/(σ²+λ²): below 1 % at the ready pose.
    assert!((jjp - nalgebra::Matrix6::identity()).norm() < 1e-2, "{jjp}");
    let kin0 = model.forward_kinematics(&JointVector::zeros());
    let j0 = model.tcp_jacobian(&kin0);
    let jp0 = damped_pseudo_inverse(&j0, 0.01).unwrap();
    assert!(jp0.iter().all(|v| v.is_finite()));
    // ||J+|| <= 1 / (2 λ) = 50.
    let sv = jp0.singular_values();
    assert!(sv.max() <= 50.0 + 1e-9, "{}", sv.max());
}

/// The vector form the joint reference uses equals the explicit `J+` times the vector to
/// rounding, at the ready pose, near the stretched-out singularity and at random poses.
#[test]
fn dls_inverse_times_a_vector_equals_the_explicit_inverse() {
    let model = panda();
    let x = Vector6::new(0.3, -0.2, 0.1, 0.05, -0.4, 0.2);
    let mut poses = vec![ready(), JointVector::zeros()];
    for k in 0..20 {
        poses.push(JointVector::from_fn(|i, _| {
            ((k * 7 + i) as f64 * 0.91).sin()
        }));
    }
    for q in poses {
        let jac = model.tcp_jacobian(&model.forward_kinematics(&q));
        for damping in [0.0, 0.01, 0.05] {
            let Ok(jp) = damped_pseudo_inverse(&jac, damping) else {
                continue;
            };
            let want = jp * x;
            let got = damped_pseudo_inverse_times(&jac, damping, &x).unwrap();
            let err = (got - want).norm();
            assert!(
                err <= 1e-12 * want.norm().max(1.0),
                "q {q:?}: error {err:e}"
            );
        }
    }
}

fn reference_input(
    model: &PandaModel,
    q: &JointVector,
    p_c: Vector3<f64>,
    r_c: Rotation3<f64>,
) -> JointReferenceInput {
    let kin = model.forward_kinematics(q);
    JointReferenceInput {
        q: *q,
        p: kin.tcp.translation.vector,
        r: kin.tcp.rotation,
        jacobian: model.tcp_jacobian(&kin),
        p_c,
        r_c,
        twist_c: Vector6::zeros(),
    }
}

#[test]
fn joint_reference_is_at_rest_on_target_and_converges_at_k_pc() {
    let model = panda();
    let q0 = ready();
    let mut jr = JointReference::new(JointConfig::default(), &q0).unwrap();
    let kin = model.forward_kinematics(&q0);
    let (p0, r0) = (kin.tcp.translation.vector, kin.tcp.rotation);
    let sp = *jr.step(&reference_input(&model, &q0, p0, r0)).unwrap();
    assert!(sp.dq_d.norm() < 1e-12);
    assert!((sp.q_d - q0).norm() < 1e-12);
    // A 1 cm and 0.05 rad offset of the compliant reference; the arm follows q_d exactly
    // (kinematic loop). The error decays as exp(-K_pc t): after 4 s to exp(-1) = 0.37.
    let p_c = p0 + Vector3::new(0.01, -0.005, 0.0);
    let r_c = Rotation3::from_axis_angle(&Vector3::x_axis(), 0.05) * r0;
    let mut q = q0;
    for _ in 0..4000 {
        let sp = *jr.step(&reference_input(&model, &q, p_c, r_c)).unwrap();
        q = sp.q_d;
    }
    let kin = model.forward_kinematics(&q);
    let e_p = (p_c - kin.tcp.translation.vector).norm() / 0.011_180_3;
    let e_r = (r_c * kin.tcp.rotation.inverse()).angle() / 0.05;
    let want = (-1.0f64).exp();
    assert!((e_p - want).abs() < 0.02, "position error ratio {e_p}");
    assert!((e_r - want).abs() < 0.02, "orientation error ratio {e_r}");
    // The null-space pull keeps the posture near the start.
    assert!((q - q0).norm() < 0.1);
}

#[test]
fn compensation_follows_the_torque_convention() {
    let model = panda();
    let q = JointVector::from_column_slice(&[0.3, -0.6, 0.2, -2.1, 0.4, 1.7, 0.9]);
    let dq = JointVector::from_column_slice(&[0.5, -0.4, 0.8, 0.3, -1.1, 0.9, 1.5]);
    let fci = DynamicsCompensation {
        convention: TorqueConvention::ExcludesGravityAndFriction,
        friction: None,
    };
    assert_eq!(fci.torque(&model, &q, &dq), model.coriolis_torque(&q, &dq));
    let full = DynamicsCompensation {
        convention: TorqueConvention::Full,
        friction: Some(JointFriction::panda()),
    };
    let want = model.coriolis_torque(&q, &dq)
        + model.gravity_torque(&q)
        + JointFriction::panda().torque(&dq);
    assert!((full.torque(&model, &q, &dq) - want).norm() < 1e-9);
    // Friction vanishes at rest and has the sign of the motion.
    let f = JointFriction::panda();
    assert!(f.torque(&JointVector::zeros()).norm() < 1e-15);
    assert!(
        f.torque(&JointVector::from_element(1.0))
            .iter()
            .all(|t| *t > 0.0)
    );
}
