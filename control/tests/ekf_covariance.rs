//! EKF covariance and fault behaviour: P exactly symmetric and positive semi-definite over long
//! runs (both forms), non-finite inputs refused with the last estimate held, and the
//! innovation-based health flag.

mod ekf_sim;

use ekf_sim::{measure, panda, ready, sensors};
use nalgebra::{DMatrix, SMatrix, SymmetricEigen};
use osif_control::ekf::{Ekf, EkfConfig, EkfForm, EkfInput, EkfStepError};
use osif_hal::JointVector;
use osif_hal::model::PandaModel;
use osif_sim::SensorChain;

/// A moving joint trajectory with the spec's sensor noise and a varying torque input: the
/// covariance recursion sees B(q) and J(q) change every step.
fn input(model: &PandaModel, noise: &mut SensorChain, k: usize) -> EkfInput {
    let t = k as f64 * 1e-3;
    let w = 2.0 * std::f64::consts::PI * 0.5;
    let phase = JointVector::from_fn(|i, _| i as f64);
    let q = ready() + phase.map(|p| 0.3 * (w * t + p).sin());
    let dq = phase.map(|p| 0.3 * w * (w * t + p).cos());
    let kin = model.forward_kinematics(&q);
    let jac = model.tcp_jacobian(&kin);
    let tau = phase.map(|p| 2.0 * (3.0 * t + p).sin());
    let (yq, ydq) = measure(noise, &q, &dq);
    EkfInput {
        q: yq,
        dq: ydq,
        tau_pid: tau,
        jacobian: jac,
        q_d: q,
        dq_d: dq,
        int_q_d: JointVector::zeros(),
    }
}

fn check_psd<const N: usize>(p: &SMatrix<f64, N, N>, step: usize, worst: &mut f64) {
    assert!(p.iter().all(|v| v.is_finite()), "step {step}: P not finite");
    assert_eq!(*p, p.transpose(), "step {step}: P not exactly symmetric");
    let eig = SymmetricEigen::new(DMatrix::from_column_slice(N, N, p.as_slice())).eigenvalues;
    let (min, max) = (eig.min(), eig.max());
    // Round-off allowance: eigenvalues of a symmetric matrix are exact to ~N ε |P|.
    let tol = 1e-13 * max.max(1e-300) * N as f64;
    assert!(
        min >= -tol,
        "step {step}: min eigenvalue {min:e} (max {max:e})"
    );
    *worst = worst.min(min / max);
}

fn covariance_stays_symmetric_psd(form: EkfForm, steps: usize, every: usize) {
    let model = panda();
    let mut noise = sensors(2e-5, 2e-3, 11);
    let cfg = EkfConfig {
        form,
        ..EkfConfig::default()
    };
    let mut ekf = Ekf::new(cfg, &ready()).unwrap();
    let first = input(&model, &mut noise, 0);
    ekf.reset(&first.q, &first.dq, &JointVector::zeros());
    let mut worst = f64::INFINITY;
    for k in 1..=steps {
        let inp = input(&model, &mut noise, k);
        ekf.step(&model, &inp).unwrap();
        if k % every == 0 || k == steps {
            match form {
                EkfForm::Observable => check_psd(&ekf.covariance::<21>().unwrap(), k, &mut worst),
                EkfForm::Paper => check_psd(&ekf.covariance::<28>().unwrap(), k, &mut worst),
            }
        }
    }
    println!("{form:?}: {steps} steps, worst min/max eigenvalue ratio {worst:e}");
    assert_eq!(ekf.fault_count(), 0);
}

#[test]
fn covariance_stays_symmetric_psd_over_two_thousand_steps() {
    covariance_stays_symmetric_psd(EkfForm::Observable, 2_000, 50);
    covariance_stays_symmetric_psd(EkfForm::Paper, 2_000, 50);
}

#[test]
fn covariance_stays_symmetric_psd_over_a_hundred_thousand_steps() {
    covariance_stays_symmetric_psd(EkfForm::Observable, 100_000, 1_000);
    covariance_stays_symmetric_psd(EkfForm::Paper, 100_000, 1_000);
}

#[test]
fn covariance_accessor_refuses_the_wrong_size() {
    let ekf = Ekf::new(EkfConfig::default(), &ready()).unwrap();
    assert!(ekf.covariance::<21>().is_some());
    assert!(ekf.covariance::<28>().is_none());
}

#[test]
fn a_non_finite_measurement_is_refused_and_the_last_estimate_held() {
    let model = panda();
    let mut noise = sensors(2e-5, 2e-3, 3);
    let mut ekf = Ekf::new(EkfConfig::default(), &ready()).unwrap();
    for k in 1..100 {
        ekf.step(&model, &input(&model, &mut noise, k)).unwrap();
    }
    let held = *ekf.estimate();
    let p_before = ekf.covariance::<21>().unwrap();
    let mut bad = input(&model, &mut noise, 100);
    bad.dq[3] = f64::NAN;
    assert_eq!(ekf.step(&model, &bad), Err(EkfStepError::NonFiniteInput));
    bad.dq[3] = 0.0;
    bad.tau_pid[0] = f64::INFINITY;
    assert_eq!(ekf.step(&model, &bad), Err(EkfStepError::NonFiniteInput));
    assert_eq!(*ekf.estimate(), held);
    assert_eq!(ekf.covariance::<21>().unwrap(), p_before);
    assert_eq!(ekf.fault_count(), 2);
    assert_eq!(ekf.last_fault(), Some(EkfStepError::NonFiniteInput));
    assert!(ekf.step(&model, &input(&model, &mut noise, 101)).is_ok());
    assert!(format!("{}", EkfStepError::NonFiniteInput).contains("NonFiniteInput"));
}

#[test]
fn invalid_configurations_are_refused() {
    let bad = [
        EkfConfig {
            dt: 0.0,
            ..EkfConfig::default()
        },
        EkfConfig {
            sigma_q: f64::NAN,
            ..EkfConfig::default()
        },
        EkfConfig {
            tau_floor: -1.0,
            ..EkfConfig::default()
        },
        EkfConfig {
            wrench_walk: [0.1, 0.1, -0.1, 0.0, 0.0, 0.0],
            ..EkfConfig::default()
        },
        EkfConfig {
            nis_window: 0.5,
            ..EkfConfig::default()
        },
    ];
    for cfg in bad {
        assert!(Ekf::new(cfg, &ready()).is_err(), "{cfg:?}");
    }
}

/// At rest with no input the model is exact: the filter is consistent (NIS average near its
/// mean, 14) and healthy; a 1 mrad jump of one joint's position reading drives the NIS average
/// over the bound.
#[test]
fn the_health_flag_trips_on_an_inconsistent_measurement() {
    let model = panda();
    let mut noise = sensors(2e-5, 2e-3, 5);
    let q0 = ready();
    let kin = model.forward_kinematics(&q0);
    let jac = model.tcp_jacobian(&kin);
    let mut ekf = Ekf::new(EkfConfig::default(), &q0).unwrap();
    let meas = |noise: &mut SensorChain, offset: f64| {
        let (mut q, dq) = measure(noise, &q0, &JointVector::zeros());
        q[1] += offset;
        EkfInput::new(q, dq, JointVector::zeros(), jac)
    };
    let mut sum = 0.0;
    for k in 0..2000 {
        let e = *ekf.step(&model, &meas(&mut noise, 0.0)).unwrap();
        if k >= 500 {
            sum += e.nis;
        }
        assert!(e.healthy, "step {k}: nis average {}", e.nis_average);
    }
    let mean_nis = sum / 1500.0;
    println!("consistent NIS mean {mean_nis:.2} (14 expected)");
    assert!((mean_nis - 14.0).abs() < 3.0);
    let mut tripped = false;
    for _ in 0..50 {
        tripped |= !ekf.step(&model, &meas(&mut noise, 1e-3)).unwrap().healthy;
    }
    assert!(tripped, "a 1 mrad jump must trip the health flag");
}
