//! The whole controller of Figure 2, one RT-safe [`Controller::step`] per cycle:
//!
//! ```text
//! joint state ─► estimator (EKF | momentum observer | sensor) ─► τ̂_ext
//!             ─► wrench, eq. (3) ─► tare (spec §3) ─► f̂ = +f̂_ext,z
//!             ─► task (spec §5) ─► OSIF axis: fuzzy α (eq. 21), impact law (eq. 32) or
//!                force law (eq. 39-51), adaptation (eqs. 52-53)
//!             ─► Cartesian impedance, eqs. (1)-(2) ─► joint reference, eq. (4)
//!             ─► joint PID + compensation, eqs. (5), (7) ─► τ_cmd
//! ```
//!
//! The safety guard ([`crate::safety`]) is not inside: the daemon applies it to the output, and
//! tells the controller what was actually written ([`ControllerInput::tau_written_prev`]), which
//! is the estimators' known input for the next cycle.
//!
//! Decisions where the spec is silent:
//! * **Idle hold** (no task yet): a stiff hold of the start pose (K_max, D_max) that does *not*
//!   feed the untared wrench estimate into the impedance (its model-error bias of a few newtons
//!   would make the arm drift). After a task (or on [`Controller::hold`]) the hold is compliant:
//!   the tared wrench moves the reference, so a hold entered in contact releases the pressed
//!   force smoothly instead of keeping it. Only with an accepted tare: after a task that ended
//!   before its tare was done (or whose tare was rejected) the hold stays stiff, for the same
//!   reason as the idle hold.
//! * **Tare in contact** (defence in depth, [`crate::wrench::TareLimits`]): a task start
//!   raises the compliant reference to the measured TCP if it was below it, and the tare
//!   phase holds it (the target rises to the start height, never below the reference). The
//!   hold before may be pressing on something with its reference inside it: a stiff hold's
//!   eq. (4) feedback `K_pc (x_c - x)` keeps pushing the arm towards it (20 → 33 N in 6 s on
//!   10 kN/m), and a compliant hold's reference sits `f/K` above its target, which holding
//!   the target would push into the surface. A rejected tare ends the task with [`AbortReason::TareInContact`]
//!   in the same cycle and the stiff hold keeps the arm there. It presses a little harder for
//!   a while: the joint setpoint follows the raised reference at `K_pc` (eq. 4, 4 s), and
//!   until it arrives the PID integral winds towards the old setpoint (7.5 N start: peak
//!   +19 % at 15-25 s, +14 % at most after 50 s; bounded at 25 % by
//!   `the_hold_after_a_rejected_tare_presses_at_most_25_percent_harder`).
//!   [`Controller::reset_to`] forgets the last accepted tare.
//! * **Axis state** for the high-level laws is the compliant reference `x_c` on z (see
//!   [`crate::osif`]); x, y run at K_max, D_max towards the start pose, rotation at 100 N m/rad,
//!   ζ = 1 (spec §2).
//! * **Faults**: a failed block holds its last good value and the step reports the first
//!   failure in [`ControllerOutput::fault`]; the command is the last good command (the guard
//!   then latches and damps).

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use crate::adapt::{AdaptParams, Mode};
use crate::ekf::{Ekf, EkfConfig, EkfConfigError, EkfInput};
use crate::impedance::{
    CartesianImpedance, CompliantReference, ImpedanceConfig, ImpedanceConfigError, ImpedanceInput,
};
use crate::joint::{
    DynamicsCompensation, Jacobian, JointConfigError, JointFriction, JointPid, JointReference,
    JointReferenceConfig, JointReferenceInput, PidConfig,
};
use crate::observer::{
    MomentumObserver, MomentumObserverConfig, ObserverConfigError, SensorPassthrough,
};
use crate::osif::{AxisInput, AxisOutput, OsifAxis, OsifConfig, OsifConfigError};
use crate::task::{
    AbortReason, TaskDirective, TaskInput, TaskOutcome, TaskParams, TaskPhase, TaskRunner,
};
use crate::wrench::{
    DEFAULT_TARE_MAX_FORCE_N, DEFAULT_TARE_MAX_SHIFT_N, TareLimits, TarePhase, WrenchConfig,
    WrenchConfigError, WrenchEstimator, WrenchTare,
};
use nalgebra::{Rotation3, Vector3, Vector6};
use osif_hal::model::{Kinematics, PandaModel};
use osif_hal::{Capabilities, DOF, JointState, JointVector, TorqueConvention};
use serde::Deserialize;

/// Which external-torque estimate drives the controller (spec §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorKind {
    /// The EKF (sensorless, the default).
    #[default]
    Ekf,
    /// De Luca's momentum observer (sensorless baseline).
    Observer,
    /// The HAL's torque sensors (sensor-based OSIF).
    Sensor,
}

impl EstimatorKind {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Ekf => "ekf",
            Self::Observer => "observer",
            Self::Sensor => "sensor",
        }
    }
}

/// Everything the controller needs at setup. `Default` is the spec's (§2-§4, §7).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    pub estimator: EstimatorKind,
    pub ekf: EkfConfig,
    pub observer: MomentumObserverConfig,
    pub wrench: WrenchConfig,
    /// Tare: estimator settling, then averaging, in cycles (100 + 100 = 200 ms at 1 kHz).
    pub tare_settle_steps: u32,
    pub tare_average_steps: u32,
    /// Tare contact checks, N (> 0; inf disables): the averaged force's norm (absolute), and
    /// its change from the last accepted tare (relative). Defaults and their measurements:
    /// [`crate::wrench::TareLimits`].
    pub tare_max_force_n: f64,
    pub tare_max_shift_n: f64,
    pub impedance: ImpedanceConfig,
    pub joint_reference: JointReferenceConfig,
    pub pid: PidConfig,
    pub osif: OsifConfig,
    /// Control period, s (every block's `dt` must equal it).
    pub dt: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            estimator: EstimatorKind::Ekf,
            ekf: EkfConfig::default(),
            observer: MomentumObserverConfig::default(),
            wrench: WrenchConfig::default(),
            tare_settle_steps: 100,
            tare_average_steps: 100,
            tare_max_force_n: DEFAULT_TARE_MAX_FORCE_N,
            tare_max_shift_n: DEFAULT_TARE_MAX_SHIFT_N,
            impedance: ImpedanceConfig::default(),
            joint_reference: JointReferenceConfig::default(),
            pid: PidConfig::default(),
            osif: OsifConfig::default(),
            dt: 1e-3,
        }
    }
}

/// Why a controller could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerConfigError {
    #[error("ekf: {0}")]
    Ekf(#[from] EkfConfigError),
    #[error("observer: {0}")]
    Observer(#[from] ObserverConfigError),
    #[error("wrench: {0}")]
    Wrench(#[from] WrenchConfigError),
    #[error("impedance: {0}")]
    Impedance(#[from] ImpedanceConfigError),
    #[error("joint loop: {0}")]
    Joint(#[from] JointConfigError),
    #[error("osif: {0}")]
    Osif(#[from] OsifConfigError),
    /// The blocks disagree on the control period or the impedance mass.
    #[error("Inconsistent: {0}")]
    Inconsistent(&'static str),
    /// The HAL cannot serve this configuration (e.g. `sensor` without torque sensors).
    #[error("Unsupported: {0}")]
    Unsupported(&'static str),
    #[error("NonFinite: the initial joint state is not finite")]
    NonFiniteInitialState,
}

/// Why a cycle did not run cleanly (the first failure; the last good command is held). Its
/// code and description: osif-rt's `ToWire`, onto osif-msgs' `ControllerFaultCode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControllerFault {
    /// The joint state or the last written torque is not finite.
    NonFiniteInput,
    /// The EKF step failed (state held).
    Estimator,
    /// The wrench mapping failed.
    Wrench,
    /// The task-axis controller refused its input.
    Axis,
    /// The Cartesian impedance failed (e.g. the Euler singularity).
    Impedance,
    /// The joint reference failed.
    JointReference,
    /// The PID failed.
    Pid,
}

/// One cycle's input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerInput {
    /// This cycle's joint state.
    pub state: JointState,
    /// The torque the HAL received last cycle (after the safety guard), N m.
    pub tau_written_prev: JointVector,
}

/// What the controller is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ControlActivity {
    /// Holding a pose (no task).
    Hold,
    /// Running a task (see [`ControllerOutput::task_phase`]).
    Task,
}

/// One cycle's output: the command and the telemetry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerOutput {
    /// The torque command in the HAL's convention, N m (before the guard).
    pub tau_cmd: JointVector,
    /// The PID part (eq. 5), N m.
    pub tau_pid: JointVector,
    /// TCP pose (base frame).
    pub tcp_position: Vector3<f64>,
    pub tcp_rotation: Rotation3<f64>,
    /// TCP twist `J dq` (linear m/s, angular rad/s, base frame).
    pub tcp_twist: Vector6<f64>,
    /// Estimated external joint torque, N m.
    pub tau_ext: JointVector,
    /// Raw wrench estimate (on the robot, base frame), N and N m.
    pub wrench_raw: Vector6<f64>,
    /// The tare subtracted from it.
    pub tare: Vector6<f64>,
    /// The tared wrench (what the impedance and the laws use).
    pub wrench: Vector6<f64>,
    /// Contact force along the surface normal, tared, N (>= 0 pressing).
    pub f_hat: f64,
    /// The task axis this cycle (meaningful while a task runs).
    pub axis: AxisOutput,
    pub activity: ControlActivity,
    pub task_phase: Option<TaskPhase>,
    pub task_outcome: Option<TaskOutcome>,
    /// Compliant reference position and twist.
    pub p_c: Vector3<f64>,
    pub twist_c: Vector6<f64>,
    /// EKF health (true for the other estimators).
    pub estimator_healthy: bool,
    pub nis_average: f64,
    /// The wrench mapping is near a singularity.
    pub near_singular: bool,
    /// The first failure this cycle.
    pub fault: Option<ControllerFault>,
}

impl ControllerOutput {
    fn idle(axis: AxisOutput) -> Self {
        Self {
            tau_cmd: JointVector::zeros(),
            tau_pid: JointVector::zeros(),
            tcp_position: Vector3::zeros(),
            tcp_rotation: Rotation3::identity(),
            tcp_twist: Vector6::zeros(),
            tau_ext: JointVector::zeros(),
            wrench_raw: Vector6::zeros(),
            tare: Vector6::zeros(),
            wrench: Vector6::zeros(),
            f_hat: 0.0,
            axis,
            activity: ControlActivity::Hold,
            task_phase: None,
            task_outcome: None,
            p_c: Vector3::zeros(),
            twist_c: Vector6::zeros(),
            estimator_healthy: true,
            nis_average: 0.0,
            near_singular: false,
            fault: None,
        }
    }
}

/// Boxed at setup: the EKF's block covariance is several KiB.
#[derive(Debug, Clone)]
#[allow(
    clippy::disallowed_types,
    reason = "boxed once at setup; the step only borrows"
)]
enum Estimator {
    Ekf(Box<Ekf>),
    Observer(Box<MomentumObserver>),
    Sensor(SensorPassthrough),
}

impl Estimator {
    /// The configured estimator at the initial state (setup; allocates).
    #[allow(
        clippy::disallowed_types,
        reason = "boxed once at setup; the step only borrows"
    )]
    fn new(
        cfg: &ControllerConfig,
        model: &PandaModel,
        q0: &JointVector,
        dq0: &JointVector,
    ) -> Result<Self, ControllerConfigError> {
        Ok(match cfg.estimator {
            EstimatorKind::Ekf => Self::Ekf(Box::new(Ekf::new(cfg.ekf, q0)?)),
            EstimatorKind::Observer => Self::Observer(Box::new(MomentumObserver::new(
                cfg.observer,
                model,
                q0,
                dq0,
            )?)),
            EstimatorKind::Sensor => Self::Sensor(SensorPassthrough::new()),
        })
    }
}

/// Why a command was refused (nothing changed).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CommandError {
    #[error("task parameters: {0}")]
    Params(#[from] crate::task::TaskParamError),
    #[error("references: {0}")]
    References(#[from] crate::osif::OsifStepError),
    #[error("NoTask: no task is running")]
    NoTask,
}

/// The controller (built at setup; [`Controller::step`] is RT-safe).
#[derive(Debug, Clone)]
pub struct Controller {
    cfg: ControllerConfig,
    model: PandaModel,
    comp: DynamicsCompensation,
    estimator: Estimator,
    wrench: WrenchEstimator,
    tare: WrenchTare,
    axis: OsifAxis,
    impedance: CartesianImpedance,
    joint_ref: JointReference,
    pid: JointPid,
    task: Option<TaskRunner>,
    /// Hold / task targets: start pose of the current activity.
    p_hold: Vector3<f64>,
    r_hold: Rotation3<f64>,
    /// The hold feeds the wrench into the impedance (after a task or an explicit hold).
    compliant_hold: bool,
    comp_prev: JointVector,
    first: bool,
    last: ControllerOutput,
    sdre_fallbacks: u64,
}

impl Controller {
    /// Validates the configuration against the model and the HAL and builds every block at the
    /// initial state (setup; allocates).
    pub fn new(
        cfg: ControllerConfig,
        model: PandaModel,
        caps: &Capabilities,
        initial: &JointState,
    ) -> Result<Self, ControllerConfigError> {
        let dt = cfg.dt;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ControllerConfigError::Inconsistent(
                "dt must be finite and > 0",
            ));
        }
        let same = |a: f64| (a - dt).abs() <= 1e-12;
        if !(same(cfg.ekf.dt)
            && same(cfg.observer.dt)
            && same(cfg.impedance.dt)
            && same(cfg.joint_reference.dt)
            && same(cfg.pid.dt)
            && same(cfg.osif.dt))
        {
            return Err(ControllerConfigError::Inconsistent(
                "every block's dt must equal the control period",
            ));
        }
        if (cfg.impedance.mass_t - cfg.osif.sdre.m).abs() > 1e-12 {
            return Err(ControllerConfigError::Inconsistent(
                "the impedance mass must equal the high-level laws' M",
            ));
        }
        if cfg.estimator == EstimatorKind::Sensor && !caps.has_torque_sensors {
            return Err(ControllerConfigError::Unsupported(
                "estimator = \"sensor\" needs a HAL with torque sensors",
            ));
        }
        let q0 = initial.q;
        let dq0 = initial.dq;
        if q0.iter().chain(dq0.iter()).any(|v| !v.is_finite()) {
            return Err(ControllerConfigError::NonFiniteInitialState);
        }
        let comp = DynamicsCompensation {
            convention: caps.torque_convention,
            friction: match caps.torque_convention {
                TorqueConvention::Full => Some(JointFriction::panda()),
                TorqueConvention::ExcludesGravityAndFriction => None,
            },
        };
        let estimator = Estimator::new(&cfg, &model, &q0, &dq0)?;
        let kin = model.forward_kinematics(&q0);
        let p0 = kin.tcp.translation.vector;
        let r0 = kin.tcp.rotation;
        let axis = OsifAxis::new(cfg.osif)?;
        let idle_axis = idle_axis_output(&cfg.osif.adapt, p0.z);
        let mut c = Self {
            cfg,
            comp,
            estimator,
            wrench: WrenchEstimator::new(cfg.wrench)?,
            tare: WrenchTare::new(cfg.tare_settle_steps, cfg.tare_average_steps)?.with_limits(
                TareLimits {
                    max_force_n: cfg.tare_max_force_n,
                    max_shift_n: cfg.tare_max_shift_n,
                },
            )?,
            axis,
            impedance: CartesianImpedance::new(cfg.impedance, &p0, &r0)?,
            joint_ref: JointReference::new(cfg.joint_reference, &q0)?,
            pid: JointPid::new(cfg.pid)?,
            task: None,
            p_hold: p0,
            r_hold: r0,
            compliant_hold: false,
            comp_prev: JointVector::zeros(),
            first: true,
            last: ControllerOutput::idle(idle_axis),
            sdre_fallbacks: 0,
            model,
        };
        c.last.tcp_position = p0;
        c.last.tcp_rotation = r0;
        c.last.p_c = p0;
        Ok(c)
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    pub fn model(&self) -> &PandaModel {
        &self.model
    }

    /// The running (or last finished) task.
    pub fn task(&self) -> Option<&TaskRunner> {
        self.task.as_ref()
    }

    /// The task-axis controller (switching force, counters).
    pub fn axis(&self) -> &OsifAxis {
        &self.axis
    }

    /// The wrench tare (phase, rejection, the last accepted force).
    pub fn wrench_tare(&self) -> &WrenchTare {
        &self.tare
    }

    /// Forgets the last accepted tare, so the next task's tare is judged by the absolute check
    /// alone (after a deliberate payload change, which the relative check would refuse).
    /// RT-safe.
    pub fn forget_tare(&mut self) {
        self.tare.clear_history();
    }

    /// The last output.
    pub fn last_output(&self) -> &ControllerOutput {
        &self.last
    }

    /// SDRE fallbacks since construction.
    pub fn sdre_fallbacks(&self) -> u64 {
        self.sdre_fallbacks
    }

    /// Starts a task from the current compliant pose (params validated by the caller with
    /// [`TaskParams::validate`]; the references are re-checked here). RT-safe; on error
    /// nothing changes.
    pub fn start_task(&mut self, params: TaskParams) -> Result<(), CommandError> {
        self.axis.start(params.f_imp_max, params.f_ref)?;
        let r = *self.impedance.reference();
        // After a task (or a hold) the arm rests at its commanded hold height, which the
        // compliant reference may still be settling towards (the retract ends within 1 mm):
        // starting the next task from the reference instead walked repeated probes down by
        // ~0.6 mm each, into the surface after ~28 (found by the soak test).
        let z_start = if self.compliant_hold {
            self.p_hold.z
        } else {
            r.p_c.z
        };
        // The tare phase holds the arm where it is (module docs): the compliant reference is
        // never below the arm (a reference inside a surface the arm rests on would press it
        // harder), and otherwise stays where it was — in free space the arm sits below its
        // reference by the static tracking error, and re-anchoring the reference at the arm
        // would move it during the tare and bias the tare (found by the 1-hour soak: the hold
        // after each task settled up to 0.9 mm low). The hold target is the start height, but
        // never below the reference.
        let arm_z = self.last.tcp_position.z;
        let mut anchor = r.p_c;
        anchor.z = r.p_c.z.max(arm_z);
        self.impedance.reset(&anchor, &r.r_c);
        self.p_hold = anchor;
        self.p_hold.z = z_start.max(anchor.z);
        self.r_hold = r.r_c;
        self.tare.reset();
        self.task = Some(TaskRunner::new(params, z_start));
        Ok(())
    }

    /// Live references for the running task (last value wins). RT-safe; on error nothing
    /// changes.
    pub fn set_references(&mut self, f_imp_max: f64, f_ref: f64) -> Result<(), CommandError> {
        let task = self.task.as_mut().ok_or(CommandError::NoTask)?;
        if task.phase() == TaskPhase::Finished {
            return Err(CommandError::NoTask);
        }
        self.axis.set_references(f_imp_max, f_ref)?;
        task.set_references(f_imp_max, f_ref);
        Ok(())
    }

    /// Stops the running task (`reason`: a stop command, a lost lease, a fault): in contact
    /// the task retracts first, otherwise it finishes at once and the arm holds. RT-safe.
    pub fn abort_task(&mut self, reason: AbortReason) {
        let z = self.impedance.reference().p_c.z;
        if let Some(t) = self.task.as_mut() {
            t.abort(reason, z);
        }
    }

    /// Holds the current compliant pose (compliant: a pressed force is released; stiff when
    /// no tare was accepted, see the module docs). Aborts a running task. RT-safe.
    pub fn hold(&mut self) {
        if let Some(t) = self.task.as_mut() {
            t.stop_now(AbortReason::Stopped);
        }
        let r = *self.impedance.reference();
        self.p_hold = r.p_c;
        self.r_hold = r.r_c;
        self.compliant_hold = true;
    }

    /// Re-initialises the estimator, the references and the integrators at the measured state
    /// (after a fault is recovered), and forgets the last accepted tare (the relative tare
    /// check starts afresh). RT-safe.
    pub fn reset_to(&mut self, state: &JointState) {
        let kin = self.model.forward_kinematics(&state.q);
        let p = kin.tcp.translation.vector;
        let r = kin.tcp.rotation;
        self.impedance.reset(&p, &r);
        self.joint_ref.reset(&state.q);
        self.pid.reset();
        self.tare.reset();
        self.tare.clear_history();
        self.task = None;
        self.p_hold = p;
        self.r_hold = r;
        self.compliant_hold = false;
        self.first = true;
        match &mut self.estimator {
            Estimator::Ekf(e) => e.reset(&state.q, &state.dq, &JointVector::zeros()),
            Estimator::Observer(o) => o.reset(&self.model, &state.q, &state.dq),
            Estimator::Sensor(_) => {}
        }
    }

    /// One control cycle, in Figure 2's order. RT-safe: no allocation, no panic, bounded work.
    pub fn step(&mut self, input: &ControllerInput, out: &mut ControllerOutput) {
        // The cycle is computed straight into the caller's buffer, starting from the last good
        // output: two copies of the ~1 KiB output per cycle instead of four (it was built in a
        // local, returned by value, stored, then copied out).
        *out = self.last;
        match self.try_step(input, out) {
            Ok(()) => self.last = *out,
            Err(fault) => {
                self.last.fault = Some(fault);
                *out = self.last;
            }
        }
    }

    /// One cycle into `out` (which holds the last good output on entry; on error the caller
    /// discards it).
    fn try_step(
        &mut self,
        input: &ControllerInput,
        out: &mut ControllerOutput,
    ) -> Result<(), ControllerFault> {
        let s = &input.state;
        let finite = |v: &JointVector| v.iter().all(|x| x.is_finite());
        if !(finite(&s.q) && finite(&s.dq) && finite(&input.tau_written_prev)) {
            return Err(ControllerFault::NonFiniteInput);
        }
        let kin = self.model.forward_kinematics(&s.q);
        let jac = self.model.tcp_jacobian(&kin);
        out.fault = None;
        out.tcp_position = kin.tcp.translation.vector;
        out.tcp_rotation = kin.tcp.rotation;
        out.tcp_twist = jac * s.dq;

        // 1. External torque (Sec. IV).
        let tau_ext = self.external_torque(input, &kin, &jac, out)?;
        out.tau_ext = tau_ext;

        // 2. Wrench, eq. (3), and the tare (spec §3) while a task is in its tare phase.
        let (wrench, tare_accepted) = self.tared_wrench(&jac, &tau_ext, out)?;
        // Contact force along the surface normal (+z): see `osif` for the sign.
        let f_hat = wrench[2];
        out.f_hat = f_hat;

        // 3. Task and task axis (Secs. V-VIII).
        let target = self.task_and_axis(f_hat, tare_accepted, out)?;

        // 4. Cartesian impedance, eqs. (1)-(2).
        let c = *self
            .impedance
            .step(&ImpedanceInput {
                p_d: target.p_d,
                r_d: self.r_hold,
                twist_d: target.twist_d,
                wrench: if target.feed_wrench {
                    wrench
                } else {
                    Vector6::zeros()
                },
                stiffness_t: target.stiffness,
                damping_t: target.damping,
            })
            .map_err(|_| ControllerFault::Impedance)?;
        out.p_c = c.p_c;
        out.twist_c = c.twist_c;

        // 5. Joint reference, eq. (4); 6. PID + compensation, eqs. (5), (7).
        self.joint_torque(s, &kin, &jac, &c, out)
    }

    /// Step 1: the external joint torque from the configured estimator. The known input is
    /// what was applied last cycle; the first cycle (re)initialises the estimator instead.
    fn external_torque(
        &mut self,
        input: &ControllerInput,
        kin: &Kinematics<DOF>,
        jac: &Jacobian,
        out: &mut ControllerOutput,
    ) -> Result<JointVector, ControllerFault> {
        let s = &input.state;
        let u_prev = input.tau_written_prev - self.comp_prev;
        let first = self.first;
        self.first = false;
        let tau_ext = match &mut self.estimator {
            Estimator::Ekf(ekf) => {
                if first {
                    ekf.reset(&s.q, &s.dq, &JointVector::zeros());
                    ekf.estimate().tau_ext
                } else {
                    let sp = self.joint_ref.setpoint();
                    let e = ekf
                        .step(
                            &self.model,
                            &EkfInput {
                                q: s.q,
                                dq: s.dq,
                                tau_pid: u_prev,
                                jacobian: *jac,
                                q_d: sp.q_d,
                                dq_d: sp.dq_d,
                                int_q_d: sp.int_q_d,
                            },
                        )
                        .map_err(|_| ControllerFault::Estimator)?;
                    out.estimator_healthy = e.healthy;
                    out.nis_average = e.nis_average;
                    e.tau_ext
                }
            }
            Estimator::Observer(obs) => {
                if first {
                    obs.reset(&self.model, &s.q, &s.dq);
                    JointVector::zeros()
                } else {
                    // tau_m: what the motors applied net of friction (see `observer`).
                    let tau_m = match self.comp.convention {
                        TorqueConvention::ExcludesGravityAndFriction => {
                            // This cycle's kinematics: no second set of sines and cosines.
                            input.tau_written_prev + self.model.gravity_torque_with(kin)
                        }
                        TorqueConvention::Full => {
                            let f = self.comp.friction.map(|f| f.torque(&s.dq));
                            input.tau_written_prev - f.unwrap_or_else(JointVector::zeros)
                        }
                    };
                    *obs.step(&self.model, &s.q, &s.dq, &tau_m)
                        .map_err(|_| ControllerFault::Estimator)?
                }
            }
            Estimator::Sensor(sensor) => *sensor
                .step(&s.tau_ext_sensor)
                .map_err(|_| ControllerFault::Estimator)?,
        };
        Ok(tau_ext)
    }

    /// Step 2: the wrench of eq. (3), tared while a task is in its tare phase or once a tare is
    /// done (spec §3), and whether a tare was accepted (only then is the wrench fit to move a
    /// hold, module docs).
    fn tared_wrench(
        &mut self,
        jac: &Jacobian,
        tau_ext: &JointVector,
        out: &mut ControllerOutput,
    ) -> Result<(Vector6<f64>, bool), ControllerFault> {
        let w = *self
            .wrench
            .step(jac, tau_ext)
            .map_err(|_| ControllerFault::Wrench)?;
        out.wrench_raw = w.wrench;
        out.near_singular = w.near_singular;
        let task_taring = self
            .task
            .as_ref()
            .is_some_and(|t| t.phase() == TaskPhase::Tare);
        let wrench = if task_taring || self.tare.phase() == TarePhase::Done {
            self.tare.step(&w.wrench)
        } else {
            w.wrench
        };
        out.tare = *self.tare.tare();
        out.wrench = wrench;
        Ok((wrench, self.tare.phase() == TarePhase::Done))
    }

    /// Step 3: the task's directive and, while it drives the axis, the OSIF axis (fuzzy α,
    /// impact or force law, adaptation): what the impedance tracks this cycle. Without a
    /// running task, the hold of the module docs.
    fn task_and_axis(
        &mut self,
        f_hat: f64,
        tare_accepted: bool,
        out: &mut ControllerOutput,
    ) -> Result<ImpedanceTarget, ControllerFault> {
        let reference = *self.impedance.reference();
        let mut target = ImpedanceTarget {
            stiffness: Vector3::repeat(self.cfg.osif.adapt.k_max),
            damping: Vector3::repeat(self.cfg.osif.adapt.d_max),
            p_d: self.p_hold,
            twist_d: Vector6::zeros(),
            feed_wrench: self.compliant_hold && tare_accepted,
        };
        out.activity = ControlActivity::Hold;
        out.task_phase = None;
        out.task_outcome = None;
        if let Some(task) = self.task.as_mut() {
            if self.tare.phase() == TarePhase::Rejected {
                // Finishes the task this cycle, before any approach.
                task.reject_tare();
            }
            let directive = task.step(&TaskInput {
                dt: self.cfg.dt,
                z: reference.p_c.z,
                f_hat,
                mode: self.axis.mode(),
                tare_done: tare_accepted,
            });
            out.task_phase = Some(directive.phase);
            out.task_outcome = Some(task.outcome());
            if directive.phase == TaskPhase::Finished {
                if !self.compliant_hold {
                    // The task just finished: hold where it ended, compliantly; after a
                    // retract, at the start height itself (`TaskRunner::hold_z`), so repeated
                    // tasks do not walk down.
                    self.p_hold = reference.p_c;
                    if let Some(z) = task.hold_z() {
                        self.p_hold.z = z;
                    }
                    self.r_hold = reference.r_c;
                    self.compliant_hold = true;
                }
                target.p_d = self.p_hold;
                target.feed_wrench = tare_accepted;
            } else {
                out.activity = ControlActivity::Task;
                self.compliant_hold = false;
                target.feed_wrench = directive.phase != TaskPhase::Tare;
                if directive.axis_active {
                    self.axis_step(&directive, f_hat, &reference, &mut target, out)?;
                } else if let Some(z) = directive.retract_z {
                    target.p_d.z = z;
                }
            }
        }
        if self.task.is_none() || out.activity == ControlActivity::Hold {
            out.axis = idle_axis_output(&self.cfg.osif.adapt, reference.p_c.z);
        }
        Ok(target)
    }

    /// The OSIF axis on z (eq. 20) while the task drives it: the task's force reference, then
    /// the adapted K_t, D_t (eqs. 52-53) and the set-point z_d, ż_d of the active law.
    fn axis_step(
        &mut self,
        directive: &TaskDirective,
        f_hat: f64,
        reference: &CompliantReference,
        target: &mut ImpedanceTarget,
        out: &mut ControllerOutput,
    ) -> Result<(), ControllerFault> {
        let (f_imp, _) = self.axis.references();
        if (self.axis.references().1 - directive.f_ref).abs() > 0.0 {
            self.axis
                .set_references(f_imp, directive.f_ref)
                .map_err(|_| ControllerFault::Axis)?;
        }
        let a = self
            .axis
            .step(&AxisInput {
                f_hat,
                z: reference.p_c.z,
                zdot: reference.twist_c[2],
            })
            .map_err(|_| ControllerFault::Axis)?;
        out.axis = a;
        if a.sdre_fallback.is_some() {
            self.sdre_fallbacks = self.sdre_fallbacks.saturating_add(1);
        }
        target.stiffness.z = a.k_t;
        target.damping.z = a.d_t;
        target.p_d.z = a.z_d;
        target.twist_d[2] = a.zdot_d;
        Ok(())
    }

    /// Steps 5-6: the joint reference of eq. (4) from the compliant reference, then the PID and
    /// the dynamics compensation, eqs. (5), (7), into `out.tau_cmd`.
    fn joint_torque(
        &mut self,
        s: &JointState,
        kin: &Kinematics<DOF>,
        jac: &Jacobian,
        c: &CompliantReference,
        out: &mut ControllerOutput,
    ) -> Result<(), ControllerFault> {
        let sp = *self
            .joint_ref
            .step(&JointReferenceInput {
                q: s.q,
                p: kin.tcp.translation.vector,
                r: kin.tcp.rotation,
                jacobian: *jac,
                p_c: c.p_c,
                r_c: c.r_c,
                twist_c: c.twist_c,
            })
            .map_err(|_| ControllerFault::JointReference)?;
        // From this cycle's kinematics (bit-identical to `torque(q, dq)`): the RNEA reuses the
        // controller's sines and cosines instead of computing its own.
        let comp = self.comp.torque_with(&self.model, kin, &s.dq);
        let torque = *self
            .pid
            .step(&sp, &s.q, &s.dq, &comp)
            .map_err(|_| ControllerFault::Pid)?;
        self.comp_prev = comp;
        out.tau_cmd = torque.tau_cmd;
        out.tau_pid = torque.tau_pid;
        Ok(())
    }
}

/// What the Cartesian impedance tracks this cycle (eqs. 1-2): the adapted stiffness and
/// damping per axis, the set-point and its twist, and whether the tared wrench drives it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ImpedanceTarget {
    stiffness: Vector3<f64>,
    damping: Vector3<f64>,
    p_d: Vector3<f64>,
    twist_d: Vector6<f64>,
    feed_wrench: bool,
}

fn idle_axis_output(adapt: &AdaptParams, z: f64) -> AxisOutput {
    AxisOutput {
        alpha: 0.0,
        mode: Mode::Impact,
        k_t: adapt.k_max,
        d_t: adapt.d_max,
        z_d: z,
        zdot_d: 0.0,
        u: 0.0,
        v_ref: 0.0,
        z_c: f64::NAN,
        push: 0.0,
        force_integral: 0.0,
        sdre_solved: false,
        sdre_fallback: None,
        impact_saturated: false,
        switched: false,
    }
}
