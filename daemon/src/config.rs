//! The daemon's typed configuration: one TOML file (`config/osifd.toml` is the reference, every
//! key with its default), loaded and validated before the RT thread starts (architecture rule 7).
//!
//! * Keys are kebab-case; every table refuses unknown keys; every key is optional and defaults
//!   to the spec's parameters (§2-§7), which are the `Default` impls of the `osif-control`
//!   types, so [`DaemonConfig::default`] is what an empty file gives.
//! * Loading has two stages. Parsing (TOML syntax, unknown keys, wrong types, wrong array
//!   lengths) gives [`ConfigError::Syntax`] or [`ConfigError::Schema`]; then a semantic pass
//!   checks every value's range and the cross-key rules, builds the control-crate
//!   configurations and runs their own validators (the OSIF axis with its fuzzy engine and
//!   impact design, the safety guard, the EKF, the joint loop, the impedance), giving
//!   [`ConfigError::Invalid`]. Every error names the file, the key path (`controller.joint.kp`)
//!   and, where the key is in the file, its line.
//! * Values the control crate needs twice come from one key: the impedance mass
//!   (`controller.impedance.mass-t`) is also the impact and force laws' M; the impact design's
//!   damping is `controller.adapt.d-min`; the EKF's PID gains are `controller.joint.kp/kd/ki`;
//!   the PID's torque saturation is `safety.tau-max`; the force law's initial reference is
//!   `tasks.default-f-ref`; every block's `dt` is `rt.period-us`; the guard's deadline run is
//!   `rt.max-missed-run`.
//! * Relative paths (`hal.scenario`) are relative to the daemon's working directory.
//! * No environment variable changes any of it.

use osif_control::adapt::AdaptParams;
use osif_control::controller::{ControllerConfig, EstimatorKind};
use osif_control::ekf::{EkfConfig, EkfForm as CtlEkfForm};
use osif_control::force::{
    FfWeight as CtlFfWeight, QLayout as CtlQLayout, SdreOptions, SdreParams,
};
use osif_control::fuzzy::{MAX_RESOLUTION, SwitchingParams};
use osif_control::impact::ImpactParams;
use osif_control::impedance::{CartesianImpedance, ImpedanceConfig};
use osif_control::joint::{JointPid, JointReference, JointReferenceConfig, PidConfig};
use osif_control::observer::MomentumObserverConfig;
use osif_control::osif::{
    FuzzyInputs as CtlFuzzyInputs, Handoff as CtlHandoff, ImpactLaw as CtlImpactLaw, OsifAxis,
    OsifConfig, OsifConfigError, SurfaceLatch as CtlSurfaceLatch,
};
use osif_control::safety::{Guard, SafetyLimits};
use osif_control::task::{TaskKind, TaskLimits, TaskParams};
use osif_control::wrench::{
    TareLimits, WrenchConfig, WrenchConfigError, WrenchEstimator, WrenchTare,
};
use osif_hal::{DOF, JointVector};
use serde::Deserialize;
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Duration;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

// =============================================================================================
// Errors
// =============================================================================================

/// Why a configuration was refused. Every variant names the file (`origin`); the key path is
/// dotted kebab-case (`controller.joint.kp`, an array entry `controller.joint.kp[3]`); lines
/// and columns are 1-based.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{file}: cannot read the configuration: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    /// The text is not TOML.
    #[error("{file}{}: not valid TOML: {message}", at(*.line, *.column))]
    Syntax {
        file: String,
        line: Option<usize>,
        column: Option<usize>,
        message: String,
    },
    /// The TOML is valid but does not fit the schema: an unknown key, a value of the wrong
    /// type (a string for a number, a float for an integer), an array of the wrong length or
    /// an unknown enum value. `message` says what was expected.
    #[error("{file}{}: {}{message}", at(*.line, *.column), key_prefix(.key.as_deref()))]
    Schema {
        file: String,
        key: Option<String>,
        line: Option<usize>,
        column: Option<usize>,
        message: String,
    },
    /// A value parsed but is out of range or inconsistent with another key.
    #[error("{file}{}: `{key}` = {value}: expected {expected}", at(*.line, None))]
    Invalid {
        file: String,
        key: String,
        line: Option<usize>,
        value: String,
        expected: String,
    },
}

fn at(line: Option<usize>, column: Option<usize>) -> String {
    match (line, column) {
        (Some(l), Some(c)) => format!(":{l}:{c}"),
        (Some(l), None) => format!(":{l}"),
        _ => String::new(),
    }
}

fn key_prefix(key: Option<&str>) -> String {
    key.map(|k| format!("`{k}`: ")).unwrap_or_default()
}

impl ConfigError {
    /// The file (or origin) the error is about.
    pub fn file(&self) -> &str {
        match self {
            Self::Io { file, .. }
            | Self::Syntax { file, .. }
            | Self::Schema { file, .. }
            | Self::Invalid { file, .. } => file,
        }
    }

    /// The dotted key path, where known.
    pub fn key(&self) -> Option<&str> {
        match self {
            Self::Schema { key, .. } => key.as_deref(),
            Self::Invalid { key, .. } => Some(key),
            Self::Io { .. } | Self::Syntax { .. } => None,
        }
    }

    /// The 1-based line, where known.
    pub fn line(&self) -> Option<usize> {
        match self {
            Self::Syntax { line, .. } | Self::Schema { line, .. } | Self::Invalid { line, .. } => {
                *line
            }
            Self::Io { .. } => None,
        }
    }
}

// =============================================================================================
// Enumerations
// =============================================================================================

/// What to do when the process cannot get real-time scheduling, locked memory or its CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RealtimePolicy {
    /// Refuse to start (set this on a robot PC).
    Enforce,
    /// Warn and run best-effort (a laptop, CI, the simulator).
    #[default]
    Ignore,
}

impl RealtimePolicy {
    /// The key's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Enforce => "enforce",
            Self::Ignore => "ignore",
        }
    }
}

/// How the 1 kHz loop is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClockKind {
    /// The HAL's clock when it paces (a robot's state packets, the simulator in real time),
    /// else the absolute-deadline `clock_nanosleep`.
    #[default]
    Auto,
    /// The daemon's absolute-deadline `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`, for
    /// a HAL without a clock.
    Nanosleep,
    /// Nobody sleeps: simulated time only, as fast as the CPU allows (tests; `sim` only).
    Lockstep,
}

impl ClockKind {
    /// The key's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Nanosleep => "nanosleep",
            Self::Lockstep => "lockstep",
        }
    }
}

/// Which hardware-abstraction layer drives the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HalKind {
    /// The simulated Panda (`osif-sim`) in the world of `hal.scenario`.
    #[default]
    Sim,
    /// A real Franka arm (FR3 or Panda) over the FCI (`[hal.franka]`, `osif-franka`).
    Franka,
}

impl HalKind {
    /// The key's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Sim => "sim",
            Self::Franka => "franka",
        }
    }
}

/// Which external-torque estimate drives the controller (spec §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Estimator {
    /// The extended Kalman filter (sensorless OSIF, the paper's method).
    #[default]
    Ekf,
    /// De Luca's momentum observer (sensorless baseline).
    Observer,
    /// The HAL's joint torque sensors (sensor-based OSIF; needs a HAL that has them).
    Sensor,
}

impl From<Estimator> for EstimatorKind {
    fn from(e: Estimator) -> Self {
        match e {
            Estimator::Ekf => Self::Ekf,
            Estimator::Observer => Self::Observer,
            Estimator::Sensor => Self::Sensor,
        }
    }
}

/// The EKF's state-space form (spec §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EkfForm {
    /// `[dq; q; tau_ext]`, 21 states, the applied PID torque as a known input (the default:
    /// observable and cheaper).
    #[default]
    Observable,
    /// The paper's `[dq; q; ∫q; tau_ext]`, 28 states (eqs. 9-11 corrected).
    Paper,
}

impl From<EkfForm> for CtlEkfForm {
    fn from(f: EkfForm) -> Self {
        match f {
            EkfForm::Observable => Self::Observable,
            EkfForm::Paper => Self::Paper,
        }
    }
}

/// The impact set-point law (spec §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ImpactLaw {
    /// Eq. (32) with `G1 = K1`, `G2 = -K2`: tracks v_ref exactly (the default).
    #[default]
    UPi,
    /// App. A's LQ tracking law (overshoots v_ref, hence the impact limit, by ~5 % at D = 200).
    ULqt,
}

impl From<ImpactLaw> for CtlImpactLaw {
    fn from(l: ImpactLaw) -> Self {
        match l {
            ImpactLaw::UPi => Self::UPi,
            ImpactLaw::ULqt => Self::ULqt,
        }
    }
}

/// Which inputs the fuzzy switching engine sees (spec §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FuzzyInputs {
    /// `|f̂|` only (Remark 3; the paper's experiments; the default).
    #[default]
    ForceOnly,
    /// `|f̂|` and `|ẋ|` (eq. 19, rules #1-#4; uses `v-l1` .. `v-h2`).
    ForceAndVelocity,
}

impl From<FuzzyInputs> for CtlFuzzyInputs {
    fn from(f: FuzzyInputs) -> Self {
        match f {
            FuzzyInputs::ForceOnly => Self::ForceOnly,
            FuzzyInputs::ForceAndVelocity => Self::ForceAndVelocity,
        }
    }
}

/// Layout of the SDRE state weights in eq. (45) (spec §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QLayout {
    /// Position weight on x, velocity weight on ẋ, as the text of §VII says (the default).
    #[default]
    Semantic,
    /// The printed indices (which contradict the text).
    AsPrinted,
}

impl From<QLayout> for CtlQLayout {
    fn from(q: QLayout) -> Self {
        match q {
            QLayout::Semantic => Self::Semantic,
            QLayout::AsPrinted => Self::AsPrinted,
        }
    }
}

/// The weight W of the force law's feed-forward, eq. (51) (spec §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FfWeight {
    /// `W = Q_tot`: exact integral action, zero steady-state force error (the default).
    #[default]
    QTot,
    /// `W = Q_f` as printed: settles at 13.5 N for f_ref = 30 N.
    QF,
}

impl From<FfWeight> for CtlFfWeight {
    fn from(w: FfWeight) -> Self {
        match w {
            FfWeight::QTot => Self::QTot,
            FfWeight::QF => Self::QF,
        }
    }
}

/// The impact → force handoff (spec §4, "where the paper's method needs engineering").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Handoff {
    /// Bounded blocked push carried across the switch: keeps the impact limit, switches once
    /// (the default).
    #[default]
    Bumpless,
    /// The paper's laws with the runtime rules only (overshoots on stiff surfaces).
    Paper,
}

impl From<Handoff> for CtlHandoff {
    fn from(h: Handoff) -> Self {
        match h {
            Handoff::Bumpless => Self::Bumpless,
            Handoff::Paper => Self::Paper,
        }
    }
}

/// When the surface position `z_c` of the force model is latched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SurfaceLatch {
    /// At every entry into force mode (the default: an assembly meets new surfaces).
    #[default]
    EveryContact,
    /// At the first switch of a task only (the spec's literal rule).
    First,
}

impl From<SurfaceLatch> for CtlSurfaceLatch {
    fn from(s: SurfaceLatch) -> Self {
        match s {
            SurfaceLatch::EveryContact => Self::EveryContact,
            SurfaceLatch::First => Self::First,
        }
    }
}

/// The most detailed log level written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LogLevel {
    /// Failures only.
    Error,
    /// Failures and degraded operation (missed deadlines, best-effort real time).
    Warn,
    /// Plus state changes: start, tasks, faults, leases (the default).
    #[default]
    Info,
    /// Plus per-command detail.
    Debug,
    /// Everything (not for the RT thread's normal operation).
    Trace,
}

impl LogLevel {
    /// The key's spelling (also a `tracing` filter directive).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Error => "error",
            Self::Warn => "warn",
            Self::Info => "info",
            Self::Debug => "debug",
            Self::Trace => "trace",
        }
    }

    /// The `tracing` level.
    pub fn to_tracing(self) -> tracing::Level {
        match self {
            Self::Error => tracing::Level::ERROR,
            Self::Warn => tracing::Level::WARN,
            Self::Info => tracing::Level::INFO,
            Self::Debug => tracing::Level::DEBUG,
            Self::Trace => tracing::Level::TRACE,
        }
    }
}

// =============================================================================================
// Tables
// =============================================================================================

/// The whole file. `Default` is an empty file: the spec's parameters, the simulated Panda.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct DaemonConfig {
    /// `[rt]`: the real-time thread.
    pub rt: RtConfig,
    /// `[hal]`: which robot.
    pub hal: HalConfig,
    /// `[controller]`: the OSIF controller (build it with [`DaemonConfig::controller_config`]).
    pub controller: ControllerSection,
    /// `[safety]`: the guard's limits (build them with [`DaemonConfig::safety_limits`]).
    pub safety: SafetySection,
    /// `[tasks]`: accepted task parameter ranges and the defaults the daemon reports.
    pub tasks: TasksSection,
    /// `[lease]`: the commanding client's lease.
    pub lease: LeaseConfig,
    /// `[ipc]`: iceoryx2 services.
    pub ipc: IpcConfig,
    /// `[log]`: logging.
    pub log: LogConfig,
}

/// `[rt]`: the real-time thread.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct RtConfig {
    /// CPU the RT thread is pinned to (0-based); absent = the last online core.
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority of the RT thread, 1..=99 (80: above IRQ threads' default 50, below
    /// the kernel's watchdogs at 99).
    pub priority: u8,
    /// Without SCHED_FIFO, locked memory or the CPU: "enforce" refuses to start (set it on a
    /// robot PC), "ignore" warns and runs best-effort.
    pub realtime: RealtimePolicy,
    /// RT thread stack, KiB (>= 256; pre-faulted and locked before the loop).
    pub stack_kib: usize,
    /// Loop pacing: "auto" (the HAL's clock when it paces, else absolute-deadline
    /// clock_nanosleep), "nanosleep", or "lockstep" (simulated time, `sim` only).
    pub clock: ClockKind,
    /// Control period, µs (100..=10000; the spec's 1 kHz = 1000). Every block's dt.
    pub period_us: u32,
    /// Consecutive lost cycles (late, or without a new state sample) that stop the robot (>= 1;
    /// libfranka's 20).
    pub max_missed_run: u32,
    /// Timer slack of the RT thread, ns (1 = the smallest; 0 would mean the kernel's 50 µs
    /// default); must be below the period.
    pub timer_slack_ns: u64,
    /// SCHED_FIFO priority of the service thread (commands, setpoints, lease), 0..=98
    /// (0 = normal scheduling; always kept below `priority`, see the method `service_priority()`). 10: below the RT thread and the IRQ threads, above every normal
    /// process, so a setpoint is forwarded one event wake-up after it was published even when
    /// the other core is loaded. The thread sleeps between events (it never spins), so it
    /// cannot starve the machine. Refused without permission: a warning, never fatal.
    pub service_priority: u8,
}

impl Default for RtConfig {
    fn default() -> Self {
        Self {
            cpu: None,
            priority: 80,
            realtime: RealtimePolicy::Ignore,
            stack_kib: 1024,
            clock: ClockKind::Auto,
            period_us: 1000,
            max_missed_run: SafetyLimits::default().max_missed_run,
            timer_slack_ns: 1,
            service_priority: 10,
        }
    }
}

impl RtConfig {
    /// The control period.
    pub fn period(&self) -> Duration {
        Duration::from_micros(u64::from(self.period_us))
    }

    /// The control period, s.
    pub fn dt(&self) -> f64 {
        f64::from(self.period_us) / 1e6
    }

    /// The service thread's SCHED_FIFO priority in effect: `service_priority`, kept below the
    /// RT thread's (`priority - 1` at most), so it can never preempt the control loop.
    pub fn service_priority(&self) -> u8 {
        self.service_priority.min(self.priority.saturating_sub(1))
    }

    /// The CPU to pin to: `cpu`, or the last of `online` cores (`online` >= 1).
    pub fn cpu_or_last(&self, online: usize) -> usize {
        self.cpu.unwrap_or(online.saturating_sub(1))
    }

    /// The RT thread's stack, bytes.
    pub fn stack_bytes(&self) -> usize {
        self.stack_kib.saturating_mul(1024)
    }
}

/// `[hal]`: which robot.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct HalConfig {
    /// "sim" (the simulated Panda) or "franka" (a real Panda, `[hal.franka]`).
    pub kind: HalKind,
    /// Scenario of the simulated world (`sim` only); a relative path is relative to the
    /// daemon's working directory (the repository root in development).
    pub scenario: PathBuf,
    /// `[hal.franka]`: the real Panda (`franka` only).
    pub franka: FrankaConfig,
}

impl Default for HalConfig {
    fn default() -> Self {
        Self {
            kind: HalKind::Sim,
            scenario: PathBuf::from("config/scenarios/probe-10n.toml"),
            franka: FrankaConfig::default(),
        }
    }
}

/// `[hal.franka]`: a real Franka arm (FR3 or Panda) over the FCI (`osif-franka`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct FrankaConfig {
    /// Host name or IP address of the robot's control box (FCI), optionally `:port` (1337);
    /// required for "franka".
    pub host: String,
    /// libfranka's realtime_config: "enforce" refuses to run without a real-time kernel
    /// (libfranka's default), "ignore" lets it try.
    pub realtime: RealtimePolicy,
    /// FCI version: "auto" (FR3's 10, then the Panda's 5), "5" or "10".
    pub fci_version: String,
    /// The controller's model: "robot" (the URDF the robot serves, FCI v10) or a URDF path.
    pub model: String,
    /// The TCP in the flange frame, m.
    pub tcp_offset: [f64; 3],
    /// Collision thresholds sent to the robot (absent: the robot keeps its own). Joint torques,
    /// N m: contact flagged above lower, reflex above upper.
    pub lower_torque_thresholds: Option<[f64; DOF]>,
    pub upper_torque_thresholds: Option<[f64; DOF]>,
    /// Cartesian force/torque thresholds (x, y, z N; roll, pitch, yaw N m).
    pub lower_force_thresholds: Option<[f64; 6]>,
    pub upper_force_thresholds: Option<[f64; 6]>,
    /// Payload the robot compensates, kg (0: none sent; the robot keeps its own).
    pub load_mass: f64,
    /// Payload centre of mass in the flange frame, m.
    pub load_com: [f64; 3],
    /// Payload inertia about its centre of mass, flange axes, kg m², row-major 3x3.
    pub load_inertia: [f64; 9],
}

impl Default for FrankaConfig {
    fn default() -> Self {
        Self {
            host: String::new(),
            realtime: RealtimePolicy::Enforce,
            fci_version: "auto".into(),
            model: "robot".into(),
            tcp_offset: [0.0; 3],
            lower_torque_thresholds: None,
            upper_torque_thresholds: None,
            lower_force_thresholds: None,
            upper_force_thresholds: None,
            load_mass: 0.0,
            load_com: [0.0; 3],
            load_inertia: [0.0; 9],
        }
    }
}

impl FrankaConfig {
    /// The HAL's configuration (after [`DaemonConfig::validate`]).
    pub fn hal_config(&self) -> osif_franka::FrankaConfig {
        let collision = match (
            self.lower_torque_thresholds,
            self.upper_torque_thresholds,
            self.lower_force_thresholds,
            self.upper_force_thresholds,
        ) {
            (Some(lt), Some(ut), Some(lf), Some(uf)) => Some(osif_franka::CollisionThresholds {
                lower_torque: lt,
                upper_torque: ut,
                lower_force: lf,
                upper_force: uf,
            }),
            _ => None,
        };
        osif_franka::FrankaConfig {
            host: self.host.trim().to_owned(),
            realtime_enforce: self.realtime == RealtimePolicy::Enforce,
            fci: match self.fci_version.as_str() {
                "5" => osif_franka::FciChoice::V5,
                "10" => osif_franka::FciChoice::V10,
                _ => osif_franka::FciChoice::Auto,
            },
            collision,
            load: (self.load_mass > 0.0).then_some(osif_franka::Load {
                mass: self.load_mass,
                com: self.load_com,
                inertia: self.load_inertia,
            }),
            model: if self.model == "robot" {
                osif_franka::ModelSource::Robot
            } else {
                osif_franka::ModelSource::File(PathBuf::from(&self.model))
            },
            tcp_offset: self.tcp_offset,
        }
    }
}

/// `[controller]`: the OSIF controller of Figure 2.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ControllerSection {
    /// External-torque estimate: "ekf" (sensorless), "observer" (momentum observer) or
    /// "sensor" (the HAL's torque sensors).
    pub estimator: Estimator,
    /// EKF state-space form: "observable" (21 states) or "paper" (28 states).
    pub ekf_form: EkfForm,
    /// EKF joint position measurement noise, standard deviation, rad (> 0).
    pub sigma_q: f64,
    /// EKF joint velocity measurement noise, standard deviation, rad/s (> 0).
    pub sigma_dq: f64,
    /// Encoder quantisation step, rad (>= 0; adds step²/12 to the position variance).
    pub encoder_step: f64,
    /// EKF health: bound on the averaged normalised innovation squared (> 0; ~14 when
    /// consistent).
    pub ekf_nis_bound: f64,
    /// EKF health: length of the NIS average, cycles (>= 1).
    pub ekf_nis_window: f64,
    /// Momentum-observer gain K_o per joint, 1/s (> 0, K_o dt < 2).
    #[serde(deserialize_with = "exact")]
    pub observer_k_o: [f64; DOF],
    /// Tare: estimator settling time before averaging, ms (>= 0).
    pub tare_settle_ms: u32,
    /// Tare: averaging time of the wrench offset, ms (at least one period).
    pub tare_average_ms: u32,
    /// Tare contact check: a tare whose averaged force exceeds this is rejected (the task
    /// aborts with "tare-in-contact" without moving), N (> 0; inf disables).
    pub tare_max_force_n: f64,
    /// Tare contact check: a tare whose force differs from the last accepted one (since the
    /// start or the last recover) by more than this is rejected, N (> 0; inf disables).
    pub tare_max_shift_n: f64,
    /// `[controller.impedance]`: the Cartesian impedance, eqs. (1)-(2).
    pub impedance: ImpedanceSection,
    /// `[controller.joint]`: joint reference (eq. 4) and joint PID (eq. 5).
    pub joint: JointSection,
    /// `[controller.switching]`: fuzzy switching variable α and mode switch.
    pub switching: SwitchingSection,
    /// `[controller.impact]`: the optimal impact controller (Sec. VI).
    pub impact: ImpactSection,
    /// `[controller.force]`: the SDRE force controller (Sec. VII) and the handoff.
    pub force: ForceSection,
    /// `[controller.adapt]`: impedance adaptation, eqs. (20), (52), (53).
    pub adapt: AdaptSection,
}

impl Default for ControllerSection {
    fn default() -> Self {
        let c = ControllerConfig::default();
        Self {
            estimator: Estimator::Ekf,
            ekf_form: EkfForm::Observable,
            sigma_q: c.ekf.sigma_q,
            sigma_dq: c.ekf.sigma_dq,
            encoder_step: c.ekf.encoder_step,
            ekf_nis_bound: c.ekf.nis_bound,
            ekf_nis_window: c.ekf.nis_window,
            observer_k_o: vec7(&c.observer.k_o),
            // One cycle is 1 ms at the default period.
            tare_settle_ms: c.tare_settle_steps,
            tare_average_ms: c.tare_average_steps,
            tare_max_force_n: c.tare_max_force_n,
            tare_max_shift_n: c.tare_max_shift_n,
            impedance: ImpedanceSection::default(),
            joint: JointSection::default(),
            switching: SwitchingSection::default(),
            impact: ImpactSection::default(),
            force: ForceSection::default(),
            adapt: AdaptSection::default(),
        }
    }
}

/// `[controller.impedance]`: the Cartesian impedance (spec §2, §7).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ImpedanceSection {
    /// Translational mass M_t per axis, kg (0.01..=1000; also the impact and force laws' M).
    pub mass_t: f64,
    /// Rotational inertia M_φ per axis, kg m² (0.01..=1000).
    pub mass_r: f64,
    /// Rotational stiffness K_φ, N m/rad (>= 0).
    pub stiffness_r: f64,
    /// Rotational damping ratio ζ (>= 0; D_φ = 2 ζ sqrt(K_φ M_φ)).
    pub zeta_r: f64,
}

impl Default for ImpedanceSection {
    fn default() -> Self {
        let d = ImpedanceConfig::default();
        Self {
            mass_t: d.mass_t,
            mass_r: d.mass_r,
            stiffness_r: d.stiffness_r,
            zeta_r: d.zeta_r,
        }
    }
}

/// `[controller.joint]`: joint reference (eq. 4) and PID (eq. 5) (spec §2).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct JointSection {
    /// Cartesian feedback gain K_pc per axis (x, y, z, rx, ry, rz), 1/s (>= 0).
    #[serde(deserialize_with = "exact")]
    pub k_pc: [f64; 6],
    /// Damping λ of the least-squares pseudo-inverse of J (> 0).
    pub dls_damping: f64,
    /// Null-space posture gain k_ns, 1/s (>= 0).
    pub k_ns: f64,
    /// Proportional gains K_p per joint, N m/rad (>= 0; also the EKF's model).
    #[serde(deserialize_with = "exact")]
    pub kp: [f64; DOF],
    /// Derivative gains K_d per joint, N m s/rad (>= 0).
    #[serde(deserialize_with = "exact")]
    pub kd: [f64; DOF],
    /// Integral gains K_i per joint, N m/(rad s) (>= 0).
    #[serde(deserialize_with = "exact")]
    pub ki: [f64; DOF],
    /// Anti-windup clamp on |K_i ∫e| per joint, N m (>= 0).
    #[serde(deserialize_with = "exact")]
    pub integral_limit: [f64; DOF],
}

impl Default for JointSection {
    fn default() -> Self {
        let r = JointReferenceConfig::default();
        let p = PidConfig::default();
        Self {
            k_pc: r.k_pc,
            dls_damping: r.damping,
            k_ns: r.k_ns,
            kp: vec7(&p.kp),
            kd: vec7(&p.kd),
            ki: vec7(&p.ki),
            integral_limit: vec7(&p.integral_limit),
        }
    }
}

/// `[controller.switching]`: the fuzzy switching variable (eq. 21, interpretation P1) and the
/// mode switch (eq. 20, spec §4 rule 2).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct SwitchingSection {
    /// Force breakpoint f_l1, N (low force fully true below it; >= 0).
    pub f_l1: f64,
    /// Force breakpoint f_l2, N (high force starts; f_l1 <= f_l2 <= f_h1).
    pub f_l2: f64,
    /// Force breakpoint f_h1, N (low force ends; f_l2 <= f_h1 <= f_h2).
    pub f_h1: f64,
    /// Force breakpoint f_h2, N (high force fully true above it; > f_l1).
    pub f_h2: f64,
    /// α_m1: "motion" output term fully true below it (0 <= α_m1 < α_m2 <= 1).
    pub alpha_m1: f64,
    /// α_m2: "motion" output term zero above it.
    pub alpha_m2: f64,
    /// α_c1: "contact" output term zero below it (0 <= α_c1 < α_c2 <= 1).
    pub alpha_c1: f64,
    /// α_c2: "contact" output term fully true above it.
    pub alpha_c2: f64,
    /// Velocity breakpoint v_l1, m/s (two-input rules only; >= 0).
    pub v_l1: f64,
    /// Velocity breakpoint v_l2, m/s (v_l1 <= v_l2 <= v_h1).
    pub v_l2: f64,
    /// Velocity breakpoint v_h1, m/s (v_l2 <= v_h1 <= v_h2).
    pub v_h1: f64,
    /// Velocity breakpoint v_h2, m/s (> v_l1).
    pub v_h2: f64,
    /// Centroid defuzzification resolution, samples (2..=10000; the cost is linear in it).
    pub resolution: usize,
    /// Engine inputs: "force-only" (Remark 3) or "force-and-velocity" (eq. 19).
    pub fuzzy_inputs: FuzzyInputs,
    /// Hysteresis on α_min for leaving force mode (0 <= h < 1; spec §4 rule 2).
    pub hysteresis: f64,
    /// Least time in force mode before it may be left, s (>= 0; 0 = off).
    pub min_force_dwell_s: f64,
}

impl Default for SwitchingSection {
    fn default() -> Self {
        let s = SwitchingParams::default();
        let o = OsifConfig::default();
        Self {
            f_l1: s.f_l1,
            f_l2: s.f_l2,
            f_h1: s.f_h1,
            f_h2: s.f_h2,
            alpha_m1: s.alpha_m1,
            alpha_m2: s.alpha_m2,
            alpha_c1: s.alpha_c1,
            alpha_c2: s.alpha_c2,
            v_l1: s.v_l1,
            v_l2: s.v_l2,
            v_h1: s.v_h1,
            v_h2: s.v_h2,
            resolution: s.resolution,
            fuzzy_inputs: FuzzyInputs::ForceOnly,
            hysteresis: o.hysteresis,
            min_force_dwell_s: o.min_force_dwell_s,
        }
    }
}

/// `[controller.impact]`: the optimal impact controller (Sec. VI; its M is
/// `controller.impedance.mass-t`, its D is `controller.adapt.d-min`, spec §4 rule 5).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ImpactSection {
    /// Coefficient of restitution λ, in [0, 1].
    pub lambda: f64,
    /// Impact duration Δt_imp, s (> 0).
    pub dt_imp: f64,
    /// Velocity weight q_v (>= 0).
    pub q_v: f64,
    /// Impact-force-integral weight q_∫f (>= 0).
    pub q_intf: f64,
    /// Set-point law: "u-pi" (eq. 32, exact v_ref tracking) or "u-lqt" (App. A).
    pub law: ImpactLaw,
}

impl Default for ImpactSection {
    fn default() -> Self {
        let p = ImpactParams::default();
        Self {
            lambda: p.lambda,
            dt_imp: p.dt_imp,
            q_v: p.q_v,
            q_intf: p.q_intf,
            law: ImpactLaw::UPi,
        }
    }
}

/// `[controller.force]`: the SDRE force controller (Sec. VII; its M is
/// `controller.impedance.mass-t`, its initial reference `tasks.default-f-ref`) and the
/// impact → force handoff.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ForceSection {
    /// Environment stiffness model K_e, N/m (> 0; the paper gives none).
    pub k_e: f64,
    /// Stiffness uncertainty U as a fraction of K_e (>= 0; U = u-ke-frac K_e).
    pub u_ke_frac: f64,
    /// β_f (>= 0).
    pub beta: f64,
    /// Position weight q_x (>= 0).
    pub q_x: f64,
    /// Velocity weight q_ẋ (>= 0).
    pub q_xdot: f64,
    /// Force-integral weight q_∫f (>= 0).
    pub q_intf: f64,
    /// Position weight scaling g_%x (>= 0).
    pub g_x: f64,
    /// Force-integral weight scaling g_%∫f (>= 0).
    pub g_intf: f64,
    /// Velocity normalisation ẋ_max, m/s (> 0).
    pub xdot_max: f64,
    /// Weight layout of eq. (45): "semantic" or "as-printed".
    pub q_layout: QLayout,
    /// Clamp the weight ratio r = min(f̂/f_ref, 1) (keeps the CARE solvable above ~45 N).
    pub q_clamp: bool,
    /// Feed-forward weight of eq. (51): "q-tot" (exact integral action) or "q-f" (printed).
    pub ff_weight: FfWeight,
    /// Below this K_t the SDRE is not called, N/m (>= 0; spec §4 rule 4).
    pub kt_floor: f64,
    /// Impact → force handoff: "bumpless" or "paper".
    pub handoff: Handoff,
    /// Blocked-push margin above the switching force, N (>= 0; bumpless only).
    pub handoff_margin_n: f64,
    /// Rise rate of the force reference from the switching force to f_ref, N/s (>= 0;
    /// 0 = a step; bumpless only).
    pub force_ramp_rate: f64,
    /// Surface latch: "every-contact" or "first".
    pub surface_latch: SurfaceLatch,
}

impl Default for ForceSection {
    fn default() -> Self {
        let p = SdreParams::default();
        let o = SdreOptions::default();
        let c = OsifConfig::default();
        Self {
            k_e: p.k_e,
            u_ke_frac: 0.2,
            beta: p.beta,
            q_x: p.q_x,
            q_xdot: p.q_xdot,
            q_intf: p.q_intf,
            g_x: p.g_x,
            g_intf: p.g_intf,
            xdot_max: p.xdot_max,
            q_layout: QLayout::Semantic,
            q_clamp: o.q_clamp,
            ff_weight: FfWeight::QTot,
            kt_floor: o.kt_floor,
            handoff: Handoff::Bumpless,
            handoff_margin_n: c.handoff_margin,
            force_ramp_rate: c.force_ramp_rate,
            surface_latch: SurfaceLatch::EveryContact,
        }
    }
}

/// `[controller.adapt]`: impedance adaptation, eqs. (20), (52), (53) corrected.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct AdaptSection {
    /// α_min: force mode above it (0 <= α_min < α_max).
    pub alpha_min: f64,
    /// α_max: full stiffness and damping above it (<= 1).
    pub alpha_max: f64,
    /// Stiffness K_min on the task axis in impact mode, N/m (0 <= K_min <= K_max).
    pub k_min: f64,
    /// Stiffness K_max (full contact; x, y always), N/m.
    pub k_max: f64,
    /// Damping D_min, N s/m (> 0; also the impact design's D).
    pub d_min: f64,
    /// Damping D_max (full contact; x, y always), N s/m (>= D_min).
    pub d_max: f64,
}

impl Default for AdaptSection {
    fn default() -> Self {
        let a = AdaptParams::default();
        Self {
            alpha_min: a.alpha_min,
            alpha_max: a.alpha_max,
            k_min: a.k_min,
            k_max: a.k_max,
            d_min: a.d_min,
            d_max: a.d_max,
        }
    }
}

/// `[safety]`: the guard's limits (spec §6). The joint position limits are the Panda's
/// (`SafetyLimits::default`); the deadline run is `rt.max-missed-run`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct SafetySection {
    /// Torque limit per joint, N m (> 0; also the PID's saturation).
    #[serde(deserialize_with = "exact")]
    pub tau_max: [f64; DOF],
    /// Torque rate limit, N m/s (> 0).
    pub dtau_max: f64,
    /// Distance from a joint position limit at which the guard trips, rad (>= 0).
    pub q_margin: f64,
    /// Joint velocity limit per joint, rad/s (> 0).
    #[serde(deserialize_with = "exact")]
    pub dq_max: [f64; DOF],
    /// Cartesian TCP speed limit, m/s (> 0).
    pub tcp_speed_max: f64,
    /// Contact force above which the task aborts, N (> 0).
    pub force_abort_n: f64,
    /// Damping of the tripped guard's hold torque -D dq per joint, N m s/rad (> 0).
    #[serde(deserialize_with = "exact")]
    pub hold_damping: [f64; DOF],
}

impl Default for SafetySection {
    fn default() -> Self {
        let s = SafetyLimits::default();
        Self {
            tau_max: vec7(&s.tau_max),
            dtau_max: s.dtau_max,
            q_margin: s.q_margin,
            dq_max: vec7(&s.dq_max),
            tcp_speed_max: s.tcp_speed_max,
            force_abort_n: s.force_abort_n,
            hold_damping: vec7(&s.hold_damping),
        }
    }
}

/// `[tasks]`: the accepted ranges of task parameters (`[min, max]`, inclusive) and the
/// defaults the daemon reports (a client uses its own when a flag is absent).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct TasksSection {
    /// Impact-force limit f_ref_imp range, N (the approach speed is proportional).
    #[serde(deserialize_with = "exact")]
    pub f_imp_max: [f64; 2],
    /// Contact-force reference range, N (min above the switching force, max <= the abort).
    #[serde(deserialize_with = "exact")]
    pub f_ref: [f64; 2],
    /// Hold-time range, s.
    #[serde(deserialize_with = "exact")]
    pub hold_s: [f64; 2],
    /// Range of the travel without contact before a task gives up, m.
    #[serde(deserialize_with = "exact")]
    pub max_travel_m: [f64; 2],
    /// Whole-task timeout range, s.
    #[serde(deserialize_with = "exact")]
    pub timeout_s: [f64; 2],
    /// Assembly insertion-depth range, m.
    #[serde(deserialize_with = "exact")]
    pub depth_m: [f64; 2],
    /// Default impact-force limit, N (the paper's 10 N).
    pub default_f_imp_max: f64,
    /// Default contact-force reference, N (the paper's 30 N; also the force law's initial
    /// reference).
    pub default_f_ref: f64,
    /// Default hold time once the force settled, s.
    pub default_hold_s: f64,
    /// Default travel without contact before giving up, m.
    pub default_max_travel_m: f64,
    /// Default whole-task timeout, s.
    pub default_timeout_s: f64,
    /// Default assembly insertion depth below the task's start, m.
    pub default_depth_m: f64,
}

impl Default for TasksSection {
    fn default() -> Self {
        let l = TaskLimits::default();
        let p = TaskParams::probe();
        let a = TaskParams::assemble();
        Self {
            f_imp_max: l.f_imp_max,
            f_ref: l.f_ref,
            hold_s: l.hold_s,
            max_travel_m: l.max_travel_m,
            timeout_s: l.timeout_s,
            depth_m: l.depth_m,
            default_f_imp_max: p.f_imp_max,
            default_f_ref: p.f_ref,
            default_hold_s: p.hold_s,
            default_max_travel_m: p.max_travel_m,
            default_timeout_s: p.timeout_s,
            default_depth_m: a.depth_m,
        }
    }
}

impl TasksSection {
    /// The default request of a task kind (the `default-*` keys; `depth_m` is 0 for a probe).
    pub fn default_task(&self, kind: TaskKind) -> TaskParams {
        TaskParams {
            kind,
            f_imp_max: self.default_f_imp_max,
            f_ref: self.default_f_ref,
            hold_s: self.default_hold_s,
            max_travel_m: self.default_max_travel_m,
            timeout_s: self.default_timeout_s,
            depth_m: match kind {
                TaskKind::Probe => 0.0,
                TaskKind::Assemble => self.default_depth_m,
            },
        }
    }
}

/// `[lease]`: the right of one client to command the robot.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct LeaseConfig {
    /// A lease not renewed within this time expires and the robot holds its pose, ms
    /// (10..=10000; 250: a client renews at >= 10 Hz, so two lost renewals are tolerated).
    pub timeout_ms: u32,
}

impl Default for LeaseConfig {
    fn default() -> Self {
        Self { timeout_ms: 250 }
    }
}

impl LeaseConfig {
    /// The lease timeout.
    pub fn timeout(&self) -> Duration {
        Duration::from_millis(u64::from(self.timeout_ms))
    }
}

/// `[ipc]`: the iceoryx2 services.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct IpcConfig {
    /// Rate of the state-changed event notifications, Hz (1..=the control rate).
    pub state_event_hz: u32,
    /// The daemon's iceoryx2 node name (non-empty, a valid iceoryx2 node name).
    pub node_name: String,
}

impl Default for IpcConfig {
    fn default() -> Self {
        Self {
            state_event_hz: 100,
            node_name: "osifd".to_owned(),
        }
    }
}

/// `[log]`: logging.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct LogConfig {
    /// Most detailed level written: "error", "warn", "info", "debug" or "trace".
    pub level: LogLevel,
}

/// Deserializes an array of exactly `N` numbers (serde's own `[f64; N]` ignores extra
/// entries with the TOML deserializer).
fn exact<'de, D: serde::Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    <[f64; N]>::try_from(v.as_slice()).map_err(|_| {
        serde::de::Error::invalid_length(v.len(), &format!("an array of {N} numbers").as_str())
    })
}

fn vec7(v: &JointVector) -> [f64; DOF] {
    let mut a = [0.0; DOF];
    a.iter_mut().zip(v.iter()).for_each(|(a, v)| *a = *v);
    a
}

// =============================================================================================
// Loading
// =============================================================================================

/// Limits of the integer keys (documented on the fields).
const PERIOD_US: (u32, u32) = (100, 10_000);
const STACK_KIB: (usize, usize) = (256, 1 << 20);
const LEASE_MS: (u32, u32) = (10, 10_000);
const RESOLUTION: (usize, usize) = (2, 10_000);
/// The inputs of the impact design.
const IMPACT_DESIGN_KEYS: [&str; 6] = [
    "controller.impedance.mass-t",
    "controller.adapt.d-min",
    "controller.impact.lambda",
    "controller.impact.dt-imp",
    "controller.impact.q-v",
    "controller.impact.q-intf",
];
/// The keys the switching force depends on.
const SWITCHING_FORCE_KEYS: [&str; 15] = [
    "controller.switching.f-l1",
    "controller.switching.f-l2",
    "controller.switching.f-h1",
    "controller.switching.f-h2",
    "controller.switching.alpha-m1",
    "controller.switching.alpha-m2",
    "controller.switching.alpha-c1",
    "controller.switching.alpha-c2",
    "controller.switching.v-l1",
    "controller.switching.v-l2",
    "controller.switching.v-h1",
    "controller.switching.v-h2",
    "controller.switching.resolution",
    "controller.switching.fuzzy-inputs",
    "controller.adapt.alpha-min",
];
/// Impedance masses, kg or kg m² (far outside, the impact design's Riccati solution fails).
const MASS: (f64, f64) = (0.01, 1000.0);
/// `CPU_SETSIZE`.
const MAX_CPU: usize = 1024;

impl DaemonConfig {
    /// Reads, parses and validates a file (setup).
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, ConfigError> {
        let path = path.as_ref();
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            file: origin.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &origin)
    }

    /// Parses and validates TOML text; `origin` names it in errors (a file name).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let doc = match DeTable::parse(text) {
            Ok(doc) => doc,
            Err(e) => {
                let (line, column) = e.span().map(|s| line_col(text, s.start)).unzip();
                return Err(ConfigError::Syntax {
                    file: origin.to_owned(),
                    line,
                    column,
                    message: e.message().trim().to_owned(),
                });
            }
        };
        let cfg: Self = toml::from_str(text).map_err(|e| {
            let span = e.span();
            let (line, column) = span.clone().map(|s| line_col(text, s.start)).unzip();
            let key = span.and_then(|s| key_at(doc.get_ref(), &s));
            ConfigError::Schema {
                file: origin.to_owned(),
                key,
                line,
                column,
                message: e.message().trim().to_owned(),
            }
        })?;
        let ctx = Ctx {
            origin,
            text,
            doc: Some(doc.get_ref()),
        };
        cfg.check(&ctx)?;
        Ok(cfg)
    }

    /// Runs the semantic validation on a configuration built in code (`from_toml_str` and
    /// `from_file` already did).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.check(&Ctx {
            origin: "<config>",
            text: "",
            doc: None,
        })
    }

    // ---- builders -------------------------------------------------------------------------

    /// The controller's configuration (dt from `rt.period-us`; the duplicated values derived
    /// from one key each, see the module docs). Equal to `ControllerConfig::default()` for
    /// the default file.
    pub fn controller_config(&self) -> ControllerConfig {
        let c = &self.controller;
        let dt = self.rt.dt();
        let kp = JointVector::from_column_slice(&c.joint.kp);
        let kd = JointVector::from_column_slice(&c.joint.kd);
        let ki = JointVector::from_column_slice(&c.joint.ki);
        let m = c.impedance.mass_t;
        let s = &c.switching;
        let f = &c.force;
        let adapt = AdaptParams {
            alpha_min: c.adapt.alpha_min,
            alpha_max: c.adapt.alpha_max,
            k_min: c.adapt.k_min,
            k_max: c.adapt.k_max,
            d_min: c.adapt.d_min,
            d_max: c.adapt.d_max,
        };
        ControllerConfig {
            estimator: c.estimator.into(),
            ekf: EkfConfig {
                form: c.ekf_form.into(),
                dt,
                sigma_q: c.sigma_q,
                sigma_dq: c.sigma_dq,
                encoder_step: c.encoder_step,
                kp,
                kd,
                ki,
                nis_bound: c.ekf_nis_bound,
                nis_window: c.ekf_nis_window,
                ..EkfConfig::default()
            },
            observer: MomentumObserverConfig {
                k_o: JointVector::from_column_slice(&c.observer_k_o),
                dt,
            },
            wrench: WrenchConfig::default(),
            tare_settle_steps: self.ms_to_steps(c.tare_settle_ms),
            tare_average_steps: self.ms_to_steps(c.tare_average_ms),
            tare_max_force_n: c.tare_max_force_n,
            tare_max_shift_n: c.tare_max_shift_n,
            impedance: ImpedanceConfig {
                mass_t: m,
                mass_r: c.impedance.mass_r,
                stiffness_r: c.impedance.stiffness_r,
                zeta_r: c.impedance.zeta_r,
                dt,
            },
            joint_reference: JointReferenceConfig {
                k_pc: c.joint.k_pc,
                damping: c.joint.dls_damping,
                k_ns: c.joint.k_ns,
                dt,
            },
            pid: PidConfig {
                kp,
                kd,
                ki,
                integral_limit: JointVector::from_column_slice(&c.joint.integral_limit),
                tau_max: JointVector::from_column_slice(&self.safety.tau_max),
                dt,
            },
            osif: OsifConfig {
                impact: ImpactParams {
                    m,
                    d: adapt.d_min,
                    lambda: c.impact.lambda,
                    dt_imp: c.impact.dt_imp,
                    q_v: c.impact.q_v,
                    q_intf: c.impact.q_intf,
                },
                impact_law: c.impact.law.into(),
                sdre: SdreParams {
                    m,
                    k_e: f.k_e,
                    u: f.u_ke_frac * f.k_e,
                    beta: f.beta,
                    q_x: f.q_x,
                    q_xdot: f.q_xdot,
                    q_intf: f.q_intf,
                    g_x: f.g_x,
                    g_intf: f.g_intf,
                    xdot_max: f.xdot_max,
                    f_ref: self.tasks.default_f_ref,
                },
                sdre_options: SdreOptions {
                    q_layout: f.q_layout.into(),
                    q_clamp: f.q_clamp,
                    ff_weight: f.ff_weight.into(),
                    kt_floor: f.kt_floor,
                    ..SdreOptions::default()
                },
                adapt,
                switching: SwitchingParams {
                    f_l1: s.f_l1,
                    f_l2: s.f_l2,
                    f_h1: s.f_h1,
                    f_h2: s.f_h2,
                    alpha_m1: s.alpha_m1,
                    alpha_m2: s.alpha_m2,
                    alpha_c1: s.alpha_c1,
                    alpha_c2: s.alpha_c2,
                    v_l1: s.v_l1,
                    v_l2: s.v_l2,
                    v_h1: s.v_h1,
                    v_h2: s.v_h2,
                    resolution: s.resolution,
                },
                fuzzy_inputs: s.fuzzy_inputs.into(),
                hysteresis: s.hysteresis,
                handoff: f.handoff.into(),
                handoff_margin: f.handoff_margin_n,
                surface_latch: f.surface_latch.into(),
                force_ramp_rate: f.force_ramp_rate,
                min_force_dwell_s: s.min_force_dwell_s,
                dt,
            },
            dt,
        }
    }

    /// The safety guard's limits (joint position limits: the Panda's).
    pub fn safety_limits(&self) -> SafetyLimits {
        let s = &self.safety;
        SafetyLimits {
            tau_max: JointVector::from_column_slice(&s.tau_max),
            dtau_max: s.dtau_max,
            q_margin: s.q_margin,
            dq_max: JointVector::from_column_slice(&s.dq_max),
            tcp_speed_max: s.tcp_speed_max,
            force_abort_n: s.force_abort_n,
            max_missed_run: self.rt.max_missed_run,
            hold_damping: JointVector::from_column_slice(&s.hold_damping),
            dt: self.rt.dt(),
            ..SafetyLimits::default()
        }
    }

    /// The accepted task parameter ranges.
    pub fn task_limits(&self) -> TaskLimits {
        let t = &self.tasks;
        TaskLimits {
            f_imp_max: t.f_imp_max,
            f_ref: t.f_ref,
            hold_s: t.hold_s,
            max_travel_m: t.max_travel_m,
            timeout_s: t.timeout_s,
            depth_m: t.depth_m,
        }
    }

    /// Milliseconds to control cycles, rounded to the nearest cycle.
    fn ms_to_steps(&self, ms: u32) -> u32 {
        let period = u64::from(self.rt.period_us.max(1));
        let steps = (u64::from(ms) * 1000 + period / 2) / period;
        u32::try_from(steps).unwrap_or(u32::MAX)
    }

    // ---- semantic validation --------------------------------------------------------------

    fn check(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        self.check_rt(cx)?;
        self.check_hal(cx)?;
        self.check_controller(cx)?;
        self.check_safety(cx)?;
        self.check_tasks(cx)?;
        let f_switch = self.check_built_controller(cx)?;
        self.check_task_forces(cx, f_switch)?;
        self.check_service(cx)?;
        Ok(())
    }

    fn check_rt(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        let rt = &self.rt;
        if let Some(cpu) = rt.cpu {
            cx.int("rt.cpu", cpu, 0, MAX_CPU - 1)?;
        }
        cx.int("rt.priority", rt.priority, 1, 99)?;
        cx.int("rt.service-priority", rt.service_priority, 0, 98)?;
        cx.int("rt.stack-kib", rt.stack_kib, STACK_KIB.0, STACK_KIB.1)?;
        cx.int("rt.period-us", rt.period_us, PERIOD_US.0, PERIOD_US.1)?;
        cx.int("rt.max-missed-run", rt.max_missed_run, 1, u32::MAX)?;
        let period_ns = u64::from(rt.period_us) * 1000;
        if !(1..period_ns).contains(&rt.timer_slack_ns) {
            return Err(cx.invalid(
                "rt.timer-slack-ns",
                rt.timer_slack_ns,
                format!("an integer in [1, {period_ns}) ns (below the period)"),
            ));
        }
        if rt.clock == ClockKind::Lockstep && self.hal.kind != HalKind::Sim {
            return Err(cx.invalid(
                "rt.clock",
                "\"lockstep\"",
                "\"auto\" or \"nanosleep\": lockstep (simulated time) needs hal.kind = \"sim\"",
            ));
        }
        Ok(())
    }

    fn check_hal(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        let hal = &self.hal;
        match hal.kind {
            HalKind::Sim => {
                if hal.scenario.as_os_str().is_empty() {
                    return Err(cx.invalid(
                        "hal.scenario",
                        "\"\"",
                        "the path of a scenario file (hal.kind = \"sim\")",
                    ));
                }
            }
            HalKind::Franka => {
                let host = hal.franka.host.trim();
                if host.is_empty() || host.chars().any(|c| c.is_whitespace() || c.is_control()) {
                    return Err(cx.invalid(
                        "hal.franka.host",
                        format!("{:?}", hal.franka.host),
                        "the robot's host name or IP address (required for hal.kind = \"franka\")",
                    ));
                }
                let f = &hal.franka;
                if !["auto", "5", "10"].contains(&f.fci_version.as_str()) {
                    return Err(cx.invalid(
                        "hal.franka.fci-version",
                        format!("{:?}", f.fci_version),
                        "\"auto\", \"5\" or \"10\"",
                    ));
                }
                if f.model.trim().is_empty() {
                    return Err(cx.invalid(
                        "hal.franka.model",
                        "\"\"",
                        "\"robot\" or the path of a URDF file",
                    ));
                }
                for (i, v) in f.tcp_offset.iter().enumerate() {
                    cx.range(&format!("hal.franka.tcp-offset[{i}]"), *v, -1.0, 1.0)?;
                }
                let set = [
                    f.lower_torque_thresholds.is_some(),
                    f.upper_torque_thresholds.is_some(),
                    f.lower_force_thresholds.is_some(),
                    f.upper_force_thresholds.is_some(),
                ];
                if set.iter().any(|&b| b) && !set.iter().all(|&b| b) {
                    return Err(cx.invalid(
                        "hal.franka.lower-torque-thresholds",
                        "(some thresholds set)",
                        "all four threshold keys (lower/upper torque and force) or none",
                    ));
                }
                let pairs: [(&str, &[f64], &[f64]); 2] = [
                    (
                        "torque",
                        f.lower_torque_thresholds
                            .as_ref()
                            .map_or(&[][..], |a| &a[..]),
                        f.upper_torque_thresholds
                            .as_ref()
                            .map_or(&[][..], |a| &a[..]),
                    ),
                    (
                        "force",
                        f.lower_force_thresholds
                            .as_ref()
                            .map_or(&[][..], |a| &a[..]),
                        f.upper_force_thresholds
                            .as_ref()
                            .map_or(&[][..], |a| &a[..]),
                    ),
                ];
                for (what, lo, up) in pairs {
                    for (i, (l, u)) in lo.iter().zip(up.iter()).enumerate() {
                        let key = format!("hal.franka.lower-{what}-thresholds[{i}]");
                        cx.non_negative(&key, *l)?;
                        if !(u.is_finite() && u >= l) {
                            return Err(cx.invalid(
                                &format!("hal.franka.upper-{what}-thresholds[{i}]"),
                                u,
                                format!("a finite value >= the lower threshold {l}"),
                            ));
                        }
                    }
                }
                cx.range("hal.franka.load-mass", f.load_mass, 0.0, 10.0)?;
                for (i, v) in f.load_com.iter().enumerate() {
                    cx.range(&format!("hal.franka.load-com[{i}]"), *v, -1.0, 1.0)?;
                }
                for (i, v) in f.load_inertia.iter().enumerate() {
                    if !v.is_finite() {
                        return Err(cx.invalid(
                            &format!("hal.franka.load-inertia[{i}]"),
                            v,
                            "a finite number",
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    fn check_controller(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        let c = &self.controller;
        let dt = self.rt.dt();
        cx.positive("controller.sigma-q", c.sigma_q)?;
        cx.positive("controller.sigma-dq", c.sigma_dq)?;
        cx.non_negative("controller.encoder-step", c.encoder_step)?;
        cx.positive("controller.ekf-nis-bound", c.ekf_nis_bound)?;
        cx.range("controller.ekf-nis-window", c.ekf_nis_window, 1.0, 1e9)?;
        for (i, &k) in c.observer_k_o.iter().enumerate() {
            let key = format!("controller.observer-k-o[{i}]");
            cx.positive(&key, k)?;
            if k * dt >= 2.0 {
                return Err(cx.invalid(
                    &key,
                    k,
                    format!("K_o < {} 1/s (K_o dt < 2, else unstable)", 2.0 / dt),
                ));
            }
        }
        if self.ms_to_steps(c.tare_average_ms) == 0 {
            return Err(cx.invalid(
                "controller.tare-average-ms",
                c.tare_average_ms,
                "at least one control period",
            ));
        }
        for (key, v) in [
            ("controller.tare-max-force-n", c.tare_max_force_n),
            ("controller.tare-max-shift-n", c.tare_max_shift_n),
        ] {
            // NaN is refused; inf is allowed (it disables the check).
            if v.is_nan() || v <= 0.0 {
                return Err(cx.invalid(key, v, "a number > 0 (inf disables the check)"));
            }
        }

        let i = &c.impedance;
        cx.range("controller.impedance.mass-t", i.mass_t, MASS.0, MASS.1)?;
        cx.range("controller.impedance.mass-r", i.mass_r, MASS.0, MASS.1)?;
        cx.non_negative("controller.impedance.stiffness-r", i.stiffness_r)?;
        cx.non_negative("controller.impedance.zeta-r", i.zeta_r)?;

        let j = &c.joint;
        cx.each("controller.joint.k-pc", &j.k_pc, Sign::NonNegative)?;
        cx.positive("controller.joint.dls-damping", j.dls_damping)?;
        cx.non_negative("controller.joint.k-ns", j.k_ns)?;
        cx.each("controller.joint.kp", &j.kp, Sign::NonNegative)?;
        cx.each("controller.joint.kd", &j.kd, Sign::NonNegative)?;
        cx.each("controller.joint.ki", &j.ki, Sign::NonNegative)?;
        cx.each(
            "controller.joint.integral-limit",
            &j.integral_limit,
            Sign::NonNegative,
        )?;

        let s = &c.switching;
        let p = "controller.switching";
        cx.non_negative(&format!("{p}.f-l1"), s.f_l1)?;
        cx.ordered(p, &[("f-l1", s.f_l1), ("f-l2", s.f_l2), ("f-h1", s.f_h1)])?;
        cx.ordered(p, &[("f-h1", s.f_h1), ("f-h2", s.f_h2)])?;
        if s.f_h2 <= s.f_l1 {
            return Err(cx.invalid(&format!("{p}.f-h2"), s.f_h2, "> f-l1 (a force range)"));
        }
        for (k, v) in [
            ("alpha-m1", s.alpha_m1),
            ("alpha-m2", s.alpha_m2),
            ("alpha-c1", s.alpha_c1),
            ("alpha-c2", s.alpha_c2),
        ] {
            cx.range(&format!("{p}.{k}"), v, 0.0, 1.0)?;
        }
        cx.strictly_ordered(p, ("alpha-m1", s.alpha_m1), ("alpha-m2", s.alpha_m2))?;
        cx.strictly_ordered(p, ("alpha-c1", s.alpha_c1), ("alpha-c2", s.alpha_c2))?;
        cx.non_negative(&format!("{p}.v-l1"), s.v_l1)?;
        cx.ordered(p, &[("v-l1", s.v_l1), ("v-l2", s.v_l2), ("v-h1", s.v_h1)])?;
        cx.ordered(p, &[("v-h1", s.v_h1), ("v-h2", s.v_h2)])?;
        if s.v_h2 <= s.v_l1 {
            return Err(cx.invalid(&format!("{p}.v-h2"), s.v_h2, "> v-l1 (a velocity range)"));
        }
        let max_res = RESOLUTION.1.min(MAX_RESOLUTION);
        cx.int(
            &format!("{p}.resolution"),
            s.resolution,
            RESOLUTION.0,
            max_res,
        )?;
        let h = s.hysteresis;
        if !(h.is_finite() && (0.0..1.0).contains(&h)) {
            return Err(cx.invalid(&format!("{p}.hysteresis"), h, "a number in [0, 1)"));
        }
        cx.non_negative(&format!("{p}.min-force-dwell-s"), s.min_force_dwell_s)?;

        let m = &c.impact;
        cx.range("controller.impact.lambda", m.lambda, 0.0, 1.0)?;
        cx.positive("controller.impact.dt-imp", m.dt_imp)?;
        cx.non_negative("controller.impact.q-v", m.q_v)?;
        cx.non_negative("controller.impact.q-intf", m.q_intf)?;

        let f = &c.force;
        let p = "controller.force";
        cx.positive(&format!("{p}.k-e"), f.k_e)?;
        for (k, v) in [
            ("u-ke-frac", f.u_ke_frac),
            ("beta", f.beta),
            ("q-x", f.q_x),
            ("q-xdot", f.q_xdot),
            ("q-intf", f.q_intf),
            ("g-x", f.g_x),
            ("g-intf", f.g_intf),
            ("kt-floor", f.kt_floor),
            ("handoff-margin-n", f.handoff_margin_n),
            ("force-ramp-rate", f.force_ramp_rate),
        ] {
            cx.non_negative(&format!("{p}.{k}"), v)?;
        }
        cx.positive(&format!("{p}.xdot-max"), f.xdot_max)?;
        let u = f.u_ke_frac * f.k_e;
        if !u.is_finite() {
            return Err(cx.invalid(
                &format!("{p}.u-ke-frac"),
                f.u_ke_frac,
                "a fraction whose U = u-ke-frac * k-e is finite",
            ));
        }

        let a = &c.adapt;
        let p = "controller.adapt";
        cx.range(&format!("{p}.alpha-min"), a.alpha_min, 0.0, 1.0)?;
        cx.range(&format!("{p}.alpha-max"), a.alpha_max, 0.0, 1.0)?;
        cx.strictly_ordered(p, ("alpha-min", a.alpha_min), ("alpha-max", a.alpha_max))?;
        cx.non_negative(&format!("{p}.k-min"), a.k_min)?;
        cx.non_negative(&format!("{p}.k-max"), a.k_max)?;
        cx.ordered(p, &[("k-min", a.k_min), ("k-max", a.k_max)])?;
        cx.positive(&format!("{p}.d-min"), a.d_min)?;
        cx.positive(&format!("{p}.d-max"), a.d_max)?;
        cx.ordered(p, &[("d-min", a.d_min), ("d-max", a.d_max)])?;
        Ok(())
    }

    /// Builds the control-crate blocks whose constructors need no robot model and runs their
    /// own validators; returns the switching force (where α first exceeds α_min), N. (The
    /// range checks above refuse everything these know of; this is the backstop for what
    /// only a design finds, e.g. a Riccati solution that does not stabilise.)
    fn check_built_controller(&self, cx: &Ctx<'_>) -> Result<f64, ConfigError> {
        let cc = self.controller_config();
        let rejected = |key: String, what: &dyn fmt::Display| {
            let value = cx.value_text(&key);
            cx.invalid(
                &key,
                value,
                format!("a value the controller accepts ({what})"),
            )
        };
        cc.ekf
            .validate()
            .map_err(|e| rejected("controller".into(), &e))?;
        let axis = OsifAxis::new(cc.osif).map_err(|e| {
            let key = match e {
                // No parameter is named: blame the first design input in the file.
                OsifConfigError::Impact(osif_control::impact::ImpactError::NotStabilizing) => {
                    IMPACT_DESIGN_KEYS
                        .iter()
                        .copied()
                        .find(|k| cx.present(k))
                        .unwrap_or("controller.impact")
                        .to_owned()
                }
                OsifConfigError::NoSwitch | OsifConfigError::Fuzzy(_) => SWITCHING_FORCE_KEYS
                    .iter()
                    .copied()
                    .find(|k| cx.present(k))
                    .unwrap_or("controller.switching")
                    .to_owned(),
                _ => osif_error_key(&e),
            };
            rejected(key, &e)
        })?;
        JointPid::new(cc.pid).map_err(|e| rejected("controller.joint".into(), &e))?;
        JointReference::new(cc.joint_reference, &JointVector::zeros())
            .map_err(|e| rejected("controller.joint".into(), &e))?;
        CartesianImpedance::new(
            cc.impedance,
            &nalgebra::Vector3::zeros(),
            &nalgebra::Rotation3::identity(),
        )
        .map_err(|e| rejected("controller.impedance".into(), &e))?;
        WrenchEstimator::new(cc.wrench).map_err(|e| rejected("controller".into(), &e))?;
        WrenchTare::new(cc.tare_settle_steps, cc.tare_average_steps)
            .map_err(|e| rejected("controller.tare-average-ms".into(), &e))?
            .with_limits(TareLimits {
                max_force_n: cc.tare_max_force_n,
                max_shift_n: cc.tare_max_shift_n,
            })
            .map_err(|e| {
                let key = match e {
                    WrenchConfigError::NotPositiveLimit("tare_max_shift_n") => {
                        "controller.tare-max-shift-n"
                    }
                    _ => "controller.tare-max-force-n",
                };
                rejected(key.into(), &e)
            })?;
        Ok(axis.switching_force())
    }

    fn check_safety(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        let s = &self.safety;
        cx.each("safety.tau-max", &s.tau_max, Sign::Positive)?;
        cx.positive("safety.dtau-max", s.dtau_max)?;
        cx.non_negative("safety.q-margin", s.q_margin)?;
        cx.each("safety.dq-max", &s.dq_max, Sign::Positive)?;
        cx.positive("safety.tcp-speed-max", s.tcp_speed_max)?;
        cx.positive("safety.force-abort-n", s.force_abort_n)?;
        cx.each("safety.hold-damping", &s.hold_damping, Sign::Positive)?;
        Guard::new(self.safety_limits()).map_err(|e| {
            cx.invalid(
                "safety.q-margin",
                s.q_margin,
                format!("limits the guard accepts: {e}"),
            )
        })?;
        Ok(())
    }

    fn check_tasks(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        let t = &self.tasks;
        let ranges = [
            ("f-imp-max", t.f_imp_max, t.default_f_imp_max),
            ("f-ref", t.f_ref, t.default_f_ref),
            ("hold-s", t.hold_s, t.default_hold_s),
            ("max-travel-m", t.max_travel_m, t.default_max_travel_m),
            ("timeout-s", t.timeout_s, t.default_timeout_s),
            ("depth-m", t.depth_m, t.default_depth_m),
        ];
        for (k, [lo, hi], default) in ranges {
            let key = format!("tasks.{k}");
            if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo <= hi) {
                return Err(cx.invalid(
                    &key,
                    format!("[{lo}, {hi}]"),
                    "[min, max] with 0 <= min <= max, both finite",
                ));
            }
            let dkey = format!("tasks.default-{k}");
            if !(default.is_finite() && default >= lo && default <= hi) {
                return Err(cx.invalid(
                    &dkey,
                    default,
                    format!("a number within tasks.{k} = [{lo}, {hi}]"),
                ));
            }
        }
        for (k, [lo, _]) in [
            ("f-imp-max", t.f_imp_max),
            ("max-travel-m", t.max_travel_m),
            ("timeout-s", t.timeout_s),
            ("depth-m", t.depth_m),
        ] {
            if lo <= 0.0 {
                return Err(cx.invalid(&format!("tasks.{k}"), lo, "a minimum > 0"));
            }
        }
        let limits = self.task_limits();
        for kind in [TaskKind::Probe, TaskKind::Assemble] {
            t.default_task(kind).validate(&limits).map_err(|e| {
                cx.invalid("tasks", kind.as_str(), format!("valid default tasks: {e}"))
            })?;
        }
        Ok(())
    }

    /// The force ranges against the switching force and the abort limit.
    fn check_task_forces(&self, cx: &Ctx<'_>, f_switch: f64) -> Result<(), ConfigError> {
        let t = &self.tasks;
        let abort = self.safety.force_abort_n;
        if t.f_ref[0] <= f_switch {
            // Blame a key of the file: the range, else what moved the switching force.
            let moved = SWITCHING_FORCE_KEYS.iter().copied().find(|k| cx.present(k));
            return Err(match moved {
                Some(key) if !cx.present("tasks.f-ref") => cx.invalid(
                    key,
                    cx.value_text(key),
                    format!(
                        "a value whose switching force ({f_switch:.4} N) is below the minimum \
                         of tasks.f-ref = {} N",
                        t.f_ref[0]
                    ),
                ),
                _ => cx.invalid(
                    "tasks.f-ref",
                    format!("[{}, {}]", t.f_ref[0], t.f_ref[1]),
                    format!(
                        "a minimum above the switching force {f_switch:.4} N (else force mode \
                         is never entered)"
                    ),
                ),
            });
        }
        for (k, hi) in [("f-ref", t.f_ref[1]), ("f-imp-max", t.f_imp_max[1])] {
            if hi > abort {
                let key = format!("tasks.{k}");
                if !cx.present(&key) && cx.present("safety.force-abort-n") {
                    return Err(cx.invalid(
                        "safety.force-abort-n",
                        abort,
                        format!("a limit >= the maximum of {key} = {hi} N"),
                    ));
                }
                return Err(cx.invalid(
                    &key,
                    format!("[.., {hi}]"),
                    format!("a maximum <= safety.force-abort-n = {abort} N"),
                ));
            }
        }
        Ok(())
    }

    fn check_service(&self, cx: &Ctx<'_>) -> Result<(), ConfigError> {
        cx.int(
            "lease.timeout-ms",
            self.lease.timeout_ms,
            LEASE_MS.0,
            LEASE_MS.1,
        )?;
        let rate = 1_000_000 / self.rt.period_us.max(1);
        cx.int("ipc.state-event-hz", self.ipc.state_event_hz, 1, rate)?;
        let name = &self.ipc.node_name;
        let max = iceoryx2::prelude::NodeName::max_len();
        let printable = name.chars().all(|c| c.is_ascii_graphic());
        if name.is_empty()
            || name.len() > max
            || !printable
            || iceoryx2::prelude::NodeName::new(name).is_err()
        {
            return Err(cx.invalid(
                "ipc.node-name",
                format!("{name:?}"),
                format!("a non-empty name of printable ASCII, at most {max} bytes"),
            ));
        }
        Ok(())
    }
}

/// The configuration key behind a control-crate parameter name.
fn param_key(name: &str) -> Option<&'static str> {
    Some(match name {
        "m" => "controller.impedance.mass-t",
        "d" => "controller.adapt.d-min",
        "lambda" => "controller.impact.lambda",
        "dt_imp" => "controller.impact.dt-imp",
        "q_v" => "controller.impact.q-v",
        "k_e" => "controller.force.k-e",
        "u" => "controller.force.u-ke-frac",
        "beta" => "controller.force.beta",
        "q_x" => "controller.force.q-x",
        "q_xdot" => "controller.force.q-xdot",
        "g_x" => "controller.force.g-x",
        "g_intf" => "controller.force.g-intf",
        "xdot_max" => "controller.force.xdot-max",
        "f_ref" | "sdre.f_ref" => "tasks.default-f-ref",
        "kt_floor" => "controller.force.kt-floor",
        "alpha_min" => "controller.adapt.alpha-min",
        "alpha_max" => "controller.adapt.alpha-max",
        "dt" => "rt.period-us",
        "hysteresis" => "controller.switching.hysteresis",
        "min_force_dwell_s" => "controller.switching.min-force-dwell-s",
        "force_ramp_rate" => "controller.force.force-ramp-rate",
        "handoff_margin" => "controller.force.handoff-margin-n",
        _ => return None,
    })
}

/// The most specific key an [`OsifConfigError`] is about.
fn osif_error_key(e: &OsifConfigError) -> String {
    use osif_control::adapt::AdaptError as A;
    use osif_control::force::SdreError as S;
    use osif_control::impact::ImpactError as I;
    let named =
        |table: &str, name: &str| param_key(name).map_or_else(|| table.to_owned(), str::to_owned);
    match e {
        OsifConfigError::Impact(I::NonFinite(n) | I::NonPositive(n) | I::OutOfRange(n)) => {
            // `q_intf` exists in both laws.
            if *n == "q_intf" {
                "controller.impact.q-intf".into()
            } else {
                named("controller.impact", n)
            }
        }
        OsifConfigError::Impact(I::NotStabilizing) => "controller.impact".into(),
        OsifConfigError::Sdre(S::NonFinite(n) | S::NonPositive(n) | S::Negative(n)) => {
            if *n == "q_intf" {
                "controller.force.q-intf".into()
            } else {
                named("controller.force", n)
            }
        }
        OsifConfigError::Adapt(A::NonFinite(n) | A::BadBounds(n)) => named("controller.adapt", n),
        OsifConfigError::Adapt(A::EmptyAlphaRange { .. }) => "controller.adapt.alpha-max".into(),
        OsifConfigError::Adapt(A::BadHysteresis(_)) => "controller.switching.hysteresis".into(),
        OsifConfigError::OutOfRange(n) => named("controller", n),
        OsifConfigError::Fuzzy(_) | OsifConfigError::NoSwitch => "controller.switching".into(),
        OsifConfigError::Inconsistent(_) => "controller".into(),
    }
}

// =============================================================================================
// Locating keys
// =============================================================================================

/// 1-based line and column of a byte offset.
fn line_col(text: &str, pos: usize) -> (usize, usize) {
    let pos = pos.min(text.len());
    let before = text.get(..pos).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before.get(start..).map_or(0, |s| s.chars().count()) + 1;
    (line, column)
}

fn overlaps(span: &std::ops::Range<usize>, target: &std::ops::Range<usize>) -> bool {
    span.start <= target.start && target.start < span.end.max(span.start + 1)
}

/// The dotted path of the deepest key whose key or value span holds the start of `target`.
fn key_at(doc: &DeTable<'_>, target: &std::ops::Range<usize>) -> Option<String> {
    fn walk(
        table: &DeTable<'_>,
        target: &std::ops::Range<usize>,
        path: &mut Vec<String>,
        best: &mut Option<Vec<String>>,
    ) {
        for (k, v) in table.iter() {
            path.push(k.get_ref().to_string());
            visit(v, target, path, best, overlaps(&k.span(), target));
            path.pop();
        }
    }
    fn visit(
        v: &Spanned<DeValue<'_>>,
        target: &std::ops::Range<usize>,
        path: &mut Vec<String>,
        best: &mut Option<Vec<String>>,
        on_key: bool,
    ) {
        if (on_key || overlaps(&v.span(), target))
            && best.as_ref().is_none_or(|b| b.len() <= path.len())
        {
            *best = Some(path.clone());
        }
        match v.get_ref() {
            DeValue::Table(t) => walk(t, target, path, best),
            DeValue::Array(a) => {
                for (i, item) in a.iter().enumerate() {
                    if let Some(last) = path.last_mut() {
                        let base = last.clone();
                        *last = format!("{base}[{i}]");
                        visit(item, target, path, best, false);
                        if let Some(last) = path.last_mut() {
                            *last = base;
                        }
                    }
                }
            }
            _ => {}
        }
    }
    let mut best = None;
    walk(doc, target, &mut Vec::new(), &mut best);
    best.map(|p| p.join("."))
}

/// The span of a dotted key (array indices ignored), or of its deepest ancestor in the file.
fn key_span(doc: &DeTable<'_>, key: &str) -> Option<std::ops::Range<usize>> {
    let mut table = doc;
    let mut found = None;
    for part in key.split('.') {
        let name = part.split('[').next().unwrap_or(part);
        let (k, v) = table.iter().find(|(k, _)| k.get_ref().as_ref() == name)?;
        found = Some(k.span());
        match v.get_ref() {
            DeValue::Table(t) => table = t,
            _ => break,
        }
    }
    found
}

/// The validation context: the origin and, for text, the parsed document (for lines).
struct Ctx<'a> {
    origin: &'a str,
    text: &'a str,
    doc: Option<&'a DeTable<'a>>,
}

#[derive(Clone, Copy)]
enum Sign {
    Positive,
    NonNegative,
}

impl Ctx<'_> {
    /// The value of a key as written in the file, else a placeholder.
    fn value_text(&self, key: &str) -> String {
        let found = self.doc.and_then(|doc| {
            let mut table = doc;
            let mut value = None;
            for part in key.split('.') {
                let (_, v) = table.iter().find(|(k, _)| k.get_ref().as_ref() == part)?;
                value = Some(v);
                if let DeValue::Table(t) = v.get_ref() {
                    table = t;
                }
            }
            value.and_then(|v| match v.get_ref() {
                DeValue::Table(_) => None,
                _ => self.text.get(v.span()).map(str::to_owned),
            })
        });
        found.unwrap_or_else(|| "(default)".to_owned())
    }

    fn line_of(&self, key: &str) -> Option<usize> {
        let doc = self.doc?;
        // The key itself, else its deepest ancestor present in the file.
        let mut k = key;
        loop {
            if let Some(span) = key_span(doc, k) {
                return Some(line_col(self.text, span.start).0);
            }
            k = &k[..k.rfind('.')?];
        }
    }

    fn invalid(
        &self,
        key: &str,
        value: impl fmt::Display,
        expected: impl Into<String>,
    ) -> ConfigError {
        ConfigError::Invalid {
            file: self.origin.to_owned(),
            key: key.to_owned(),
            line: self.line_of(key),
            value: value.to_string(),
            expected: expected.into(),
        }
    }

    fn positive(&self, key: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(key, v, "a finite number > 0"))
        }
    }

    fn non_negative(&self, key: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(self.invalid(key, v, "a finite number >= 0"))
        }
    }

    fn range(&self, key: &str, v: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v >= lo && v <= hi {
            Ok(())
        } else {
            Err(self.invalid(key, v, format!("a number in [{lo}, {hi}]")))
        }
    }

    fn int<T: PartialOrd + fmt::Display>(
        &self,
        key: &str,
        v: T,
        lo: T,
        hi: T,
    ) -> Result<(), ConfigError> {
        if v >= lo && v <= hi {
            Ok(())
        } else {
            Err(self.invalid(key, &v, format!("an integer in [{lo}, {hi}]")))
        }
    }

    fn each(&self, key: &str, v: &[f64], sign: Sign) -> Result<(), ConfigError> {
        for (i, &x) in v.iter().enumerate() {
            let k = format!("{key}[{i}]");
            match sign {
                Sign::Positive => self.positive(&k, x)?,
                Sign::NonNegative => self.non_negative(&k, x)?,
            }
        }
        Ok(())
    }

    /// Whether the exact key is written in the file.
    fn present(&self, key: &str) -> bool {
        self.doc.is_some_and(|doc| {
            key_span(doc, key).is_some_and(|span| {
                // `key_span` falls back to an ancestor; compare the key text itself.
                let last = key.rsplit('.').next().unwrap_or(key);
                self.text
                    .get(span)
                    .is_some_and(|t| t.trim_matches('"') == last)
            })
        })
    }

    /// Blames the upper key of a violated order, unless only the lower one is in the file.
    fn order_error(
        &self,
        table: &str,
        (ka, a): (&str, f64),
        (kb, b): (&str, f64),
        strict: bool,
    ) -> ConfigError {
        let (lo, hi) = (format!("{table}.{ka}"), format!("{table}.{kb}"));
        let op = if strict { ">" } else { ">=" };
        let op_rev = if strict { "<" } else { "<=" };
        if self.present(&lo) && !self.present(&hi) {
            self.invalid(&lo, a, format!("a finite number {op_rev} {kb} = {b}"))
        } else {
            self.invalid(&hi, b, format!("a finite number {op} {ka} = {a}"))
        }
    }

    /// `a <= b <= ...` within one table.
    fn ordered(&self, table: &str, v: &[(&str, f64)]) -> Result<(), ConfigError> {
        for w in v.windows(2) {
            if let [a, b] = w
                && !(a.1.is_finite() && b.1.is_finite() && a.1 <= b.1)
            {
                return Err(self.order_error(table, *a, *b, false));
            }
        }
        Ok(())
    }

    fn strictly_ordered(
        &self,
        table: &str,
        a: (&str, f64),
        b: (&str, f64),
    ) -> Result<(), ConfigError> {
        if a.1.is_finite() && b.1.is_finite() && a.1 < b.1 {
            Ok(())
        } else {
            Err(self.order_error(table, a, b, true))
        }
    }
}
