//! # osif-lab: in-process experiments on the simulated Panda
//!
//! One run of a task through the same
//! RT cycle code as osifd ([`osif_rt::cycle::Cycle`]: read → command → controller →
//! guard → write → state message), recorded with the simulator's ground truth, and the figures
//! of merit computed from it.
//!
//! * [`Inputs`] — everything a run depends on (scenario text, daemon config text, task
//!   parameters, seed, in-memory variations); stored as `inputs.json` so [`replay`] can re-run
//!   it bit-identically.
//! * [`run`] — one run: lockstep, one `Cycle<SimHal>` built exactly as `osifd` builds it.
//! * [`metrics`] — the `metrics.json` keys (lab/EXPERIMENTS.md).
//! * [`write_outputs`] — `telemetry.csv`, `truth.csv`, `force.svg`, `metrics.json`,
//!   `inputs.json`, `outcome.json` in a directory.
//! * [`paper`] — the paper's §IX reproduced, `report.md`.
//! * [`sweep`] — stiffness × height × impact limit × seed × estimator, in parallel.
//! * [`tuning`] — EKF detection delay vs estimate noise over process-noise scalings.
//! * [`builtin`] — the files built into the binaries (`osif builtin list|show`).

// The RT path and every library never panic: errors are typed values (architecture rule 4).
// Tests, benches and tool binaries may unwrap (clippy.toml allows it in unit tests).
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod builtin;
pub mod chart;
pub mod metrics;
pub mod paper;
pub mod plot;
pub mod pushes;
pub mod sweep;
pub mod tuning;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use osif_control::controller::{Controller, EstimatorKind};
use osif_control::osif::Handoff;
use osif_control::safety::Guard;
use osif_control::task::{BASE_DOWN, DirectionFrame, TaskKind, TaskOutcome, TaskParams};
use osif_daemon::config::DaemonConfig;
use osif_hal::Hal;
use osif_msgs::{RefusalReason, StateV3, TaskOutcomeCode};
use osif_rt::channels::{RtCommand, RtCommandKind, RtEvent};
use osif_rt::codes::ToWire;
use osif_rt::cycle::Cycle;
use osif_sim::builtin::ScenarioSource;
use osif_sim::scenario::{EnvironmentConfig, Scenario};
use osif_sim::{ContactMaterial, SimHal, SimPacing};
use serde::{Deserialize, Serialize};

use crate::plot::{PlotRefs, plot_svg};
use osif_client::csv::{CsvWriter, Row, row_of};

pub use metrics::Metrics;

/// Schema name of `inputs.json`.
pub const INPUTS_SCHEMA: &str = "osif-experiment-inputs/1";

/// The instance id of every in-process run (fixed: the telemetry must not depend on the clock).
pub const INSTANCE_ID: u64 = 0x051F_E59E_0000_0001;

/// Why an experiment could not run or be written.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The scenario, the config or an option is wrong (the message says which).
    #[error("setup: {0}")]
    Setup(String),
    /// Reading or writing a file failed.
    #[error("io: {what}: {source}")]
    Io {
        what: String,
        source: std::io::Error,
    },
    /// CSV or plot output of the client library failed.
    #[error(transparent)]
    Client(#[from] osif_client::Error),
}

fn io_err(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> ExperimentError {
    let what = what.into();
    move |source| ExperimentError::Io { what, source }
}

/// Reads a file to a string.
pub fn read_text(path: &Path) -> Result<String, ExperimentError> {
    std::fs::read_to_string(path).map_err(io_err(format!("read {}", path.display())))
}

/// Writes a file (creating its directory).
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), ExperimentError> {
    if let Some(dir) = path.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).map_err(io_err(format!("create {}", dir.display())))?;
    }
    std::fs::write(path, bytes).map_err(io_err(format!("write {}", path.display())))
}

/// Everything one run depends on. Stored as `inputs.json`; [`replay`] re-runs from it alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Inputs {
    /// [`INPUTS_SCHEMA`].
    pub schema: String,
    /// A name for tables and titles (the scenario file's stem, plus the variation).
    pub name: String,
    /// The scenario file's text (the file is not needed to replay).
    pub scenario_toml: String,
    /// The directory the scenario's `robot.urdf` is resolved against (the scenario file's
    /// directory when it was read).
    pub scenario_dir: PathBuf,
    /// The daemon config text (`None`: the defaults, `DaemonConfig::default()`).
    pub config_toml: Option<String>,
    /// "probe", "assemble" or "hold" (no task: the arm holds its start pose under impedance
    /// control for `max_time_s`, as for the pushes of a `[[push]]` scenario).
    pub task: String,
    /// Estimator override: "ekf", "observer" or "sensor" (`None`: the config's).
    pub estimator: Option<String>,
    /// Handoff override: "bumpless" or "paper" (`None`: the config's).
    pub handoff: Option<String>,
    /// Impact force limit f_ref_imp, N.
    pub f_imp_n: f64,
    /// Force reference f_ref, N.
    pub f_ref_n: f64,
    /// Hold time once settled, s.
    pub hold_s: f64,
    /// Travel without contact before the task gives up, m.
    pub max_travel_m: f64,
    /// Task timeout, s.
    pub timeout_s: f64,
    /// Assemble: insertion depth below the start, m (0 for a probe).
    pub depth_m: f64,
    /// Overrides the scenario's `sim.seed`.
    pub seed: Option<u64>,
    /// Overrides the surface stiffness K_e, N/m (surface scenarios only).
    pub surface_stiffness_n_per_m: Option<f64>,
    /// Moves the surface along its normal, m (+: towards the robot; surface scenarios only).
    pub surface_height_offset_m: Option<f64>,
    /// Scales the EKF process noise (`wrench_walk` and `tau_floor`; the tuning record only).
    pub ekf_process_noise_scale: Option<f64>,
    /// Impact control alone (force mode never entered: the paper's Fig. 5).
    #[serde(default)]
    pub impact_only: bool,
    /// Scales the encoder and velocity noise (`sensors.q_noise_std`, `dq_noise_std`).
    #[serde(default)]
    pub sensor_noise_scale: Option<f64>,
    /// Overrides the true arm's mass error (`robot.mass_error_frac`).
    #[serde(default)]
    pub mass_error_frac: Option<f64>,
    /// Overrides the true friction multiple (`sim.friction`).
    #[serde(default)]
    pub friction: Option<f64>,
    /// Overrides the undeclared payload, kg (`robot.payload_mass`, at the scenario's
    /// `payload_com`).
    #[serde(default)]
    pub payload_mass_kg: Option<f64>,
    /// The task's approach direction in the base frame (unit); absent: base -z.
    #[serde(default)]
    pub direction: Option<[f64; 3]>,
    /// The task's declared free-space clearance, m; absent: none.
    #[serde(default)]
    pub clear_m: Option<f64>,
    /// The task's stiffest expected surface, N/m; absent: the config's `k-e-max`.
    #[serde(default)]
    pub k_e_max_n_per_m: Option<f64>,
    /// The run ends at this simulated time at the latest, s.
    pub max_time_s: f64,
    /// Time recorded after the task outcome became final, s.
    pub after_outcome_s: f64,
}

impl Inputs {
    /// A run of `task` on the scenario file `path` with the task defaults of the config (the
    /// paper's values: 10 N, 30 N, 2 s hold).
    pub fn from_scenario_file(path: &Path, task: TaskKind) -> Result<Self, ExperimentError> {
        let text = read_text(path)?;
        let dir = path
            .parent()
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        let dir = std::fs::canonicalize(&dir).unwrap_or(dir);
        let name = path.file_stem().map_or_else(
            || "scenario".to_owned(),
            |s| s.to_string_lossy().into_owned(),
        );
        Ok(Self::from_scenario_text(name, text, dir, task))
    }

    /// As [`Inputs::from_scenario_file`] for a scenario file or a built-in scenario's name
    /// (`probe-10n`; [`osif_sim::builtin::ScenarioSource::locate`]: an existing file first).
    pub fn from_scenario(spec: &Path, task: TaskKind) -> Result<Self, ExperimentError> {
        let source =
            ScenarioSource::locate(spec).map_err(|e| ExperimentError::Setup(e.to_string()))?;
        let dir = std::fs::canonicalize(&source.base_dir).unwrap_or(source.base_dir);
        Ok(Self::from_scenario_text(
            source.name,
            source.text,
            dir,
            task,
        ))
    }

    /// As [`Inputs::from_scenario_file`] from scenario text and its base directory.
    #[must_use]
    pub fn from_scenario_text(name: String, text: String, dir: PathBuf, task: TaskKind) -> Self {
        let p = match task {
            TaskKind::Probe => TaskParams::probe(),
            TaskKind::Assemble => TaskParams::assemble(),
        };
        Self {
            schema: INPUTS_SCHEMA.to_owned(),
            name,
            scenario_toml: text,
            scenario_dir: dir,
            config_toml: None,
            task: task.as_str().to_owned(),
            estimator: None,
            handoff: None,
            f_imp_n: p.f_imp_max,
            f_ref_n: p.f_ref,
            hold_s: p.hold_s,
            max_travel_m: p.max_travel_m,
            timeout_s: 30.0,
            depth_m: p.depth_m,
            seed: None,
            surface_stiffness_n_per_m: None,
            surface_height_offset_m: None,
            ekf_process_noise_scale: None,
            impact_only: false,
            sensor_noise_scale: None,
            mass_error_frac: None,
            friction: None,
            payload_mass_kg: None,
            direction: None,
            clear_m: None,
            k_e_max_n_per_m: None,
            max_time_s: 40.0,
            after_outcome_s: 0.5,
        }
    }

    /// Whether this run starts no task (`task = "hold"`).
    #[must_use]
    pub fn is_hold(&self) -> bool {
        self.task == "hold"
    }

    /// The task kind.
    pub fn task_kind(&self) -> Result<TaskKind, ExperimentError> {
        TaskKind::from_name(&self.task).ok_or_else(|| {
            ExperimentError::Setup(format!(
                "task {:?}: expected \"probe\" or \"assemble\"",
                self.task
            ))
        })
    }

    /// The task request.
    pub fn task_params(&self) -> Result<TaskParams, ExperimentError> {
        Ok(TaskParams {
            kind: self.task_kind()?,
            f_imp_max: self.f_imp_n,
            f_ref: self.f_ref_n,
            hold_s: self.hold_s,
            max_travel_m: self.max_travel_m,
            timeout_s: self.timeout_s,
            depth_m: self.depth_m,
            direction: self.direction.unwrap_or(BASE_DOWN),
            direction_frame: DirectionFrame::Base,
            clear_m: self.clear_m.unwrap_or(0.0),
            k_e_max: self.k_e_max_n_per_m.unwrap_or(0.0),
        })
    }

    /// The scenario with this run's variations applied in memory.
    pub fn scenario(&self) -> Result<Scenario, ExperimentError> {
        let mut s = Scenario::from_toml_str(&self.scenario_toml, &self.scenario_dir)
            .map_err(|e| ExperimentError::Setup(format!("scenario {}: {e}", self.name)))?;
        if let Some(seed) = self.seed {
            s.seed = seed;
        }
        self.apply_plant_variations(&mut s)?;
        if self.surface_stiffness_n_per_m.is_some() || self.surface_height_offset_m.is_some() {
            let tcp_default = || -> Result<f64, ExperimentError> {
                let model = s
                    .true_model()
                    .map_err(|e| ExperimentError::Setup(e.to_string()))?;
                Ok(model.forward_kinematics(&s.q0).tcp.translation.vector.z)
            };
            let EnvironmentConfig::Surface {
                height,
                normal,
                material,
            } = s.environment
            else {
                return Err(ExperimentError::Setup(format!(
                    "{}: stiffness and height variations need a surface scenario",
                    self.name
                )));
            };
            let h0 = match height {
                Some(h) => h,
                // The simulator's default: 3 cm below the TCP along the normal.
                None => normal.z * tcp_default()? - 0.03,
            };
            let k = self.surface_stiffness_n_per_m.unwrap_or(material.stiffness);
            if !(k.is_finite() && (100.0..=1e6).contains(&k)) {
                return Err(ExperimentError::Setup(format!(
                    "surface stiffness {k} N/m outside 100..=1e6"
                )));
            }
            s.environment = EnvironmentConfig::Surface {
                height: Some(h0 + self.surface_height_offset_m.unwrap_or(0.0)),
                normal,
                material: ContactMaterial::new(k, material.restitution, material.friction),
            };
        }
        Ok(s)
    }

    /// The sensor, model-error, friction and payload variations, each checked as the scenario
    /// file's key would be.
    fn apply_plant_variations(&self, s: &mut Scenario) -> Result<(), ExperimentError> {
        let check = |what: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(v)
            } else {
                Err(ExperimentError::Setup(format!(
                    "{what} {v} outside {lo}..={hi}"
                )))
            }
        };
        if let Some(k) = self.sensor_noise_scale {
            let k = check("sensor noise scale", k, 0.0, 100.0)?;
            s.sensors.q_noise_std *= k;
            s.sensors.dq_noise_std *= k;
        }
        if let Some(m) = self.mass_error_frac {
            s.mass_error_frac = check("mass error", m, -0.5, 0.5)?;
        }
        if let Some(f) = self.friction {
            s.friction = check("friction", f, 0.0, 5.0)?;
        }
        if let Some(m) = self.payload_mass_kg {
            s.payload_mass = check("payload mass", m, 0.0, 5.0)?;
        }
        Ok(())
    }

    /// The daemon config with this run's overrides.
    pub fn daemon_config(&self) -> Result<DaemonConfig, ExperimentError> {
        let mut cfg = match &self.config_toml {
            Some(t) => DaemonConfig::from_toml_str(t, "inputs.config_toml")
                .map_err(|e| ExperimentError::Setup(format!("config: {e}")))?,
            None => DaemonConfig::default(),
        };
        if let Some(e) = &self.estimator {
            cfg.controller.estimator = parse_estimator(e)?;
        }
        if let Some(h) = &self.handoff {
            cfg.controller.force.handoff = match h.as_str() {
                "bumpless" => Handoff::Bumpless,
                "paper" => Handoff::Paper,
                h => {
                    return Err(ExperimentError::Setup(format!(
                        "handoff {h:?}: expected \"bumpless\" or \"paper\""
                    )));
                }
            };
        }
        cfg.validate()
            .map_err(|e| ExperimentError::Setup(format!("config: {e}")))?;
        Ok(cfg)
    }

    /// The estimator this run uses ("ekf", "observer", "sensor").
    pub fn estimator_name(&self) -> Result<&'static str, ExperimentError> {
        Ok(self.daemon_config()?.controller.estimator.as_str())
    }
}

/// "ekf" | "observer" | "sensor".
pub fn parse_estimator(e: &str) -> Result<EstimatorKind, ExperimentError> {
    match e {
        "ekf" => Ok(EstimatorKind::Ekf),
        "observer" => Ok(EstimatorKind::Observer),
        "sensor" => Ok(EstimatorKind::Sensor),
        e => Err(ExperimentError::Setup(format!(
            "estimator {e:?}: expected ekf, observer or sensor"
        ))),
    }
}

/// One cycle as the metrics need it: the state message's fields and the simulator's ground
/// truth after that cycle (the force the physics computed during it; stamped with the cycle's
/// read time, so a detection delay is over- rather than under-estimated, by < 1 ms).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Cycle time (the state read), s.
    pub t: f64,
    pub robot_state: u32,
    pub task_phase: u32,
    pub task_outcome: u32,
    pub mode: u32,
    pub phase_switches: u32,
    pub fault_code: u32,
    pub alpha: f64,
    /// Scalar contact force estimate (tared, >= 0 pressing), N.
    pub f_hat: f64,
    /// Estimated wrench force on the robot, base frame, N.
    pub f_hat_xyz: [f64; 3],
    /// True external force on the robot (contact plus scheduled push), base frame, N.
    pub f_true_xyz: [f64; 3],
    pub k_t: f64,
    pub d_t: f64,
    /// The task axis, against the task's approach direction (unit, base frame; +z for the
    /// default direction base -z).
    pub axis: [f64; 3],
    /// True TCP position along the task axis (z for the default direction), m.
    pub z_true: f64,
    /// True TCP velocity along the task axis, m/s.
    pub vz_true: f64,
    pub in_contact: bool,
    /// Largest penetration, m.
    pub penetration: f64,
}

impl Sample {
    /// The true contact force along the task axis (against the approach: pressing), N.
    #[must_use]
    pub fn f_true(&self) -> f64 {
        dot3(&self.axis, &self.f_true_xyz)
    }
}

/// The recorded run.
#[derive(Debug, Clone)]
pub struct Run {
    pub inputs: Inputs,
    pub samples: Vec<Sample>,
    /// The rows `osif plot` reads (from the state messages).
    pub rows: Vec<Row>,
    /// `telemetry.csv` (the client's CSV of every state message), when recorded.
    pub telemetry_csv: Option<Vec<u8>>,
    /// `truth.csv` (the simulator's extra ground truth per cycle), when recorded.
    pub truth_csv: Option<Vec<u8>>,
    /// The task's outcome (`None`: still running at `max_time_s`).
    pub outcome: Option<TaskOutcome>,
    /// Guard and robot faults (wire codes) and controller faults (100 + code), in order.
    pub fault_codes: Vec<u32>,
    /// α_min of the configuration.
    pub alpha_min: f64,
    /// `controller.axis().switching_force()`, N.
    pub switch_force_n: f64,
    /// SDRE fallbacks over the run.
    pub sdre_fallbacks: u64,
    /// Cycles run.
    pub cycles: u64,
}

impl Run {
    /// The outcome's wire code (the code osifd would publish), for what is shared with the
    /// daemon's clients: the `osif` exit code.
    #[must_use]
    pub fn outcome_code(&self) -> Option<TaskOutcomeCode> {
        self.outcome.map(ToWire::to_wire)
    }
}

/// The header of `truth.csv`.
pub const TRUTH_HEADER: &str = "time_s,in_contact,penetration_m,f_true_x_n,f_true_y_n,f_true_z_n,\
tcp_true_x_m,tcp_true_y_m,tcp_true_z_m,tcp_true_vx_m_per_s,tcp_true_vy_m_per_s,tcp_true_vz_m_per_s";

/// Runs one experiment. `record` keeps the CSV bytes (the sweep does not need them).
pub fn run(inputs: &Inputs, record: bool) -> Result<Run, ExperimentError> {
    run_observed(inputs, record, |_, _| {})
}

/// As [`run`], calling `observe` after every cycle with the cycle's [`Sample`] and the
/// controller (its last output has the task axis's internals: the force integral, K_t, the
/// SDRE's state), for traces of a run (`lab/examples/trace_case.rs`).
pub fn run_observed(
    inputs: &Inputs,
    record: bool,
    mut observe: impl FnMut(&Sample, &Controller),
) -> Result<Run, ExperimentError> {
    let params = if inputs.is_hold() {
        None
    } else {
        Some(inputs.task_params()?)
    };
    let (mut cycle, alpha_min) = build_cycle(inputs)?;
    let switch_force_n = cycle.controller().axis().switching_force();
    let max_cycles = (inputs.max_time_s * 1000.0).round().max(1.0) as u64;
    let after_cycles = (inputs.after_outcome_s * 1000.0).round().max(0.0) as u64;
    let mut samples = Vec::with_capacity(max_cycles.min(200_000) as usize);
    let mut rows = Vec::with_capacity(samples.capacity());
    let mut csv = record.then(|| CsvWriter::new(Vec::new(), "telemetry.csv"));
    let mut truth = record.then(|| {
        let mut s = String::with_capacity(1 << 20);
        s.push_str(TRUTH_HEADER);
        s.push('\n');
        s
    });
    let mut fault_codes = Vec::new();
    let mut final_at: Option<u64> = None;
    let mut outcome = None;
    for k in 0..max_cycles {
        let mut events = |e: RtEvent| match e {
            RtEvent::Fault { code, .. } => fault_codes.push(code),
            RtEvent::ControllerFault { code, .. } => fault_codes.push(100 + code),
            _ => {}
        };
        if cycle.read().is_err() {
            return Err(ExperimentError::Setup(
                "the simulated HAL read failed".into(),
            ));
        }
        if k == 0
            && let Some(params) = params
        {
            start_task(&mut cycle, params, &mut events)?;
        }
        cycle.compute_and_write(0, &mut events);
        let m: &StateV3 = cycle.message();
        let gt = cycle.hal.ground_truth();
        let s = sample_of(m, &gt);
        observe(&s, cycle.controller());
        samples.push(s);
        rows.push(row_of(m));
        if let Some(w) = csv.as_mut() {
            w.write_state(m)?;
        }
        if let Some(t) = truth.as_mut() {
            write_truth_line(t, &s, &gt);
        }
        if final_at.is_none()
            && let Some(o) = cycle.controller().task().map(|t| t.outcome())
            && o != TaskOutcome::Running
        {
            final_at = Some(k);
            outcome = Some(o);
        }
        if final_at.is_some_and(|f| k >= f + after_cycles) {
            break;
        }
    }
    let cycles = cycle.cycles();
    let sdre_fallbacks = cycle.controller().sdre_fallbacks();
    let telemetry_csv = match csv {
        Some(w) => Some(w.finish()?),
        None => None,
    };
    Ok(Run {
        inputs: inputs.clone(),
        samples,
        rows,
        telemetry_csv,
        truth_csv: truth.map(String::into_bytes),
        outcome,
        fault_codes,
        alpha_min,
        switch_force_n,
        sdre_fallbacks,
        cycles,
    })
}

/// The run's cycle on the simulated Panda in lockstep, built as osifd builds it
/// (`osif_daemon::daemon`) from the inputs' config, with the EKF process-noise scaling applied;
/// and the config's α_min.
fn build_cycle(inputs: &Inputs) -> Result<(Cycle<SimHal>, f64), ExperimentError> {
    let scenario = inputs.scenario()?;
    let dcfg = inputs.daemon_config()?;
    let mut ccfg = dcfg.controller_config();
    if let Some(s) = inputs.ekf_process_noise_scale {
        if !(s.is_finite() && s > 0.0) {
            return Err(ExperimentError::Setup(format!(
                "EKF process-noise scale {s}: must be > 0"
            )));
        }
        for w in &mut ccfg.ekf.wrench_walk {
            *w *= s;
        }
        ccfg.ekf.tau_floor *= s;
    }
    ccfg.switching.impact_only = inputs.impact_only;
    let mut hal = SimHal::from_scenario(&scenario, SimPacing::Lockstep)
        .map_err(|e| ExperimentError::Setup(format!("HAL: {e}")))?;
    let caps = hal.capabilities();
    let model = hal.nominal_model().clone();
    let initial = hal
        .read()
        .map_err(|e| ExperimentError::Setup(format!("HAL: {e}")))?;
    let controller = Controller::new(ccfg, model, &caps, &initial)
        .map_err(|e| ExperimentError::Setup(format!("controller: {e}")))?;
    let guard = Guard::new(dcfg.safety_limits())
        .map_err(|e| ExperimentError::Setup(format!("safety: {e}")))?;
    let cycle = Cycle::new(hal, controller, guard, INSTANCE_ID, initial)
        .map_err(|e| ExperimentError::Setup(format!("cycle: {e}")))?;
    Ok((cycle, dcfg.controller.adapt.alpha_min))
}

/// Starts the run's task in the first cycle, as the service thread hands it to the RT thread.
fn start_task(
    cycle: &mut Cycle<SimHal>,
    params: TaskParams,
    events: &mut impl FnMut(RtEvent),
) -> Result<(), ExperimentError> {
    let ack = cycle.apply(
        &RtCommand {
            id: 1,
            kind: RtCommandKind::StartTask(params),
        },
        events,
    );
    if ack.reason == RefusalReason::Accepted {
        Ok(())
    } else {
        Err(ExperimentError::Setup(format!(
            "the task was refused: {:?}",
            ack.reason
        )))
    }
}

fn dot3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// One cycle's [`Sample`]: the state message and the simulator's ground truth.
fn sample_of(m: &StateV3, gt: &osif_sim::GroundTruth) -> Sample {
    let d = m.task_direction_o;
    let axis = [-d[0], -d[1], -d[2]];
    Sample {
        t: m.time_s,
        robot_state: m.robot_state,
        task_phase: m.task_phase,
        task_outcome: m.task_outcome,
        mode: m.mode,
        phase_switches: m.phase_switches,
        fault_code: m.fault_code,
        alpha: m.alpha,
        f_hat: m.f_hat,
        f_hat_xyz: [m.f_ext_hat_o[0], m.f_ext_hat_o[1], m.f_ext_hat_o[2]],
        // Everything external: the contact plus a scheduled push (what the estimator sees).
        f_true_xyz: {
            let w = gt.external_wrench();
            [w[0], w[1], w[2]]
        },
        k_t: m.k_t,
        d_t: m.d_t,
        axis,
        z_true: dot3(&axis, &gt.tcp_position.into()),
        vz_true: dot3(&axis, &gt.tcp_velocity.into()),
        in_contact: gt.in_contact,
        penetration: gt.penetration,
    }
}

/// One `truth.csv` line ([`TRUTH_HEADER`]'s columns).
fn write_truth_line(t: &mut String, s: &Sample, gt: &osif_sim::GroundTruth) {
    let p = gt.tcp_position;
    let v = gt.tcp_velocity;
    let _ = writeln!(
        t,
        "{},{},{},{},{},{},{},{},{},{},{},{}",
        s.t,
        u8::from(s.in_contact),
        s.penetration,
        s.f_true_xyz[0],
        s.f_true_xyz[1],
        s.f_true_xyz[2],
        p.x,
        p.y,
        p.z,
        v.x,
        v.y,
        v.z
    );
}

/// A short text of an outcome.
#[must_use]
pub fn outcome_text(o: Option<TaskOutcome>) -> String {
    match o {
        None => "running at the time limit".to_owned(),
        Some(TaskOutcome::Running) => "running".to_owned(),
        Some(TaskOutcome::Completed) => "completed".to_owned(),
        Some(TaskOutcome::Aborted(r)) => format!("aborted: {}", r.as_str()),
    }
}

/// The run's extra facts beside the metrics (`outcome.json`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct OutcomeFile {
    pub name: String,
    pub task: String,
    pub estimator: String,
    pub outcome: String,
    pub fault_codes: Vec<u32>,
    pub cycles: u64,
    pub sdre_fallbacks: u64,
    pub alpha_min: f64,
    pub hold_force_mean_n: Option<f64>,
    pub peak_force_n: f64,
}

/// Writes `inputs.json`, `telemetry.csv`, `truth.csv`, `metrics.json`, `outcome.json` and
/// `force.svg` into `dir`; returns the metrics.
pub fn write_outputs(run: &Run, dir: &Path) -> Result<Metrics, ExperimentError> {
    std::fs::create_dir_all(dir).map_err(io_err(format!("create {}", dir.display())))?;
    let m = metrics::compute(run);
    let json = |v: &dyn erased::Json| v.to_pretty();
    write_file(&dir.join("inputs.json"), json(&run.inputs).as_bytes())?;
    write_file(&dir.join("metrics.json"), json(&m).as_bytes())?;
    let o = OutcomeFile {
        name: run.inputs.name.clone(),
        task: run.inputs.task.clone(),
        estimator: run.inputs.estimator_name()?.to_owned(),
        outcome: outcome_text(run.outcome),
        fault_codes: run.fault_codes.clone(),
        cycles: run.cycles,
        sdre_fallbacks: run.sdre_fallbacks,
        alpha_min: run.alpha_min,
        hold_force_mean_n: metrics::hold_force_mean(&run.samples),
        peak_force_n: run.samples.iter().map(Sample::f_true).fold(0.0, f64::max),
    };
    write_file(&dir.join("outcome.json"), json(&o).as_bytes())?;
    if let Some(b) = &run.telemetry_csv {
        write_file(&dir.join("telemetry.csv"), b)?;
    }
    if let Some(b) = &run.truth_csv {
        write_file(&dir.join("truth.csv"), b)?;
    }
    plot_svg(
        &run.rows,
        &dir.join("force.svg"),
        PlotRefs {
            f_imp: Some(run.inputs.f_imp_n),
            f_ref: Some(run.inputs.f_ref_n),
        },
        &format!(
            "{} {} ({})",
            run.inputs.name,
            run.inputs.task,
            run.inputs.estimator_name()?
        ),
    )?;
    Ok(m)
}

/// Reads `DIR/inputs.json`.
pub fn read_inputs(dir: &Path) -> Result<Inputs, ExperimentError> {
    let path = dir.join("inputs.json");
    let text = read_text(&path)?;
    let inputs: Inputs = serde_json::from_str(&text)
        .map_err(|e| ExperimentError::Setup(format!("{}: {e}", path.display())))?;
    if inputs.schema != INPUTS_SCHEMA {
        return Err(ExperimentError::Setup(format!(
            "{}: schema {:?}, expected {INPUTS_SCHEMA:?}",
            path.display(),
            inputs.schema
        )));
    }
    Ok(inputs)
}

/// Re-runs the experiment recorded in `recorded` from its `inputs.json` into `out`; returns
/// the run and whether `telemetry.csv` and `truth.csv` are byte-identical to the recorded ones.
pub fn replay(recorded: &Path, out: &Path) -> Result<(Run, bool), ExperimentError> {
    let inputs = read_inputs(recorded)?;
    let r = run(&inputs, true)?;
    write_outputs(&r, out)?;
    let mut same = true;
    for f in ["telemetry.csv", "truth.csv"] {
        let a = std::fs::read(recorded.join(f))
            .map_err(io_err(format!("read {}", recorded.join(f).display())))?;
        let b = std::fs::read(out.join(f))
            .map_err(io_err(format!("read {}", out.join(f).display())))?;
        same &= a == b;
    }
    Ok((r, same))
}

/// JSON output of the serialisable types here, without `unwrap`.
mod erased {
    pub trait Json {
        fn to_pretty(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn to_pretty(&self) -> String {
            serde_json::to_string_pretty(self)
                .map_or_else(|e| format!("{{\"error\": \"{e}\"}}"), |s| s + "\n")
        }
    }
}

/// The shipped scenario directory, found from the current directory upwards
/// (`config/scenarios`).
#[must_use]
pub fn find_scenario_dir() -> Option<PathBuf> {
    let mut dir = std::env::current_dir().ok()?;
    loop {
        let c = dir.join("config").join("scenarios");
        if c.join("probe-10n.toml").is_file() {
            return Some(c);
        }
        if !dir.pop() {
            return None;
        }
    }
}

/// A shipped scenario's [`Inputs`] (`name` is the file stem, e.g. `probe-10n`).
pub fn shipped(dir: &Path, name: &str, task: TaskKind) -> Result<Inputs, ExperimentError> {
    Inputs::from_scenario_file(&dir.join(format!("{name}.toml")), task)
}

/// A shipped scenario's [`Inputs`] from `dir` ([`shipped`]), or the built-in one of that name
/// when `dir` is `None` (installed binaries, any working directory).
pub fn shipped_or_builtin(
    dir: Option<&Path>,
    name: &str,
    task: TaskKind,
) -> Result<Inputs, ExperimentError> {
    match dir {
        Some(dir) => shipped(dir, name, task),
        None => {
            let text = osif_sim::builtin::scenario_text(name)
                .ok_or_else(|| ExperimentError::Setup(format!("no built-in scenario {name:?}")))?;
            Ok(Inputs::from_scenario_text(
                name.to_owned(),
                text.to_owned(),
                PathBuf::from("."),
                task,
            ))
        }
    }
}
