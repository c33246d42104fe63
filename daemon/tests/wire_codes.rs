//! The controller's task codes are what the wire says they are: osifd copies
//! `TaskPhase::as_u32` and `TaskOutcome::as_u32` into `StateV2` unchanged, and clients decode
//! them with osif-msgs. A code added on one side only (as `tare-in-contact` once was) fails here.

use osif_control::task::{AbortReason, TaskOutcome, TaskPhase};
use osif_msgs::{TaskOutcomeCode, TaskPhaseCode};

#[test]
fn every_task_outcome_decodes_to_the_same_outcome_on_the_wire() {
    use AbortReason as A;
    use TaskOutcomeCode as W;
    let pairs = [
        (TaskOutcome::Running, W::Running),
        (TaskOutcome::Completed, W::Completed),
        (TaskOutcome::Aborted(A::NoContact), W::NoContact),
        (TaskOutcome::Aborted(A::ForceLimit), W::ForceLimit),
        (TaskOutcome::Aborted(A::Timeout), W::Timeout),
        (TaskOutcome::Aborted(A::Fault), W::Fault),
        (TaskOutcome::Aborted(A::Stopped), W::Stopped),
        (TaskOutcome::Aborted(A::TareInContact), W::TareInContact),
    ];
    // Every wire outcome is produced by exactly one controller outcome.
    assert_eq!(pairs.len(), W::ALL.len());
    for (ctl, wire) in pairs {
        assert_eq!(
            TaskOutcomeCode::from_u32(ctl.as_u32()),
            Some(wire),
            "{ctl:?}"
        );
    }
}

#[test]
fn every_task_phase_decodes_to_the_same_phase_on_the_wire() {
    let phases = [
        (TaskPhase::Tare, TaskPhaseCode::Tare),
        (TaskPhase::Approach, TaskPhaseCode::Approach),
        (TaskPhase::Contact, TaskPhaseCode::Contact),
        (TaskPhase::Hold, TaskPhaseCode::Hold),
        (TaskPhase::Release, TaskPhaseCode::Release),
        (TaskPhase::Retract, TaskPhaseCode::Retract),
        (TaskPhase::Finished, TaskPhaseCode::Finished),
    ];
    assert_eq!(phases.len() + 1, TaskPhaseCode::ALL.len(), "+ None");
    for (ctl, wire) in phases {
        assert_eq!(TaskPhaseCode::from_u32(ctl.as_u32()), Some(wire), "{ctl:?}");
    }
}

#[test]
fn every_guard_fault_decodes_to_the_same_fault_on_the_wire() {
    use osif_control::safety::FaultCode as G;
    use osif_msgs::FaultKind as W;
    // Exhaustive: a new guard fault does not compile here until it is given its wire meaning.
    let meaning = |g: G| match g {
        G::NonFiniteState => W::NonFiniteState,
        G::TcpSpeedLimit => W::TcpSpeedLimit,
        G::ContactForceLimit => W::ContactForceLimit,
        G::EstimatorUnhealthy => W::EstimatorUnhealthy,
        G::DeadlineMissed { .. } => W::DeadlineMissed,
        G::StaleState { .. } => W::StaleState,
        G::NonFiniteCommand { joint } => W::NonFiniteCommand { joint },
        G::JointPositionLimit { joint } => W::JointPositionLimit { joint },
        G::JointVelocityLimit { joint } => W::JointVelocityLimit { joint },
    };
    let mut faults = vec![
        G::NonFiniteState,
        G::TcpSpeedLimit,
        G::ContactForceLimit,
        G::EstimatorUnhealthy,
        G::DeadlineMissed { run: 20 },
        G::StaleState { run: 20 },
    ];
    for joint in 0..7 {
        faults.push(G::NonFiniteCommand { joint });
        faults.push(G::JointPositionLimit { joint });
        faults.push(G::JointVelocityLimit { joint });
    }
    let mut codes = std::collections::HashSet::new();
    for g in faults {
        let code = osif_rt::codes::fault_code(g);
        assert_eq!(W::from_u32(code), Some(meaning(g)), "{g:?} -> {code}");
        assert!(codes.insert(code), "{g:?}: code {code} used twice");
    }
    assert_eq!(
        W::from_u32(osif_rt::codes::FAULT_ROBOT),
        Some(W::RobotFault)
    );
}
