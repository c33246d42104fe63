//! Joint limits: the robot stops with a fault code, the state stays finite.

mod common;

use osif_hal::{Hal, HalError, JointVector, RobotFault, TorqueCommand};

#[test]
fn a_joint_driven_into_its_limit_faults_with_a_code_and_the_state_stays_finite() {
    let mut sim = common::sim(common::IDEAL);
    let q0 = *sim.plant().q();
    let lower = sim.nominal_model().limits().lower[3];
    let mut fault = None;
    for _ in 0..3000 {
        let s = sim.read().unwrap();
        // Hold every joint but the elbow (joint 4), drive that one at -1 rad/s.
        let mut tau = (q0 - s.q) * 300.0 - s.dq * 30.0;
        tau[3] = (30.0 * (-1.0 - s.dq[3])).clamp(-80.0, 80.0);
        match sim.write(&TorqueCommand { seq: s.seq, tau }) {
            Ok(()) => {}
            Err(e) => {
                fault = Some(e);
                break;
            }
        }
    }
    assert_eq!(
        fault,
        Some(HalError::Fault(RobotFault::JointPositionLimit { joint: 3 }))
    );
    let g = sim.ground_truth();
    assert!(g.q.iter().chain(g.dq.iter()).all(|v| v.is_finite()));
    assert_eq!(g.q[3], lower);
    assert_eq!(g.dq, JointVector::zeros());
    // Latched: further commands are dropped (nothing applied: the arm stays on its limit),
    // reads still give a finite state.
    let s = sim.read().unwrap();
    assert!(s.q.iter().all(|v| v.is_finite()));
    let mut away = JointVector::zeros();
    away[3] = 20.0;
    let dropped = sim.write(&TorqueCommand {
        seq: s.seq,
        tau: away,
    });
    assert_eq!(dropped, Ok(()));
    assert_eq!(
        sim.fault(),
        Some(RobotFault::JointPositionLimit { joint: 3 })
    );
    assert_eq!(sim.ground_truth().q[3], lower);
    assert_eq!(sim.ground_truth().dq, JointVector::zeros());
    // Recovery clears it; a command away from the limit works again.
    sim.recover();
    let s = sim.read().unwrap();
    let mut tau = JointVector::zeros();
    tau[3] = 2.0;
    sim.write(&TorqueCommand { seq: s.seq, tau }).unwrap();
    assert_eq!(sim.fault(), None);
}

#[test]
fn a_joint_faster_than_its_velocity_limit_stops_the_robot() {
    let mut sim = common::sim(common::IDEAL);
    let mut tau = JointVector::zeros();
    tau[6] = 12.0; // the wrist has little inertia: it passes 2.61 rad/s quickly
    let mut fault = None;
    for _ in 0..2000 {
        let s = sim.read().unwrap();
        if let Err(e) = sim.write(&TorqueCommand { seq: s.seq, tau }) {
            fault = Some(e);
            break;
        }
    }
    assert!(
        matches!(
            fault,
            Some(HalError::Fault(RobotFault::JointVelocityLimit { joint: 6 }))
                | Some(HalError::Fault(RobotFault::JointPositionLimit { joint: 6 }))
        ),
        "{fault:?}"
    );
    assert!(sim.ground_truth().q.iter().all(|v| v.is_finite()));
}
