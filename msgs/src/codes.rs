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
        /// [`TaskParamsV1::f_imp_max`](crate::TaskParamsV1::f_imp_max).
        FImpMax = 1, "f-imp-max", "the impact force limit f_imp_max (N)";
        /// [`TaskParamsV1::f_ref`](crate::TaskParamsV1::f_ref).
        FRef = 2, "f-ref", "the force-control reference f_ref (N)";
        /// [`TaskParamsV1::hold_s`](crate::TaskParamsV1::hold_s).
        HoldS = 3, "hold-s", "the hold time hold_s (s)";
        /// [`TaskParamsV1::max_travel_m`](crate::TaskParamsV1::max_travel_m).
        MaxTravelM = 4, "max-travel-m", "the maximum travel without contact max_travel_m (m)";
        /// [`TaskParamsV1::timeout_s`](crate::TaskParamsV1::timeout_s).
        TimeoutS = 5, "timeout-s", "the task timeout timeout_s (s)";
        /// [`TaskParamsV1::depth_m`](crate::TaskParamsV1::depth_m).
        DepthM = 6, "depth-m", "the insertion depth depth_m (m)";
        /// [`SetpointV1::f_ref_imp`](crate::SetpointV1::f_ref_imp).
        FRefImp = 7, "f-ref-imp", "the setpoint's impact force limit f_ref_imp (N)";
        /// [`SetpointV1::valid_mask`](crate::SetpointV1::valid_mask).
        ValidMask = 8, "valid-mask", "the setpoint's valid mask (unknown bits or nothing set)";
    }
}

wire_code! {
    /// The daemon's robot state, carried in [`StateV1::robot_state`](crate::StateV1::robot_state)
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
    }
}

wire_code! {
    /// Which task is (or was last) running, carried in
    /// [`StateV1::task_id`](crate::StateV1::task_id).
    TaskId {
        /// No task.
        None = 0, "none", "no task";
        /// Probe a surface: impact control down -z, force control at f_ref, hold, retract.
        Probe = 1, "probe", "probe a surface";
        /// Insert a carried part onto its shaft to a depth.
        Assemble = 2, "assemble", "insert a carried part to a depth";
    }
}

wire_code! {
    /// The high-level control mode, carried in [`StateV1::mode`](crate::StateV1::mode).
    ModeCode {
        /// Impact (motion) control: approach until contact.
        Impact = 0, "impact", "impact (approach) control";
        /// Force control at f_ref.
        Force = 1, "force", "force control";
    }
}

wire_code! {
    /// What a client asks the daemon to do, carried in [`CommandV1::kind`](crate::CommandV1::kind).
    ///
    /// Code 0 is deliberately unused: an all-zero request is an unknown command, not a valid one.
    CommandKind {
        /// Ask for the lease (the right to move the robot). Needs no token.
        AcquireLease = 1, "acquire-lease", "ask for the lease";
        /// Extend the held lease before it expires.
        RenewLease = 2, "renew-lease", "extend the held lease";
        /// Give the held lease back (the robot goes to a safe hold if a task runs).
        ReleaseLease = 3, "release-lease", "give the lease back";
        /// Start the probe task with [`CommandV1::params`](crate::CommandV1::params).
        StartProbe = 4, "start-probe", "start the probe task";
        /// Start the assemble task with [`CommandV1::params`](crate::CommandV1::params).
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
    }
}

impl CommandKind {
    /// Whether the daemon requires the client to hold the lease (a matching token) for this kind.
    /// `AcquireLease` and `Status` need none; everything else does.
    #[must_use]
    pub const fn needs_lease(self) -> bool {
        !matches!(self, Self::AcquireLease | Self::Status)
    }
}

/// Decoding a wire code or header field failed. Never UB, never a panic: an unknown code is this
/// error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// [`CommandV1::kind`](crate::CommandV1::kind) is not a [`CommandKind`] code.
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
