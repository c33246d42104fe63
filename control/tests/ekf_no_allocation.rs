//! The per-cycle estimator and low-level functions allocate nothing after construction: a
//! counting global allocator over 1e4 steps after a warm-up (the pattern of
//! hal/tests/no_allocation.rs), counting only on the thread that opted in, so the test
//! harness's own allocations (progress reports, other tests) do not count.

mod ekf_sim;

use ekf_sim::{measure, panda, ready, sensors};
use nalgebra::{Rotation3, Vector3, Vector6};
use osif_control::ekf::{Ekf, EkfConfig, EkfForm, EkfInput};
use osif_control::impedance::{CartesianImpedance, ImpedanceConfig, ImpedanceInput};
use osif_control::joint::{
    DynamicsCompensation, JointConfig, JointFriction, JointPid, JointReference, JointReferenceInput,
};
use osif_control::observer::{MomentumObserver, MomentumObserverConfig, SensorPassthrough};
use osif_control::wrench::{WrenchConfig, WrenchEstimator, WrenchTare};
use osif_hal::{JointVector, TorqueConvention};
use osif_sim::SensorChain;
use osif_testkit::alloc::{CountingAllocator, allocations_in};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn a_thousand_cycles_of_the_estimators_and_the_low_level_allocate_nothing() {
    cycles_allocate_nothing(1_000);
}

#[test]
fn ten_thousand_cycles_of_the_estimators_and_the_low_level_allocate_nothing() {
    cycles_allocate_nothing(10_000);
}

/// `n` cycles after a 200-cycle warm-up: impedance, joint reference, compensation (both
/// conventions), PID, both EKF forms, the momentum observer, the sensor passthrough, the
/// wrench and the tare.
fn cycles_allocate_nothing(n: usize) {
    let model = panda();
    let q0 = ready();
    let mut noise = sensors(2e-5, 2e-3, 1);
    let mut ekf = Ekf::new(EkfConfig::default(), &q0).unwrap();
    let mut paper = Ekf::new(
        EkfConfig {
            form: EkfForm::Paper,
            ..EkfConfig::default()
        },
        &q0,
    )
    .unwrap();
    let mut obs =
        MomentumObserver::new(MomentumObserverConfig::default(), &model, &q0, &q0).unwrap();
    let mut sensor = SensorPassthrough::new();
    let mut wrench = WrenchEstimator::new(WrenchConfig::default()).unwrap();
    let mut tare = WrenchTare::new(100, 100).unwrap();
    let mut reference = JointReference::new(JointConfig::default(), &q0).unwrap();
    let mut pid = JointPid::new(JointConfig::default()).unwrap();
    let comp_fci = DynamicsCompensation {
        convention: TorqueConvention::ExcludesGravityAndFriction,
        friction: None,
    };
    let comp_full = DynamicsCompensation {
        convention: TorqueConvention::Full,
        friction: Some(JointFriction::panda()),
    };
    let kin0 = model.forward_kinematics(&q0);
    let p0 = kin0.tcp.translation.vector;
    let r0 = kin0.tcp.rotation;
    let mut imp = CartesianImpedance::new(ImpedanceConfig::default(), &p0, &r0).unwrap();

    let mut checksum = 0.0f64;
    let mut cycle = |k: usize, noise: &mut SensorChain| {
        let t = k as f64 * 1e-3;
        let (q, dq) = measure(
            noise,
            &(q0 + JointVector::from_fn(|i, _| 0.05 * (t + i as f64).sin())),
            &JointVector::from_fn(|i, _| 0.05 * (t + i as f64).cos()),
        );
        let kin = model.forward_kinematics(&q);
        let jac = model.tcp_jacobian(&kin);
        let force = Vector6::new(0.0, 0.0, -5.0 * (1.0 + t.sin()), 0.0, 0.0, 0.0);
        let c = imp
            .step(&ImpedanceInput {
                p_d: p0,
                r_d: r0,
                twist_d: Vector6::zeros(),
                wrench: force,
                frame: Rotation3::identity(),
                stiffness_t: Vector3::new(2000.0, 2000.0, 500.0),
                damping_t: Vector3::new(2000.0, 2000.0, 400.0),
            })
            .unwrap();
        let sp = *reference
            .step(&JointReferenceInput {
                q,
                p: kin.tcp.translation.vector,
                r: kin.tcp.rotation,
                jacobian: jac,
                p_c: c.p_c,
                r_c: c.r_c,
                twist_c: c.twist_c,
            })
            .unwrap();
        let comp = if k.is_multiple_of(2) {
            comp_fci.torque(&model, &q, &dq)
        } else {
            comp_full.torque(&model, &q, &dq)
        };
        let out = *pid.step(&sp, &q, &dq, &comp).unwrap();
        let input = EkfInput {
            q,
            dq,
            tau_pid: out.tau_pid,
            jacobian: jac,
            q_d: sp.q_d,
            dq_d: sp.dq_d,
            int_q_d: sp.int_q_d,
        };
        let e = ekf.step(&model, &input).unwrap().tau_ext;
        let ep = paper.step(&model, &input).unwrap().tau_ext;
        let r = *obs.step(&model, &q, &dq, &out.tau_cmd).unwrap();
        let s = *sensor.step(&e).unwrap();
        let w = wrench.step(&jac, &e).unwrap().wrench;
        let tared = tare.step(&w);
        e[0] + ep[1] + r[2] + s[3] + tared[2] + out.tau_cmd[4] + c.r_c.angle()
    };
    for k in 0..200 {
        checksum += cycle(k, &mut noise);
    }
    let allocations = allocations_in(|| {
        for k in 200..200 + n {
            checksum += cycle(k, &mut noise);
        }
    });
    assert!(checksum.is_finite());
    assert_eq!(allocations, 0, "{allocations} allocations in {n} cycles");
}
