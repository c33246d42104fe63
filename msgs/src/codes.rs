//! `u32` code enums carried on the wire.
//!
//! The payloads store every code as a plain `u32`; these enums are the typed view. A code is
//! decoded with `from_u32`, which returns `None` for an unknown value: a peer built against a newer
//! [`WIRE_VERSION`](crate::WIRE_VERSION) (or a corrupted sample) can never produce an invalid enum
//! value, because nothing here transmutes a wire integer into an enum.

use core::fmt;

/// Defines a `#[repr(u32)]` wire code enum with `from_u32`, `as_u32`, `as_str` (stable kebab-case
/// name), `from_name`, `describe` (one human sentence), `ALL` and `Display` (the kebab-case name).
macro_rules! wire_code {
    (
        $(#[$meta:meta])*
        $name:ident {
            $(
                $(#[$vmeta:meta])*
                $variant:ident = $value:literal, $kebab:literal, $desc:literal;
            )+
        }
    ) => {
        $(#[$meta])*
        #[repr(u32)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum $name {
            $(
                $(#[$vmeta])*
                $variant = $value,
            )+
        }

        impl $name {
            /// Every variant, in code order.
            pub const ALL: &'static [Self] = &[$(Self::$variant),+];

            /// Decodes a wire code; `None` for a code this build does not know.
            #[must_use]
            pub const fn from_u32(code: u32) -> Option<Self> {
                match code {
                    $($value => Some(Self::$variant),)+
                    _ => None,
                }
            }

            /// The wire code.
            #[must_use]
            pub const fn as_u32(self) -> u32 {
                self as u32
            }

            /// The stable kebab-case name (for logs, the CLI and JSON output; never changes for a
            /// given code).
            #[must_use]
            pub const fn as_str(self) -> &'static str {
                match self {
                    $(Self::$variant => $kebab,)+
                }
            }

            /// Parses the kebab-case name returned by [`Self::as_str`].
            #[must_use]
            pub fn from_name(name: &str) -> Option<Self> {
                match name {
                    $($kebab => Some(Self::$variant),)+
                    _ => None,
                }
            }

            /// One human-readable sentence.
            #[must_use]
            pub const fn describe(self) -> &'static str {
                match self {
                    $(Self::$variant => $desc,)+
                }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl From<$name> for u32 {
            fn from(value: $name) -> u32 {
                value.as_u32()
            }
        }
    };
}

wire_code! {
    /// Why the daemon refused a command (or `Accepted`). Carried in [`ReplyV1::reason`]; the field
    /// at fault, when there is one, is carried separately in [`ReplyV1::field`] as a [`FieldId`].
    ///
    /// [`ReplyV1::reason`]: crate::ReplyV1::reason
    /// [`ReplyV1::field`]: crate::ReplyV1::field
    RefusalReason {
        /// The command was accepted.
        Accepted = 0, "accepted", "the command was accepted";
        /// A parameter was NaN or infinite.
        NotFinite = 1, "not-finite", "a parameter is NaN or infinite";
        /// A parameter was finite but outside its allowed range.
        OutOfRange = 2, "out-of-range", "a parameter is outside its allowed range";
        /// The command needs a lease and the client holds none.
        NoLease = 3, "no-lease", "the command needs a lease and this client holds none";
        /// Another client holds the lease.
        LeaseHeldByOther = 4, "lease-held-by-other", "another client holds the lease";
        /// The lease token does not match the current lease (expired, released or forged).
        BadLeaseToken = 5, "bad-lease-token", "the lease token does not match the current lease";
        /// The command is not allowed in the current robot state.
        WrongState = 6, "wrong-state", "the command is not allowed in the current robot state";
        /// The robot is faulted; only `recover` (and `status`) are accepted.
        Faulted = 7, "faulted", "the robot is faulted; send recover first";
        /// The command kind code is unknown to the daemon.
        UnknownCommand = 8, "unknown-command", "the command kind is unknown to the daemon";
        /// The client's wire version differs from the daemon's.
        VersionMismatch = 9, "version-mismatch", "the client's wire version differs from the daemon's";
        /// A setpoint's `seq` is not newer than the last one applied under this lease (a
        /// duplicate or a reordered sample).
        StaleSequence = 10, "stale-sequence", "the setpoint's seq is not newer than the last applied one";
        /// The move's target (or a point on its path) is outside the joint limits or the reachable workspace.
        Unreachable = 11, "unreachable", "the move's target (or a point on its path) is outside the joint limits or the reachable workspace";
    }
}

impl RefusalReason {
    /// `true` only for [`RefusalReason::Accepted`].
    #[must_use]
    pub const fn is_accepted(self) -> bool {
        matches!(self, Self::Accepted)
    }
}

wire_code! {
    /// Which parameter a refusal is about (`None` when the refusal is not about one field).
    FieldId {
        /// No particular field.
        None = 0, "none", "no particular field";
        /// [`TaskParamsV2::f_imp_max`](crate::TaskParamsV2::f_imp_max).
        FImpMax = 1, "f-imp-max", "the impact force limit f_imp_max (N)";
        /// [`TaskParamsV2::f_ref`](crate::TaskParamsV2::f_ref).
        FRef = 2, "f-ref", "the force-control reference f_ref (N)";
        /// [`TaskParamsV2::hold_s`](crate::TaskParamsV2::hold_s).
        HoldS = 3, "hold-s", "the hold time hold_s (s)";
        /// [`TaskParamsV2::max_travel_m`](crate::TaskParamsV2::max_travel_m).
        MaxTravelM = 4, "max-travel-m", "the maximum travel without contact max_travel_m (m)";
        /// [`TaskParamsV2::timeout_s`](crate::TaskParamsV2::timeout_s).
        TimeoutS = 5, "timeout-s", "the task timeout timeout_s (s)";
        /// [`TaskParamsV2::depth_m`](crate::TaskParamsV2::depth_m).
        DepthM = 6, "depth-m", "the insertion depth depth_m (m)";
        /// [`SetpointV1::f_ref_imp`](crate::SetpointV1::f_ref_imp).
        FRefImp = 7, "f-ref-imp", "the setpoint's impact force limit f_ref_imp (N)";
        /// [`SetpointV1::valid_mask`](crate::SetpointV1::valid_mask).
        ValidMask = 8, "valid-mask", "the setpoint's valid mask (unknown bits or nothing set)";
        /// The task's approach direction (a unit vector).
        Direction = 9, "direction", "the task's approach direction (a unit vector)";
        /// The frame of the task's direction (base or tool).
        DirectionFrame = 10, "direction-frame", "the frame of the task's direction (base or tool)";
        /// The free-space clearance clear_m (m).
        ClearM = 11, "clear-m", "the free-space clearance clear_m (m)";
        /// The move's target kind (joints, pose or position).
        MoveTarget = 12, "move-target", "the move's target kind (joints, pose or position)";
        /// The move's joint target q (rad).
        MoveJoints = 13, "move-joints", "the move's joint target q (rad)";
        /// The move's TCP position target (m).
        MovePosition = 14, "move-position", "the move's TCP position target (m)";
        /// The move's TCP orientation target (a unit quaternion).
        MoveOrientation = 15, "move-orientation", "the move's TCP orientation target (a unit quaternion)";
        /// The move's velocity scale, (0, 1].
        VelocityScale = 16, "velocity-scale", "the move's velocity scale, (0, 1]";
        /// The move's unexpected-contact threshold (N).
        ContactForceN = 17, "contact-force-n", "the move's unexpected-contact threshold (N)";
        /// The move's interpolation (auto, joint or cartesian).
        Interpolation = 18, "interpolation", "the move's interpolation (auto, joint or cartesian)";
        /// The payload mass (kg).
        PayloadMass = 19, "payload-mass", "the payload mass (kg)";
        /// The payload centre of mass in the flange frame (m).
        PayloadCom = 20, "payload-com", "the payload centre of mass in the flange frame (m)";
        /// The task's stiffest expected surface K_e,max (N/m).
        KeMax = 21, "k-e-max", "the task's stiffest expected surface k_e_max (N/m)";
    }
}

wire_code! {
    /// The daemon's robot state, carried in [`StateV3::robot_state`](crate::StateV3::robot_state)
    /// and [`ReplyV1::robot_state`](crate::ReplyV1::robot_state).
    RobotStateCode {
        /// Not commanded by a task; the controller holds no task (the arm rests under the
        /// robot's own gravity compensation or a damped hold).
        Idle = 0, "idle", "no task is running";
        /// Holding the current pose (after `hold`, `stop`, a finished task or a lease loss).
        Holding = 1, "holding", "holding the current pose";
        /// A task (probe or assemble) is running.
        Running = 2, "running", "a task is running";
        /// The safety guard tripped; a fault code is latched until `recover`.
        Fault = 3, "fault", "the safety guard tripped; a fault is latched until recover";
        /// A move runs.
        Moving = 4, "moving", "a move runs";
    }
}

wire_code! {
    /// Which task is (or was last) running, carried in
    /// [`StateV3::task_id`](crate::StateV3::task_id).
    TaskId {
        /// No task.
        None = 0, "none", "no task";
        /// Probe a surface: impact control down -z, force control at f_ref, hold, retract.
        Probe = 1, "probe", "probe a surface";
        /// Insert a carried part onto its shaft to a depth.
        Assemble = 2, "assemble", "insert a carried part to a depth";
        /// Move the arm to a joint configuration or a TCP pose.
        Move = 3, "move", "move the arm to a joint configuration or a TCP pose";
    }
}

wire_code! {
    /// The high-level control mode, carried in [`StateV3::mode`](crate::StateV3::mode).
    ModeCode {
        /// Impact (motion) control: approach until contact.
        Impact = 0, "impact", "impact (approach) control";
        /// Force control at f_ref.
        Force = 1, "force", "force control";
    }
}

wire_code! {
    /// The frame of [`TaskParamsV2::direction`](crate::TaskParamsV2::direction).
    DirectionFrame {
        /// The robot base frame O.
        Base = 0, "base", "the robot base frame O";
        /// The TCP frame at the task's start.
        Tool = 1, "tool", "the TCP frame at the task's start";
    }
}

wire_code! {
    /// What a move's target is ([`MoveParamsV1::target`](crate::MoveParamsV1::target)).
    MoveTarget {
        /// A joint configuration.
        Joints = 1, "joints", "a joint configuration";
        /// A TCP position and orientation.
        Pose = 2, "pose", "a TCP position and orientation";
        /// A TCP position, keeping the orientation.
        Position = 3, "position", "a TCP position, keeping the orientation";
    }
}

wire_code! {
    /// How a move interpolates ([`MoveParamsV1::interpolation`](crate::MoveParamsV1::interpolation)).
    MoveInterpolation {
        /// Joint space for large motions, Cartesian for short ones.
        Auto = 0, "auto", "joint space for large motions, Cartesian for short ones";
        /// Joint space.
        Joint = 1, "joint", "joint space";
        /// A straight TCP line, orientation on SO(3).
        Cartesian = 2, "cartesian", "a straight TCP line, orientation on SO(3)";
    }
}

wire_code! {
    /// What a client asks the daemon to do, carried in [`CommandV2::kind`](crate::CommandV2::kind).
    ///
    /// Code 0 is deliberately unused: an all-zero request is an unknown command, not a valid one.
    CommandKind {
        /// Ask for the lease (the right to move the robot). Needs no token.
        AcquireLease = 1, "acquire-lease", "ask for the lease";
        /// Extend the held lease before it expires.
        RenewLease = 2, "renew-lease", "extend the held lease";
        /// Give the held lease back (the robot goes to a safe hold if a task runs).
        ReleaseLease = 3, "release-lease", "give the lease back";
        /// Start the probe task with [`CommandV2::params`](crate::CommandV2::params).
        StartProbe = 4, "start-probe", "start the probe task";
        /// Start the assemble task with [`CommandV2::params`](crate::CommandV2::params).
        StartAssemble = 5, "start-assemble", "start the assemble task";
        /// Stop the running task (retract if the task defines it, then hold).
        Stop = 6, "stop", "stop the running task";
        /// Hold the current pose now.
        Hold = 7, "hold", "hold the current pose";
        /// Clear a latched fault (the robot then holds).
        Recover = 8, "recover", "clear a latched fault";
        /// Change f_ref_imp (carried in `params.f_imp_max`) and f_ref (`params.f_ref`) of the
        /// running task; the other parameters are ignored.
        SetSetpoint = 9, "set-setpoint", "change the running task's force references";
        /// No-op; the daemon just replies with its state (needs no lease).
        Status = 10, "status", "report the daemon's state";
        /// Move the arm to a joint configuration or a TCP pose.
        Move = 11, "move", "move the arm to a joint configuration or a TCP pose";
        /// Set the payload the model carries at the flange.
        SetPayload = 12, "set-payload", "set the payload the model carries at the flange";
    }
}

impl CommandKind {
    /// Whether the daemon requires the client to hold the lease (a matching token) for this kind.
    /// `AcquireLease` and `Status` need none, and `Stop` and `Hold` are accepted from anyone
    /// (anyone may stop the arm); everything else does.
    #[must_use]
    pub const fn needs_lease(self) -> bool {
        !matches!(
            self,
            Self::AcquireLease | Self::Status | Self::Stop | Self::Hold
        )
    }
}

/// Decoding a wire code or header field failed. Never UB, never a panic: an unknown code is this
/// error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// [`CommandV2::kind`](crate::CommandV2::kind) is not a [`CommandKind`] code.
    UnknownCommandKind(u32),
    /// A robot-state field is not a [`RobotStateCode`].
    UnknownRobotState(u32),
    /// A task field is not a [`TaskId`].
    UnknownTaskId(u32),
    /// A mode field is not a [`ModeCode`].
    UnknownMode(u32),
    /// A reason field is not a [`RefusalReason`].
    UnknownRefusalReason(u32),
    /// A field-id field is not a [`FieldId`].
    UnknownFieldId(u32),
    /// The payload's `wire_version` is not this build's [`WIRE_VERSION`](crate::WIRE_VERSION).
    VersionMismatch {
        /// This build's version.
        expected: u32,
        /// The version found in the payload.
        found: u32,
    },
}

impl DecodeError {
    /// The refusal the daemon replies with when a command fails to decode.
    #[must_use]
    pub const fn refusal(self) -> RefusalReason {
        match self {
            Self::VersionMismatch { .. } => RefusalReason::VersionMismatch,
            _ => RefusalReason::UnknownCommand,
        }
    }
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UnknownCommandKind(c) => write!(f, "UnknownCommandKind: command kind code {c}"),
            Self::UnknownRobotState(c) => write!(f, "UnknownRobotState: robot state code {c}"),
            Self::UnknownTaskId(c) => write!(f, "UnknownTaskId: task id code {c}"),
            Self::UnknownMode(c) => write!(f, "UnknownMode: mode code {c}"),
            Self::UnknownRefusalReason(c) => {
                write!(f, "UnknownRefusalReason: refusal reason code {c}")
            }
            Self::UnknownFieldId(c) => write!(f, "UnknownFieldId: field id code {c}"),
            Self::VersionMismatch { expected, found } => write!(
                f,
                "VersionMismatch: wire version {found}, this build speaks {expected}"
            ),
        }
    }
}

impl core::error::Error for DecodeError {}

wire_code! {
    /// Phase of the current task, carried in [`StateV3::task_phase`](crate::StateV3::task_phase)
    /// (osif-rt converts osif-control's `TaskPhase` to it; `None` when no task runs).
    TaskPhaseCode {
        /// No task runs.
        None = 0, "none", "no task runs";
        /// Free space, still: the estimator converges and the wrench is tared.
        Tare = 1, "tare", "taring the force estimate in free space";
        /// Moving down under impact control.
        Approach = 2, "approach", "approaching under impact control";
        /// In force control, not yet settled.
        Contact = 3, "contact", "in contact, force not yet settled";
        /// Settled at f_ref, holding for `hold_s`.
        Hold = 4, "hold", "holding the reference force";
        /// Assemble: the force reference ramps to zero.
        Release = 5, "release", "releasing the force";
        /// Back to the start height.
        Retract = 6, "retract", "retracting to the start height";
        /// Finished (see the outcome).
        Finished = 7, "finished", "the task finished";
        /// Crossing the declared free-space clearance.
        Clear = 8, "clear", "crossing the declared free-space clearance";
        /// Moving along the trajectory.
        Moving = 9, "moving", "moving along the trajectory";
        /// Bringing the move to rest.
        Stopping = 10, "stopping", "bringing the move to rest";
    }
}

wire_code! {
    /// Outcome or abort reason of the current/last task, carried in
    /// [`StateV3::task_outcome`](crate::StateV3::task_outcome) (osif-rt converts osif-control's
    /// `TaskOutcome` to it): 0 running, 1 completed, the abort reasons from 101.
    TaskOutcomeCode {
        /// The task is running (or no task ran).
        Running = 0, "running", "the task is running";
        /// The task completed.
        Completed = 1, "completed", "the task completed";
        /// Aborted: `max_travel_m` below the start without contact.
        NoContact = 101, "no-contact", "no contact within max travel";
        /// Aborted: the contact force exceeded the task's abort level.
        ForceLimit = 102, "force-limit", "contact force above the abort level";
        /// Aborted: the task took longer than `timeout_s`.
        Timeout = 103, "timeout", "the task took longer than its timeout";
        /// Aborted: the controller or the safety guard faulted (see the fault code).
        Fault = 104, "fault", "the controller or the safety guard faulted";
        /// Aborted: a stop command (or a lost lease).
        Stopped = 105, "stopped", "stopped by a stop command or a lost lease";
        /// Aborted before the approach: the free-space tare measured a force that looks like
        /// contact (the arm already touched something when the task started).
        TareInContact = 106, "tare-in-contact", "the tare measured a contact force: move the arm clear of the surface (after a payload change, send recover)";
        /// A force above the contact threshold stopped the motion (a move, or a task's declared clearance); holding.
        UnexpectedContact = 107, "unexpected-contact", "a force above the contact threshold stopped the motion (a move, or a task's declared clearance); holding";
        /// Aborted before the approach: the free-space tare measured a weight hanging at the
        /// TCP, an undeclared payload (not a contact).
        PayloadDetected = 108, "payload-detected", "the tare measured an undeclared payload: declare it ([controller] payload-mass-kg, payload-com-m) or set tare-payload = \"apply\"";
    }
}

impl TaskOutcomeCode {
    /// `true` for the abort reasons (codes >= 100).
    #[must_use]
    pub const fn is_aborted(self) -> bool {
        self.as_u32() >= 100
    }

    /// `true` once the task has ended (completed or aborted).
    #[must_use]
    pub const fn is_finished(self) -> bool {
        !matches!(self, Self::Running)
    }
}

/// Defines the latched-fault enum from one table: the faults without a joint with their code,
/// then the per-joint faults with their base code (wire code `base + joint`, the joint 0-based
/// below [`DOF`](crate::DOF)). Each row gives the code, the stable kebab-case name and the
/// description once; `from_u32`, `as_u32`, `as_str`, `describe` and `joint` are derived from it.
macro_rules! fault_code_table {
    (
        $(#[$meta:meta])*
        $name:ident {
            $(
                $(#[$vmeta:meta])*
                $variant:ident = $value:literal, $kebab:literal, $desc:literal;
            )+
        }
        per_joint {
            $(
                $(#[$jmeta:meta])*
                $jvariant:ident = $base:literal + joint, $jkebab:literal, $jdesc:literal;
            )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $(
                $(#[$vmeta])*
                $variant,
            )+
            $(
                $(#[$jmeta])*
                $jvariant {
                    /// Joint, 0-based.
                    joint: u8,
                },
            )+
        }

        impl $name {
            /// The table's rows in code order: every fault without a joint, then every
            /// per-joint fault at joint 0.
            pub const ROWS: &'static [Self] = &[
                $(Self::$variant,)+
                $(Self::$jvariant { joint: 0 },)+
            ];

            /// Decodes a wire fault code; `None` for a code this build does not know.
            #[must_use]
            pub const fn from_u32(code: u32) -> Option<Self> {
                const JOINTS: u32 = crate::DOF as u32;
                match code {
                    $($value => Some(Self::$variant),)+
                    $(
                        c if c >= $base && c - $base < JOINTS => Some(Self::$jvariant {
                            joint: (c - $base) as u8,
                        }),
                    )+
                    _ => None,
                }
            }

            /// The wire code.
            #[must_use]
            pub const fn as_u32(self) -> u32 {
                match self {
                    $(Self::$variant => $value,)+
                    $(Self::$jvariant { joint } => $base + joint as u32,)+
                }
            }

            /// The joint (0-based) the fault is about, if any.
            #[must_use]
            pub const fn joint(self) -> Option<u8> {
                match self {
                    $(Self::$jvariant { joint })|+ => Some(joint),
                    _ => None,
                }
            }

            /// The stable kebab-case name of the kind (without the joint).
            #[must_use]
            pub const fn as_str(self) -> &'static str {
                match self {
                    $(Self::$variant => $kebab,)+
                    $(Self::$jvariant { .. } => $jkebab,)+
                }
            }

            /// One human-readable sentence (without the joint; see [`Self::joint`]).
            #[must_use]
            pub const fn describe(self) -> &'static str {
                match self {
                    $(Self::$variant => $desc,)+
                    $(Self::$jvariant { .. } => $jdesc,)+
                }
            }
        }

        impl From<$name> for u32 {
            fn from(value: $name) -> u32 {
                value.as_u32()
            }
        }
    };
}

fault_code_table! {
    /// A latched safety fault, decoded from [`StateV3::fault_code`](crate::StateV3::fault_code).
    /// Code 1 is unused; every code not in the table is unknown ([`FaultKind::from_u32`]
    /// returns `None`).
    FaultKind {
        /// No fault.
        None = 0, "none", "no fault";
        /// The measured state (q or dq) was not finite.
        NonFiniteState = 2, "non-finite-state", "the measured joint state was not finite";
        /// The TCP moved faster than the Cartesian speed limit.
        TcpSpeedLimit = 3, "tcp-speed-limit", "the TCP moved faster than the speed limit";
        /// The (estimated) contact force exceeded the abort limit.
        ContactForceLimit = 4, "contact-force-limit", "the contact force exceeded the abort limit";
        /// The external-torque estimator reported itself unhealthy.
        EstimatorUnhealthy = 5, "estimator-unhealthy", "the external-torque estimator is unhealthy";
        /// Too many consecutive cycles missed their deadline.
        DeadlineMissed = 6, "deadline-missed", "too many consecutive control cycles missed their deadline";
        /// The HAL (the robot) reported a fault (its own code is in
        /// [`StateV3::robot_fault`](crate::StateV3::robot_fault), a [`RobotFaultCode`]).
        RobotFault = 7, "robot-fault", "the robot (HAL) reported a fault";
        /// The controller failed (a numerical failure it could not hold through).
        ControllerFault = 8, "controller-fault", "the controller failed";
        /// The robot's state stopped updating: too many samples in a row carried no new
        /// measurement (a frozen state packet).
        StaleState = 9, "stale-state", "the robot's state stopped updating (too many samples in a row without a new one)";
    }
    per_joint {
        /// The controller produced a NaN or infinite torque on this joint.
        NonFiniteCommand = 10 + joint, "non-finite-command", "the commanded joint torque was not finite";
        /// A joint came within the margin of its position limit.
        JointPositionLimit = 20 + joint, "joint-position-limit", "a joint reached its position limit margin";
        /// A joint exceeded its velocity limit.
        JointVelocityLimit = 30 + joint, "joint-velocity-limit", "a joint exceeded its velocity limit";
    }
}

impl fmt::Display for FaultKind {
    /// The kebab-case name, with ` (joint N)` 1-based when the fault is about a joint.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())?;
        match self.joint() {
            Some(j) => write!(f, " (joint {})", j as u32 + 1),
            None => Ok(()),
        }
    }
}

/// Decodes a wire fault code into its description and the joint (0-based) it is about; `None`
/// for an unknown code. Allocation-free: see [`FaultKind`] for the numbering.
#[must_use]
pub const fn fault_description(code: u32) -> Option<(&'static str, Option<u8>)> {
    match FaultKind::from_u32(code) {
        Some(kind) => Some((kind.describe(), kind.joint())),
        None => None,
    }
}

#[cfg(test)]
mod task_and_fault_code_tests {
    use super::*;

    #[test]
    fn task_phase_and_outcome_codes_have_the_documented_numbers() {
        let phases = [
            (TaskPhaseCode::None, 0),
            (TaskPhaseCode::Tare, 1),
            (TaskPhaseCode::Approach, 2),
            (TaskPhaseCode::Contact, 3),
            (TaskPhaseCode::Hold, 4),
            (TaskPhaseCode::Release, 5),
            (TaskPhaseCode::Retract, 6),
            (TaskPhaseCode::Finished, 7),
            (TaskPhaseCode::Clear, 8),
            (TaskPhaseCode::Moving, 9),
            (TaskPhaseCode::Stopping, 10),
        ];
        assert_eq!(phases.len(), TaskPhaseCode::ALL.len());
        for (p, c) in phases {
            assert_eq!(p.as_u32(), c);
            assert_eq!(TaskPhaseCode::from_u32(c), Some(p));
            assert_eq!(TaskPhaseCode::from_name(p.as_str()), Some(p));
        }
        assert_eq!(TaskPhaseCode::from_u32(11), None);
        let outcomes = [
            (TaskOutcomeCode::Running, 0),
            (TaskOutcomeCode::Completed, 1),
            (TaskOutcomeCode::NoContact, 101),
            (TaskOutcomeCode::ForceLimit, 102),
            (TaskOutcomeCode::Timeout, 103),
            (TaskOutcomeCode::Fault, 104),
            (TaskOutcomeCode::Stopped, 105),
            (TaskOutcomeCode::TareInContact, 106),
            (TaskOutcomeCode::UnexpectedContact, 107),
            (TaskOutcomeCode::PayloadDetected, 108),
        ];
        assert_eq!(outcomes.len(), TaskOutcomeCode::ALL.len());
        for (o, c) in outcomes {
            assert_eq!(o.as_u32(), c);
            assert_eq!(TaskOutcomeCode::from_u32(c), Some(o));
            assert_eq!(o.is_aborted(), c >= 100);
            assert_eq!(o.is_finished(), c != 0);
        }
        assert_eq!(
            TaskOutcomeCode::NoContact.describe(),
            "no contact within max travel"
        );
        assert_eq!(
            TaskOutcomeCode::ForceLimit.describe(),
            "contact force above the abort level"
        );
        assert_eq!(TaskOutcomeCode::from_u32(2), None);
        assert_eq!(TaskOutcomeCode::from_u32(100), None);
        assert_eq!(TaskOutcomeCode::from_u32(109), None);
    }

    #[test]
    fn every_known_fault_code_round_trips_and_others_are_unknown() {
        let mut known = 0;
        for code in 0..64u32 {
            match FaultKind::from_u32(code) {
                Some(kind) => {
                    known += 1;
                    assert_eq!(kind.as_u32(), code);
                    let (text, joint) = fault_description(code).unwrap_or(("", None));
                    assert_eq!(text, kind.describe());
                    assert_eq!(joint, kind.joint());
                }
                None => assert_eq!(fault_description(code), None),
            }
        }
        assert_eq!(known, 9 + 3 * 7);
        // Every row at every joint round-trips, so no per-joint range overlaps another code.
        for (i, row) in FaultKind::ROWS.iter().enumerate() {
            for other in &FaultKind::ROWS[i + 1..] {
                assert_ne!(row.as_str(), other.as_str(), "names are unique");
            }
            let joints = if row.joint().is_some() { crate::DOF } else { 1 };
            for j in 0..joints as u8 {
                let kind = match *row {
                    FaultKind::NonFiniteCommand { .. } => FaultKind::NonFiniteCommand { joint: j },
                    FaultKind::JointPositionLimit { .. } => {
                        FaultKind::JointPositionLimit { joint: j }
                    }
                    FaultKind::JointVelocityLimit { .. } => {
                        FaultKind::JointVelocityLimit { joint: j }
                    }
                    k => k,
                };
                assert_eq!(FaultKind::from_u32(kind.as_u32()), Some(kind), "{kind:?}");
            }
        }

        assert_eq!(FaultKind::from_u32(1), None);
        assert_eq!(FaultKind::from_u32(9), Some(FaultKind::StaleState));
        assert_eq!(FaultKind::from_u32(19), None);
        assert_eq!(FaultKind::from_u32(17), None);
        assert_eq!(FaultKind::from_u32(37), None);
        assert_eq!(FaultKind::from_u32(u32::MAX), None);
        assert_eq!(
            FaultKind::from_u32(12),
            Some(FaultKind::NonFiniteCommand { joint: 2 })
        );
        assert_eq!(
            FaultKind::from_u32(26),
            Some(FaultKind::JointPositionLimit { joint: 6 })
        );
        assert_eq!(
            fault_description(30),
            Some(("a joint exceeded its velocity limit", Some(0)))
        );
        assert_eq!(
            fault_description(7),
            Some(("the robot (HAL) reported a fault", None))
        );
    }
}

wire_code! {
    /// The robot's own mode (libfranka's robot modes), carried as a `u8` in
    /// [`StateV3::robot_mode`](crate::StateV3::robot_mode); 0 there means not reported (a HAL
    /// without a robot status) and is no `RobotModeCode`.
    RobotModeCode {
        /// A mode the HAL does not model.
        Other = 1, "other", "a mode the HAL does not model";
        /// Ready; no motion or external controller running.
        Idle = 2, "idle", "ready; no motion or external controller running";
        /// A motion or an external controller (osif) is running.
        Move = 3, "move", "a motion or an external controller (osif) is running";
        /// Hand guiding.
        Guiding = 4, "guiding", "hand guiding";
        /// A reflex stopped the robot; it needs an error recovery.
        Reflex = 5, "reflex", "a reflex stopped the robot; it needs an error recovery";
        /// The user stop is pressed.
        UserStopped = 6, "user-stopped", "the user stop is pressed";
        /// An error recovery is running.
        AutomaticErrorRecovery = 7, "automatic-error-recovery", "an error recovery is running";
    }
}

wire_code! {
    /// The fault the robot (the HAL) reports itself, carried as a `u8` in
    /// [`StateV3::robot_fault`](crate::StateV3::robot_fault); 0 there means none and is no
    /// `RobotFaultCode`. While one is reported the latched fault is [`FaultKind::RobotFault`].
    RobotFaultCode {
        /// A joint reached its position limit.
        JointPositionLimit = 1, "joint-position-limit", "joint position limit";
        /// A joint exceeded its velocity limit.
        JointVelocityLimit = 2, "joint-velocity-limit", "joint velocity limit";
        /// The robot's collision or torque reflex tripped.
        Reflex = 3, "reflex", "collision/torque reflex";
        /// Too many consecutive cycles without a command.
        CommunicationConstraintsViolation = 4, "communication-constraints-violation", "communication constraints violation";
        /// The state became non-finite (a simulator guard).
        NonFiniteState = 5, "non-finite-state", "non-finite state";
        /// The robot cannot be reached, or the connection to it was lost.
        Disconnected = 6, "disconnected", "robot unreachable or disconnected";
        /// The robot speaks another version of its control protocol.
        IncompatibleVersion = 7, "incompatible-version", "incompatible robot protocol version";
        /// The robot is controlled by another client, or not in a mode that accepts control.
        Busy = 8, "busy", "robot busy (another client, or a mode that refuses control)";
        /// The robot's client requires a real-time kernel or priority this machine lacks.
        RealtimeRequired = 9, "realtime-required", "real-time kernel or priority required";
        /// The user stop (enabling device) is pressed.
        UserStop = 10, "user-stop", "user stop pressed";
        /// The robot rejected a command or reported an error none of the above covers.
        Rejected = 11, "rejected", "command rejected by the robot";
    }
}

/// The `u8` wire field of the robot's own codes (`robot_mode`, `robot_fault`): every code of
/// these tables is below 256.
macro_rules! byte_code {
    ($name:ident) => {
        impl $name {
            /// Decodes the `u8` wire field; `None` for 0 and unknown codes.
            #[must_use]
            pub const fn from_u8(code: u8) -> Option<Self> {
                Self::from_u32(code as u32)
            }

            /// The `u8` wire code.
            #[must_use]
            pub const fn as_u8(self) -> u8 {
                self as u8
            }
        }
    };
}
byte_code!(RobotModeCode);
byte_code!(RobotFaultCode);

/// The name of a [`StateV3::robot_mode`](crate::StateV3::robot_mode) code
/// ([`RobotModeCode::as_str`]); `None` for 0 (not reported) and unknown codes.
pub const fn robot_mode_name(code: u8) -> Option<&'static str> {
    match RobotModeCode::from_u8(code) {
        Some(m) => Some(m.as_str()),
        None => None,
    }
}

/// What a [`StateV3::robot_fault`](crate::StateV3::robot_fault) code means
/// ([`RobotFaultCode::describe`]); `None` for 0 (none) and unknown codes.
pub const fn robot_fault_name(code: u8) -> Option<&'static str> {
    match RobotFaultCode::from_u8(code) {
        Some(f) => Some(f.describe()),
        None => None,
    }
}

wire_code! {
    /// Why a control cycle failed (the controller held its last good command): the code of the
    /// RT side's controller-fault event, which osifd logs and the lab records (as 100 + the
    /// code). Not latched and not in [`StateV3`](crate::StateV3): a fault that stops the robot
    /// is a [`FaultKind`]. Code 0 is unused.
    ControllerFaultCode {
        /// The joint state or the last written torque was not finite.
        NonFiniteInput = 1, "non-finite-input", "non-finite input";
        /// The EKF step failed (state held).
        Estimator = 2, "estimator", "estimator step failed";
        /// The wrench mapping failed.
        Wrench = 3, "wrench", "wrench mapping failed";
        /// The task-axis controller refused its input.
        Axis = 4, "axis", "task-axis controller refused its input";
        /// The Cartesian impedance failed (e.g. the Euler singularity).
        Impedance = 5, "impedance", "Cartesian impedance failed";
        /// The joint reference failed.
        JointReference = 6, "joint-reference", "joint reference failed";
        /// The PID failed.
        Pid = 7, "pid", "joint PID failed";
    }
}

#[cfg(test)]
mod robot_code_tests {
    use super::*;

    /// The numbers and names clients already decode (wire version 2): a table edit that
    /// renumbers or renames one fails here.
    #[test]
    fn robot_mode_and_fault_codes_keep_their_published_numbers_and_names() {
        let modes = [
            (1, "other"),
            (2, "idle"),
            (3, "move"),
            (4, "guiding"),
            (5, "reflex"),
            (6, "user-stopped"),
            (7, "automatic-error-recovery"),
        ];
        assert_eq!(modes.len(), RobotModeCode::ALL.len());
        for (code, name) in modes {
            let m = RobotModeCode::from_u8(code);
            assert_eq!(m.map(RobotModeCode::as_u8), Some(code));
            assert_eq!(robot_mode_name(code), Some(name));
        }
        let faults = [
            (1, "joint position limit"),
            (2, "joint velocity limit"),
            (3, "collision/torque reflex"),
            (4, "communication constraints violation"),
            (5, "non-finite state"),
            (6, "robot unreachable or disconnected"),
            (7, "incompatible robot protocol version"),
            (
                8,
                "robot busy (another client, or a mode that refuses control)",
            ),
            (9, "real-time kernel or priority required"),
            (10, "user stop pressed"),
            (11, "command rejected by the robot"),
        ];
        assert_eq!(faults.len(), RobotFaultCode::ALL.len());
        for (code, text) in faults {
            let f = RobotFaultCode::from_u8(code);
            assert_eq!(f.map(RobotFaultCode::as_u8), Some(code));
            assert_eq!(robot_fault_name(code), Some(text));
        }
        for v in RobotFaultCode::ALL {
            assert_eq!(RobotFaultCode::from_name(v.as_str()), Some(*v));
        }
    }

    #[test]
    fn controller_fault_codes_are_one_to_seven() {
        assert_eq!(ControllerFaultCode::ALL.len(), 7);
        for (c, code) in ControllerFaultCode::ALL.iter().zip(1..) {
            assert_eq!(c.as_u32(), code);
        }
        assert_eq!(ControllerFaultCode::from_u32(0), None);
        assert_eq!(
            ControllerFaultCode::Estimator.describe(),
            "estimator step failed"
        );
    }

    #[test]
    fn robot_mode_and_fault_codes_have_names_and_zero_means_none() {
        assert_eq!(robot_mode_name(0), None);
        assert_eq!(robot_mode_name(5), Some("reflex"));
        assert_eq!(robot_mode_name(8), None);
        assert_eq!(robot_fault_name(0), None);
        assert_eq!(
            robot_fault_name(4),
            Some("communication constraints violation")
        );
        assert!((1..=11).all(|c| robot_fault_name(c).is_some()));
        assert_eq!(robot_fault_name(12), None);
    }
}
