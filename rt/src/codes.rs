//! The wire codes of the RT side's values (`osif_msgs` tables), converted in this one place.
//! The control and HAL types and the msgs codes live in crates that do not know each other, so
//! the conversions are functions here (the orphan rule forbids `From` between two foreign
//! types).

use osif_control::safety::FaultCode;
use osif_control::task::{TaskKind, TaskPhase};
use osif_msgs::TaskId;

/// Wire code of a guard fault (see `osif_msgs` fault codes): 2 non-finite state, 3 TCP speed,
/// 4 contact force, 5 estimator, 6 deadline, 9 stale state, 10+j non-finite command, 20+j
/// position limit, 30+j velocity limit.
pub fn fault_code(f: FaultCode) -> u32 {
    match f {
        FaultCode::NonFiniteCommand { joint } => 10 + u32::from(joint),
        FaultCode::NonFiniteState => 2,
        FaultCode::JointPositionLimit { joint } => 20 + u32::from(joint),
        FaultCode::JointVelocityLimit { joint } => 30 + u32::from(joint),
        FaultCode::TcpSpeedLimit => 3,
        FaultCode::ContactForceLimit => 4,
        FaultCode::EstimatorUnhealthy => 5,
        FaultCode::DeadlineMissed { .. } => 6,
        FaultCode::StaleState { .. } => 9,
    }
}
/// Wire code of a fault the robot (HAL) reported.
pub const FAULT_ROBOT: u32 = 7;

/// Wire code of a robot mode ([`StateV2::robot_mode`]; 0 = not reported).
pub fn robot_mode_code(m: osif_hal::RobotMode) -> u8 {
    use osif_hal::RobotMode as M;
    match m {
        M::Other => 1,
        M::Idle => 2,
        M::Move => 3,
        M::Guiding => 4,
        M::Reflex => 5,
        M::UserStopped => 6,
        M::AutomaticErrorRecovery => 7,
    }
}

/// Wire code of the HAL's fault ([`StateV2::robot_fault`]; `osif_msgs::robot_fault_name`).
pub fn robot_fault_code(f: osif_hal::RobotFault) -> u8 {
    use osif_hal::RobotFault as F;
    match f {
        F::JointPositionLimit { .. } => 1,
        F::JointVelocityLimit { .. } => 2,
        F::Reflex => 3,
        F::CommunicationConstraintsViolation => 4,
        F::NonFiniteState => 5,
        F::Disconnected => 6,
        F::IncompatibleVersion => 7,
        F::Busy => 8,
        F::RealtimeRequired => 9,
        F::UserStop => 10,
        F::Rejected => 11,
    }
}

/// Wire code of a task phase (the control crate's ids; 0 = no task).
pub fn phase_code(p: Option<TaskPhase>) -> u32 {
    p.map_or(0, TaskPhase::as_u32)
}

/// Wire id of a task kind.
pub fn task_id(kind: TaskKind) -> TaskId {
    match kind {
        TaskKind::Probe => TaskId::Probe,
        TaskKind::Assemble => TaskId::Assemble,
    }
}
