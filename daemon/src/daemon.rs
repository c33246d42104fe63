//! Setup glue, one short linear path (architecture.md): config → HAL, model, controller,
//! guard, cycle → the state publisher thread → the RT thread (OS setup, loop) → the service
//! thread (this one) → shutdown. Nothing here runs per cycle.

use crate::config::{ClockKind, DaemonConfig, HalKind, RealtimePolicy};
use crate::svc::{self, Service, SvcSettings};
use osif_control::controller::Controller;
use osif_control::safety::Guard;
use osif_franka::FrankaHal;
use osif_hal::Hal;
use osif_msgs::ipc::{self, access};
use osif_rt::thread::{RtThreadConfig, spawn_publisher, spawn_rt_thread};
use osif_rt::{Cycle, LoopPacing, Realtime, RtSettings, channels};
use osif_sim::{ScenarioError, SimHal, SimPacing, scenario::Scenario};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// Run-time options beside the config file.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Service name prefix (tests run isolated daemons).
    pub prefix: String,
    /// Lockstep speed factor (1 = real time; 0 = as fast as the CPU allows).
    pub speed: f64,
    /// Stop after this many cycles (tests, benchmarks).
    pub max_cycles: Option<u64>,
    /// Write the RT loop's timing (`osif_rt::timing::TimingStats::report`) here when it ends
    /// (the `jitter` benchmark measures the real osifd process this way).
    pub timing_report: Option<std::path::PathBuf>,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            prefix: String::new(),
            speed: 1.0,
            max_cycles: None,
            timing_report: None,
        }
    }
}

/// Why the daemon could not start or stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error("scenario: {0}")]
    Scenario(String),
    #[error("HAL: {0}")]
    Hal(String),
    #[error("controller: {0}")]
    Controller(#[from] osif_control::controller::ControllerConfigError),
    #[error("safety: {0}")]
    Safety(String),
    #[error(transparent)]
    Access(#[from] access::AccessError),
    #[error(transparent)]
    Rt(#[from] osif_rt::thread::RtStartError),
    #[error(transparent)]
    Ipc(#[from] ipc::IpcError),
    #[error(transparent)]
    Svc(#[from] svc::SvcError),
    #[error("the RT thread: {0}")]
    Thread(String),
    #[error("{0}")]
    Unsupported(String),
}

/// A random-enough instance id (clients detect a restarted daemon by its change).
pub fn instance_id() -> u64 {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    (t ^ (u64::from(std::process::id()) << 32)).wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1
}

/// `[rt] isolate-non-rt`: keeps the calling thread, and every thread it starts afterwards
/// (they inherit its affinity), off the RT thread's core. The RT core is resolved first
/// (`rt.cpu`, else the last core the process may use, written into `cfg.rt.cpu`): once this
/// thread's affinity leaves it out, the RT thread, which inherits that affinity, could no
/// longer find it as "the last core". The RT thread pins itself to it in its own setup. `None`
/// when not asked for, else whether the kernel accepted it. Setup; call it before the non-RT
/// threads are spawned (osifd's `main` does, before its signal watcher; [`run`] does again,
/// harmlessly).
pub fn place_non_rt_threads(cfg: &mut DaemonConfig) -> Option<bool> {
    if !cfg.rt.isolate_non_rt {
        return None;
    }
    let rt_core = cfg.rt.cpu.or_else(osif_rt::default_rt_core)?;
    cfg.rt.cpu = Some(rt_core);
    Some(osif_rt::keep_off_core(rt_core))
}

/// `[rt] cpu-dma-latency-us`: the PM QoS request, held while the returned file is open (the
/// kernel drops it on close). `None` when not asked for; a refusal is logged, never fatal.
fn hold_cpu_dma_latency(cfg: &DaemonConfig) -> Option<std::fs::File> {
    use std::io::Write;
    let us = cfg.rt.cpu_dma_latency_us?;
    let opened = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .and_then(|mut f| {
            // The device takes a binary s32 (a text "0x…" form exists too).
            f.write_all(&(us.min(i32::MAX as u32) as i32).to_ne_bytes())?;
            Ok(f)
        });
    match opened {
        Ok(f) => {
            tracing::info!(us, "holding /dev/cpu_dma_latency");
            Some(f)
        }
        Err(e) => {
            tracing::warn!("rt.cpu-dma-latency-us: /dev/cpu_dma_latency: {e} (not held)");
            None
        }
    }
}

/// `[rt] idle-poll`: the RT core's PM QoS resume latency held at "n/a" (the cpuidle governor
/// then polls instead of halting on that core only), the previous value put back on drop.
struct IdlePoll {
    path: std::path::PathBuf,
    previous: String,
}

impl IdlePoll {
    fn hold(cfg: &DaemonConfig) -> Option<Self> {
        if !cfg.rt.idle_poll {
            return None;
        }
        let cpu = cfg.rt.cpu.or_else(osif_rt::default_rt_core)?;
        let path = std::path::PathBuf::from(format!(
            "/sys/devices/system/cpu/cpu{cpu}/power/pm_qos_resume_latency_us"
        ));
        let held = std::fs::read_to_string(&path).and_then(|previous| {
            std::fs::write(&path, "n/a")?;
            Ok(previous.trim().to_string())
        });
        match held {
            Ok(previous) => {
                tracing::info!(cpu, "rt.idle-poll: the RT core polls when idle");
                Some(Self { path, previous })
            }
            Err(e) => {
                tracing::warn!("rt.idle-poll: {}: {e} (the core may halt)", path.display());
                None
            }
        }
    }
}

impl Drop for IdlePoll {
    fn drop(&mut self) {
        let _ = std::fs::write(&self.path, &self.previous);
    }
}

/// Builds everything from the config and runs until `stop` is set (or `max_cycles`).
pub fn run(
    cfg: &DaemonConfig,
    opts: &RunOptions,
    stop: Arc<AtomicBool>,
) -> Result<(), DaemonError> {
    let mut cfg = cfg.clone();
    if place_non_rt_threads(&mut cfg) == Some(false) {
        tracing::warn!("rt.isolate-non-rt: no other core to move the non-RT threads to");
    }
    match cfg.hal.kind {
        HalKind::Sim => run_sim(&cfg, opts, stop),
        HalKind::Franka => run_franka(&cfg, opts, stop),
    }
}

/// The RT side of osifd on the simulated Panda, as built from a config by [`sim_setup`].
#[derive(Debug)]
pub struct SimSetup<H: Hal> {
    /// The cycle: the scenario's HAL, the config's controller and safety guard.
    pub cycle: Cycle<H>,
    /// The loop pacing `rt.clock` asks for (lockstep at the given speed, else nanosleep).
    pub pacing: LoopPacing,
    /// This run's instance id (in every state message).
    pub instance_id: u64,
}

/// Builds osifd's simulated-Panda cycle from `cfg` (its scenario, `controller_config()`,
/// `safety_limits()`, `rt.clock` and `rt.period_us`; `speed` is the lockstep speed factor).
/// osifd runs exactly this, and the benchmarks measure it. Setup only.
pub fn sim_setup(cfg: &DaemonConfig, speed: f64) -> Result<SimSetup<SimHal>, DaemonError> {
    sim_setup_with(cfg, speed, |sim| sim)
}

/// [`sim_setup`] with the simulated HAL wrapped by `wrap` after its initial read (a benchmark's
/// pass-through instrument; the controller is built from the unwrapped HAL's capabilities,
/// model and initial state).
pub fn sim_setup_with<H: Hal>(
    cfg: &DaemonConfig,
    speed: f64,
    wrap: impl FnOnce(SimHal) -> H,
) -> Result<SimSetup<H>, DaemonError> {
    let scenario = Scenario::load(&cfg.hal.scenario).map_err(|e| match e {
        // These name the scenario themselves.
        ScenarioError::NotFound { .. } | ScenarioError::Io { .. } => {
            DaemonError::Scenario(e.to_string())
        }
        e => DaemonError::Scenario(format!("{}: {e}", cfg.hal.scenario.display())),
    })?;
    let (sim_pacing, pacing) = match cfg.rt.clock {
        ClockKind::Lockstep => (
            SimPacing::Lockstep,
            LoopPacing::Lockstep {
                period_ns: cfg.rt.period().as_nanos() as u64,
                speed,
            },
        ),
        // The simulator has no clock of its own to pace by: the daemon sleeps.
        ClockKind::Auto | ClockKind::Nanosleep => (
            SimPacing::Caller,
            LoopPacing::Nanosleep {
                period_ns: cfg.rt.period().as_nanos() as u64,
                spin_ns: u64::from(cfg.rt.spin_us) * 1000,
                warm: cfg.rt.warm_cache,
                warm_compute: cfg.rt.warm_compute,
            },
        ),
    };
    let mut hal = SimHal::from_scenario(&scenario, sim_pacing)
        .map_err(|e| DaemonError::Hal(e.to_string()))?;
    let caps = hal.capabilities();
    let model = hal.nominal_model().clone();
    let initial = hal.read().map_err(|e| DaemonError::Hal(e.to_string()))?;
    let controller = Controller::new(cfg.controller_config(), model, &caps, &initial)?;
    let guard = Guard::new(cfg.safety_limits()).map_err(|e| DaemonError::Safety(e.to_string()))?;
    let id = instance_id();
    let cycle = Cycle::new(wrap(hal), controller, guard, id, initial)
        .map_err(|e| DaemonError::Hal(e.to_string()))?;
    Ok(SimSetup {
        cycle,
        pacing,
        instance_id: id,
    })
}

/// The RT thread's settings and pacing from `cfg`. Lockstep at full speed never sleeps, so it
/// keeps normal scheduling (SCHED_FIFO would let it own its core).
pub fn rt_thread_config(
    cfg: &DaemonConfig,
    pacing: LoopPacing,
    max_cycles: Option<u64>,
) -> RtThreadConfig {
    let never_sleeps = matches!(pacing, LoopPacing::Lockstep { speed, .. } if speed <= 0.0);
    let settings = RtSettings {
        cpu: cfg.rt.cpu,
        priority: i32::from(cfg.rt.priority),
        sched_fifo: !never_sleeps,
        realtime: match cfg.rt.realtime {
            RealtimePolicy::Enforce => Realtime::Enforce,
            RealtimePolicy::Ignore => Realtime::Ignore,
        },
        stack_kib: cfg.rt.stack_kib,
        timer_slack_ns: cfg.rt.timer_slack_ns,
    };
    RtThreadConfig {
        settings,
        pacing,
        max_cycles,
    }
}

fn run_sim(
    cfg: &DaemonConfig,
    opts: &RunOptions,
    stop: Arc<AtomicBool>,
) -> Result<(), DaemonError> {
    let SimSetup {
        cycle,
        pacing,
        instance_id: id,
    } = sim_setup(cfg, opts.speed)?;
    tracing::info!(
        scenario = %cfg.hal.scenario.display(),
        clock = cfg.rt.clock.as_str(),
        estimator = ?cfg.controller.estimator,
        instance = format!("{id:016x}"),
        "osifd starting"
    );
    let moves = svc::MoveSettings {
        model: cycle.controller().model().clone(),
        config: cfg.motion_config(),
    };
    serve(cfg, opts, stop, id, pacing, Some(moves), move || Ok(cycle))
}

/// A real Franka arm: connect here (typed errors reported; the daemon still starts, faulted,
/// when the model does not need the robot), build the HAL and the cycle on the RT thread
/// (franka-rs's control handle is `!Send`), pace the loop by the robot's packets.
fn run_franka(
    cfg: &DaemonConfig,
    opts: &RunOptions,
    stop: Arc<AtomicBool>,
) -> Result<(), DaemonError> {
    if cfg.rt.clock == ClockKind::Nanosleep {
        return Err(DaemonError::Unsupported(
            "rt.clock = \"nanosleep\" with hal.kind = \"franka\": the robot paces the loop; use \"auto\"".into(),
        ));
    }
    let mut fcfg = cfg.hal.franka.hal_config();
    let mut ctl_cfg = cfg.controller_config();
    // The declared payload goes to the robot with `set_load` (with `[hal.franka] load-*`, if
    // any): the robot compensates it, and the HAL's model carries it (`load_model`), so the
    // controller does not add it again.
    if ctl_cfg.payload_mass_kg > 0.0 {
        let load = franka_load_with(fcfg.load, ctl_cfg.payload_mass_kg, ctl_cfg.payload_com_m);
        tracing::info!(
            mass_kg = load.mass,
            com_m = ?load.com,
            "the declared payload is sent to the robot (set_load)"
        );
        fcfg.load = Some(load);
        ctl_cfg.payload_mass_kg = 0.0;
        ctl_cfg.payload_com_m = [0.0; 3];
    }
    let connection = osif_franka::connect(&fcfg);
    match &connection {
        Ok(c) => {
            tracing::info!(host = %fcfg.host, fci_version = c.fci_version(), "robot connected")
        }
        Err(e) => tracing::error!(
            "{e}; osifd starts in Fault and reconnects in the background (then `osif recover`)"
        ),
    }
    let model =
        osif_franka::load_model(&fcfg, connection.as_ref().ok()).map_err(
            |e| match &connection {
                Err(c) => DaemonError::Hal(format!("{c}; and {e}")),
                Ok(_) => DaemonError::Hal(e.to_string()),
            },
        )?;
    let placeholder = {
        let l = model.limits();
        (l.lower + l.upper) * 0.5
    };
    let guard = Guard::new(cfg.safety_limits()).map_err(|e| DaemonError::Safety(e.to_string()))?;
    let id = instance_id();
    tracing::info!(
        host = %fcfg.host,
        model = %cfg.hal.franka.model,
        estimator = ?cfg.controller.estimator,
        instance = format!("{id:016x}"),
        "osifd starting (hal franka)"
    );
    let moves = svc::MoveSettings {
        model: model.clone(),
        config: cfg.motion_config(),
    };
    serve(
        cfg,
        opts,
        stop,
        id,
        LoopPacing::Hal,
        Some(moves),
        move || {
            let mut hal = FrankaHal::start(fcfg, connection).with_placeholder_q(placeholder);
            let caps = hal.capabilities();
            let initial = hal.read().map_err(|e| e.to_string())?;
            let controller =
                Controller::new(ctl_cfg, model, &caps, &initial).map_err(|e| e.to_string())?;
            Cycle::new(hal, controller, guard, id, initial).map_err(|e| e.to_string())
        },
    )
}

/// The load `set_load` sends: `[hal.franka] load-*` (if any) combined with the declared
/// point-mass payload (`[controller] payload-mass-kg` at `payload-com-m`, flange frame).
pub fn franka_load_with(
    load: Option<osif_franka::Load>,
    mass_kg: f64,
    com_m: [f64; 3],
) -> osif_franka::Load {
    use osif_hal::model::RigidInertia;
    let part = RigidInertia::point_mass(mass_kg, nalgebra::Vector3::from(com_m));
    let total = match load {
        None => part,
        Some(l) => RigidInertia::new(
            l.mass,
            nalgebra::Vector3::from(l.com),
            nalgebra::Matrix3::from_row_slice(&l.inertia),
        )
        .combined(&part),
    };
    let i = total.inertia;
    osif_franka::Load {
        mass: total.mass,
        com: [total.com.x, total.com.y, total.com.z],
        inertia: [
            i[(0, 0)],
            i[(0, 1)],
            i[(0, 2)],
            i[(1, 0)],
            i[(1, 1)],
            i[(1, 2)],
            i[(2, 0)],
            i[(2, 1)],
            i[(2, 2)],
        ],
    }
}

/// The services, the publisher and the RT thread around a cycle built by `make` on the RT
/// thread (after its real-time setup).
fn serve<H, F>(
    cfg: &DaemonConfig,
    opts: &RunOptions,
    stop: Arc<AtomicBool>,
    id: u64,
    pacing: LoopPacing,
    moves: Option<svc::MoveSettings>,
    make: F,
) -> Result<(), DaemonError>
where
    H: Hal,
    F: FnOnce() -> Result<Cycle<H>, String> + Send + 'static,
{
    // Who may command: only osifd's user may be able to change iceoryx2's root (ipc::access).
    access::check_ipc_root(&access::ipc_root(), access::effective_uid())?;
    // Stale shared memory of a daemon killed with SIGKILL must not block this start.
    {
        let node = ipc::node(&format!("{}-cleanup", cfg.ipc.node_name))?;
        let (cleaned, failed) = ipc::cleanup_dead_nodes(&node);
        if cleaned + failed > 0 {
            tracing::warn!(cleaned, failed, "removed resources of dead iceoryx2 nodes");
        }
    }

    let _dma_latency = hold_cpu_dma_latency(cfg);
    let _idle_poll = IdlePoll::hold(cfg);
    let ports = svc::Ports::open(&cfg.ipc.node_name, &opts.prefix)?;
    let (non_rt, rt_end) = channels::channels();
    let (state_tx, state_rx) = channels::state_channel(rt_end.shared.clone());
    let pub_thread = spawn_publisher(
        state_rx,
        rt_end.shared.clone(),
        opts.prefix.clone(),
        cfg.ipc.node_name.clone(),
    )
    .map_err(|e| DaemonError::Thread(e.to_string()))?;
    let config = rt_thread_config(cfg, pacing, opts.max_cycles);
    if !config.settings.sched_fifo {
        tracing::info!(
            "lockstep at full speed never sleeps: the RT thread keeps normal scheduling"
        );
    }
    let (granted, rt_thread) =
        spawn_rt_thread(make, rt_end, state_tx, config, |o| o.cycle.timing.clone())?;
    if granted.failures.is_empty() {
        tracing::info!(cpu = ?granted.cpu, "real-time: SCHED_FIFO, mlockall, pinned");
    } else {
        tracing::warn!(
            "real-time not fully granted (realtime = \"ignore\": running best-effort): {}",
            granted.failures.join("; ")
        );
    }
    // The non-RT threads stay unpinned unless `[rt] isolate-non-rt`: on a 2-core VM moving
    // them off the RT core did not improve the RT thread's timing (docs/rt-tuning.md) and
    // halves the CPU they have when the other core is loaded.
    let non_rt_dropped_shared = non_rt.shared.clone();
    let non_rt_dropped = &non_rt_dropped_shared.states_dropped;
    let service = Service::new(
        SvcSettings {
            prefix: opts.prefix.clone(),
            node_name: cfg.ipc.node_name.clone(),
            lease_timeout: cfg.lease.timeout(),
            state_event_hz: f64::from(cfg.ipc.state_event_hz),
            task_limits: cfg.tasks,
            ack_timeout: Duration::from_millis(500),
            moves,
        },
        non_rt,
        id,
    );
    // This (the main) thread becomes the service thread; the RT and publisher threads are
    // already running with their own scheduling.
    if let Err(e) = osif_rt::set_service_thread_priority(cfg.rt.service_priority()) {
        tracing::warn!("{e} (commands and setpoints are forwarded at normal priority)");
    }
    let result = svc::run(service, ports, stop);
    let timing = rt_thread
        .join()
        .map_err(|_| DaemonError::Thread("the RT thread panicked".into()))?;
    if let (Some(path), Some(timing)) = (&opts.timing_report, timing)
        && let Err(e) = std::fs::write(path, timing.report())
    {
        tracing::error!("timing report {}: {e}", path.display());
    }
    match pub_thread.join() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => tracing::error!("state publisher: {e}"),
        Err(_) => tracing::error!("the state publisher thread panicked"),
    }
    let dropped = non_rt_dropped.load(std::sync::atomic::Ordering::Relaxed);
    if dropped > 0 {
        tracing::warn!(
            dropped,
            "state samples dropped (the publisher thread fell behind)"
        );
    }
    tracing::info!("osifd stopped");
    result.map_err(DaemonError::from)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_declared_payload_is_combined_with_the_franka_load() {
        let alone = franka_load_with(None, 1.2, [0.01, 0.0, 0.05]);
        assert_eq!(
            (alone.mass, alone.com, alone.inertia),
            (1.2, [0.01, 0.0, 0.05], [0.0; 9])
        );
        let load = osif_franka::Load {
            mass: 0.5,
            com: [0.0, 0.0, 0.1],
            inertia: [0.0; 9],
        };
        let both = franka_load_with(Some(load), 1.0, [0.0, 0.0, 0.04]);
        assert!((both.mass - 1.5).abs() < 1e-12);
        assert!((both.com[2] - 0.06).abs() < 1e-12, "{both:?}");
        // The parallel-axis terms about the combined COM: 0.5 * 0.04² + 1 * 0.02².
        assert!((both.inertia[0] - 0.0012).abs() < 1e-12, "{both:?}");
        assert!((both.inertia[4] - 0.0012).abs() < 1e-12, "{both:?}");
        assert!(both.inertia[8].abs() < 1e-12, "{both:?}");
    }
}
