//! The controller's values are what the wire says they are: osifd writes the osif-msgs code of
//! each (osif-rt's `ToWire`) into `StateV3`, and clients decode them with osif-msgs. A value
//! added on one side only fails here, and so does a change of a published number.

use osif_control::task::{AbortReason, TaskOutcome, TaskPhase};
use osif_msgs::{TaskOutcomeCode, TaskPhaseCode};
use osif_rt::codes::ToWire;

#[test]
fn every_task_outcome_decodes_to_the_same_outcome_on_the_wire() {
    use AbortReason as A;
    use TaskOutcomeCode as W;
    // With the numbers clients have: the wire protocol is versioned.
    let pairs = [
        (TaskOutcome::Running, W::Running, 0),
        (TaskOutcome::Completed, W::Completed, 1),
        (TaskOutcome::Aborted(A::NoContact), W::NoContact, 101),
        (TaskOutcome::Aborted(A::ForceLimit), W::ForceLimit, 102),
        (TaskOutcome::Aborted(A::Timeout), W::Timeout, 103),
        (TaskOutcome::Aborted(A::Fault), W::Fault, 104),
        (TaskOutcome::Aborted(A::Stopped), W::Stopped, 105),
        (
            TaskOutcome::Aborted(A::TareInContact),
            W::TareInContact,
            106,
        ),
        (
            TaskOutcome::Aborted(A::UnexpectedContact),
            W::UnexpectedContact,
            107,
        ),
        (
            TaskOutcome::Aborted(A::PayloadDetected),
            W::PayloadDetected,
            108,
        ),
    ];
    // Every wire outcome is produced by exactly one controller outcome.
    assert_eq!(pairs.len(), W::ALL.len());
    for (ctl, wire, code) in pairs {
        assert_eq!(ctl.to_wire(), wire, "{ctl:?}");
        assert_eq!(TaskOutcomeCode::from_u32(code), Some(wire), "{ctl:?}");
    }
}

#[test]
fn every_task_phase_decodes_to_the_same_phase_on_the_wire() {
    let phases = [
        (TaskPhase::Tare, TaskPhaseCode::Tare, 1),
        (TaskPhase::Clear, TaskPhaseCode::Clear, 8),
        (TaskPhase::Approach, TaskPhaseCode::Approach, 2),
        (TaskPhase::Contact, TaskPhaseCode::Contact, 3),
        (TaskPhase::Hold, TaskPhaseCode::Hold, 4),
        (TaskPhase::Release, TaskPhaseCode::Release, 5),
        (TaskPhase::Retract, TaskPhaseCode::Retract, 6),
        (TaskPhase::Finished, TaskPhaseCode::Finished, 7),
    ];
    // + None, and the move's moving / stopping (their own layer maps them).
    assert_eq!(phases.len() + 3, TaskPhaseCode::ALL.len());
    for (ctl, wire, code) in phases {
        assert_eq!(ctl.to_wire(), wire, "{ctl:?}");
        assert_eq!(TaskPhaseCode::from_u32(code), Some(wire), "{ctl:?}");
    }
    assert_eq!(None::<TaskPhase>.to_wire().as_u32(), 0, "no task");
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
    // The numbers clients have: 2..=6 and 9, then 10/20/30 + the joint.
    let published = |g: G| match g {
        G::NonFiniteState => 2,
        G::TcpSpeedLimit => 3,
        G::ContactForceLimit => 4,
        G::EstimatorUnhealthy => 5,
        G::DeadlineMissed { .. } => 6,
        G::StaleState { .. } => 9,
        G::NonFiniteCommand { joint } => 10 + u32::from(joint),
        G::JointPositionLimit { joint } => 20 + u32::from(joint),
        G::JointVelocityLimit { joint } => 30 + u32::from(joint),
    };
    let mut codes = std::collections::HashSet::new();
    for g in faults {
        let code = g.to_wire().as_u32();
        assert_eq!(code, published(g), "{g:?}");
        assert_eq!(W::from_u32(code), Some(meaning(g)), "{g:?} -> {code}");
        assert!(codes.insert(code), "{g:?}: code {code} used twice");
    }
    assert_eq!(W::RobotFault.as_u32(), 7);
    assert_eq!(W::ControllerFault.as_u32(), 8);
}
