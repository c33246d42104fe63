//! The daemon's cycle in-process: [`Rig`] holds an `osif_rt::Cycle` (the controller → safety
//! guard → write of osifd's RT thread, its robot state machine and its commands) over a HAL,
//! the simulated Panda in lockstep by default, and steps it one cycle at a time so a test can
//! look at the controller and the simulator's ground truth between cycles. Nothing here
//! re-assembles the cycle: a step is `Cycle::compute_and_write` followed by `Cycle::read`,
//! and commands go through `Cycle::apply`, as `osif_rt::run_loop` does it.
//!
//! [`run_task`] runs one task to its end on a shipped scenario and logs every cycle beside the
//! ground truth ([`RunResult`]).

use osif_control::adapt::Mode;
use osif_control::controller::{Controller, ControllerConfig, ControllerOutput, EstimatorKind};
use osif_control::safety::{FaultCode, Guard, SafetyLimits};
use osif_control::task::{TaskOutcome, TaskParams, TaskPhase};
use osif_hal::{Hal, JointState};
use osif_msgs::RefusalReason;
use osif_rt::channels::{RtCommand, RtCommandKind, RtEvent};
use osif_rt::cycle::Cycle;
pub use osif_rt::cycle::RobotState;
use osif_sim::{GroundTruth, Scenario, SimHal, SimPacing};

/// What the cycle reported since the rig was built (counted without allocating, so a test may
/// count the allocations of a step).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Events {
    /// Cycles whose controller step failed (`RtEvent::ControllerFault`).
    pub controller_faults: u64,
    /// The last controller fault: (cycle, code).
    pub last_controller_fault: Option<(u64, u32)>,
    /// Guard or robot faults that moved the robot state to Fault (`RtEvent::Fault`).
    pub faults: u64,
    /// The first of them: (cycle, wire code).
    pub first_fault: Option<(u64, u32)>,
    /// HAL reads or writes that failed (`RtEvent::HalError`).
    pub hal_errors: u64,
    /// Tasks that ended (`RtEvent::TaskFinished`).
    pub tasks_finished: u64,
}

impl Events {
    fn record(&mut self, e: RtEvent) {
        match e {
            RtEvent::ControllerFault { cycle, code } => {
                self.controller_faults += 1;
                self.last_controller_fault = Some((cycle, code));
            }
            RtEvent::Fault { cycle, code } => {
                self.faults += 1;
                self.first_fault.get_or_insert((cycle, code));
            }
            RtEvent::HalError { .. } => self.hal_errors += 1,
            RtEvent::TaskFinished { .. } => self.tasks_finished += 1,
            _ => {}
        }
    }
}

/// The daemon's cycle over `H`, between a read and its compute (see the module docs).
#[derive(Debug)]
pub struct Rig<H: Hal = SimHal> {
    /// The cycle; its `hal` is the robot (the simulator: set its environment, read its truth).
    pub cycle: Cycle<H>,
    /// What the cycle reported.
    pub events: Events,
    /// Allocations inside `Cycle::compute_and_write`, all steps (counted only when
    /// [`crate::alloc::CountingAllocator`] is the test binary's global allocator).
    pub allocations: usize,
    next_command: u64,
}

impl Rig<SimHal> {
    /// The simulated Panda of `scenario` in lockstep, the controller of `config` on its nominal
    /// model and the default safety limits, ready for the first compute.
    pub fn new(scenario: &Scenario, config: ControllerConfig) -> Self {
        let hal =
            SimHal::from_scenario(scenario, SimPacing::Lockstep).expect("the scenario builds");
        let model = hal.nominal_model().clone();
        Self::on(hal, model, config)
    }

    /// [`Rig::new`] with the default controller but `estimator`.
    pub fn with_estimator(scenario: &Scenario, estimator: EstimatorKind) -> Self {
        Self::new(
            scenario,
            ControllerConfig {
                estimator,
                ..ControllerConfig::default()
            },
        )
    }

    /// The simulator's ground truth at the end of the last step.
    pub fn truth(&self) -> GroundTruth {
        self.cycle.hal.ground_truth()
    }

    /// One step; the ground truth at its end.
    pub fn step_truth(&mut self) -> GroundTruth {
        self.step();
        self.truth()
    }

    /// `n` steps; the ground truth at the end (now, for `n = 0`).
    pub fn run(&mut self, n: usize) -> GroundTruth {
        for _ in 0..n {
            self.step();
        }
        self.truth()
    }
}

impl<H: Hal> Rig<H> {
    /// The cycle over `hal` (its first read is taken here) with the controller of `config` on
    /// `model` and the default safety limits.
    pub fn on(mut hal: H, model: osif_hal::model::PandaModel, config: ControllerConfig) -> Self {
        let caps = hal.capabilities();
        let initial = hal.read().expect("the first read");
        let controller =
            Controller::new(config, model, &caps, &initial).expect("the controller builds");
        let guard = Guard::new(SafetyLimits::default()).expect("the default limits are valid");
        let cycle = Cycle::new(hal, controller, guard, 1, initial).expect("the cycle builds");
        Self {
            cycle,
            events: Events::default(),
            allocations: 0,
            next_command: 1,
        }
    }

    /// One cycle: controller → guard → write on the state read last, then the next read.
    pub fn step(&mut self) {
        self.step_after_missed(0);
    }

    /// One cycle after `missed_run` missed deadlines in a row (the guard's deadline policy: a
    /// run of `SafetyLimits::max_missed_run` stops the robot, as a stalled RT loop does).
    pub fn step_after_missed(&mut self, missed_run: u32) {
        let (cycle, events) = (&mut self.cycle, &mut self.events);
        self.allocations += crate::alloc::allocations_in(|| {
            cycle.compute_and_write(missed_run, &mut |e| events.record(e));
        });
        if let Err(e) = self.cycle.read() {
            panic!("cycle {}: {e}", self.cycle.cycles());
        }
    }

    /// Applies a command now (after the last read, before the next compute); its verdict.
    pub fn command(&mut self, kind: RtCommandKind) -> RefusalReason {
        let id = self.next_command;
        self.next_command += 1;
        let events = &mut self.events;
        self.cycle
            .apply(&RtCommand { id, kind }, &mut |e| events.record(e))
            .reason
    }

    /// Starts a task; it must be accepted.
    pub fn start_task(&mut self, params: TaskParams) {
        let reason = self.command(RtCommandKind::StartTask(params));
        assert_eq!(reason, RefusalReason::Accepted, "start {params:?}");
    }

    /// Stops the running task (`osif stop`): its outcome is Stopped from the next step on.
    pub fn stop(&mut self) {
        assert_eq!(self.command(RtCommandKind::Stop), RefusalReason::Accepted);
    }

    /// `osif recover`: after a fault the controller is re-initialised at the measured state
    /// (`Controller::reset_to`); otherwise the remembered free-space tare is forgotten.
    pub fn recover(&mut self) {
        assert_eq!(
            self.command(RtCommandKind::Recover),
            RefusalReason::Accepted
        );
    }

    /// The controller's output of the last step.
    pub fn output(&self) -> &ControllerOutput {
        self.cycle.output()
    }

    /// The controller.
    pub fn controller(&self) -> &Controller {
        self.cycle.controller()
    }

    /// The state read last (the next step's input).
    pub fn state(&self) -> &JointState {
        self.cycle.last_state()
    }

    /// The robot state machine.
    pub fn robot_state(&self) -> RobotState {
        self.cycle.robot_state()
    }

    /// The guard's latched fault.
    pub fn guard_fault(&self) -> Option<FaultCode> {
        self.cycle.guard().fault()
    }

    /// A controller, guard or robot fault happened since the rig was built.
    pub fn faulted(&self) -> bool {
        self.events.controller_faults > 0 || self.events.faults > 0
    }

    /// The running (or last) task's outcome.
    pub fn outcome(&self) -> Option<TaskOutcome> {
        self.controller().task().map(|t| t.outcome())
    }
}

/// One logged cycle of [`run_task`].
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    pub t: f64,
    /// True contact force along the task axis (ground truth; against the task direction, +z on
    /// the robot for base -z), N.
    pub f_true: f64,
    /// True contact force on the robot, base frame, N.
    pub f_true_xyz: [f64; 3],
    pub f_hat: f64,
    pub alpha: f64,
    pub mode: Mode,
    pub k_t: f64,
    pub phase: Option<TaskPhase>,
    /// True TCP position along the task axis (z for base -z), m.
    pub tcp_z_true: f64,
    /// True TCP position, base frame, m.
    pub tcp_true: [f64; 3],
    pub in_contact: bool,
    pub sdre_fallback: bool,
}

/// What [`run_task`] saw.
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

    /// Prints one line with the figures the task tests assert on.
    pub fn print_summary(&self, name: &str, params: &TaskParams) {
        let (c, d) = self.contact_and_detection();
        println!(
            "{name}: outcome {:?}, guard {:?}, controller faults {}, switches {}, peak impact \
             {:.2} N (limit {}), peak {:.2} N, hold {:.2} N (ref {}), contact {:?} s, detection \
             {:?} s, tare {:?}",
            self.outcome,
            self.guard_fault,
            self.controller_faults,
            self.switches,
            self.peak_impact_force(),
            params.f_imp_max,
            self.peak_force(),
            self.hold_force(),
            params.f_ref,
            c,
            d,
            self.tare.map(|v| (v * 100.0).round() / 100.0)
        );
    }
}

/// Runs `params` on `scenario` with `estimator` for at most `max_s` simulated seconds: the
/// task starts on cycle 50 (the controller settles first) and the run stops 0.2 s after it
/// finished.
pub fn run_task(
    scenario: &Scenario,
    estimator: EstimatorKind,
    params: TaskParams,
    max_s: f64,
) -> RunResult {
    params
        .validate(&Default::default())
        .expect("valid task parameters");
    let mut rig = Rig::with_estimator(scenario, estimator);
    let steps = (max_s / 1e-3) as usize;
    let mut log = Vec::with_capacity(steps);
    let mut started = false;
    let mut finished_at = None;
    for k in 0..steps {
        if k == 50 {
            rig.start_task(params);
            started = true;
        }
        let (faults, t) = (rig.events.controller_faults, rig.state().time_s);
        let truth = rig.step_truth();
        let out = *rig.output();
        if rig.events.controller_faults > faults {
            println!(
                "controller fault at t = {t:.3}: {:?} (phase {:?})",
                out.fault, out.task_phase
            );
        }
        let axis = -out.task_direction;
        let f = nalgebra::Vector3::new(
            truth.contact_wrench[0],
            truth.contact_wrench[1],
            truth.contact_wrench[2],
        );
        log.push(Sample {
            t: truth.time_s,
            f_true: axis.dot(&f),
            f_true_xyz: f.into(),
            f_hat: out.f_hat,
            alpha: out.axis.alpha,
            mode: out.axis.mode,
            k_t: out.axis.k_t,
            phase: out.task_phase,
            tcp_z_true: axis.dot(&truth.tcp_position),
            tcp_true: truth.tcp_position.into(),
            in_contact: truth.in_contact,
            sdre_fallback: out.axis.sdre_fallback.is_some(),
        });
        if started && out.task_phase == Some(TaskPhase::Finished) && finished_at.is_none() {
            finished_at = Some(k);
        }
        if finished_at.is_some_and(|f| k > f + 200) {
            break;
        }
    }
    RunResult {
        outcome: rig.outcome(),
        guard_fault: rig.guard_fault(),
        controller_faults: rig.events.controller_faults,
        switches: rig.controller().axis().counters().phase_switches,
        tare: rig.output().tare.into(),
        log,
    }
}
