//! The wire codes of the RT side's values, converted in this one place.
//!
//! Every number and its meaning is defined once, in the `osif_msgs` code tables (the wire
//! protocol is versioned and clients decode those tables). The control and HAL crates know no
//! numbers: each of their values maps here, variant to variant, onto its msgs code. Those types
//! and the msgs tables live in crates that do not know each other, and the orphan rule forbids
//! `From` between two foreign types, so the conversions are this crate's [`ToWire`] trait (and
//! `From` where one side is rt's own type). All of them are a `match`: RT-safe.

use crate::cycle::RobotState;
use osif_control::adapt::Mode;
use osif_control::controller::ControllerFault;
use osif_control::safety::FaultCode;
use osif_control::task::{AbortReason, TaskKind, TaskOutcome, TaskPhase};
use osif_hal::{RobotFault, RobotMode};
use osif_msgs::{
    ControllerFaultCode, FaultKind, ModeCode, RobotFaultCode, RobotModeCode, RobotStateCode,
    TaskId, TaskOutcomeCode, TaskPhaseCode,
};

/// A control or HAL value with a code in an `osif_msgs` table. RT-safe.
pub trait ToWire: Copy {
    /// The msgs code table.
    type Wire: Copy;
    /// The code that means this value.
    fn to_wire(self) -> Self::Wire;
}

/// The guard's fault is the latched fault of the same name (the joint kept; a deadline or
/// stale-state run length is not on the wire).
impl ToWire for FaultCode {
    type Wire = FaultKind;
    fn to_wire(self) -> FaultKind {
        match self {
            Self::NonFiniteCommand { joint } => FaultKind::NonFiniteCommand { joint },
            Self::NonFiniteState => FaultKind::NonFiniteState,
            Self::JointPositionLimit { joint } => FaultKind::JointPositionLimit { joint },
            Self::JointVelocityLimit { joint } => FaultKind::JointVelocityLimit { joint },
            Self::TcpSpeedLimit => FaultKind::TcpSpeedLimit,
            Self::ContactForceLimit => FaultKind::ContactForceLimit,
            Self::EstimatorUnhealthy => FaultKind::EstimatorUnhealthy,
            Self::DeadlineMissed { .. } => FaultKind::DeadlineMissed,
            Self::StaleState { .. } => FaultKind::StaleState,
        }
    }
}

/// The robot's own fault (`StateV3::robot_fault`; the joint of a limit fault is not on the
/// wire). The latched fault it causes is [`FaultKind::RobotFault`].
impl ToWire for RobotFault {
    type Wire = RobotFaultCode;
    fn to_wire(self) -> RobotFaultCode {
        match self {
            Self::JointPositionLimit { .. } => RobotFaultCode::JointPositionLimit,
            Self::JointVelocityLimit { .. } => RobotFaultCode::JointVelocityLimit,
            Self::Reflex => RobotFaultCode::Reflex,
            Self::CommunicationConstraintsViolation => {
                RobotFaultCode::CommunicationConstraintsViolation
            }
            Self::NonFiniteState => RobotFaultCode::NonFiniteState,
            Self::Disconnected => RobotFaultCode::Disconnected,
            Self::IncompatibleVersion => RobotFaultCode::IncompatibleVersion,
            Self::Busy => RobotFaultCode::Busy,
            Self::RealtimeRequired => RobotFaultCode::RealtimeRequired,
            Self::UserStop => RobotFaultCode::UserStop,
            Self::Rejected => RobotFaultCode::Rejected,
        }
    }
}

/// The robot's own mode (`StateV3::robot_mode`).
impl ToWire for RobotMode {
    type Wire = RobotModeCode;
    fn to_wire(self) -> RobotModeCode {
        match self {
            Self::Other => RobotModeCode::Other,
            Self::Idle => RobotModeCode::Idle,
            Self::Move => RobotModeCode::Move,
            Self::Guiding => RobotModeCode::Guiding,
            Self::Reflex => RobotModeCode::Reflex,
            Self::UserStopped => RobotModeCode::UserStopped,
            Self::AutomaticErrorRecovery => RobotModeCode::AutomaticErrorRecovery,
        }
    }
}

/// The controller's failed step (the controller-fault event).
impl ToWire for ControllerFault {
    type Wire = ControllerFaultCode;
    fn to_wire(self) -> ControllerFaultCode {
        match self {
            Self::NonFiniteInput => ControllerFaultCode::NonFiniteInput,
            Self::Estimator => ControllerFaultCode::Estimator,
            Self::Wrench => ControllerFaultCode::Wrench,
            Self::Axis => ControllerFaultCode::Axis,
            Self::Impedance => ControllerFaultCode::Impedance,
            Self::JointReference => ControllerFaultCode::JointReference,
            Self::Pid => ControllerFaultCode::Pid,
        }
    }
}

impl ToWire for TaskPhase {
    type Wire = TaskPhaseCode;
    fn to_wire(self) -> TaskPhaseCode {
        match self {
            Self::Tare => TaskPhaseCode::Tare,
            Self::Clear => TaskPhaseCode::Clear,
            Self::Approach => TaskPhaseCode::Approach,
            Self::Contact => TaskPhaseCode::Contact,
            Self::Hold => TaskPhaseCode::Hold,
            Self::Release => TaskPhaseCode::Release,
            Self::Retract => TaskPhaseCode::Retract,
            Self::Finished => TaskPhaseCode::Finished,
        }
    }
}

/// No task: [`TaskPhaseCode::None`].
impl ToWire for Option<TaskPhase> {
    type Wire = TaskPhaseCode;
    fn to_wire(self) -> TaskPhaseCode {
        self.map_or(TaskPhaseCode::None, TaskPhase::to_wire)
    }
}

/// An abort reason is the outcome of an aborted task.
impl ToWire for AbortReason {
    type Wire = TaskOutcomeCode;
    fn to_wire(self) -> TaskOutcomeCode {
        match self {
            Self::NoContact => TaskOutcomeCode::NoContact,
            Self::ForceLimit => TaskOutcomeCode::ForceLimit,
            Self::Timeout => TaskOutcomeCode::Timeout,
            Self::Fault => TaskOutcomeCode::Fault,
            Self::Stopped => TaskOutcomeCode::Stopped,
            Self::TareInContact => TaskOutcomeCode::TareInContact,
            Self::UnexpectedContact => TaskOutcomeCode::UnexpectedContact,
            Self::PayloadDetected => TaskOutcomeCode::PayloadDetected,
        }
    }
}

impl ToWire for TaskOutcome {
    type Wire = TaskOutcomeCode;
    fn to_wire(self) -> TaskOutcomeCode {
        match self {
            Self::Running => TaskOutcomeCode::Running,
            Self::Completed => TaskOutcomeCode::Completed,
            Self::Aborted(r) => r.to_wire(),
        }
    }
}

impl ToWire for TaskKind {
    type Wire = TaskId;
    fn to_wire(self) -> TaskId {
        match self {
            Self::Probe => TaskId::Probe,
            Self::Assemble => TaskId::Assemble,
        }
    }
}

/// No task: [`TaskId::None`].
impl ToWire for Option<TaskKind> {
    type Wire = TaskId;
    fn to_wire(self) -> TaskId {
        self.map_or(TaskId::None, TaskKind::to_wire)
    }
}

/// The task-axis controller's mode (`StateV3::mode`).
impl ToWire for Mode {
    type Wire = ModeCode;
    fn to_wire(self) -> ModeCode {
        match self {
            Self::Impact => ModeCode::Impact,
            Self::Force => ModeCode::Force,
        }
    }
}

impl From<RobotState> for RobotStateCode {
    fn from(s: RobotState) -> Self {
        match s {
            RobotState::Idle => Self::Idle,
            RobotState::Holding => Self::Holding,
            RobotState::Running => Self::Running,
            RobotState::Fault => Self::Fault,
            RobotState::Moving => Self::Moving,
        }
    }
}

/// A move's phase on the wire (`StateV3::task_phase`, with `task_id` = move).
impl ToWire for osif_control::moving::MovePhase {
    type Wire = TaskPhaseCode;
    fn to_wire(self) -> TaskPhaseCode {
        use osif_control::moving::MovePhase as P;
        match self {
            P::Tare => TaskPhaseCode::Tare,
            P::Moving => TaskPhaseCode::Moving,
            P::Stopping => TaskPhaseCode::Stopping,
            P::Finished => TaskPhaseCode::Finished,
        }
    }
}

/// A move's outcome on the wire (`StateV3::task_outcome`): reached = completed.
impl ToWire for osif_control::moving::MoveOutcome {
    type Wire = TaskOutcomeCode;
    fn to_wire(self) -> TaskOutcomeCode {
        use osif_control::moving::MoveOutcome as O;
        match self {
            O::Reached => TaskOutcomeCode::Completed,
            O::ContactStop => TaskOutcomeCode::UnexpectedContact,
            O::Stopped => TaskOutcomeCode::Stopped,
            O::TareInContact => TaskOutcomeCode::TareInContact,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    /// `NonFiniteCommand { joint: 3 }` → `non-finite-command`: the kebab-case of a value's
    /// variant name, which is what the msgs table names the code that means it.
    fn kebab(v: impl std::fmt::Debug) -> String {
        let debug = format!("{v:?}");
        let name = debug.split([' ', '(', '{']).next().unwrap_or("");
        let mut out = String::new();
        for (i, c) in name.chars().enumerate() {
            if c.is_ascii_uppercase() {
                if i > 0 {
                    out.push('-');
                }
                out.push(c.to_ascii_lowercase());
            } else {
                out.push(c);
            }
        }
        out
    }

    fn guard_faults() -> Vec<FaultCode> {
        // Exhaustive: a new guard fault does not compile here until it is listed.
        let _listed = |f: FaultCode| match f {
            FaultCode::NonFiniteCommand { .. }
            | FaultCode::NonFiniteState
            | FaultCode::JointPositionLimit { .. }
            | FaultCode::JointVelocityLimit { .. }
            | FaultCode::TcpSpeedLimit
            | FaultCode::ContactForceLimit
            | FaultCode::EstimatorUnhealthy
            | FaultCode::DeadlineMissed { .. }
            | FaultCode::StaleState { .. } => (),
        };
        let mut v = vec![
            FaultCode::NonFiniteState,
            FaultCode::TcpSpeedLimit,
            FaultCode::ContactForceLimit,
            FaultCode::EstimatorUnhealthy,
            FaultCode::DeadlineMissed { run: 20 },
            FaultCode::StaleState { run: 3 },
        ];
        for joint in 0..osif_msgs::DOF as u8 {
            v.push(FaultCode::NonFiniteCommand { joint });
            v.push(FaultCode::JointPositionLimit { joint });
            v.push(FaultCode::JointVelocityLimit { joint });
        }
        v
    }

    #[test]
    fn every_guard_fault_has_its_own_wire_code_of_the_same_name_and_joint() {
        let mut codes = HashSet::new();
        for g in guard_faults() {
            let w = g.to_wire();
            assert_eq!(w.as_str(), kebab(g), "{g:?}");
            let joint = match g {
                FaultCode::NonFiniteCommand { joint }
                | FaultCode::JointPositionLimit { joint }
                | FaultCode::JointVelocityLimit { joint } => Some(joint),
                _ => None,
            };
            assert_eq!(w.joint(), joint, "{g:?}");
            assert_eq!(FaultKind::from_u32(w.as_u32()), Some(w), "{g:?}");
            assert!(codes.insert(w.as_u32()), "{g:?}: code {} twice", w.as_u32());
        }
        // Neither "no fault" nor the robot's and the controller's kinds come from the guard.
        for other in [
            FaultKind::None,
            FaultKind::RobotFault,
            FaultKind::ControllerFault,
        ] {
            assert!(!codes.contains(&other.as_u32()), "{other:?}");
        }
    }

    #[test]
    fn every_robot_mode_and_fault_maps_to_the_code_of_its_name() {
        use RobotMode as M;
        let modes = [
            M::Other,
            M::Idle,
            M::Move,
            M::Guiding,
            M::Reflex,
            M::UserStopped,
            M::AutomaticErrorRecovery,
        ];
        assert_eq!(modes.len(), RobotModeCode::ALL.len());
        let codes: HashSet<_> = modes.iter().map(|m| m.to_wire()).collect();
        assert_eq!(codes.len(), modes.len());
        for m in modes {
            assert_eq!(m.to_wire().as_str(), kebab(m));
        }
        use RobotFault as F;
        let faults = [
            F::JointPositionLimit { joint: 2 },
            F::JointVelocityLimit { joint: 6 },
            F::Reflex,
            F::CommunicationConstraintsViolation,
            F::NonFiniteState,
            F::Disconnected,
            F::IncompatibleVersion,
            F::Busy,
            F::RealtimeRequired,
            F::UserStop,
            F::Rejected,
        ];
        assert_eq!(faults.len(), RobotFaultCode::ALL.len());
        let codes: HashSet<_> = faults.iter().map(|f| f.to_wire()).collect();
        assert_eq!(codes.len(), faults.len());
        for f in faults {
            assert_eq!(f.to_wire().as_str(), kebab(f));
            assert!(f.to_wire().as_u8() != 0, "0 means no robot fault");
        }
    }

    #[test]
    fn every_controller_fault_maps_to_the_code_of_its_name() {
        use ControllerFault as C;
        let faults = [
            C::NonFiniteInput,
            C::Estimator,
            C::Wrench,
            C::Axis,
            C::Impedance,
            C::JointReference,
            C::Pid,
        ];
        assert_eq!(faults.len(), ControllerFaultCode::ALL.len());
        for f in faults {
            assert_eq!(f.to_wire().as_str(), kebab(f));
        }
    }

    #[test]
    fn task_phases_outcomes_kinds_and_modes_map_to_the_codes_of_their_names() {
        use TaskPhase as P;
        let phases = [
            P::Tare,
            P::Clear,
            P::Approach,
            P::Contact,
            P::Hold,
            P::Release,
            P::Retract,
            P::Finished,
        ];
        // The wire's other phases: none, and the move's (its own layer maps them).
        let not_task = [
            TaskPhaseCode::None,
            TaskPhaseCode::Moving,
            TaskPhaseCode::Stopping,
        ];
        assert_eq!(phases.len() + not_task.len(), TaskPhaseCode::ALL.len());
        for p in phases {
            assert_eq!(p.to_wire().as_str(), kebab(p));
            assert_eq!(Some(p).to_wire(), p.to_wire());
        }
        assert_eq!(None::<TaskPhase>.to_wire(), TaskPhaseCode::None);
        use AbortReason as A;
        let outcomes = [
            TaskOutcome::Running,
            TaskOutcome::Completed,
            TaskOutcome::Aborted(A::NoContact),
            TaskOutcome::Aborted(A::ForceLimit),
            TaskOutcome::Aborted(A::Timeout),
            TaskOutcome::Aborted(A::Fault),
            TaskOutcome::Aborted(A::Stopped),
            TaskOutcome::Aborted(A::TareInContact),
            TaskOutcome::Aborted(A::UnexpectedContact),
            TaskOutcome::Aborted(A::PayloadDetected),
        ];
        assert_eq!(outcomes.len(), TaskOutcomeCode::ALL.len());
        for o in outcomes {
            let w = o.to_wire();
            match o {
                TaskOutcome::Aborted(r) => {
                    assert_eq!(w, r.to_wire());
                    assert_eq!(w.as_str(), kebab(r));
                    assert!(w.is_aborted());
                }
                _ => {
                    assert_eq!(w.as_str(), kebab(o));
                    assert!(!w.is_aborted());
                }
            }
        }
        for k in [TaskKind::Probe, TaskKind::Assemble] {
            assert_eq!(k.to_wire().as_str(), k.as_str());
            assert_eq!(Some(k).to_wire(), k.to_wire());
        }
        assert_eq!(None::<TaskKind>.to_wire(), TaskId::None);
        for m in [Mode::Impact, Mode::Force] {
            assert_eq!(m.to_wire().as_str(), m.as_str());
        }
        for s in [
            RobotState::Idle,
            RobotState::Holding,
            RobotState::Running,
            RobotState::Fault,
            RobotState::Moving,
        ] {
            assert_eq!(RobotStateCode::from(s).as_str(), kebab(s));
        }
    }
}
