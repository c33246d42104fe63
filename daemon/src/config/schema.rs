//! The schema: the tree of tables the file is read into. The controller's tables, the safety
//! guard's and the task limits are the control crate's own parameter types (their keys, their
//! defaults and their checks live there); the RT thread, the HAL, the lease, the services and
//! logging are the daemon's own, defined here.

use osif_control::controller::ControllerConfig;
use osif_control::safety::SafetyLimits;
use osif_control::task::TaskLimits;
use osif_hal::DOF;
use serde::Deserialize;
use std::path::PathBuf;
use std::time::Duration;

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

/// The whole file. `Default` is an empty file: the spec's parameters, the simulated Panda.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct DaemonConfig {
    /// `[rt]`: the real-time thread.
    pub rt: RtConfig,
    /// `[hal]`: which robot.
    pub hal: HalConfig,
    /// `[controller]`: the OSIF controller, as the file gives it (the controller runs it
    /// resolved: [`DaemonConfig::controller_config`]).
    pub controller: ControllerConfig,
    /// `[safety]`: the guard's limits, as the file gives them (the guard runs them resolved:
    /// [`DaemonConfig::safety_limits`]).
    pub safety: SafetyLimits,
    /// `[tasks]`: accepted task parameter ranges and the defaults the daemon reports.
    pub tasks: TaskLimits,
    /// `[motion]`: the limits of `osif move`, its contact threshold and interpolation rule.
    pub motion: osif_control::motion::MotionConfig,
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
    /// CPU the RT thread is pinned to (0-based); absent = the last isolated core
    /// (`isolcpus=`) if the kernel isolates any, else the last core osifd may run on.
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
    /// Keep osifd's non-RT threads (service, state publisher, signal watcher, logging) off the
    /// RT thread's core, on every other online core (`docs/rt-tuning.md` has the measurements).
    pub isolate_non_rt: bool,
    /// Wake this many µs before each deadline and spin on the clock up to it (0 = sleep to the
    /// deadline), 0..=1000; the loop uses at most half the period. Costs that much CPU per
    /// cycle on the RT core. 200: the cycle then starts within ~1 µs of its deadline unless
    /// the early wake-up itself is more than 200 µs late (its p99 was 43-189 µs on the
    /// development VM, so 100 left the p99 to chance; `docs/rt-tuning.md`). Only for the
    /// daemon's own clock (`nanosleep` pacing): a robot's packets pace without it.
    pub spin_us: u32,
    /// With `spin-us` > 0: before spinning, prefetch the RT cycle's own memory (its state, the
    /// controller's and the HAL's inline data) into the caches.
    pub warm_cache: bool,
    /// With `spin-us` > 0: before spinning, run a dry pass of the next cycle's heaviest pure
    /// computations, discarded (one EKF step on a scratch copy, the controller's kinematics,
    /// Jacobian, RNEA and mass matrix at the last measured state, and the simulated Panda's
    /// model), so that the cycle meets that code warm (`docs/rt-tuning.md`: the in-loop compute
    /// median 13 → 11 µs loaded, 10 → 9 µs idle, tight loop 8). Takes ~3.5 µs of the margin,
    /// and runs only with 20 µs of it left.
    pub warm_compute: bool,
    /// While osifd runs, hold `/dev/cpu_dma_latency` at this value, µs (0 = idle cores poll
    /// instead of halting, as cyclictest does by default); absent = the kernel's default.
    /// Needs root; refused: a warning.
    pub cpu_dma_latency_us: Option<u32>,
    /// While osifd runs, the RT core polls when idle instead of halting (its per-CPU PM QoS
    /// resume latency set to "n/a", restored at exit): the RT core only, unlike
    /// `cpu-dma-latency-us`. Needs root; refused: a warning.
    pub idle_poll: bool,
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
            isolate_non_rt: false,
            spin_us: 200,
            warm_cache: false,
            warm_compute: true,
            cpu_dma_latency_us: None,
            idle_poll: false,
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
    /// Scenario of the simulated world (`sim` only): a scenario file (a relative path is
    /// relative to the daemon's working directory) or a built-in name (`probe-10n`).
    pub scenario: PathBuf,
    /// `[hal.franka]`: the real Panda (`franka` only).
    pub franka: FrankaConfig,
}

impl Default for HalConfig {
    fn default() -> Self {
        Self {
            kind: HalKind::Sim,
            scenario: PathBuf::from("probe-10n"),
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
