//! The daemon's cycle in-process, in lockstep, on the simulated Panda: read → controller step →
//! safety guard → write, with the simulator's ground truth logged beside the estimates.

#![allow(dead_code)]

use osif_control::adapt::Mode;
use osif_control::controller::{
    Controller, ControllerConfig, ControllerInput, ControllerOutput, EstimatorKind,
};
use osif_control::safety::{FaultCode, Guard, GuardInput, SafetyLimits};
use osif_control::task::{TaskOutcome, TaskParams, TaskPhase};
use osif_hal::{Hal, JointVector, TorqueCommand};
use osif_sim::{SimHal, SimPacing, scenario::Scenario};

pub fn scenario(name: &str) -> Scenario {
    let path = format!(
        "{}/../config/scenarios/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    Scenario::from_file(path).unwrap()
}

/// One logged cycle.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    pub t: f64,
    /// True contact force (ground truth, +z on the robot), N.
    pub f_true: f64,
    pub f_hat: f64,
    pub alpha: f64,
    pub mode: Mode,
    pub k_t: f64,
    pub phase: Option<TaskPhase>,
    pub tcp_z_true: f64,
    pub in_contact: bool,
    pub sdre_fallback: bool,
}

#[derive(Debug)]
pub struct RunResult {
    pub log: Vec<Sample>,
    pub outcome: Option<TaskOutcome>,
    pub guard_fault: Option<FaultCode>,
    pub controller_faults: u64,
    pub switches: u32,
    pub tare: [f64; 6],
}

impl RunResult {
    /// Peak true force before the first switch to force mode.
    pub fn peak_impact_force(&self) -> f64 {
        self.log
            .iter()
            .take_while(|s| s.mode == Mode::Impact)
            .map(|s| s.f_true)
            .fold(0.0, f64::max)
    }

    pub fn peak_force(&self) -> f64 {
        self.log.iter().map(|s| s.f_true).fold(0.0, f64::max)
    }

    /// Mean true force over the hold phase.
    pub fn hold_force(&self) -> f64 {
        let v: Vec<f64> = self
            .log
            .iter()
            .filter(|s| s.phase == Some(TaskPhase::Hold))
            .map(|s| s.f_true)
            .collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    }

    /// First true contact and first switch to force mode, s.
    pub fn contact_and_detection(&self) -> (Option<f64>, Option<f64>) {
        let c = self.log.iter().find(|s| s.f_true > 0.0).map(|s| s.t);
        let d = self.log.iter().find(|s| s.mode == Mode::Force).map(|s| s.t);
        (c, d)
    }
}

/// Runs `params` on `scenario` with `estimator` for at most `max_s` simulated seconds (stops
/// 0.2 s after the task finishes).
pub fn run_task(
    scenario: &Scenario,
    estimator: EstimatorKind,
    params: TaskParams,
    max_s: f64,
) -> RunResult {
    let mut sim = SimHal::from_scenario(scenario, SimPacing::Lockstep).unwrap();
    let caps = sim.capabilities();
    let model = sim.nominal_model().clone();
    let state = sim.read().unwrap();
    let cfg = ControllerConfig {
        estimator,
        ..ControllerConfig::default()
    };
    let mut ctrl = Controller::new(cfg, model, &caps, &state).unwrap();
    let mut guard = Guard::new(SafetyLimits::default()).unwrap();
    let mut out = *ctrl.last_output();
    let mut written = JointVector::zeros();
    let mut log = Vec::new();
    let mut faults = 0;
    let mut state = state;
    let mut started = false;
    let mut finished_at = None;
    let steps = (max_s / 1e-3) as usize;
    for k in 0..steps {
        if k == 50 {
            params.validate(&Default::default()).unwrap();
            ctrl.start_task(params).unwrap();
            started = true;
        }
        ctrl.step(
            &ControllerInput {
                state,
                tau_written_prev: written,
            },
            &mut out,
        );
        if let Some(f) = out.fault {
            faults += 1;
            println!(
                "controller fault at t = {:.3}: {f:?} (phase {:?})",
                state.time_s, out.task_phase
            );
        }
        let g = guard.step(&GuardInput {
            q: state.q,
            dq: state.dq,
            tau: out.tau_cmd,
            tcp_speed: out.tcp_twist.fixed_rows::<3>(0).norm(),
            contact_force: out.f_hat.abs(),
            estimator_healthy: out.estimator_healthy,
            missed_run: 0,
            stale_run: 0,
        });
        written = g.tau;
        sim.write(&TorqueCommand {
            seq: state.seq,
            tau: g.tau,
        })
        .unwrap();
        let truth = sim.ground_truth();
        log.push(Sample {
            t: truth.time_s,
            f_true: truth.contact_wrench[2],
            f_hat: out.f_hat,
            alpha: out.axis.alpha,
            mode: out.axis.mode,
            k_t: out.axis.k_t,
            phase: out.task_phase,
            tcp_z_true: truth.tcp_position.z,
            in_contact: truth.in_contact,
            sdre_fallback: out.axis.sdre_fallback.is_some(),
        });
        if started && out.task_phase == Some(TaskPhase::Finished) && finished_at.is_none() {
            finished_at = Some(k);
        }
        if finished_at.is_some_and(|f| k > f + 200) {
            break;
        }
        state = sim.read().unwrap();
    }
    RunResult {
        outcome: ctrl.task().map(|t| t.outcome()),
        guard_fault: guard.fault(),
        controller_faults: faults,
        switches: ctrl.axis().counters().phase_switches,
        tare: out.tare.into(),
        log,
    }
}

pub fn print_summary(name: &str, r: &RunResult, params: &TaskParams) {
    let (c, d) = r.contact_and_detection();
    println!(
        "{name}: outcome {:?}, guard {:?}, controller faults {}, switches {}, peak impact {:.2} N (limit {}), peak {:.2} N, hold {:.2} N (ref {}), contact {:?} s, detection {:?} s, tare {:?}",
        r.outcome,
        r.guard_fault,
        r.controller_faults,
        r.switches,
        r.peak_impact_force(),
        params.f_imp_max,
        r.peak_force(),
        r.hold_force(),
        params.f_ref,
        c,
        d,
        r.tare.map(|v| (v * 100.0).round() / 100.0)
    );
}

pub fn output_is_finite(o: &ControllerOutput) -> bool {
    o.tau_cmd.iter().all(|v| v.is_finite())
}
