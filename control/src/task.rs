//! The probe and assemble tasks of osif-spec §5 as pure, deterministic state machines: phases,
//! completion and abort reasons. The daemon and the in-process experiments run this same code
//! through [`crate::controller::Controller`].
//!
//! **probe**: tare in free space → approach along -z under impact control → contact (the
//! switch to force control) → the force settles at f_ref → hold for `hold_s` → retract to the
//! start pose. **assemble**: the same (x, y stay compliant at K_max, D_max, spec §2); when the part slides
//! (the switch back to impact control) the approach resumes; done when the insertion depth
//! (the travel below the start) is reached and the force has settled; then release and retract.
//!
//! Decisions where the spec is silent:
//! * **Settled**: `|f̂ - f_ref| <= max(5 % f_ref, 1 N)` for 100 ms in force mode (the
//!   sensorless estimate has ~0.35 N RMS noise: a 2 % band would never hold still).
//! * **Force abort**: `f̂ > max(2 f_ref, f_ref + 20 N)` → abort and retract.
//! * **No contact**: `max_travel_m` travelled below the start without a switch → abort and hold
//!   (nothing is pressed, so there is nothing to release). After a contact was lost (the part
//!   slid, or the surface went away) the approach resumes with the same budget, counted from
//!   the height where the contact was lost.
//! * **Timeout**: the whole task (not counting the retract) exceeds `timeout_s` → abort; in
//!   contact the arm retracts first.
//! * **Retract**: the z target returns to the start height at 20 mm/s; done within 1 mm.
//! * **Release** (assemble): the force reference ramps to zero over 0.3 s before the retract
//!   (a HAL with a gripper would open it here; the simulated one has none).
//! * **Tare in contact**: when the controller rejects the tare (the average looked like
//!   contact, see [`crate::wrench::TareLimits`]) the task finishes at once with
//!   [`AbortReason::TareInContact`], without an approach: the arm holds where it is. When the
//!   rejected average is a weight hanging at the TCP ([`crate::wrench::PayloadCheck`]) the
//!   reason is [`AbortReason::PayloadDetected`] instead (or, with `tare-payload = "apply"`, the
//!   controller adds the estimated payload to its model and tares again, see
//!   [`crate::controller`]).

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use crate::adapt::Mode;
use serde::Deserialize;

/// Which task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskKind {
    Probe,
    Assemble,
}

impl TaskKind {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Probe => "probe",
            Self::Assemble => "assemble",
        }
    }

    /// The kind named [`TaskKind::as_str`].
    pub fn from_name(name: &str) -> Option<Self> {
        [Self::Probe, Self::Assemble]
            .into_iter()
            .find(|k| k.as_str() == name)
    }
}

/// The frame a task's direction is given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DirectionFrame {
    /// The robot base frame O.
    Base,
    /// The TCP frame at the task's start (`(0, 0, 1)` is the TCP's z axis).
    Tool,
}

/// Base -z: the approach direction of a task that names none.
pub const BASE_DOWN: [f64; 3] = [0.0, 0.0, -1.0];

/// How far from unit length a direction may be (it is normalised at the task start).
pub const DIRECTION_TOLERANCE: f64 = 1e-3;

/// A task request (validated by [`TaskParams::validate`] before it reaches the RT thread).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskParams {
    pub kind: TaskKind,
    /// Impact-force limit f_ref_imp (eq. 30), N.
    pub f_imp_max: f64,
    /// Contact-force reference f_ref, N.
    pub f_ref: f64,
    /// Hold time once settled, s.
    pub hold_s: f64,
    /// Travel below the start without contact before giving up, m.
    pub max_travel_m: f64,
    /// Whole-task timeout (approach, contact, hold), s.
    pub timeout_s: f64,
    /// Assemble: the insertion is complete when the TCP has travelled this far below the
    /// task's start height (and the force has settled), m. (From the start, not from the
    /// first contact: with an aligned part the first contact the estimate sees is the bottom.)
    pub depth_m: f64,
    /// The approach direction (unit within [`DIRECTION_TOLERANCE`], normalised at the start), in
    /// `direction_frame`. Every height of this module ("below", z) is the coordinate along
    /// `-direction`.
    pub direction: [f64; 3],
    pub direction_frame: DirectionFrame,
    /// Declared free-space clearance along the direction, crossed first at the clearance speed
    /// (`[controller.impact] clear-speed`), m; 0 = none; less than `max_travel_m`.
    pub clear_m: f64,
    /// The stiffest surface this task may meet, N/m: the impact-model approach chooses its
    /// speed for it ([`crate::impact::impact_model_speed`]); 0 = the configured
    /// `[controller.impact] k-e-max`; else within [`K_E_MAX_RANGE`].
    pub k_e_max: f64,
}

/// A task's own K_e,max when not the configured one (0), N/m: the range of
/// `[controller.impact] k-e-max` (and of the wire's `K_E_MAX_RANGE`).
pub const K_E_MAX_RANGE: [f64; 2] = [100.0, 1e7];

impl TaskParams {
    /// A probe with the paper's values: 10 N impact limit, 30 N, 2 s hold, 10 cm, 60 s.
    pub fn probe() -> Self {
        Self {
            kind: TaskKind::Probe,
            f_imp_max: 10.0,
            f_ref: 30.0,
            hold_s: 2.0,
            max_travel_m: 0.1,
            timeout_s: 60.0,
            depth_m: 0.0,
            direction: BASE_DOWN,
            direction_frame: DirectionFrame::Base,
            clear_m: 0.0,
            k_e_max: 0.0,
        }
    }

    /// The same task along `direction` in `frame`.
    pub fn along(self, direction: [f64; 3], frame: DirectionFrame) -> Self {
        Self {
            direction,
            direction_frame: frame,
            ..self
        }
    }

    /// An assembly with the paper's values; the shipped scenarios start 3 cm above a 2 cm deep
    /// shaft, so the part is home 5 cm below the start.
    pub fn assemble() -> Self {
        Self {
            kind: TaskKind::Assemble,
            depth_m: 0.05,
            ..Self::probe()
        }
    }
}

/// Which task parameter was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskField {
    FImpMax,
    FRef,
    HoldS,
    MaxTravelM,
    TimeoutS,
    DepthM,
    Direction,
    ClearM,
    KeMax,
}

impl TaskField {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::FImpMax => "f_imp_max",
            Self::FRef => "f_ref",
            Self::HoldS => "hold_s",
            Self::MaxTravelM => "max_travel_m",
            Self::TimeoutS => "timeout_s",
            Self::DepthM => "depth_m",
            Self::Direction => "direction",
            Self::ClearM => "clear_m",
            Self::KeMax => "k_e_max",
        }
    }
}

/// Why task parameters were refused (nothing was started).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TaskParamError {
    #[error("NotFinite: `{}` is not a finite number", .0.as_str())]
    NotFinite(TaskField),
    #[error("OutOfRange: `{}` = {value} is outside [{min}, {max}]", .field.as_str())]
    OutOfRange {
        field: TaskField,
        value: f64,
        min: f64,
        max: f64,
    },
}

/// The accepted ranges and the defaults inside them (the daemon's `[tasks]` table). One type
/// with the wire validators of osif-msgs, which is why it is defined in osif-params.
pub use osif_params::TaskLimits;

impl TaskParams {
    /// The default request of a task kind: the limits' `default_*` values (`depth_m` is 0 for
    /// a probe).
    pub fn defaults(kind: TaskKind, limits: &TaskLimits) -> Self {
        Self {
            kind,
            f_imp_max: limits.default_f_imp_max,
            f_ref: limits.default_f_ref,
            hold_s: limits.default_hold_s,
            max_travel_m: limits.default_max_travel_m,
            timeout_s: limits.default_timeout_s,
            depth_m: match kind {
                TaskKind::Probe => 0.0,
                TaskKind::Assemble => limits.default_depth_m,
            },
            direction: BASE_DOWN,
            direction_frame: DirectionFrame::Base,
            clear_m: 0.0,
            k_e_max: 0.0,
        }
    }

    /// Every field finite and in range (the first failing field is named). `depth_m` is
    /// checked for assemble only.
    pub fn validate(&self, limits: &TaskLimits) -> Result<(), TaskParamError> {
        let mut fields = field_checks(self, limits);
        if self.kind == TaskKind::Probe {
            fields[5] = None;
        }
        for (field, value, [min, max]) in fields.into_iter().flatten() {
            if !value.is_finite() {
                return Err(TaskParamError::NotFinite(field));
            }
            if !(value >= min && value <= max) {
                return Err(TaskParamError::OutOfRange {
                    field,
                    value,
                    min,
                    max,
                });
            }
        }
        let d = self.direction;
        if d.iter().any(|v| !v.is_finite()) {
            return Err(TaskParamError::NotFinite(TaskField::Direction));
        }
        let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let tol = DIRECTION_TOLERANCE;
        if !(norm >= 1.0 - tol && norm <= 1.0 + tol) {
            return Err(TaskParamError::OutOfRange {
                field: TaskField::Direction,
                value: norm,
                min: 1.0 - tol,
                max: 1.0 + tol,
            });
        }
        if !self.clear_m.is_finite() {
            return Err(TaskParamError::NotFinite(TaskField::ClearM));
        }
        // The clearance leaves travel to find the surface in (open upper bound).
        if !(self.clear_m >= 0.0 && self.clear_m < self.max_travel_m) {
            return Err(TaskParamError::OutOfRange {
                field: TaskField::ClearM,
                value: self.clear_m,
                min: 0.0,
                max: self.max_travel_m,
            });
        }
        if !self.k_e_max.is_finite() {
            return Err(TaskParamError::NotFinite(TaskField::KeMax));
        }
        let [lo, hi] = K_E_MAX_RANGE;
        if !(self.k_e_max == 0.0 || (self.k_e_max >= lo && self.k_e_max <= hi)) {
            return Err(TaskParamError::OutOfRange {
                field: TaskField::KeMax,
                value: self.k_e_max,
                min: lo,
                max: hi,
            });
        }
        Ok(())
    }
}

type FieldCheck = Option<(TaskField, f64, [f64; 2])>;

fn field_checks(p: &TaskParams, l: &TaskLimits) -> [FieldCheck; 6] {
    [
        Some((TaskField::FImpMax, p.f_imp_max, l.f_imp_max)),
        Some((TaskField::FRef, p.f_ref, l.f_ref)),
        Some((TaskField::HoldS, p.hold_s, l.hold_s)),
        Some((TaskField::MaxTravelM, p.max_travel_m, l.max_travel_m)),
        Some((TaskField::TimeoutS, p.timeout_s, l.timeout_s)),
        Some((TaskField::DepthM, p.depth_m, l.depth_m)),
    ]
}

/// Where a task is (its wire code: osif-rt's `ToWire`, onto osif-msgs' `TaskPhaseCode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskPhase {
    /// Free space, still: the estimator converges and the wrench is tared.
    Tare,
    /// Crossing the declared free-space clearance at the clearance speed.
    Clear,
    /// Moving down under impact control.
    Approach,
    /// In force control, not yet settled.
    Contact,
    /// Settled at f_ref, holding for `hold_s`.
    Hold,
    /// Assemble: the force reference ramps to zero.
    Release,
    /// Back to the start height.
    Retract,
    /// Finished (see the outcome).
    Finished,
}

/// Why a task was aborted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AbortReason {
    /// `max_travel_m` below the start without contact.
    NoContact,
    /// The contact force exceeded the task's abort level.
    ForceLimit,
    /// The task took longer than `timeout_s`.
    Timeout,
    /// The controller or the guard faulted.
    Fault,
    /// A stop command (or a lost lease).
    Stopped,
    /// The tare at the task start looked like contact (rejected): nothing moved.
    TareInContact,
    /// A force above the threshold where none was expected (inside the declared clearance).
    UnexpectedContact,
    /// The tare at the task start measured a weight hanging at the TCP in free space, an
    /// undeclared payload (rejected, not a contact; `crate::wrench::PayloadDiagnosis`, the
    /// mass in `Controller::wrench_tare`): nothing moved. Declare it (`[controller]
    /// payload-mass-kg`, `payload-com-m`) or let the tare apply it (`tare-payload = "apply"`).
    PayloadDetected,
}

impl AbortReason {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::NoContact => "no contact within max travel",
            Self::ForceLimit => "contact force above the abort level",
            Self::Timeout => "timeout",
            Self::Fault => "fault",
            Self::Stopped => "stopped",
            Self::TareInContact => "the tare measured a contact force",
            Self::UnexpectedContact => "a contact inside the declared clearance",
            Self::PayloadDetected => {
                "the tare measured an undeclared payload: set [controller] payload-mass-kg \
                 (and payload-com-m), or tare-payload = \"apply\""
            }
        }
    }
}

/// How a task ended (or that it has not). Its wire code: osif-rt's `ToWire`, onto osif-msgs'
/// `TaskOutcomeCode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskOutcome {
    Running,
    Completed,
    Aborted(AbortReason),
}

/// What the task sees each cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskInput {
    /// Control period, s.
    pub dt: f64,
    /// Compliant reference z, m.
    pub z: f64,
    /// Tared contact force, N.
    pub f_hat: f64,
    /// The task-axis mode this cycle.
    pub mode: Mode,
    /// The wrench tare is done.
    pub tare_done: bool,
}

/// What the controller should do this cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskDirective {
    pub phase: TaskPhase,
    /// Run the OSIF axis on z (approach, contact, hold, release).
    pub axis_active: bool,
    /// The force reference for the axis, N (ramps to 0 in release).
    pub f_ref: f64,
    /// Retract target height, m (`Some` in the retract phase).
    pub retract_z: Option<f64>,
    /// Clearance target height and its rate along z, m and m/s (`Some` in the clear phase).
    pub clear: Option<(f64, f64)>,
    /// The tare should run (the task just started).
    pub tare: bool,
}

/// What a task reports (times from the task start, s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskReport {
    pub elapsed_s: f64,
    /// First switch to force mode.
    pub detection_time_s: Option<f64>,
    /// Force first settled.
    pub settled_time_s: Option<f64>,
    pub peak_force_n: f64,
    /// Mean force over the hold, N.
    pub hold_force_n: f64,
    /// Height of the first contact, m.
    pub first_contact_z: Option<f64>,
}

/// Settling band and time, retract speed and tolerance, release time (module docs).
const SETTLE_S: f64 = 0.1;
/// Time constant of the force the settling test looks at, s: the estimate's noise (0.35-0.75 N
/// RMS sensorless, correlated over ~10 ms) averaged down ~3×, so a reference is reached on
/// its mean rather than on 100 consecutive noisy samples inside the band (with twice the
/// encoder noise a 6 N probe never settled, issue 16); the rise it delays is ~0.1 s.
const SETTLE_FILTER_S: f64 = 0.05;
const RETRACT_SPEED: f64 = 0.02;
const RETRACT_TOL: f64 = 1e-3;
const RELEASE_S: f64 = 0.3;

/// How the declared clearance is crossed: a trapezoidal speed profile from rest to rest (the
/// impedance filters its corners), and the force that ends it as an unexpected contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClearProfile {
    /// Cruise speed, m/s.
    pub speed: f64,
    /// Acceleration and deceleration, m/s².
    pub accel: f64,
}

impl Default for ClearProfile {
    fn default() -> Self {
        Self {
            speed: 0.25,
            accel: 1.0,
        }
    }
}
/// How close to the insertion depth counts as reached, m.
const DEPTH_TOL: f64 = 1e-3;

/// One running task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskRunner {
    params: TaskParams,
    phase: TaskPhase,
    outcome: TaskOutcome,
    /// Why the retract was started (None: normal completion).
    pending_abort: Option<AbortReason>,
    t: f64,
    t_phase: f64,
    z_start: f64,
    /// Reference height where the last contact was lost (the approach resumed).
    z_lost: f64,
    settled_for: f64,
    /// The estimate through a first-order filter of `SETTLE_FILTER_S`, N (settling test).
    f_settle: f64,
    hold_sum: f64,
    hold_n: u64,
    retract_z: f64,
    /// The task ended by completing its retract (the arm is meant to be back at `z_start`).
    retracted: bool,
    clear: ClearProfile,
    /// Distance covered in the clearance and the speed of its profile, m and m/s.
    clear_s: f64,
    clear_v: f64,
    report: TaskReport,
}

impl TaskRunner {
    /// Starts a task at the height `z_start` (params already validated) with the default
    /// clearance profile. RT-safe.
    pub fn new(params: TaskParams, z_start: f64) -> Self {
        Self::with_clear_profile(params, z_start, ClearProfile::default())
    }

    /// Starts a task at the height `z_start` (params already validated); a declared clearance is
    /// crossed with `clear`. RT-safe.
    pub fn with_clear_profile(params: TaskParams, z_start: f64, clear: ClearProfile) -> Self {
        Self {
            params,
            phase: TaskPhase::Tare,
            outcome: TaskOutcome::Running,
            pending_abort: None,
            t: 0.0,
            t_phase: 0.0,
            z_start,
            z_lost: z_start,
            settled_for: 0.0,
            f_settle: 0.0,
            hold_sum: 0.0,
            hold_n: 0,
            retract_z: z_start,
            retracted: false,
            clear,
            clear_s: 0.0,
            clear_v: 0.0,
            report: TaskReport {
                elapsed_s: 0.0,
                detection_time_s: None,
                settled_time_s: None,
                peak_force_n: 0.0,
                hold_force_n: f64::NAN,
                first_contact_z: None,
            },
        }
    }

    pub fn params(&self) -> &TaskParams {
        &self.params
    }

    pub fn phase(&self) -> TaskPhase {
        self.phase
    }

    /// The height to hold after the task finished: the start height when it ended by
    /// retracting (`None` otherwise: hold where it stopped). The retract ends once the
    /// reference is within `RETRACT_TOL` (1 mm) of the start; holding that last position would
    /// leave each task up to 1 mm below the one before, and repeated probes would walk down into
    /// the surface (after ~28 probes a tare in contact; `daemon/tests/soak.rs` checks it).
    pub fn hold_z(&self) -> Option<f64> {
        (self.phase == TaskPhase::Finished && self.retracted).then_some(self.z_start)
    }

    pub fn outcome(&self) -> TaskOutcome {
        self.outcome
    }

    pub fn report(&self) -> &TaskReport {
        &self.report
    }

    /// Live update of the references (last value wins). RT-safe.
    pub fn set_references(&mut self, f_imp_max: f64, f_ref: f64) {
        self.params.f_imp_max = f_imp_max;
        self.params.f_ref = f_ref;
    }

    /// Aborts from outside (stop command, lost lease, fault): retract when in contact, else
    /// finish at once. RT-safe.
    pub fn abort(&mut self, reason: AbortReason, z: f64) {
        if self.phase == TaskPhase::Finished {
            return;
        }
        match self.phase {
            TaskPhase::Contact | TaskPhase::Hold | TaskPhase::Release
                if reason != AbortReason::Fault =>
            {
                self.start_retract(Some(reason), z)
            }
            _ => self.finish(TaskOutcome::Aborted(reason)),
        }
    }

    /// The tare was rejected (it looked like contact, or like an undeclared payload when
    /// `payload`): in the tare phase the task finishes at once with
    /// [`AbortReason::TareInContact`] (or [`AbortReason::PayloadDetected`]), before any
    /// approach; in any other phase (no tare runs there) nothing changes. RT-safe.
    pub fn reject_tare(&mut self, payload: bool) {
        if self.phase == TaskPhase::Tare {
            let reason = if payload {
                AbortReason::PayloadDetected
            } else {
                AbortReason::TareInContact
            };
            self.finish(TaskOutcome::Aborted(reason));
        }
    }

    /// Ends the task now, without a retract (hold, fault). RT-safe.
    pub fn stop_now(&mut self, reason: AbortReason) {
        if self.phase != TaskPhase::Finished {
            self.finish(TaskOutcome::Aborted(reason));
        }
    }

    fn enter(&mut self, phase: TaskPhase) {
        self.phase = phase;
        self.t_phase = 0.0;
    }

    fn finish(&mut self, outcome: TaskOutcome) {
        self.outcome = outcome;
        self.enter(TaskPhase::Finished);
    }

    fn start_retract(&mut self, reason: Option<AbortReason>, z: f64) {
        self.pending_abort = reason;
        self.retract_z = z;
        self.enter(TaskPhase::Retract);
    }

    fn settled(&self, f: f64) -> bool {
        let band = (0.05 * self.params.f_ref).max(1.0);
        (f - self.params.f_ref).abs() <= band
    }

    /// Advances the clearance profile one cycle; true once it has covered `distance` and is at
    /// rest. Trapezoidal: accelerate to the cruise speed, decelerate when the rest of the way is
    /// the braking distance `v² / 2a`.
    fn step_clear(&mut self, distance: f64, dt: f64) -> bool {
        let ClearProfile { speed, accel } = self.clear;
        let remaining = (distance - self.clear_s).max(0.0);
        let braking = self.clear_v * self.clear_v / (2.0 * accel);
        self.clear_v = if remaining <= braking {
            // The speed that stops exactly at the end.
            (2.0 * accel * remaining).sqrt()
        } else {
            (self.clear_v + accel * dt).min(speed)
        };
        self.clear_s = (self.clear_s + self.clear_v * dt).min(distance);
        let done = self.clear_s >= distance;
        if done {
            self.clear_v = 0.0;
        }
        done
    }

    /// One cycle. RT-safe: no allocation, bounded work.
    pub fn step(&mut self, input: &TaskInput) -> TaskDirective {
        let dt = input.dt;
        self.t_phase += dt;
        if self.phase != TaskPhase::Retract && self.phase != TaskPhase::Finished {
            self.t += dt;
        }
        self.report.elapsed_s = self.t;
        let f = input.f_hat;
        if self.phase != TaskPhase::Tare && f.is_finite() {
            self.report.peak_force_n = self.report.peak_force_n.max(f);
        }
        let p = self.params;
        let in_contact_phase = matches!(
            self.phase,
            TaskPhase::Clear
                | TaskPhase::Approach
                | TaskPhase::Contact
                | TaskPhase::Hold
                | TaskPhase::Release
        );
        if in_contact_phase {
            if f > (2.0 * p.f_ref).max(p.f_ref + 20.0) {
                self.start_retract(Some(AbortReason::ForceLimit), input.z);
            } else if self.t > p.timeout_s {
                if self.report.first_contact_z.is_some() {
                    self.start_retract(Some(AbortReason::Timeout), input.z);
                } else {
                    self.finish(TaskOutcome::Aborted(AbortReason::Timeout));
                }
            }
        }
        match self.phase {
            TaskPhase::Tare => {
                if input.tare_done {
                    if p.clear_m > 0.0 {
                        self.enter(TaskPhase::Clear);
                    } else {
                        self.enter(TaskPhase::Approach);
                    }
                }
            }
            TaskPhase::Clear => {
                // The user declared free space: a force above the task's impact limit here is
                // not the surface but something unexpected; stop at once and hold (compliantly:
                // the hold releases what was pressed). Otherwise the next speed of the profile.
                if f > p.f_imp_max {
                    self.finish(TaskOutcome::Aborted(AbortReason::UnexpectedContact));
                } else if self.step_clear(p.clear_m, dt) {
                    self.enter(TaskPhase::Approach);
                }
            }
            TaskPhase::Approach => {
                if input.mode == Mode::Force {
                    if self.report.detection_time_s.is_none() {
                        self.report.detection_time_s = Some(self.t);
                        self.report.first_contact_z = Some(input.z);
                    }
                    self.settled_for = 0.0;
                    self.f_settle = f;
                    self.enter(TaskPhase::Contact);
                } else {
                    let travel = match self.report.first_contact_z {
                        None => self.z_start - input.z,
                        Some(_) => self.z_lost - input.z,
                    };
                    if travel > p.max_travel_m {
                        self.finish(TaskOutcome::Aborted(AbortReason::NoContact));
                    }
                }
            }
            TaskPhase::Contact => {
                if input.mode == Mode::Impact {
                    // The part slid (assemble) or the contact was lost: approach again.
                    self.z_lost = input.z;
                    self.enter(TaskPhase::Approach);
                } else {
                    if f.is_finite() {
                        self.f_settle += dt / SETTLE_FILTER_S.max(dt) * (f - self.f_settle);
                    }
                    self.settled_for = if self.settled(self.f_settle) {
                        self.settled_for + dt
                    } else {
                        0.0
                    };
                    let deep_enough = match p.kind {
                        TaskKind::Assemble => self.z_start - input.z >= p.depth_m - DEPTH_TOL,
                        TaskKind::Probe => true,
                    };
                    if self.settled_for >= SETTLE_S && deep_enough {
                        self.report.settled_time_s.get_or_insert(self.t);
                        self.enter(TaskPhase::Hold);
                    }
                }
            }
            TaskPhase::Hold => {
                if input.mode == Mode::Impact {
                    self.z_lost = input.z;
                    self.enter(TaskPhase::Approach);
                } else {
                    self.hold_sum += f;
                    self.hold_n += 1;
                    self.report.hold_force_n = self.hold_sum / self.hold_n as f64;
                    if self.t_phase >= p.hold_s {
                        match p.kind {
                            TaskKind::Probe => self.start_retract(None, input.z),
                            TaskKind::Assemble => self.enter(TaskPhase::Release),
                        }
                    }
                }
            }
            TaskPhase::Release => {
                if self.t_phase >= RELEASE_S {
                    self.start_retract(None, input.z);
                }
            }
            TaskPhase::Retract => {
                let step = RETRACT_SPEED * dt;
                self.retract_z += (self.z_start - self.retract_z).clamp(-step, step);
                if (input.z - self.z_start).abs() <= RETRACT_TOL
                    && (self.retract_z - self.z_start).abs() <= f64::EPSILON
                {
                    self.retracted = true;
                    let outcome = match self.pending_abort {
                        None => TaskOutcome::Completed,
                        Some(r) => TaskOutcome::Aborted(r),
                    };
                    self.finish(outcome);
                }
            }
            TaskPhase::Finished => {}
        }
        let f_ref = if self.phase == TaskPhase::Release {
            // Ramp to (almost) zero: the axis needs a positive reference.
            (p.f_ref * (1.0 - self.t_phase / RELEASE_S)).max(0.5)
        } else {
            p.f_ref
        };
        TaskDirective {
            phase: self.phase,
            axis_active: matches!(
                self.phase,
                TaskPhase::Approach | TaskPhase::Contact | TaskPhase::Hold | TaskPhase::Release
            ),
            f_ref,
            retract_z: (self.phase == TaskPhase::Retract).then_some(self.retract_z),
            clear: (self.phase == TaskPhase::Clear)
                .then_some((self.z_start - self.clear_s, -self.clear_v)),
            tare: self.phase == TaskPhase::Tare,
        }
    }
}
