//! # osif-franka: a real Franka arm as an osif HAL
//!
//! [`FrankaHal`] implements [`osif_hal::Hal`] over the Franka Control Interface (FCI) with the
//! `franka-rs` crate (a pure-Rust libfranka): external-loop torque control, one
//! [`ActiveTorqueControl::read_once`] and one [`ActiveTorqueControl::write_once`] per cycle.
//!
//! * **Pacing**: [`Hal::read`] blocks until the robot's next state packet, so the robot's
//!   1 kHz clock paces osifd's RT loop ([`Pacing::External`]); the caller must not sleep
//!   against it. Without a robot (unreachable, connection lost) `read` sleeps 1 ms itself, so a
//!   faulted daemon idles at 1 kHz instead of spinning its SCHED_FIFO core.
//! * **State**: `q`, `dq`, `tau_J` as measured; `tau_ext_hat_filtered` (the robot's external
//!   torque estimate from its joint torque sensors, sign as libfranka: acting on the robot) is
//!   [`JointState::tau_ext_sensor`]; `seq` is the robot's time in ms, so a jump is a count of
//!   lost packets (libfranka's success-rate meaning).
//! * **Commands** exclude gravity and friction: the robot adds its own compensation (the FCI
//!   convention, [`TorqueConvention::ExcludesGravityAndFriction`]). A non-finite or over-limit
//!   command is refused before it reaches the network.
//! * **Faults**: the robot's reflexes and errors (`communication_constraints_violation`,
//!   joint and Cartesian reflexes, limit violations, …), a lost connection, an unreachable
//!   host, a wrong protocol version and a robot controlled by another client become a
//!   [`RobotFault`] ([`Hal::robot_fault`]) and a typed [`FrankaHalError`]
//!   ([`FrankaHal::last_error`]). Nothing panics; while faulted the arm is held by the robot
//!   itself and commands are dropped. [`Hal::recover`] runs the robot's
//!   `automatic_error_recovery` and starts torque control again. Without a connection a
//!   background thread reconnects every second; once the state streams again, `recover`
//!   starts control (before that it is refused, so the controller is never reset at a stale
//!   state).
//!
//! ## Threads
//! The `franka-rs` control handle is `!Send` (it holds the robot's control lock), and so is
//! [`FrankaHal`]: build it on the thread that runs the loop (osifd's RT thread does). The
//! [`Robot`] connection itself is `Send`: [`connect`] may run anywhere and its result be moved
//! to the RT thread. Connecting runs on a short-lived helper thread, because `franka-rs` raises
//! the connecting thread to the highest SCHED_FIFO priority, which must not happen to osifd's
//! RT thread (it runs at its configured priority).

// The RT path and every library never panic: errors are typed values (architecture rule 4).
// Tests, benches and tool binaries may unwrap (clippy.toml allows it in unit tests).
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use franka::{
    ActiveTorqueControl, FciVersion, FrankaError, RealtimeConfig, Robot, RobotOptions, Torques,
    VersionPolicy,
};
use nalgebra::{IsometryMatrix3, Translation3, Vector3};
use osif_hal::model::{ModelConfig, ModelError, PandaModel, RigidInertia};
use osif_hal::{
    Capabilities, DOF, Hal, HalError, JointState, JointVector, Pacing, RobotFault, RobotMode,
    RobotStatus, TorqueCommand, TorqueConvention,
};
use std::path::PathBuf;
use std::time::Duration;

/// Joint torque limits of the FR3 and the Panda, N m (the robot refuses more).
pub const TAU_MAX: [f64; DOF] = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0];

/// How long connecting (handshake and model download) may take.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// How often the background connector retries an unreachable robot.
pub const RECONNECT_PERIOD: Duration = Duration::from_secs(1);

/// The FCI's control period, s.
pub const CYCLE_S: f64 = 0.001;

/// Which FCI version to speak.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FciChoice {
    /// FR3's v10 first, then the Panda's v5 (franka-rs's default).
    #[default]
    Auto,
    /// Exactly v5 (Franka Emika Robot / Panda).
    V5,
    /// Exactly v10 (FR3).
    V10,
}

/// Where the controller's robot model comes from.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum ModelSource {
    /// The URDF the robot serves (`GetRobotModel`, FCI v10).
    #[default]
    Robot,
    /// A URDF file.
    File(PathBuf),
}

/// Collision thresholds (`Robot::set_collision_behavior`, the same for the acceleration and
/// the constant-velocity phase): between lower and upper a contact is flagged, above upper the
/// robot stops with a reflex. Force control presses on purpose: raise the upper ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionThresholds {
    /// Joint torque thresholds, N m.
    pub lower_torque: [f64; DOF],
    pub upper_torque: [f64; DOF],
    /// Cartesian force/torque thresholds (x, y, z N, then roll, pitch, yaw N m).
    pub lower_force: [f64; 6],
    pub upper_force: [f64; 6],
}

/// A payload the robot compensates (`Robot::set_load`); the controller's model carries it too.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Load {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the flange frame, m.
    pub com: [f64; 3],
    /// Inertia about the centre of mass, flange axes, kg m², row-major 3x3.
    pub inertia: [f64; 9],
}

/// Everything the HAL needs (the daemon's `[hal.franka]`).
#[derive(Debug, Clone, PartialEq)]
pub struct FrankaConfig {
    /// The control box's address, optionally `:port` (default 1337).
    pub host: String,
    /// franka-rs's `RealtimeConfig`: `true` = Enforce (needs a PREEMPT_RT kernel and SCHED_FIFO).
    pub realtime_enforce: bool,
    /// FCI version policy.
    pub fci: FciChoice,
    /// Collision thresholds sent after connecting (`None`: the robot's current ones).
    pub collision: Option<CollisionThresholds>,
    /// Payload sent after connecting (`None`: the robot's current one).
    pub load: Option<Load>,
    /// The controller's model.
    pub model: ModelSource,
    /// The TCP in the flange frame, m (translation only; the flange's axes).
    pub tcp_offset: [f64; 3],
}

impl FrankaConfig {
    /// A configuration for `host` with franka-rs's defaults otherwise (realtime enforced,
    /// automatic version, the robot's thresholds, load and model).
    pub fn new(host: impl Into<String>) -> Self {
        Self {
            host: host.into(),
            realtime_enforce: true,
            fci: FciChoice::Auto,
            collision: None,
            load: None,
            model: ModelSource::Robot,
            tcp_offset: [0.0; 3],
        }
    }
}

/// Why a Franka operation failed. Every variant says what to do about it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrankaHalError {
    /// No FCI server answered at the address (wrong address, cable, FCI not activated in Desk).
    #[error("robot {host} unreachable: {reason}")]
    Unreachable { host: String, reason: String },
    /// The robot speaks another FCI version than this client asked for.
    #[error(
        "robot {host}: incompatible FCI version (robot {server}, client {client}); check hal.franka.fci-version"
    )]
    IncompatibleVersion {
        host: String,
        server: u16,
        client: u16,
    },
    /// Another client controls the robot, or its mode refuses control (brakes, guiding,
    /// a running motion).
    #[error("robot {host} busy: {reason}")]
    Busy { host: String, reason: String },
    /// `realtime = "enforce"` on a machine without a real-time kernel or SCHED_FIFO.
    #[error("robot {host}: {reason} (hal.franka.realtime = \"enforce\" needs a PREEMPT_RT kernel)")]
    Realtime { host: String, reason: String },
    /// A reflex or robot error aborted the motion; the names are libfranka's error flags.
    #[error("robot {host}: motion aborted ({errors}): {message}")]
    Reflex {
        host: String,
        errors: String,
        message: String,
    },
    /// The connection broke (UDP timeout, TCP closed).
    #[error("robot {host}: connection lost: {reason}")]
    Disconnected { host: String, reason: String },
    /// The robot refused a command (collision thresholds, load, error recovery, …).
    #[error("robot {host}: {what} rejected: {reason}")]
    Rejected {
        host: String,
        what: &'static str,
        reason: String,
    },
    /// The robot model could not be obtained or built.
    #[error("robot model: {0}")]
    Model(String),
}

impl FrankaHalError {
    /// The HAL fault this error stands for.
    pub fn fault(&self) -> RobotFault {
        match self {
            Self::Unreachable { .. } | Self::Disconnected { .. } => RobotFault::Disconnected,
            Self::IncompatibleVersion { .. } => RobotFault::IncompatibleVersion,
            Self::Busy { .. } => RobotFault::Busy,
            Self::Realtime { .. } => RobotFault::RealtimeRequired,
            Self::Reflex { errors, .. } => reflex_fault(errors),
            Self::Rejected { .. } | Self::Model(_) => RobotFault::Rejected,
        }
    }
}

/// The fault for a set of libfranka error names (comma-separated).
fn reflex_fault(errors: &str) -> RobotFault {
    if errors.contains("communication_constraints_violation") {
        RobotFault::CommunicationConstraintsViolation
    } else {
        RobotFault::Reflex
    }
}

fn host_of(cfg: &FrankaConfig) -> String {
    cfg.host.clone()
}

/// Classifies a connection-time franka-rs error.
fn connect_error(cfg: &FrankaConfig, e: FrankaError) -> FrankaHalError {
    let host = host_of(cfg);
    match e {
        FrankaError::IncompatibleVersion {
            server_version,
            library_version,
        } => FrankaHalError::IncompatibleVersion {
            host,
            server: server_version,
            client: library_version,
        },
        FrankaError::Realtime(reason) => FrankaHalError::Realtime { host, reason },
        FrankaError::Network(reason) | FrankaError::Protocol(reason) => {
            FrankaHalError::Unreachable { host, reason }
        }
        FrankaError::Model(reason) => FrankaHalError::Model(reason.to_string()),
        other => FrankaHalError::Busy {
            host,
            reason: other.to_string(),
        },
    }
}

/// Classifies an error of starting torque control.
fn start_error(cfg: &FrankaConfig, e: FrankaError) -> FrankaHalError {
    let host = host_of(cfg);
    match e {
        FrankaError::Network(reason) => FrankaHalError::Disconnected { host, reason },
        // Another control operation, a motion already running, or a mode that refuses one.
        FrankaError::InvalidOperation(reason) | FrankaError::Command(reason) => {
            FrankaHalError::Busy { host, reason }
        }
        FrankaError::Control(c) => {
            let errors = c.last_motion_errors.names().join(", ");
            if errors.is_empty() {
                FrankaHalError::Busy {
                    host,
                    reason: c.message,
                }
            } else {
                FrankaHalError::Reflex {
                    host,
                    errors,
                    message: c.message,
                }
            }
        }
        other => FrankaHalError::Rejected {
            host,
            what: "torque control",
            reason: other.to_string(),
        },
    }
}

/// Classifies an error of the running loop (read or write).
fn loop_error(cfg: &FrankaConfig, e: FrankaError) -> FrankaHalError {
    let host = host_of(cfg);
    match e {
        FrankaError::Control(c) => {
            let mut errors = c.last_motion_errors.names().join(", ");
            if errors.is_empty() {
                // The abort text names the flags when the state did not (libfranka's message).
                errors = franka::ERROR_NAMES
                    .iter()
                    .filter(|n| c.message.contains(*n))
                    .copied()
                    .collect::<Vec<_>>()
                    .join(", ");
            }
            if errors.is_empty() {
                errors = "no error flag".into();
            }
            FrankaHalError::Reflex {
                host,
                errors,
                message: c.message,
            }
        }
        FrankaError::Network(reason) | FrankaError::Protocol(reason) => {
            FrankaHalError::Disconnected { host, reason }
        }
        other => FrankaHalError::Rejected {
            host,
            what: "torque command",
            reason: other.to_string(),
        },
    }
}

/// A connected robot, not yet controlled (`Send`: may be moved to the RT thread).
#[derive(Debug)]
pub struct Connection {
    robot: Robot,
    /// The URDF the robot serves (FCI v10), when it serves one.
    pub urdf: Option<String>,
}

impl Connection {
    /// The FCI version the connection speaks (5 or 10).
    pub fn fci_version(&self) -> u16 {
        match self.robot.fci_version() {
            FciVersion::V5 => 5,
            FciVersion::V10 => 10,
        }
    }

    /// The robot's current state, read without controlling it.
    pub fn read_state(&self, cfg: &FrankaConfig) -> Result<JointState, FrankaHalError> {
        self.robot
            .read_once()
            .map(|s| joint_state(&s))
            .map_err(|e| loop_error(cfg, e))
    }
}

/// Connects to the robot at `cfg.host`, applies the collision thresholds and the load, and
/// fetches the URDF it serves. Setup, not RT; runs the connection on a helper thread (see the
/// crate docs) and may be called from any thread.
pub fn connect(cfg: &FrankaConfig) -> Result<Connection, FrankaHalError> {
    let options = RobotOptions::new(if cfg.realtime_enforce {
        RealtimeConfig::Enforce
    } else {
        RealtimeConfig::Ignore
    })
    .with_log_size(0)
    .with_version(match cfg.fci {
        FciChoice::Auto => VersionPolicy::Auto,
        FciChoice::V5 => VersionPolicy::Exact(FciVersion::V5),
        FciChoice::V10 => VersionPolicy::Exact(FciVersion::V10),
    });
    let host = cfg.host.clone();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("osif-franka-connect".into())
        .spawn(move || {
            // A connection that arrives after the deadline is dropped here (send fails).
            let _ = tx.send(Robot::with_options(&host, options));
        })
        .map_err(|e| FrankaHalError::Unreachable {
            host: cfg.host.clone(),
            reason: format!("cannot start the connecting thread: {e}"),
        })?;
    let robot = match rx.recv_timeout(CONNECT_TIMEOUT) {
        Ok(r) => r.map_err(|e| connect_error(cfg, e))?,
        // libfranka waits forever for the handshake; a robot that accepts the connection and
        // never answers is serving another client (franka-sim serves one at a time).
        Err(_) => {
            return Err(FrankaHalError::Busy {
                host: cfg.host.clone(),
                reason: format!(
                    "no answer to the FCI handshake within {} s (another client holds the \
                     robot's connection?)",
                    CONNECT_TIMEOUT.as_secs()
                ),
            });
        }
    };
    let rejected = |what: &'static str, e: FrankaError| FrankaHalError::Rejected {
        host: cfg.host.clone(),
        what,
        reason: e.to_string(),
    };
    if let Some(c) = &cfg.collision {
        robot
            .set_collision_behavior_simple(
                c.lower_torque,
                c.upper_torque,
                c.lower_force,
                c.upper_force,
            )
            .map_err(|e| rejected("set_collision_behavior", e))?;
    }
    if let Some(l) = &cfg.load {
        // franka-rs takes the inertia column-major; the config gives it row-major.
        let i = l.inertia;
        let col = [i[0], i[3], i[6], i[1], i[4], i[7], i[2], i[5], i[8]];
        robot
            .set_load(l.mass, l.com, col)
            .map_err(|e| rejected("set_load", e))?;
    }
    let urdf = match robot.fci_version() {
        FciVersion::V10 => Some(robot.robot_model().map_err(|e| connect_error(cfg, e))?),
        FciVersion::V5 => None,
    };
    Ok(Connection { robot, urdf })
}

/// The controller's model for this configuration: the robot's URDF or the configured file,
/// with the TCP offset and the load as the payload.
pub fn load_model(
    cfg: &FrankaConfig,
    connection: Option<&Connection>,
) -> Result<PandaModel, FrankaHalError> {
    let payload = cfg.load.map_or(RigidInertia::ZERO, |l| {
        let i = nalgebra::Matrix3::from_row_slice(&l.inertia);
        RigidInertia::new(l.mass, Vector3::from(l.com), i)
    });
    let mc = ModelConfig {
        tcp_offset: IsometryMatrix3::from_parts(
            Translation3::from(Vector3::from(cfg.tcp_offset)),
            nalgebra::Rotation3::identity(),
        ),
        payload,
        ..ModelConfig::default()
    };
    let err = |e: ModelError| FrankaHalError::Model(e.to_string());
    match &cfg.model {
        ModelSource::File(p) => PandaModel::from_urdf_file(p, &mc).map_err(err),
        ModelSource::Robot => match connection.and_then(|c| c.urdf.as_deref()) {
            Some(text) => PandaModel::from_urdf_str(text, &mc).map_err(err),
            None => Err(FrankaHalError::Model(match connection {
                None => "hal.franka.model = \"robot\" needs the robot (it is not connected); \
                         configure a URDF file to start without it"
                    .into(),
                Some(_) => {
                    "this robot (FCI v5) serves no URDF: set hal.franka.model to a file".into()
                }
            })),
        },
    }
}

fn joint_state(s: &franka::RobotState) -> JointState {
    let ms = s.time.as_millis();
    JointState {
        seq: ms,
        time_s: ms as f64 * 1e-3,
        q: JointVector::from(s.q),
        dq: JointVector::from(s.dq),
        tau_j: JointVector::from(s.tau_J),
        tau_ext_sensor: JointVector::from(s.tau_ext_hat_filtered),
    }
}

fn robot_mode(m: franka::RobotMode) -> RobotMode {
    match m {
        franka::RobotMode::Other => RobotMode::Other,
        franka::RobotMode::Idle => RobotMode::Idle,
        franka::RobotMode::Move => RobotMode::Move,
        franka::RobotMode::Guiding => RobotMode::Guiding,
        franka::RobotMode::Reflex => RobotMode::Reflex,
        franka::RobotMode::UserStopped => RobotMode::UserStopped,
        franka::RobotMode::AutomaticErrorRecovery => RobotMode::AutomaticErrorRecovery,
    }
}

/// The running torque control, `None` while faulted or not started.
type Control<'a> = Option<ActiveTorqueControl<'a>>;

self_cell::self_cell!(
    /// A connection and the torque control that borrows it (franka-rs's handle borrows the
    /// `Robot`; keeping both in one value lets the HAL reconnect on `recover`).
    struct Link {
        owner: Robot,
        #[not_covariant]
        dependent: Control,
    }
);

impl std::fmt::Debug for Link {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Link")
    }
}

/// What one read produced (before it is stored in the HAL).
enum ReadOutcome {
    State(franka::RobotState),
    /// The control aborted; the state read after it, if any.
    Aborted(FrankaHalError, Option<franka::RobotState>),
    /// The connection is gone.
    Lost(FrankaHalError),
}

/// A Franka arm behind the FCI as an osif [`Hal`] (`!Send`: see the crate docs).
#[derive(Debug)]
pub struct FrankaHal {
    cfg: FrankaConfig,
    link: Option<Link>,
    state: JointState,
    fault: Option<RobotFault>,
    error: Option<FrankaHalError>,
    status: Option<RobotStatus>,
    fci_version: u16,
    /// While there is no connection: the background connector's result.
    reconnect: Option<Reconnect>,
}

/// A background thread that connects until it succeeds (never on the RT thread: connecting
/// blocks for up to [`CONNECT_TIMEOUT`]).
#[derive(Debug)]
struct Reconnect {
    rx: std::sync::mpsc::Receiver<Connection>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl Reconnect {
    fn spawn(cfg: &FrankaConfig) -> Option<Self> {
        let (tx, rx) = std::sync::mpsc::channel();
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (cfg, flag) = (cfg.clone(), stop.clone());
        std::thread::Builder::new()
            .name("osif-franka-reconnect".into())
            .spawn(move || {
                while !flag.load(std::sync::atomic::Ordering::Relaxed) {
                    if let Ok(c) = connect(&cfg) {
                        let _ = tx.send(c);
                        return;
                    }
                    std::thread::sleep(RECONNECT_PERIOD);
                }
            })
            .ok()?;
        Some(Self { rx, stop })
    }
}

impl Drop for Reconnect {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

impl FrankaHal {
    /// Takes over `connection` (or, when connecting failed, starts faulted with that error so
    /// the daemon can report it and `recover` can retry) and starts torque control. Setup, not
    /// RT; call it on the thread that runs the loop. Never fails: every problem is a fault with
    /// a typed [`FrankaHal::last_error`].
    pub fn start(cfg: FrankaConfig, connection: Result<Connection, FrankaHalError>) -> Self {
        let mut hal = Self {
            cfg,
            link: None,
            state: JointState::at_rest(JointVector::zeros()),
            fault: None,
            error: None,
            status: None,
            fci_version: 0,
            reconnect: None,
        };
        match connection {
            Ok(c) => {
                if let Ok(s) = c.robot.read_once() {
                    hal.absorb(&s);
                }
                hal.fci_version = c.fci_version();
                hal.link = Some(Link::new(c.robot, |_| None));
                if let Err(e) = hal.start_control() {
                    hal.set_error(e);
                }
            }
            Err(e) => {
                hal.set_error(e);
                hal.reconnect = Reconnect::spawn(&hal.cfg);
            }
        }
        hal
    }

    /// The joint positions reported while the robot has never been reached (the state the
    /// daemon builds its controller at; nothing is commanded before a `recover`). Setup.
    pub fn with_placeholder_q(mut self, q: JointVector) -> Self {
        if self.link.is_none() {
            self.state = JointState::at_rest(q);
        }
        self
    }

    /// Installs a connection made in the background: the state streams again, the fault
    /// stays latched until `recover` starts torque control.
    fn adopt(&mut self, c: Connection) {
        self.fci_version = c.fci_version();
        if let Ok(s) = c.robot.read_once() {
            self.absorb(&s);
        }
        self.link = Some(Link::new(c.robot, |_| None));
        self.reconnect = None;
    }

    /// Connects with `cfg` and [`FrankaHal::start`]s (on the calling thread).
    pub fn connect(cfg: FrankaConfig) -> Self {
        let c = connect(&cfg);
        Self::start(cfg, c)
    }

    /// The error behind the current fault (or the last one), for the log and the tests.
    pub fn last_error(&self) -> Option<&FrankaHalError> {
        self.error.as_ref()
    }

    /// Whether torque control is running (connected, not faulted).
    pub fn is_controlling(&self) -> bool {
        self.link
            .as_ref()
            .is_some_and(|l| l.with_dependent(|_, c| c.is_some()))
    }

    /// The configuration.
    pub fn config(&self) -> &FrankaConfig {
        &self.cfg
    }

    fn set_error(&mut self, e: FrankaHalError) {
        self.fault = Some(e.fault());
        self.error = Some(e);
    }

    fn start_control(&mut self) -> Result<(), FrankaHalError> {
        let cfg = &self.cfg;
        let Some(link) = self.link.as_mut() else {
            return Err(FrankaHalError::Disconnected {
                host: cfg.host.clone(),
                reason: "not connected".into(),
            });
        };
        link.with_dependent_mut(|robot, control| {
            *control = None;
            match robot.start_torque_control() {
                Ok(c) => {
                    *control = Some(c);
                    Ok(())
                }
                Err(e) => Err(start_error(cfg, e)),
            }
        })
    }

    fn absorb(&mut self, s: &franka::RobotState) {
        let js = joint_state(s);
        // A robot never sends a non-finite state; if one arrives, keep the last good one.
        let finite = js.q.iter().chain(js.dq.iter()).all(|v| v.is_finite())
            && js.tau_j.iter().all(|v| v.is_finite())
            && js.tau_ext_sensor.iter().all(|v| v.is_finite());
        if finite {
            self.state = js;
        } else if self.fault.is_none() {
            self.fault = Some(RobotFault::NonFiniteState);
        }
        self.status = Some(RobotStatus {
            mode: robot_mode(s.robot_mode),
            protocol_version: self.fci_version,
            command_success_rate: s.control_command_success_rate,
        });
    }

    fn check(command: &TorqueCommand) -> Result<(), HalError> {
        for (j, (&t, &max)) in command.tau.iter().zip(TAU_MAX.iter()).enumerate() {
            let joint = j as u8;
            if !t.is_finite() {
                return Err(HalError::NonFiniteCommand { joint });
            }
            if t.abs() > max {
                return Err(HalError::CommandOverLimit {
                    joint,
                    value: t,
                    limit: max,
                });
            }
        }
        Ok(())
    }
}

impl Hal for FrankaHal {
    fn capabilities(&self) -> Capabilities {
        Capabilities {
            dof: DOF,
            has_torque_sensors: true,
            pacing: Pacing::External,
            torque_convention: TorqueConvention::ExcludesGravityAndFriction,
            cycle_s: CYCLE_S,
        }
    }

    /// Blocks for the robot's next state (the robot paces the loop). A reflex ends the torque
    /// control (the fault is latched, the state still streams); a lost connection leaves the
    /// last state and a 1 ms pace. Never returns an error: faults go to `robot_fault`. RT-safe
    /// while the robot runs (franka-rs receives into stack buffers); the fault path allocates
    /// (franka-rs's error texts).
    fn read(&mut self) -> Result<JointState, HalError> {
        if self.link.is_none() {
            let arrived = self.reconnect.as_ref().and_then(|r| r.rx.try_recv().ok());
            match arrived {
                Some(c) => self.adopt(c),
                None => {
                    std::thread::sleep(Duration::from_millis(1));
                    return Ok(self.state);
                }
            }
        }
        let cfg = &self.cfg;
        let Some(link) = self.link.as_mut() else {
            return Ok(self.state);
        };
        let outcome = link.with_dependent_mut(|robot, control| match control {
            Some(c) => match c.read_once() {
                Ok((s, _period)) => ReadOutcome::State(s),
                Err(e) => {
                    let e = loop_error(cfg, e);
                    // Dropping the handle cancels what is left of the motion.
                    *control = None;
                    ReadOutcome::Aborted(e, robot.read_once().ok())
                }
            },
            None => match robot.read_once() {
                Ok(s) => ReadOutcome::State(s),
                Err(e) => ReadOutcome::Lost(loop_error(cfg, e)),
            },
        });
        match outcome {
            ReadOutcome::State(s) => self.absorb(&s),
            ReadOutcome::Aborted(e, s) => {
                self.set_error(e);
                if let Some(s) = s {
                    self.absorb(&s);
                }
            }
            ReadOutcome::Lost(e) => {
                self.set_error(e);
                self.link = None;
                self.status = None;
                self.reconnect = Reconnect::spawn(&self.cfg);
            }
        }
        Ok(self.state)
    }

    /// Sends the torques (a non-finite or over-limit command is refused and nothing is sent).
    /// While faulted the command is dropped (the robot holds the arm itself) and `Ok` returned.
    /// RT-safe while the robot runs.
    fn write(&mut self, command: &TorqueCommand) -> Result<(), HalError> {
        Self::check(command)?;
        if self.fault.is_some() {
            return Ok(());
        }
        let cfg = &self.cfg;
        let Some(link) = self.link.as_mut() else {
            return Ok(());
        };
        let tau: [f64; DOF] = command.tau.into();
        let result = link.with_dependent_mut(|_, control| match control {
            Some(c) => match c.write_once(&Torques::new(tau)) {
                Ok(()) => Ok(()),
                Err(e) => {
                    *control = None;
                    Err(loop_error(cfg, e))
                }
            },
            None => Ok(()),
        });
        match result {
            Ok(()) => Ok(()),
            Err(e) => {
                let f = e.fault();
                self.set_error(e);
                Err(HalError::Fault(f))
            }
        }
    }

    fn robot_fault(&self) -> Option<RobotFault> {
        self.fault
    }

    fn robot_status(&self) -> Option<RobotStatus> {
        self.status
    }

    /// Reconnects when there is no connection, runs the robot's automatic error recovery and
    /// starts torque control again. Not RT (blocks for the robot's replies).
    fn recover(&mut self) -> Result<(), HalError> {
        if self.link.is_none() {
            // Reconnecting runs in the background (the state must stream before the
            // controller is reset at it): until it has succeeded, recover is refused.
            if self.reconnect.is_none() {
                self.reconnect = Reconnect::spawn(&self.cfg);
            }
            return Err(HalError::Fault(RobotFault::Disconnected));
        }
        let cfg = &self.cfg;
        let recovered = self.link.as_mut().map(|link| {
            link.with_dependent_mut(|robot, control| {
                *control = None;
                robot
                    .automatic_error_recovery()
                    .map_err(|e| FrankaHalError::Rejected {
                        host: cfg.host.clone(),
                        what: "automatic_error_recovery",
                        reason: e.to_string(),
                    })
            })
        });
        if let Some(Err(e)) = recovered {
            let f = e.fault();
            self.set_error(e);
            return Err(HalError::Fault(f));
        }
        if let Err(e) = self.start_control() {
            let f = e.fault();
            self.set_error(e);
            return Err(HalError::Fault(f));
        }
        self.fault = None;
        // The state the controller is reset at: the robot's, now.
        let read = self.link.as_mut().map(|link| {
            link.with_dependent_mut(|_, control| control.as_mut().map(|c| c.read_once()))
        });
        if let Some(Some(Ok((s, _)))) = read {
            self.absorb(&s);
        }
        Ok(())
    }
}

impl Drop for FrankaHal {
    /// Ends a running torque control cleanly (zero torques, `motion_finished`).
    fn drop(&mut self) {
        if let Some(link) = self.link.as_mut() {
            link.with_dependent_mut(|_, control| {
                if let Some(mut c) = control.take() {
                    let _ = c.write_once(&franka::motion_finished(Torques::new([0.0; DOF])));
                }
            });
        }
    }
}
