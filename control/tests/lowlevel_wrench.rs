//! eq. (3): the wrench from the external joint torques, its singularity guard, and the tare.

use nalgebra::Vector6;
use osif_control::wrench::{TarePhase, WrenchConfig, WrenchEstimator, WrenchStepError, WrenchTare};
use osif_hal::JointVector;
use osif_hal::model::{ModelConfig, PandaModel};

fn panda() -> PandaModel {
    let urdf = osif_testkit::paths::panda_urdf();
    PandaModel::from_urdf_file(urdf, &ModelConfig::default()).unwrap()
}

fn ready() -> JointVector {
    osif_hal::panda::ready_q()
}

#[test]
fn pseudo_inverse_round_trips_a_wrench_away_from_singularities() {
    let model = panda();
    let mut est = WrenchEstimator::new(WrenchConfig::default()).unwrap();
    let poses = [
        ready(),
        JointVector::from_column_slice(&[0.3, -0.6, 0.2, -2.1, 0.4, 1.7, 0.9]),
        JointVector::from_column_slice(&[-0.8, 0.3, 0.5, -1.5, -0.4, 2.2, -0.3]),
    ];
    let wrenches = [
        Vector6::new(0.0, 0.0, -30.0, 0.0, 0.0, 0.0),
        Vector6::new(3.0, -4.0, 12.0, 0.5, -0.2, 0.1),
        Vector6::new(-10.0, 7.0, 1.0, -1.0, 2.0, -0.3),
    ];
    for q in poses {
        let kin = model.forward_kinematics(&q);
        let jac = model.tcp_jacobian(&kin);
        for f in wrenches {
            let tau = jac.transpose() * f;
            let e = *est.step(&jac, &tau).unwrap();
            assert!(!e.near_singular, "sigma_min {}", e.sigma_min);
            assert_eq!(e.damping, 0.0);
            assert!(
                (e.wrench - f).norm() < 1e-9 * (1.0 + f.norm()),
                "{} vs {f}",
                e.wrench
            );
        }
    }
}

#[test]
fn at_a_singular_pose_the_guard_trips_and_the_output_stays_finite() {
    let model = panda();
    let mut est = WrenchEstimator::new(WrenchConfig::default()).unwrap();
    // Arm stretched straight up (elbow at 0): shoulder, elbow and wrist aligned.
    let q = JointVector::zeros();
    let kin = model.forward_kinematics(&q);
    let jac = model.tcp_jacobian(&kin);
    let tau = JointVector::from_column_slice(&[1.0, -2.0, 0.5, 3.0, -0.4, 0.2, 0.1]);
    let e = *est.step(&jac, &tau).unwrap();
    assert!(e.near_singular, "sigma_min {}", e.sigma_min);
    assert!(e.sigma_min < 1e-6);
    assert!(e.damping > 0.0);
    assert!(e.wrench.iter().all(|v| v.is_finite()));
    // Damped: never more than |J tau| / λ².
    assert!(e.wrench.norm() <= (jac * tau).norm() / (e.damping * e.damping) + 1e-9);
    // The torque the wrench explains is still close to what it can explain.
    assert!(e.wrench.norm() < 1e4);
}

#[test]
fn non_finite_input_is_refused_and_the_last_wrench_held() {
    let model = panda();
    let mut est = WrenchEstimator::new(WrenchConfig::default()).unwrap();
    let kin = model.forward_kinematics(&ready());
    let jac = model.tcp_jacobian(&kin);
    let tau = jac.transpose() * Vector6::new(1.0, 2.0, 3.0, 0.0, 0.0, 0.0);
    let good = *est.step(&jac, &tau).unwrap();
    let mut bad = tau;
    bad[2] = f64::NAN;
    assert_eq!(est.step(&jac, &bad), Err(WrenchStepError::NonFiniteInput));
    assert_eq!(*est.estimate(), good);
    assert!(
        WrenchEstimator::new(WrenchConfig {
            sigma_threshold: 0.0,
            ..WrenchConfig::default()
        })
        .is_err()
    );
}

#[test]
fn the_tare_removes_the_free_space_bias_after_settling() {
    let mut tare = WrenchTare::new(100, 100).unwrap();
    let bias = Vector6::new(0.5, -1.5, 3.0, 0.1, 0.0, -0.2);
    for k in 0..100 {
        // Start-up transient: not averaged.
        let w = bias * 10.0 * (-(k as f64) / 20.0).exp() + bias;
        assert_eq!(tare.step(&w), w);
        assert_eq!(
            tare.phase(),
            if k < 99 {
                TarePhase::Settling
            } else {
                TarePhase::Averaging
            }
        );
    }
    for _ in 0..100 {
        tare.step(&bias);
    }
    assert_eq!(tare.phase(), TarePhase::Done);
    assert!((tare.tare() - bias).norm() < 1e-12);
    let contact = Vector6::new(0.0, 0.0, -30.0, 0.0, 0.0, 0.0);
    assert!((tare.step(&(bias + contact)) - contact).norm() < 1e-12);
    assert!(WrenchTare::new(10, 0).is_err());
}
