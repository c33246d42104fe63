//! The torque convention: the firmware compensates gravity and friction.

mod common;

use osif_hal::{Hal, JointVector};

#[test]
fn a_gravity_compensated_arm_with_zero_command_stays_within_1e_6_rad_for_10_s() {
    let mut sim = common::sim(common::IDEAL);
    let q0 = *sim.plant().q();
    let mut worst = 0.0_f64;
    for _ in 0..10_000 {
        common::cycle(&mut sim, JointVector::zeros());
        worst = worst.max((sim.ground_truth().q - q0).amax());
    }
    assert!(worst < 1e-6, "drifted {worst} rad");
    assert!((sim.time_s() - 10.0).abs() < 1e-9);
}

#[test]
fn an_undeclared_payload_makes_the_compensated_arm_sag() {
    // The residual a real EKF sees: the firmware does not know the 1 kg part.
    let mut sim = common::sim(&format!("{}\n[robot]\npayload_mass = 1.0\n", common::IDEAL));
    let z0 = sim.ground_truth().tcp_position.z;
    for _ in 0..100 {
        common::cycle(&mut sim, JointVector::zeros());
    }
    assert!(sim.ground_truth().tcp_position.z < z0 - 1e-3);
}

#[test]
fn the_torque_rate_limit_spreads_a_step_over_cycles() {
    let mut sim = common::sim(common::IDEAL);
    let mut tau = JointVector::zeros();
    tau[0] = 10.0;
    common::cycle(&mut sim, tau);
    assert!((sim.ground_truth().tau_command_applied[0] - 1.0).abs() < 1e-12);
    for _ in 0..20 {
        common::cycle(&mut sim, tau);
    }
    assert!((sim.ground_truth().tau_command_applied[0] - 10.0).abs() < 1e-12);
    let s = sim.read().unwrap();
    assert_eq!(s.seq, 21);
}
