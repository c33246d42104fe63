//! # osif-hal: the hardware-abstraction layer and the robot model
//!
//! Two things live here because everything else in osif stands on them:
//!
//! * [`Hal`], the seam between the real-time loop and a robot (the simulated Panda of `osif-sim`,
//!   a real arm over the Franka FCI, ...), with its state and command types.
//! * [`model`], the rigid-body model of a serial arm loaded from URDF: forward kinematics,
//!   geometric Jacobian, RNEA, CRBA, ABA. Every algorithm is allocation-free after construction
//!   and RT-safe.
//!
//! ## Real-time contract
//! Functions documented **RT-safe** do no allocation, take no locks, make no syscalls and never
//! panic; they may be called from the 1 kHz control thread. Everything else (construction,
//! URDF loading, validation) is setup and runs before the loop starts.

// The RT path and every library never panic: errors are typed values (architecture rule 4).
// Tests, benches and tool binaries may unwrap (clippy.toml allows it in unit tests).
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod model;
pub mod panda;

use nalgebra::SVector;

/// Number of joints of the Panda build of osif. The model is generic over the joint count
/// (`Model<N>`); the HAL, the controller and the daemon use this constant.
pub const DOF: usize = 7;

/// A joint-space vector of the Panda build (rad, rad/s, N m, ... depending on use).
pub type JointVector = SVector<f64, DOF>;

/// What the commanded joint torque means to the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TorqueConvention {
    /// The robot adds its own gravity and friction compensation to the command (the Franka FCI
    /// convention, and the simulated Panda's). The controller sends `tau_PID + C(q,dq) dq`.
    ExcludesGravityAndFriction,
    /// The command is the full motor torque; the controller must add `g(q)` and friction itself.
    Full,
}

/// Who decides when the next control cycle starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// [`Hal::read`] blocks until the robot's next state packet: the robot's clock paces the
    /// loop, and the caller must not add a second sleeping loop against it.
    External,
    /// The HAL has no clock; the caller paces the loop (absolute-deadline `clock_nanosleep`).
    Caller,
    /// Simulated time: every `read`/`write` pair advances exactly one cycle; nobody sleeps.
    Lockstep,
}

/// Static facts about a HAL, asked once before the loop starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capabilities {
    /// Joint count the HAL drives; must equal [`DOF`].
    pub dof: usize,
    /// `true` when [`JointState::tau_ext_sensor`] carries a measured external torque
    /// (joint torque sensors); `false` when it is always zero.
    pub has_torque_sensors: bool,
    /// How the loop is paced (see [`Pacing`]).
    pub pacing: Pacing,
    /// What a [`TorqueCommand`] means to the robot.
    pub torque_convention: TorqueConvention,
    /// Nominal control period, s (0.001 for 1 kHz).
    pub cycle_s: f64,
}

/// One sample of the robot's joint state, as the HAL reads it at the start of a cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    /// Sample counter, increments by one per cycle; a jump means the robot dropped cycles.
    pub seq: u64,
    /// Robot time of the sample, s.
    pub time_s: f64,
    /// Measured joint positions, rad.
    pub q: JointVector,
    /// Measured joint velocities, rad/s.
    pub dq: JointVector,
    /// Measured link-side joint torques, N m (zero when the robot has no torque sensors).
    pub tau_j: JointVector,
    /// External joint torque from the robot's sensors, N m, acting on the robot
    /// (`B ddq + C dq + g = tau + tau_ext`). Only meaningful when
    /// [`Capabilities::has_torque_sensors`]; zero otherwise.
    pub tau_ext_sensor: JointVector,
}

impl JointState {
    /// A state at rest at `q`.
    pub fn at_rest(q: JointVector) -> Self {
        Self {
            seq: 0,
            time_s: 0.0,
            q,
            dq: JointVector::zeros(),
            tau_j: JointVector::zeros(),
            tau_ext_sensor: JointVector::zeros(),
        }
    }
}

/// A joint torque command, N m, in the HAL's [`TorqueConvention`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueCommand {
    /// The [`JointState::seq`] this command answers.
    pub seq: u64,
    /// Joint torques, N m.
    pub tau: JointVector,
}

/// A fault the robot itself reports (it has stopped or refuses to move).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotFault {
    /// A joint reached its position limit (0-based joint index).
    JointPositionLimit { joint: u8 },
    /// A joint exceeded its velocity limit.
    JointVelocityLimit { joint: u8 },
    /// The robot's collision or torque reflex tripped.
    Reflex,
    /// Too many consecutive cycles without a command.
    CommunicationConstraintsViolation,
    /// The state became non-finite (a simulator guard; a real robot never reports it).
    NonFiniteState,
    /// The robot cannot be reached, or the connection to it was lost.
    Disconnected,
    /// The robot speaks another version of its control protocol.
    IncompatibleVersion,
    /// The robot is controlled by another client, or not in a mode that accepts control
    /// (e.g. the brakes are closed or a motion is running).
    Busy,
    /// The robot's client requires a real-time kernel or priority this machine does not give.
    RealtimeRequired,
    /// The user stop (enabling device) is pressed.
    UserStop,
    /// The robot rejected a command or reported an error none of the above covers.
    Rejected,
}

impl std::fmt::Display for RobotFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::JointPositionLimit { joint } => write!(f, "joint {} position limit", joint + 1),
            Self::JointVelocityLimit { joint } => write!(f, "joint {} velocity limit", joint + 1),
            Self::Reflex => write!(f, "collision/torque reflex"),
            Self::CommunicationConstraintsViolation => {
                write!(f, "communication constraints violation")
            }
            Self::NonFiniteState => write!(f, "non-finite state"),
            Self::Disconnected => write!(f, "robot unreachable or disconnected"),
            Self::IncompatibleVersion => write!(f, "incompatible robot protocol version"),
            Self::Busy => write!(
                f,
                "robot busy (another client or a mode that refuses control)"
            ),
            Self::RealtimeRequired => write!(f, "real-time kernel or priority required"),
            Self::UserStop => write!(f, "user stop pressed"),
            Self::Rejected => write!(f, "command rejected by the robot"),
        }
    }
}

/// The mode of the robot's own controller, for robots that report one (libfranka's
/// `RobotMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotMode {
    /// A mode the HAL does not model.
    Other,
    /// Ready; no motion or external controller running.
    Idle,
    /// A motion or an external controller (osif) is running.
    Move,
    /// Hand guiding.
    Guiding,
    /// A reflex stopped the robot; it needs an error recovery.
    Reflex,
    /// The user stop is pressed.
    UserStopped,
    /// An error recovery is running.
    AutomaticErrorRecovery,
}

/// What a real robot reports about itself beyond the joint state (status and telemetry only;
/// the controller never uses it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotStatus {
    /// The robot controller's mode.
    pub mode: RobotMode,
    /// Version of the robot's control protocol (the Franka FCI: 10 for an FR3, 5 for a Panda).
    pub protocol_version: u16,
    /// Fraction of the last 100 commands the robot received in time, 0..=1 (libfranka's
    /// `control_command_success_rate`).
    pub command_success_rate: f64,
}

/// Why a HAL call failed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum HalError {
    /// A command component was NaN or infinite; the command was refused and nothing changed.
    #[error("command refused: joint {} torque is not finite", .joint + 1)]
    NonFiniteCommand { joint: u8 },
    /// A command component exceeded the joint's torque limit; refused, nothing changed.
    #[error("command refused: joint {} torque {value} N m exceeds the limit {limit} N m", .joint + 1)]
    CommandOverLimit { joint: u8, value: f64, limit: f64 },
    /// The robot reported a fault and stopped.
    #[error("robot fault: {0}")]
    Fault(RobotFault),
    /// The connection to the robot is gone.
    #[error("robot disconnected")]
    Disconnected,
}

/// The seam between the real-time loop and a robot.
///
/// Implementations must make [`Hal::read`] and [`Hal::write`] RT-safe. The loop calls, per
/// cycle, exactly one `read` followed by at most one `write`.
pub trait Hal {
    /// Static facts about this HAL (setup; not called in the loop).
    fn capabilities(&self) -> Capabilities;

    /// The joint state for this cycle. With [`Pacing::External`] this blocks until the robot's
    /// next packet. RT-safe.
    fn read(&mut self) -> Result<JointState, HalError>;

    /// Send this cycle's torque command. A non-finite or over-limit command is refused with an
    /// error and changes nothing. A fault the robot reports while applying it is
    /// [`HalError::Fault`]; while a fault stays latched ([`Hal::robot_fault`] is `Some`, until
    /// [`Hal::recover`]) the robot holds itself and the command is dropped: `Ok`, nothing
    /// applied (the fault is reported once, by `robot_fault`, not by every write). RT-safe.
    fn write(&mut self, command: &TorqueCommand) -> Result<(), HalError>;

    /// The true contact wrench on the robot at the TCP (base frame; force N, moment N m), for
    /// HALs that know it (a simulator). Telemetry only: the controller never sees it. RT-safe.
    fn ground_truth_wrench(&self) -> Option<[f64; 6]> {
        None
    }

    /// The robot's own fault, if it reports one (reflexes, a simulated stall, …). Latched:
    /// it stays until [`Hal::recover`] clears it, and meanwhile [`Hal::read`] still returns a
    /// finite state. RT-safe.
    fn robot_fault(&self) -> Option<RobotFault> {
        None
    }

    /// The robot's own status (mode, protocol version, command success rate), for HALs over
    /// a real robot controller; `None` otherwise. RT-safe.
    fn robot_status(&self) -> Option<RobotStatus> {
        None
    }

    /// Clears the robot's fault (the robot's error recovery). Not RT: called on `recover`.
    fn recover(&mut self) -> Result<(), HalError> {
        Ok(())
    }

    /// A dry run of the heaviest pure computation the next cycle's [`Hal::read`] /
    /// [`Hal::write`] will do (a simulator's model), its results discarded: the loop calls it
    /// in the spin before a deadline (`[rt] warm-compute`) so that the cycle meets that code
    /// warm. No side effect, no allocation, no lock, no system call. RT-safe. The default
    /// (a robot: nothing of its own to compute) does nothing.
    fn warm(&self) {}
}
