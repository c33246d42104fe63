//! The code tables and protocol constants, read from osif-msgs (`ALL`, `as_u32`, `as_str`,
//! `describe`, the `pub const`s): nothing here restates a number.

use osif_msgs as m;
use osif_msgs::{
    CommandKind, ControllerFaultCode, DirectionFrame, FaultKind, FieldId, ModeCode,
    MoveInterpolation, MoveTarget, RefusalReason, RobotFaultCode, RobotModeCode, RobotStateCode,
    SetpointV1, TaskId, TaskOutcomeCode, TaskPhaseCode,
};

/// One code of a table.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Code {
    /// The wire value.
    pub value: u32,
    /// The stable kebab-case name (`not-finite`).
    pub kebab: &'static str,
    /// One human sentence.
    pub describe: &'static str,
    /// For the per-joint faults: the joint, 0-based.
    pub joint: Option<u8>,
    /// For commands: whether the daemon requires the lease.
    pub needs_lease: Option<bool>,
}

impl Code {
    /// The identifier of the code in the generated files: `NOT_FINITE`, and for a per-joint
    /// fault `JOINT_POSITION_LIMIT_J3` (1-based, as the CLI and the logs print joints).
    #[must_use]
    pub fn ident(&self) -> String {
        let base = self.kebab.replace('-', "_").to_ascii_uppercase();
        match self.joint {
            Some(j) => format!("{base}_J{}", u32::from(j) + 1),
            None => base,
        }
    }
}

/// One code table (a Rust enum of osif-msgs).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Table {
    /// The Rust name (`RefusalReason`); also the Python enum's name.
    pub name: &'static str,
    /// The C macro prefix (`OSIF_REFUSAL_REASON`).
    pub c_prefix: &'static str,
    /// Where it is carried.
    pub carried_in: &'static str,
    /// Every code, in code order.
    pub codes: Vec<Code>,
}

/// A table of a `wire_code!` enum of osif-msgs.
macro_rules! table {
    ($ty:ident, $c:literal, $carried:literal) => {
        table!($ty, $c, $carried, |_c: $ty| None)
    };
    ($ty:ident, $c:literal, $carried:literal, $lease:expr) => {
        Table {
            name: stringify!($ty),
            c_prefix: $c,
            carried_in: $carried,
            codes: $ty::ALL
                .iter()
                .map(|c| Code {
                    value: u32::from(*c),
                    kebab: c.as_str(),
                    describe: c.describe(),
                    joint: None,
                    needs_lease: $lease(*c),
                })
                .collect(),
        }
    };
}

/// The fault table: every code `FaultKind::from_u32` knows (the per-joint ones once per joint).
fn faults() -> Table {
    let codes = (0..=u32::from(u8::MAX))
        .filter_map(FaultKind::from_u32)
        .map(|k| Code {
            value: k.as_u32(),
            kebab: k.as_str(),
            describe: k.describe(),
            joint: k.joint(),
            needs_lease: None,
        })
        .collect();
    Table {
        name: "FaultKind",
        c_prefix: "OSIF_FAULT",
        carried_in: "StateV3.fault_code",
        codes,
    }
}

/// Every code table osif-msgs defines.
#[must_use]
pub fn tables() -> Vec<Table> {
    vec![
        table!(
            RefusalReason,
            "OSIF_REFUSAL",
            "ReplyV1.reason, StateV3.last_setpoint_refusal"
        ),
        table!(
            FieldId,
            "OSIF_FIELD",
            "ReplyV1.field, StateV3.last_setpoint_refusal_field"
        ),
        table!(
            RobotStateCode,
            "OSIF_ROBOT_STATE",
            "StateV3.robot_state, ReplyV1.robot_state"
        ),
        table!(TaskId, "OSIF_TASK", "StateV3.task_id"),
        table!(ModeCode, "OSIF_MODE", "StateV3.mode"),
        table!(
            CommandKind,
            "OSIF_COMMAND",
            "CommandV2.kind",
            |c: CommandKind| Some(c.needs_lease())
        ),
        table!(TaskPhaseCode, "OSIF_PHASE", "StateV3.task_phase"),
        table!(
            DirectionFrame,
            "OSIF_DIRECTION_FRAME",
            "TaskParamsV2.direction_frame"
        ),
        table!(MoveTarget, "OSIF_MOVE_TARGET", "MoveParamsV1.target"),
        table!(
            MoveInterpolation,
            "OSIF_MOVE_INTERPOLATION",
            "MoveParamsV1.interpolation"
        ),
        table!(TaskOutcomeCode, "OSIF_OUTCOME", "StateV3.task_outcome"),
        faults(),
        table!(
            RobotModeCode,
            "OSIF_ROBOT_MODE",
            "StateV3.robot_mode (u8; 0 = not reported)"
        ),
        table!(
            RobotFaultCode,
            "OSIF_ROBOT_FAULT",
            "StateV3.robot_fault (u8; 0 = none)"
        ),
        table!(
            ControllerFaultCode,
            "OSIF_CONTROLLER_FAULT",
            "osifd's log of controller-fault events (not in StateV3)"
        ),
    ]
}

/// A protocol constant's value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Value {
    /// An integer.
    Int(u64),
    /// A boolean.
    Bool(bool),
    /// A string (a service name).
    Str(&'static str),
}

/// A named protocol constant (its osif-msgs name).
pub type Constant = (&'static str, Value);

/// `(name, Value)` pairs from constants of osif-msgs, named as there.
macro_rules! consts {
    ($($kind:ident $name:ident),+ $(,)?) => {
        vec![$((stringify!($name), consts!(@ $kind $name))),+]
    };
    (@ int $name:ident) => { Value::Int(m::$name as u64) };
    (@ bool $name:ident) => { Value::Bool(m::$name) };
    (@ str $name:ident) => { Value::Str(m::$name) };
}

/// The wire version, the service names and every QoS number of osif-msgs.
#[must_use]
pub fn constants() -> Vec<Constant> {
    let mut v = consts![
        int WIRE_VERSION,
        int DOF,
        str STATE_SERVICE,
        str COMMAND_SERVICE,
        str SETPOINT_SERVICE,
        str STATE_EVENT_SERVICE,
        str WAKE_SERVICE,
        int MAX_NODES,
        int STATE_MAX_PUBLISHERS,
        int STATE_MAX_SUBSCRIBERS,
        int STATE_HISTORY_SIZE,
        int STATE_SUBSCRIBER_BUFFER_SIZE,
        int STATE_SUBSCRIBER_MAX_BORROWED_SAMPLES,
        int STATE_PUBLISHER_MAX_LOANED_SAMPLES,
        bool STATE_SAFE_OVERFLOW,
        int SETPOINT_MAX_PUBLISHERS,
        int SETPOINT_MAX_SUBSCRIBERS,
        int SETPOINT_HISTORY_SIZE,
        int SETPOINT_SUBSCRIBER_BUFFER_SIZE,
        int SETPOINT_SUBSCRIBER_MAX_BORROWED_SAMPLES,
        bool SETPOINT_SAFE_OVERFLOW,
        int COMMAND_MAX_SERVERS,
        int COMMAND_MAX_CLIENTS,
        int COMMAND_MAX_ACTIVE_REQUESTS_PER_CLIENT,
        int COMMAND_MAX_LOANED_REQUESTS,
        int COMMAND_MAX_RESPONSE_BUFFER_SIZE,
        int COMMAND_MAX_BORROWED_RESPONSES_PER_PENDING_RESPONSE,
        bool COMMAND_SAFE_OVERFLOW_FOR_REQUESTS,
        bool COMMAND_SAFE_OVERFLOW_FOR_RESPONSES,
        bool COMMAND_FIRE_AND_FORGET,
        int COMMAND_REPLY_TIMEOUT_MS,
        int STATE_EVENT_MAX_NOTIFIERS,
        int STATE_EVENT_MAX_LISTENERS,
        int STATE_EVENT_ID_MAX_VALUE,
        int STATE_EVENT_NEW_STATE,
        int STATE_EVENT_CHANGED,
        int STATE_EVENT_NOTIFIER_DEAD,
        int STATE_EVENT_RATE_HZ,
        int WAKE_MAX_NOTIFIERS,
        int WAKE_MAX_LISTENERS,
        int WAKE_EVENT_ID_MAX_VALUE,
        int WAKE_EVENT_INPUT,
        int WAKE_POLL_INTERVAL_US,
    ];
    v.extend([
        (
            "SETPOINT_F_REF_IMP_VALID",
            Value::Int(u64::from(SetpointV1::F_REF_IMP_VALID)),
        ),
        (
            "SETPOINT_F_REF_VALID",
            Value::Int(u64::from(SetpointV1::F_REF_VALID)),
        ),
    ]);
    v
}
