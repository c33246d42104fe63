//! The whole controller of Figure 2, one RT-safe [`Controller::step`] per cycle:
//!
//! ```text
//! joint state ─► estimator (EKF | momentum observer | sensor) ─► τ̂_ext
//!             ─► wrench, eq. (3) ─► tare (spec §3) ─► f̂ = -d · f̂_ext (task direction d)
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
//! * **Payload** (`docs/payload.md`): a rejected tare whose wrench is a weight hanging at the
//!   TCP ([`crate::wrench::PayloadCheck`]) ends the task with [`AbortReason::PayloadDetected`],
//!   or with `tare-payload = "apply"` is added to the model as a point mass (at the diagnosed
//!   horizontal offset, at the TCP's height: the offset along gravity is not observable) and the
//!   tare runs again, once per task. The payload the controller adds (that, and the declared
//!   `payload-mass-kg` / `payload-com-m`) sits on top of the HAL's model's payload, which the
//!   robot compensates itself ([`Controller::set_payload`]); the controller adds its gravity
//!   torque to the command under [`TorqueConvention::ExcludesGravityAndFriction`], and the
//!   momentum observer's applied torque does not count it as the robot's.
//! * **Axis state** for the high-level laws is the compliant reference `x_c` along the task
//!   axis (see [`crate::osif`]); the other two translations run at K_max, D_max towards the
//!   start pose, rotation at 100 N m/rad, ζ = 1 (spec §2).
//! * **Task direction** (beyond the paper, which probes along base -z only): a task approaches
//!   along a unit vector d (base frame, or the TCP frame at the start). The controller works in
//!   a task frame R (base <- task) whose z is -d, the smallest rotation from the base (exactly
//!   the identity for base -z, so the default is the paper's arrangement bit for bit): every
//!   "height" of the task and the axis laws is the z coordinate in R, f̂ = -d · f̂_ext, and the
//!   impedance's translational gains are diagonal in R (eq. 1 with `K = R diag(K_t) Rᵀ`). The
//!   impact model's apparent mass is taken along d.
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
use crate::ekf::{Ekf, EkfConfig, EkfConfigError, EkfForm, EkfInput};
use crate::force::{SdreError, SdreParams};
use crate::fuzzy::SwitchingParams;
use crate::impact::{ApproachSpeed, ImpactError, ImpactParams, apparent_mass, impact_model_speed};
use crate::impedance::{
    CartesianImpedance, CompliantReference, ImpedanceConfig, ImpedanceConfigError, ImpedanceInput,
};
use crate::joint::{
    DynamicsCompensation, Jacobian, JointConfig, JointConfigError, JointFriction, JointPid,
    JointReference, JointReferenceInput, VelocityFeedback,
};
use crate::motion::{MotionGenerator, MotionPhase};
use crate::moving::{MoveOutcome, MovePhase, MoveRequest, MoveRunner, MoveStatus, MoveTracking};
use crate::observer::{
    MomentumObserver, MomentumObserverConfig, ObserverConfigError, SensorPassthrough,
};
use crate::osif::{AxisInput, AxisOutput, OsifAxis, OsifConfig, OsifConfigError};
use crate::param::{Expected, Field, ParamError, joint_vector, non_negative, positive, within};
use crate::reach::MovePlan;
use crate::task::{
    AbortReason, ClearProfile, DirectionFrame, TaskDirective, TaskInput, TaskOutcome, TaskParams,
    TaskPhase, TaskRunner,
};
use crate::wrench::{
    DEFAULT_TARE_MAX_FORCE_N, DEFAULT_TARE_MAX_SHIFT_N, PayloadCheck, PayloadDiagnosis, TareDrift,
    TareLimits, TarePhase, WrenchConfig, WrenchConfigError, WrenchEstimator, WrenchTare,
};
use nalgebra::{Rotation3, Vector3, Vector6};
use osif_hal::model::{InertiaProblem, Kinematics, PandaModel, RigidInertia};
use osif_hal::{Capabilities, DOF, JointState, JointVector, TorqueConvention};
use serde::Deserialize;
use std::time::Duration;

/// Which external-torque estimate drives the controller (spec §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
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

/// What a task does when its tare is rejected and the wrench is an undeclared payload
/// ([`crate::wrench::PayloadCheck`]): the `[controller]` key `tare-payload`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TarePayload {
    /// The task ends with [`AbortReason::PayloadDetected`] (the default: a model change is the
    /// user's decision).
    #[default]
    Refuse,
    /// The estimated mass (a point mass at the estimated horizontal offset, at the TCP's
    /// height) is added to the model and the tare runs again, once per task.
    Apply,
}

impl TarePayload {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Refuse => "refuse",
            Self::Apply => "apply",
        }
    }
}

/// The largest declared payload, kg (the Panda's rated payload is 3 kg).
pub const MAX_PAYLOAD_KG: f64 = 3.0;
/// The largest declared COM coordinate (flange frame), m.
pub const MAX_PAYLOAD_COM_M: f64 = 0.3;

/// Everything the controller needs at setup, the config's `[controller]` table: its own keys
/// (the estimator, the EKF's noise and health, the observer's gain, the tare) and one field per
/// sub-table. The fields marked "not a key" are the blocks' configurations built from the
/// keys, and the values that come from another table; [`ControllerConfig::resolved`] sets
/// them. `Default` is the spec's (§2-§4, §7), resolved for 1 kHz.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// External-torque estimate.
    pub estimator: EstimatorKind,
    /// EKF state-space form.
    pub ekf_form: EkfForm,
    /// EKF joint position measurement noise, standard deviation, rad (> 0).
    pub sigma_q: f64,
    /// EKF joint velocity measurement noise, standard deviation, rad/s (> 0).
    pub sigma_dq: f64,
    /// Encoder quantisation step, rad (>= 0; adds step²/12 to the position variance).
    pub encoder_step: f64,
    /// EKF health: bound on the averaged normalised innovation squared (> 0).
    pub ekf_nis_bound: f64,
    /// EKF health: length of the NIS average, cycles ([`NIS_WINDOW_RANGE`]).
    pub ekf_nis_window: f64,
    /// Momentum-observer gain K_o per joint, 1/s (> 0, K_o dt < 2).
    #[serde(deserialize_with = "joint_vector")]
    pub observer_k_o: JointVector,
    /// Tare: estimator settling before averaging, ms.
    pub tare_settle_ms: u32,
    /// Tare: averaging time of the wrench offset, ms (at least one period).
    pub tare_average_ms: u32,
    /// Tare contact checks, N (> 0; inf disables): the averaged force's norm (absolute), and
    /// its change from the last accepted tare (relative). Defaults and their measurements:
    /// [`crate::wrench::TareLimits`].
    pub tare_max_force_n: f64,
    pub tare_max_shift_n: f64,
    /// What a task does when its tare measured an undeclared payload: "refuse" (the task ends
    /// with `payload-detected`) or "apply" (the estimate goes into the model, the tare runs
    /// again).
    pub tare_payload: TarePayload,
    /// The tare follows the estimate's free-space drift along a task's approach (its slope
    /// against the axis position, [`TareDrift`]); `false`: the start tare only, as the spec.
    pub tare_follows_approach: bool,
    /// The payload the gripper carries, declared: its mass, kg ([0, 3]), and its COM in the
    /// flange frame, m (each within ±0.3). A point mass, added to the model on top of whatever
    /// the HAL's model carries (the hand, the Franka's `[hal.franka] load-*`); the controller
    /// compensates its gravity ([`Controller::set_payload`]). osifd sends it to a Franka with
    /// `set_load` instead (the robot compensates it, the HAL's model carries it).
    pub payload_mass_kg: f64,
    pub payload_com_m: [f64; 3],
    /// `[controller.impedance]`: the Cartesian impedance, eqs. (1)-(2).
    pub impedance: ImpedanceConfig,
    /// `[controller.joint]`: joint reference (eq. 4) and PID (eq. 5).
    pub joint: JointConfig,
    /// `[controller.switching]`: fuzzy α (eq. 21) and the mode switch (eq. 20).
    pub switching: SwitchingParams,
    /// `[controller.impact]`: the optimal impact controller (Sec. VI).
    pub impact: ImpactParams,
    /// `[controller.force]`: the SDRE force controller (Sec. VII) and the handoff.
    pub force: SdreParams,
    /// `[controller.adapt]`: impedance adaptation, eqs. (20), (52), (53).
    pub adapt: AdaptParams,
    /// The EKF (not a key: its form, noise, health, PID model and dt come from the keys; the
    /// rest is its own tuning, [`EkfConfig::default`]).
    #[serde(skip)]
    pub ekf: EkfConfig,
    /// The momentum observer (not a key: `observer_k_o` and dt).
    #[serde(skip)]
    pub observer: MomentumObserverConfig,
    /// The wrench mapping (not a key).
    #[serde(skip)]
    pub wrench: WrenchConfig,
    /// Tare: settling, then averaging, in cycles (not keys: the `_ms` keys at the period).
    #[serde(skip)]
    pub tare_settle_steps: u32,
    #[serde(skip)]
    pub tare_average_steps: u32,
    /// Control period, s (every block's `dt` must equal it; not a key here: the RT loop's).
    #[serde(skip)]
    pub dt: f64,
}

/// The accepted lengths of the EKF's NIS average, cycles.
pub const NIS_WINDOW_RANGE: (f64, f64) = (1.0, 1e9);

/// The keys the impact design (Sec. VI, App. A) is computed from, in the order a failed
/// design blames them.
pub const IMPACT_DESIGN_INPUTS: [Field; 6] = [
    Field::new("mass_t").in_table("impedance"),
    Field::new("d_min").in_table("adapt"),
    Field::new("lambda").in_table("impact"),
    Field::new("dt_imp").in_table("impact"),
    Field::new("q_v").in_table("impact"),
    Field::new("q_intf").in_table("impact"),
];

/// The keys the switching force (where α first exceeds α_min) depends on, in the order a
/// failed switch blames them.
pub const SWITCHING_FORCE_INPUTS: [Field; 15] = [
    Field::new("f_l1").in_table("switching"),
    Field::new("f_l2").in_table("switching"),
    Field::new("f_h1").in_table("switching"),
    Field::new("f_h2").in_table("switching"),
    Field::new("alpha_m1").in_table("switching"),
    Field::new("alpha_m2").in_table("switching"),
    Field::new("alpha_c1").in_table("switching"),
    Field::new("alpha_c2").in_table("switching"),
    Field::new("v_l1").in_table("switching"),
    Field::new("v_l2").in_table("switching"),
    Field::new("v_h1").in_table("switching"),
    Field::new("v_h2").in_table("switching"),
    Field::new("resolution").in_table("switching"),
    Field::new("fuzzy_inputs").in_table("switching"),
    Field::new("alpha_min").in_table("adapt"),
];

impl Default for ControllerConfig {
    fn default() -> Self {
        let ekf = EkfConfig::default();
        let observer = MomentumObserverConfig::default();
        Self {
            estimator: EstimatorKind::Ekf,
            ekf_form: ekf.form,
            sigma_q: ekf.sigma_q,
            sigma_dq: ekf.sigma_dq,
            encoder_step: ekf.encoder_step,
            ekf_nis_bound: ekf.nis_bound,
            ekf_nis_window: ekf.nis_window,
            observer_k_o: observer.k_o,
            tare_settle_ms: 100,
            tare_average_ms: 100,
            tare_max_force_n: DEFAULT_TARE_MAX_FORCE_N,
            tare_max_shift_n: DEFAULT_TARE_MAX_SHIFT_N,
            tare_payload: TarePayload::Refuse,
            tare_follows_approach: true,
            payload_mass_kg: 0.0,
            payload_com_m: [0.0; 3],
            impedance: ImpedanceConfig::default(),
            joint: JointConfig::default(),
            switching: SwitchingParams::default(),
            impact: ImpactParams::default(),
            force: SdreParams::default(),
            adapt: AdaptParams::default(),
            ekf,
            observer,
            wrench: WrenchConfig::default(),
            tare_settle_steps: 100,
            tare_average_steps: 100,
            dt: 1e-3,
        }
    }
}

impl ControllerConfig {
    /// This configuration with every value that comes from another key filled in: the one
    /// place where that happens.
    /// * Every block's `dt` is the control `period` (the RT loop's `period-us`).
    /// * The impact and force laws' M is the impedance's `mass_t`; the impact design's D is
    ///   the adaptation's `d_min` (spec §4 rule 5).
    /// * The force law's `u = u_ke_frac k_e`; its initial reference is `f_ref` (the default
    ///   task's, `tasks.default-f-ref`).
    /// * The PID's saturation is the guard's torque limit `tau_max` (`safety.tau-max`).
    /// * The EKF's form, noise and health are this table's keys, its PID model the joint
    ///   gains; the observer's gain is `observer_k_o`.
    /// * The tare's settling and averaging times in cycles: the `_ms` keys rounded to the
    ///   nearest cycle.
    ///
    /// Call it again after changing a key in code.
    pub fn resolved(self, period: Duration, tau_max: &JointVector, f_ref: f64) -> Self {
        let dt = period.as_secs_f64();
        let m = self.impedance.mass_t;
        let j = &self.joint;
        Self {
            impedance: ImpedanceConfig {
                dt,
                ..self.impedance
            },
            joint: JointConfig {
                tau_max: *tau_max,
                dt,
                ..self.joint
            },
            impact: ImpactParams {
                m,
                d: self.adapt.d_min,
                ..self.impact
            },
            force: SdreParams {
                m,
                u: self.force.u_ke_frac * self.force.k_e,
                f_ref,
                ..self.force
            },
            ekf: EkfConfig {
                form: self.ekf_form,
                dt,
                sigma_q: self.sigma_q,
                sigma_dq: self.sigma_dq,
                encoder_step: self.encoder_step,
                kp: j.kp,
                kd: j.kd,
                ki: j.ki,
                nis_bound: self.ekf_nis_bound,
                nis_window: self.ekf_nis_window,
                ..self.ekf
            },
            observer: MomentumObserverConfig {
                k_o: self.observer_k_o,
                dt,
            },
            tare_settle_steps: cycles(self.tare_settle_ms, period),
            tare_average_steps: cycles(self.tare_average_ms, period),
            dt,
            ..self
        }
    }

    /// The task axis's configuration (its four tables and the period).
    pub fn osif(&self) -> OsifConfig {
        OsifConfig {
            impact: self.impact,
            sdre: self.force,
            adapt: self.adapt,
            switching: self.switching,
            dt: self.dt,
        }
    }

    /// Checks every key of the table and of its sub-tables, the first failure named (setup;
    /// on a resolved configuration: the observer's bound and the tare's cycles depend on the
    /// period). Values from other tables are checked there.
    pub fn validate(&self) -> Result<(), ParamError> {
        let f = Field::new;
        positive(f("sigma_q"), self.sigma_q)?;
        positive(f("sigma_dq"), self.sigma_dq)?;
        non_negative(f("encoder_step"), self.encoder_step)?;
        positive(f("ekf_nis_bound"), self.ekf_nis_bound)?;
        let (lo, hi) = NIS_WINDOW_RANGE;
        within(f("ekf_nis_window"), self.ekf_nis_window, lo, hi)?;
        for (i, &k) in self.observer_k_o.iter().enumerate() {
            let field = f("observer_k_o").at(i);
            positive(field, k)?;
            // The rectangle rule of the discrete observer is stable for K_o dt < 2.
            if k * self.dt >= 2.0 {
                let expected = Expected::Below {
                    name: "K_o",
                    bound: 2.0 / self.dt,
                    unit: "1/s (K_o dt < 2, else unstable)",
                };
                return Err(ParamError::number(field, k, expected));
            }
        }
        if self.tare_average_steps == 0 {
            let expected = Expected::Text("at least one control period");
            let ms = f64::from(self.tare_average_ms);
            return Err(ParamError::number(f("tare_average_ms"), ms, expected));
        }
        for (name, v) in [
            ("tare_max_force_n", self.tare_max_force_n),
            ("tare_max_shift_n", self.tare_max_shift_n),
        ] {
            // NaN is refused; inf is allowed (it disables the check).
            if v.is_nan() || v <= 0.0 {
                let expected = Expected::Text("a number > 0 (inf disables the check)");
                return Err(ParamError::number(f(name), v, expected));
            }
        }
        within(
            f("payload_mass_kg"),
            self.payload_mass_kg,
            0.0,
            MAX_PAYLOAD_KG,
        )?;
        for (i, &c) in self.payload_com_m.iter().enumerate() {
            let m = MAX_PAYLOAD_COM_M;
            within(f("payload_com_m").at(i), c, -m, m)?;
        }
        let tables: [(&'static str, Result<(), ParamError>); 6] = [
            ("impedance", self.impedance.validate()),
            ("joint", self.joint.validate()),
            ("switching", self.switching.validate()),
            ("impact", self.impact.validate()),
            ("force", self.force.validate()),
            ("adapt", self.adapt.validate()),
        ];
        for (table, r) in tables {
            r.map_err(|e| e.in_table(table))?;
        }
        Ok(())
    }

    /// Builds the blocks that need no robot model and runs their own validators: the
    /// backstop for what only a design finds (a Riccati solution that does not stabilise, α
    /// never exceeding α_min). Returns the switching force, N (where α first exceeds α_min).
    /// Setup, on a resolved configuration that passed [`ControllerConfig::validate`]; a
    /// refusal says which keys to blame ([`ControllerConfigError::blame`]).
    pub fn check_design(&self) -> Result<f64, ControllerConfigError> {
        self.ekf.validate()?;
        let axis = OsifAxis::new(self.osif())?;
        JointPid::new(self.joint)?;
        JointReference::new(self.joint, &JointVector::zeros())?;
        CartesianImpedance::new(self.impedance, &Vector3::zeros(), &Rotation3::identity())?;
        WrenchEstimator::new(self.wrench)?;
        WrenchTare::new(self.tare_settle_steps, self.tare_average_steps)?
            .with_limits(self.tare_limits())?;
        Ok(axis.switching_force())
    }

    fn tare_limits(&self) -> TareLimits {
        TareLimits {
            max_force_n: self.tare_max_force_n,
            max_shift_n: self.tare_max_shift_n,
        }
    }
}

/// Milliseconds to control cycles, rounded to the nearest cycle (half a cycle up).
fn cycles(ms: u32, period: Duration) -> u32 {
    let period_ns = period.as_nanos().max(1);
    let steps = (u128::from(ms) * 1_000_000 + period_ns / 2) / period_ns;
    u32::try_from(steps).unwrap_or(u32::MAX)
}

/// Which keys of `[controller]` a refused configuration is blamed on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Blame {
    /// The first of these the user set, else the sub-table (`""`: `[controller]` itself).
    Inputs(&'static [Field], &'static str),
    /// This key.
    Field(Field),
}

/// Why a controller could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerConfigError {
    /// A key is out of range (see [`ControllerConfig::validate`]).
    #[error("{0}")]
    Param(#[from] ParamError),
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

impl ControllerConfigError {
    /// The keys of `[controller]` this refusal is about. A failed design names no parameter:
    /// the keys it is computed from, in the order to blame them, and the table.
    pub fn blame(&self) -> Blame {
        use ControllerConfigError as E;
        let table = |t: &'static str| Blame::Inputs(&[], t);
        match self {
            E::Param(p) => Blame::Field(p.field()),
            E::Osif(OsifConfigError::Impact(ImpactError::NotStabilizing)) => {
                Blame::Inputs(&IMPACT_DESIGN_INPUTS, "impact")
            }
            E::Osif(OsifConfigError::NoSwitch | OsifConfigError::Fuzzy(_)) => {
                Blame::Inputs(&SWITCHING_FORCE_INPUTS, "switching")
            }
            E::Osif(OsifConfigError::Impact(ImpactError::Param(p))) => {
                Blame::Field(p.in_table("impact").field())
            }
            E::Osif(OsifConfigError::Sdre(SdreError::Param(p))) => {
                Blame::Field(p.in_table("force").field())
            }
            E::Osif(OsifConfigError::Param(p)) => Blame::Field(p.field()),
            E::Osif(OsifConfigError::Adapt(_)) => table("adapt"),
            E::Joint(_) => table("joint"),
            E::Impedance(_) => table("impedance"),
            // The tare's checks (`WrenchTare`); the rest is the wrench mapping's.
            E::Wrench(WrenchConfigError::NotPositive("average_steps")) => {
                Blame::Field(Field::new("tare_average_ms"))
            }
            E::Wrench(WrenchConfigError::NotPositiveLimit("tare_max_shift_n")) => {
                Blame::Field(Field::new("tare_max_shift_n"))
            }
            E::Wrench(WrenchConfigError::NotPositiveLimit(_)) => {
                Blame::Field(Field::new("tare_max_force_n"))
            }
            E::Osif(OsifConfigError::Inconsistent(_) | OsifConfigError::OutOfRange(_))
            | E::Ekf(_)
            | E::Observer(_)
            | E::Wrench(_)
            | E::Inconsistent(_)
            | E::Unsupported(_)
            | E::NonFiniteInitialState => table(""),
        }
    }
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
    /// Moving (see [`ControllerOutput::motion`]).
    Move,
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
    /// Contact force along the task axis (against the task direction), tared, N (>= 0 pressing).
    pub f_hat: f64,
    /// The current (or last) task's approach direction, a unit vector in the base frame.
    pub task_direction: Vector3<f64>,
    /// The estimated undeformed surface point (the compliant reference moved along the task axis
    /// to the latched z_c), base frame, m; NaN while not latched.
    pub contact_point: Vector3<f64>,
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
    /// The current (or last) move: phase, outcome, progress.
    pub motion: Option<MoveStatus>,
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
            task_direction: Vector3::new(0.0, 0.0, -1.0),
            contact_point: Vector3::repeat(f64::NAN),
            axis,
            activity: ControlActivity::Hold,
            task_phase: None,
            task_outcome: None,
            p_c: Vector3::zeros(),
            twist_c: Vector6::zeros(),
            estimator_healthy: true,
            nis_average: 0.0,
            near_singular: false,
            motion: None,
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
    #[error("Busy: a task or a move is running")]
    Busy,
    #[error("move: {0}")]
    Move(&'static str),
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
    /// The tare's drift along a task's approach (boxed at setup: 13 KiB of delay line).
    #[allow(
        clippy::disallowed_types,
        reason = "boxed once at setup; the step only borrows"
    )]
    drift: Box<TareDrift>,
    /// `[rt] warm-compute`: a scratch EKF the warm pass copies the filter into and steps on
    /// the last input (boxed at setup; `None` without the EKF), and that input.
    #[allow(
        clippy::disallowed_types,
        reason = "boxed once at setup; the warm pass only borrows"
    )]
    warm_ekf: Option<Box<Ekf>>,
    last_ekf_input: Option<EkfInput>,
    axis: OsifAxis,
    impedance: CartesianImpedance,
    joint_ref: JointReference,
    pid: JointPid,
    task: Option<TaskRunner>,
    /// Hold / task targets: start pose of the current activity.
    p_hold: Vector3<f64>,
    r_hold: Rotation3<f64>,
    /// The task frame (base <- task): its z axis is the task axis, against the approach
    /// direction (identity for base -z). Every "height" of the task and the OSIF axis is the
    /// z coordinate in this frame; the impedance's gains are diagonal in it.
    r_task: Rotation3<f64>,
    /// The task direction as requested (normalised, base frame): `-z` of `r_task` up to rounding,
    /// published exactly.
    task_direction: Vector3<f64>,
    /// The current (or last) task's estimated surface point, latched at its first switch to
    /// force mode (NaN until then); kept after the task for the client (scan, probe --at).
    contact_point: Vector3<f64>,
    /// The hold feeds the wrench into the impedance (after a task or an explicit hold).
    compliant_hold: bool,
    comp_prev: JointVector,
    first: bool,
    last: ControllerOutput,
    sdre_fallbacks: u64,
    /// The approach speed is to be chosen at the next cycle (from its pose): set when a task
    /// starts or its impact limit changes.
    approach_pending: bool,
    /// The payload the HAL's model carried at setup (the robot compensates its gravity).
    hal_payload: RigidInertia,
    /// The payload the controller added on top (declared, or applied by a tare), flange frame:
    /// the controller compensates its gravity.
    added_payload: RigidInertia,
    /// Its COM in the TCP frame, m (precomputed for the per-cycle gravity torque).
    added_com_tcp: Vector3<f64>,
    /// The running task's tare applied a payload already (once per task).
    tare_payload_applied: bool,
    /// The last payload a tare diagnosed, and whether it was applied; how many so far.
    tare_payload: Option<(PayloadDiagnosis, bool)>,
    tare_payloads: u64,
    /// The trajectory generator of moves (built and boxed at setup: its Ruckig state is
    /// ~55 KiB, which the RT thread's stack would otherwise carry through every move of the
    /// controller by value).
    #[allow(
        clippy::disallowed_types,
        reason = "boxed once at setup; the step only borrows"
    )]
    motion: Box<MotionGenerator>,
    /// The current (or last) move.
    moving: Option<MoveRunner>,
    /// Why the last move's trajectory could not start (validated at `start_move`: `None` unless
    /// the generator refused what the checks let through).
    last_move_error: Option<crate::motion::MotionError>,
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
        cfg.validate()?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ControllerConfigError::Inconsistent(
                "dt must be finite and > 0",
            ));
        }
        let same = |a: f64| (a - dt).abs() <= 1e-12;
        if !(same(cfg.ekf.dt)
            && same(cfg.observer.dt)
            && same(cfg.impedance.dt)
            && same(cfg.joint.dt))
        {
            return Err(ControllerConfigError::Inconsistent(
                "every block's dt must equal the control period",
            ));
        }
        if (cfg.impedance.mass_t - cfg.force.m).abs() > 1e-12 {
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
        let axis = OsifAxis::new(cfg.osif())?;
        #[allow(
            clippy::disallowed_types,
            reason = "boxed once at setup; the step only borrows"
        )]
        let motion = Box::new(
            MotionGenerator::new(dt)
                .map_err(|_| ControllerConfigError::Inconsistent("dt must be finite and > 0"))?,
        );
        #[allow(
            clippy::disallowed_types,
            reason = "boxed once at setup; the step only borrows"
        )]
        let drift = Box::new(TareDrift::default());
        #[allow(
            clippy::disallowed_types,
            reason = "boxed once at setup; the warm pass only borrows"
        )]
        let warm_ekf = match &estimator {
            Estimator::Ekf(ekf) => Some(Box::new((**ekf).clone())),
            _ => None,
        };
        let idle_axis = idle_axis_output(&cfg.adapt, p0.z);
        let mut c = Self {
            cfg,
            comp,
            estimator,
            wrench: WrenchEstimator::new(cfg.wrench)?,
            tare: WrenchTare::new(cfg.tare_settle_steps, cfg.tare_average_steps)?
                .with_limits(cfg.tare_limits())?,
            drift,
            warm_ekf,
            last_ekf_input: None,
            axis,
            impedance: CartesianImpedance::new(cfg.impedance, &p0, &r0)?,
            joint_ref: JointReference::new(cfg.joint, &q0)?,
            pid: JointPid::new(cfg.joint)?,
            task: None,
            p_hold: p0,
            r_hold: r0,
            r_task: Rotation3::identity(),
            task_direction: Vector3::new(0.0, 0.0, -1.0),
            contact_point: Vector3::repeat(f64::NAN),
            compliant_hold: false,
            comp_prev: JointVector::zeros(),
            first: true,
            last: ControllerOutput::idle(idle_axis),
            sdre_fallbacks: 0,
            approach_pending: false,
            hal_payload: *model.payload(),
            added_payload: RigidInertia::ZERO,
            added_com_tcp: Vector3::zeros(),
            tare_payload_applied: false,
            tare_payload: None,
            tare_payloads: 0,
            motion,
            moving: None,
            last_move_error: None,
            model,
        };
        c.tare = c.tare.clone().with_payload_check(PayloadCheck {
            gravity: c.model.gravity(),
            ..PayloadCheck::default()
        });
        if c.cfg.payload_mass_kg > 0.0 {
            let declared =
                RigidInertia::point_mass(c.cfg.payload_mass_kg, Vector3::from(c.cfg.payload_com_m));
            c.set_payload(declared)
                .map_err(|_| ControllerConfigError::Inconsistent("payload is not physical"))?;
        }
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

    /// The payload the controller carries on top of the HAL's model (declared or applied by a
    /// tare), flange frame.
    pub fn added_payload(&self) -> &RigidInertia {
        &self.added_payload
    }

    /// Sets the payload the controller adds to the HAL's model (flange frame; replaces the
    /// last one): the model's payload becomes the HAL's combined with it
    /// ([`PandaModel::set_payload`], in place), and from the next cycle the controller
    /// compensates its gravity (under [`TorqueConvention::ExcludesGravityAndFriction`] the
    /// robot compensates only what it knows, the HAL's payload; under `Full` the model's
    /// gravity has it). A non-physical payload is refused and nothing changes. RT-safe: no
    /// allocation (a 3×3 eigen-decomposition validates it).
    pub fn set_payload(&mut self, added: RigidInertia) -> Result<(), InertiaProblem> {
        added.validate()?;
        // Combined only when both have mass: `combined` with a massless side rounds the COM
        // by an ulp, which gives a point mass a tensor that is not positive definite.
        let total = if added.mass == 0.0 {
            self.hal_payload
        } else if self.hal_payload.mass == 0.0 {
            added
        } else {
            self.hal_payload.combined(&added)
        };
        self.model.set_payload(total)?;
        self.added_payload = added;
        self.added_com_tcp = self
            .model
            .tcp_in_flange()
            .inverse_transform_point(&nalgebra::Point3::from(added.com))
            .coords;
        Ok(())
    }

    /// The joint torque that holds the added payload's weight at this pose (zero without
    /// one): `-Jᵀ [F; r × F]` with `F = m g` at the COM `r` from the TCP (the gravity torque
    /// of a body on the flange, from the TCP Jacobian). RT-safe.
    pub fn added_payload_gravity(&self, kin: &Kinematics<DOF>, jac: &Jacobian) -> JointVector {
        let m = self.added_payload.mass;
        if m <= 0.0 {
            return JointVector::zeros();
        }
        let f = self.model.gravity() * m;
        let r = kin.tcp.rotation * self.added_com_tcp;
        let moment = r.cross(&f);
        let w = Vector6::new(f.x, f.y, f.z, moment.x, moment.y, moment.z);
        -(jac.transpose() * w)
    }

    /// `tare-payload = "apply"`: a point mass of the diagnosed mass at the diagnosed COM,
    /// added to what the controller carries (mass and COM combined, the tensor kept). The COM's offset along gravity is not observable
    /// in one orientation: it is put at the TCP's height (a part held in the gripper hangs at
    /// the TCP; at this orientation the gravity torque is exact wherever it is). RT-safe.
    fn apply_tare_payload(
        &mut self,
        d: &PayloadDiagnosis,
        tcp_rotation: &Rotation3<f64>,
    ) -> Result<(), InertiaProblem> {
        // COM in the TCP frame, then in the flange frame.
        let com_tcp = tcp_rotation.inverse() * d.com_offset_m;
        let com_flange = self
            .model
            .tcp_in_flange()
            .transform_point(&nalgebra::Point3::from(com_tcp))
            .coords;
        // Added as a point mass: `combined` would give two point masses the inertia of a rod,
        // which is not positive definite (refused); what was added before keeps its tensor.
        let a = self.added_payload;
        let mass = a.mass + d.mass_kg;
        let com = (a.com * a.mass + com_flange * d.mass_kg) / mass;
        self.set_payload(RigidInertia::new(mass, com, a.inertia))
    }

    /// A rejected tare: with `tare-payload = "apply"` and a payload diagnosed, once per task,
    /// the payload goes into the model and the tare runs again (the task stays in its tare
    /// phase); otherwise the task finishes this cycle, before any approach, as a payload or
    /// as a contact. RT-safe.
    fn tare_rejected(&mut self, tcp_rotation: &Rotation3<f64>) {
        // Once: the task leaves its tare phase now (the rejection stays until the next tare).
        if self.task.as_ref().map(TaskRunner::phase) != Some(TaskPhase::Tare) {
            return;
        }
        let payload = self.tare.payload_diagnosis().copied();
        let apply = self.cfg.tare_payload == TarePayload::Apply && !self.tare_payload_applied;
        if let Some(d) = payload {
            self.tare_payloads += 1;
            self.tare_payload = Some((d, false));
            if apply {
                self.tare_payload_applied = true;
                if self.apply_tare_payload(&d, tcp_rotation).is_ok() {
                    self.tare_payload = Some((d, true));
                    self.tare.reset();
                    return;
                }
            }
        }
        if let Some(task) = self.task.as_mut() {
            task.reject_tare(payload.is_some());
        }
    }

    /// The last payload a rejected tare diagnosed (the task refused it, or applied it:
    /// `true`), and how many were diagnosed since setup (a new one when it grows).
    pub fn tare_payload(&self) -> (Option<&(PayloadDiagnosis, bool)>, u64) {
        (self.tare_payload.as_ref(), self.tare_payloads)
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
        if self.moving.as_ref().is_some_and(MoveRunner::active) {
            return Err(CommandError::Busy);
        }
        let direction = match params.direction_frame {
            DirectionFrame::Base => Vector3::from(params.direction),
            DirectionFrame::Tool => self.last.tcp_rotation * Vector3::from(params.direction),
        };
        let r_task = task_frame(&direction).ok_or(CommandError::Params(
            crate::task::TaskParamError::NotFinite(crate::task::TaskField::Direction),
        ))?;
        self.axis.start(params.f_imp_max, params.f_ref)?;
        // From here on every height is along the task axis.
        self.r_task = r_task;
        self.task_direction = direction.normalize();
        self.contact_point = Vector3::repeat(f64::NAN);
        let r = *self.impedance.reference();
        // After a task (or a hold) the arm rests at its commanded hold height, which the
        // compliant reference may still be settling towards (the retract ends within 1 mm):
        // starting the next task from the reference would walk repeated probes down by ~0.6 mm
        // each, into the surface after ~28 (`daemon/tests/soak.rs` checks the start heights).
        let z_start = if self.compliant_hold {
            self.axis_coord(&self.p_hold)
        } else {
            self.axis_coord(&r.p_c)
        };
        // The tare phase holds the arm where it is (module docs): the compliant reference is
        // never below the arm (a reference inside a surface the arm rests on would press it
        // harder), and otherwise stays where it was — in free space the arm sits below its
        // reference by the static tracking error, and re-anchoring the reference at the arm
        // would move it during the tare and bias the tare (the hold after each task would settle
        // up to 0.9 mm low). The hold target is the start height, but
        // never below the reference.
        let arm_z = self.axis_coord(&self.last.tcp_position);
        let anchor_z = self.axis_coord(&r.p_c).max(arm_z);
        let anchor = self.at_axis_coord(&r.p_c, anchor_z);
        self.impedance.reset(&anchor, &r.r_c);
        self.p_hold = self.at_axis_coord(&anchor, z_start.max(anchor_z));
        self.r_hold = r.r_c;
        self.tare.reset();
        self.tare_payload_applied = false;
        let clear = ClearProfile {
            speed: self.cfg.impact.clear_speed,
            accel: self.cfg.impact.clear_accel,
        };
        self.task = Some(TaskRunner::with_clear_profile(params, z_start, clear));
        self.approach_pending = true;
        self.moving = None;
        Ok(())
    }

    /// Starts a move (checked beforehand with [`crate::reach::plan_move`]; see
    /// [`crate::moving`]): the tare, then the trajectory from the current reference. Refused
    /// while a task or another move runs. RT-safe; on error nothing changes.
    pub fn start_move(&mut self, request: MoveRequest) -> Result<(), CommandError> {
        if self.moving.as_ref().is_some_and(MoveRunner::active)
            || self
                .task
                .as_ref()
                .is_some_and(|t| t.phase() != TaskPhase::Finished)
        {
            return Err(CommandError::Busy);
        }
        if !(request.contact_force_n.is_finite() && request.contact_force_n > 0.0) {
            return Err(CommandError::Move("contact_force_n must be finite and > 0"));
        }
        let finite = |v: &JointVector| v.iter().all(|x| x.is_finite());
        match &request.plan {
            MovePlan::Joint {
                q_target,
                speed_scale,
            } => {
                if !(speed_scale.is_finite() && *speed_scale > 0.0 && *speed_scale <= 1.0) {
                    return Err(CommandError::Move("speed_scale must be in (0, 1]"));
                }
                if !finite(q_target) {
                    return Err(CommandError::Move("non-finite joint target"));
                }
                if !request.joint_limits.is_valid() {
                    return Err(CommandError::Move("joint limits must be finite and > 0"));
                }
            }
            MovePlan::Cartesian {
                position,
                orientation,
                ..
            } => {
                if !(position.iter().chain(orientation.matrix().iter())).all(|v| v.is_finite()) {
                    return Err(CommandError::Move("non-finite target pose"));
                }
                if !request.cartesian_limits.is_valid() {
                    return Err(CommandError::Move(
                        "Cartesian limits must be finite and > 0",
                    ));
                }
            }
        }
        let r = *self.impedance.reference();
        self.p_hold = r.p_c;
        self.r_hold = r.r_c;
        self.compliant_hold = false;
        self.tare.reset();
        self.task = None;
        self.moving = Some(MoveRunner::new(request));
        Ok(())
    }

    /// The current (or last) move.
    pub fn current_move(&self) -> Option<&MoveRunner> {
        self.moving.as_ref()
    }

    /// Why the last move's trajectory could not start (see the field).
    pub fn last_move_error(&self) -> Option<crate::motion::MotionError> {
        self.last_move_error
    }

    /// A stop or hold during a move: the trajectory brakes (as fast as its limits allow), then
    /// the arm holds. Returns whether a move was running.
    fn stop_move(&mut self) -> bool {
        let Some(m) = self.moving.as_mut() else {
            return false;
        };
        if !m.active() {
            return false;
        }
        if m.request_stop() {
            self.motion.stop();
        }
        true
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
        self.approach_pending = true;
        Ok(())
    }

    /// Stops the running task (`reason`: a stop command, a lost lease, a fault): in contact
    /// the task retracts first, otherwise it finishes at once and the arm holds. RT-safe.
    pub fn abort_task(&mut self, reason: AbortReason) {
        if self.stop_move() {
            return;
        }
        let z = self.axis_coord(&self.impedance.reference().p_c);
        if let Some(t) = self.task.as_mut() {
            t.abort(reason, z);
        }
    }

    /// Holds the current compliant pose (compliant: a pressed force is released; stiff when
    /// no tare was accepted, see the module docs). Aborts a running task. RT-safe.
    pub fn hold(&mut self) {
        if self.stop_move() {
            return;
        }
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
        self.moving = None;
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
        if self.approach_pending {
            self.approach_pending = false;
            self.choose_approach_speed(&kin, &jac)?;
        }

        // The added payload's weight, which the robot does not compensate (`set_payload`).
        let g_payload = match self.comp.convention {
            TorqueConvention::ExcludesGravityAndFriction => self.added_payload_gravity(&kin, &jac),
            TorqueConvention::Full => JointVector::zeros(),
        };

        // 1. External torque (Sec. IV).
        let tau_ext = self.external_torque(input, &kin, &jac, &g_payload, out)?;
        out.tau_ext = tau_ext;

        // 2. Wrench, eq. (3), and the tare (spec §3) while a task is in its tare phase.
        let (wrench, tare_accepted) = self.tared_wrench(&jac, &tau_ext, out)?;
        // Contact force along the task axis (+z of the task frame, against the approach
        // direction): see `osif` for the sign.
        let f_hat = self.axis_coord(&Vector3::new(wrench[0], wrench[1], wrench[2]));
        out.f_hat = f_hat;
        out.task_direction = self.task_direction;

        // 3. Task and task axis (Secs. V-VIII), or the move (`moving`).
        let tracking = if self.moving.as_ref().is_some_and(MoveRunner::active) {
            self.move_step(&wrench, tare_accepted, out)?
        } else {
            out.motion = self.moving.map(|m| m.status);
            Tracking::Impedance(self.task_and_axis(f_hat, tare_accepted, out)?)
        };

        // 4. Cartesian impedance, eqs. (1)-(2) (or a move's sample as the reference).
        let c = match &tracking {
            Tracking::Impedance(target) => *self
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
                    frame: self.r_task,
                    stiffness_t: target.stiffness,
                    damping_t: target.damping,
                })
                .map_err(|_| ControllerFault::Impedance)?,
            Tracking::Reference(c) | Tracking::Joint { reference: c, .. } => {
                self.impedance
                    .set_state(c)
                    .map_err(|_| ControllerFault::Impedance)?;
                *c
            }
        };
        out.p_c = c.p_c;
        out.twist_c = c.twist_c;

        // 5. Joint reference, eq. (4) (or a joint move's sample); 6. PID + compensation,
        // eqs. (5), (7).
        let target = match &tracking {
            Tracking::Joint { q, dq, .. } => JointTarget::Direct(*q, *dq),
            _ => JointTarget::Compliant(&c),
        };
        self.joint_torque(s, &kin, &jac, target, &g_payload, out)
    }

    /// Step 3 during a move ([`crate::moving`]): the tare, then one trajectory sample per
    /// cycle and how it is tracked; an unexpected contact (tared force norm above the move's
    /// threshold) holds compliantly at once while the generator brakes.
    fn move_step(
        &mut self,
        wrench: &Vector6<f64>,
        tare_accepted: bool,
        out: &mut ControllerOutput,
    ) -> Result<Tracking, ControllerFault> {
        out.activity = ControlActivity::Move;
        out.task_phase = None;
        out.task_outcome = None;
        let reference = *self.impedance.reference();
        out.axis = idle_axis_output(&self.cfg.adapt, reference.p_c.z);
        let stiff_hold = ImpedanceTarget {
            stiffness: Vector3::repeat(self.cfg.adapt.k_max),
            damping: Vector3::repeat(self.cfg.adapt.d_max),
            p_d: self.p_hold,
            twist_d: Vector6::zeros(),
            feed_wrench: false,
        };
        let Some(mut m) = self.moving else {
            return Ok(Tracking::Impedance(stiff_hold));
        };
        if m.status.phase == MovePhase::Tare {
            // A part in the gripper that the model does not carry (diagnosed as a payload, not a
            // contact) does not stop a move: its weight is the tare (`osif identify-payload`
            // moves the wrist with it to measure it).
            if self.tare.phase() == TarePhase::Rejected && self.tare.accept_payload() {
                self.moving = Some(m);
                out.motion = Some(m.status);
                return Ok(Tracking::Impedance(stiff_hold));
            }
            if self.tare.phase() == TarePhase::Rejected {
                m.finish(MoveOutcome::TareInContact);
                self.moving = Some(m);
                out.motion = Some(m.status);
                // Stiff: no accepted tare (the module docs of `controller`).
                self.compliant_hold = true;
                return Ok(Tracking::Impedance(stiff_hold));
            }
            if !tare_accepted {
                self.moving = Some(m);
                out.motion = Some(m.status);
                return Ok(Tracking::Impedance(stiff_hold));
            }
            let started = match &m.request.plan {
                MovePlan::Joint {
                    q_target,
                    speed_scale,
                } => self.motion.start_joint(
                    &self.joint_ref.setpoint().q_d,
                    q_target,
                    &m.request.joint_limits.scaled(*speed_scale),
                ),
                MovePlan::Cartesian {
                    position,
                    orientation,
                    ..
                } => self.motion.start_cartesian(
                    &reference.p_c,
                    &reference.r_c,
                    position,
                    orientation,
                    &m.request.cartesian_limits,
                ),
            };
            match started {
                Ok(d) => m.started(d),
                Err(e) => {
                    self.last_move_error = Some(e);
                    // Validated at `start_move`: not reached; end the move where it is.
                    m.finish(MoveOutcome::Stopped);
                    self.moving = Some(m);
                    out.motion = Some(m.status);
                    self.compliant_hold = true;
                    return Ok(Tracking::Impedance(stiff_hold));
                }
            }
        }
        let force = wrench.fixed_rows::<3>(0).norm();
        let contact = m.watch_force(force);
        if contact {
            self.motion.stop();
        }
        let in_contact = m.status.outcome == Some(MoveOutcome::ContactStop);
        let sample = *self.motion.step();
        m.status.progress = self.motion.progress();
        if self.motion.is_done() {
            let outcome = if self.motion.phase() == MotionPhase::Reached {
                MoveOutcome::Reached
            } else {
                m.status.outcome.unwrap_or(MoveOutcome::Stopped)
            };
            m.finish(outcome);
        }
        self.moving = Some(m);
        out.motion = Some(m.status);
        if in_contact {
            // The contact reaction: a compliant hold at the reference from this cycle on (the
            // generator's stop only brings it to rest); the tared wrench pushes the reference
            // back out of the contact.
            if contact {
                self.p_hold = reference.p_c;
                self.r_hold = reference.r_c;
                self.compliant_hold = true;
                // The reference stops dead (its twist zeroed): the joint PID brakes the arm as
                // hard as its gains allow, instead of the reference coasting on at the move's
                // speed while the impedance's damping slows it.
                self.impedance
                    .set_state(&CompliantReference {
                        twist_c: Vector6::zeros(),
                        ..reference
                    })
                    .map_err(|_| ControllerFault::Impedance)?;
            }
            if !m.active() {
                self.end_move_hold(&reference);
            }
            return Ok(Tracking::Impedance(ImpedanceTarget {
                p_d: self.p_hold,
                feed_wrench: true,
                ..stiff_hold
            }));
        }
        let tracking = match (sample.kind, m.request.tracking) {
            (crate::motion::MotionKind::Cartesian, MoveTracking::Direct) => {
                Tracking::Reference(CompliantReference {
                    p_c: sample.position,
                    r_c: sample.orientation,
                    twist_c: twist(&sample.linear_velocity, &sample.angular_velocity),
                })
            }
            (crate::motion::MotionKind::Cartesian, MoveTracking::ImpedanceTarget) => {
                self.r_hold = sample.orientation;
                Tracking::Impedance(ImpedanceTarget {
                    p_d: sample.position,
                    twist_d: twist(&sample.linear_velocity, &sample.angular_velocity),
                    ..stiff_hold
                })
            }
            (crate::motion::MotionKind::Joint, tracking) => {
                let kin = self.model.forward_kinematics(&sample.q);
                let jac = self.model.tcp_jacobian(&kin);
                let c = CompliantReference {
                    p_c: kin.tcp.translation.vector,
                    r_c: kin.tcp.rotation,
                    twist_c: jac * sample.dq,
                };
                if tracking == MoveTracking::Direct {
                    Tracking::Joint {
                        q: sample.q,
                        dq: sample.dq,
                        reference: c,
                    }
                } else {
                    self.r_hold = c.r_c;
                    Tracking::Impedance(ImpedanceTarget {
                        p_d: c.p_c,
                        twist_d: c.twist_c,
                        ..stiff_hold
                    })
                }
            }
        };
        if !m.active() {
            let end = match &tracking {
                Tracking::Reference(c) | Tracking::Joint { reference: c, .. } => *c,
                Tracking::Impedance(t) => CompliantReference {
                    p_c: t.p_d,
                    r_c: self.r_hold,
                    twist_c: Vector6::zeros(),
                },
            };
            self.end_move_hold(&end);
            if sample.kind == crate::motion::MotionKind::Joint {
                self.joint_ref.set_posture(&sample.q);
            }
        }
        Ok(tracking)
    }

    /// The hold after a move: where the trajectory came to rest, compliantly (feeding the
    /// wrench only with an accepted tare, as after a task).
    fn end_move_hold(&mut self, end: &CompliantReference) {
        self.p_hold = end.p_c;
        self.r_hold = end.r_c;
        self.compliant_hold = true;
    }

    /// The impact law's approach speed for the task's limit at this pose
    /// ([`ApproachSpeed`]): once per task start or limit change (a 7×7 mass matrix and its
    /// Cholesky factor, ~2 µs). RT-safe.
    fn choose_approach_speed(
        &mut self,
        kin: &Kinematics<DOF>,
        jac: &Jacobian,
    ) -> Result<(), ControllerFault> {
        // The task's own stiffest surface, when it declares one (else the configured).
        let task_k_e_max = self.task.as_ref().map_or(0.0, |t| t.params().k_e_max);
        let p = &ImpactParams {
            k_e_max: if task_k_e_max > 0.0 {
                task_k_e_max
            } else {
                self.cfg.impact.k_e_max
            },
            ..self.cfg.impact
        };
        let (f_imp, _) = self.axis.references();
        let speed = match p.approach {
            ApproachSpeed::Eq30 => None,
            ApproachSpeed::Fixed => Some(p.approach_speed),
            ApproachSpeed::ImpactModel => {
                let m = self.model.mass_matrix_with(kin);
                // The approach direction: against the task axis.
                let n = -(self.r_task * Vector3::z());
                let m_eff = apparent_mass(&m, jac, &n).ok_or(ControllerFault::Axis)?;
                Some(impact_model_speed(f_imp, p, m_eff, self.cfg.adapt.d_min))
            }
        };
        let speed = speed.map(|v| v.min(p.max_approach_speed));
        self.axis
            .set_approach_speed(speed)
            .map_err(|_| ControllerFault::Axis)
    }

    /// Step 1: the external joint torque from the configured estimator. The known input is
    /// what was applied last cycle; the first cycle (re)initialises the estimator instead.
    fn external_torque(
        &mut self,
        input: &ControllerInput,
        kin: &Kinematics<DOF>,
        jac: &Jacobian,
        g_payload: &JointVector,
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
                    let ekf_input = EkfInput {
                        q: s.q,
                        dq: s.dq,
                        tau_pid: u_prev,
                        jacobian: *jac,
                        q_d: sp.q_d,
                        dq_d: sp.dq_d,
                        int_q_d: sp.int_q_d,
                    };
                    self.last_ekf_input = Some(ekf_input);
                    let e = ekf
                        .step(&self.model, &ekf_input)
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
                            // The robot added the gravity it knows: the model's but the
                            // payload the controller compensates itself (in the command).
                            input.tau_written_prev + self.model.gravity_torque_with(kin) - g_payload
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
            .is_some_and(|t| t.phase() == TaskPhase::Tare)
            || self
                .moving
                .as_ref()
                .is_some_and(|m| m.status.phase == MovePhase::Tare);
        let was_done = self.tare.phase() == TarePhase::Done;
        let mut wrench = if task_taring || was_done {
            self.tare.step(&w.wrench)
        } else {
            w.wrench
        };
        self.follow_tare_drift(was_done, &mut wrench, &out.tcp_position);
        out.tare = *self.tare.tare();
        out.wrench = wrench;
        Ok((wrench, self.tare.phase() == TarePhase::Done))
    }

    /// The tare's drift along the current (or last) task's approach ([`TareDrift`]).
    pub fn tare_drift(&self) -> &TareDrift {
        &self.drift
    }

    /// Step 2b: the tare follows the estimate's free-space drift along a task's approach
    /// ([`TareDrift`]): started where the task's tare completes, fed over the approach in
    /// impact mode, frozen from contact on, off whenever no tare is done (a move's tare, a
    /// reset). Corrects the tared `wrench`'s force at the measured TCP.
    fn follow_tare_drift(&mut self, was_done: bool, wrench: &mut Vector6<f64>, tcp: &Vector3<f64>) {
        if self.tare.phase() != TarePhase::Done {
            self.drift.clear();
            return;
        }
        let s = self.axis_coord(tcp);
        let phase = self.task.as_ref().map(TaskRunner::phase);
        if !was_done {
            if phase == Some(TaskPhase::Tare) && self.cfg.tare_follows_approach {
                self.drift.start(s);
            }
            return;
        }
        if !self.drift.active() {
            return;
        }
        let force = Vector3::new(wrench[0], wrench[1], wrench[2]);
        match phase {
            Some(TaskPhase::Approach) if self.axis.mode() == Mode::Impact => {
                self.drift
                    .observe_approach(s, &force, self.axis_coord(&force));
            }
            Some(TaskPhase::Tare | TaskPhase::Clear) => {}
            _ => self.drift.freeze(),
        }
        let c = self.drift.correction(s);
        wrench[0] -= c.x;
        wrench[1] -= c.y;
        wrench[2] -= c.z;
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
            stiffness: Vector3::repeat(self.cfg.adapt.k_max),
            damping: Vector3::repeat(self.cfg.adapt.d_max),
            p_d: self.p_hold,
            twist_d: Vector6::zeros(),
            feed_wrench: self.compliant_hold && tare_accepted,
        };
        out.activity = ControlActivity::Hold;
        out.task_phase = None;
        out.task_outcome = None;
        if self.tare.phase() == TarePhase::Rejected {
            self.tare_rejected(&out.tcp_rotation);
        }
        let z = self.axis_coord(&reference.p_c);
        if let Some(task) = self.task.as_mut() {
            let directive = task.step(&TaskInput {
                dt: self.cfg.dt,
                z,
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
                        self.p_hold = at_axis_coord(&self.r_task, &reference.p_c, z);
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
                    target.p_d = at_axis_coord(&self.r_task, &target.p_d, z);
                } else if let Some((z, zdot)) = directive.clear {
                    target.p_d = at_axis_coord(&self.r_task, &target.p_d, z);
                    let v = self.r_task * Vector3::new(0.0, 0.0, zdot);
                    target.twist_d[0] = v.x;
                    target.twist_d[1] = v.y;
                    target.twist_d[2] = v.z;
                }
            }
        }
        if self.task.is_none() || out.activity == ControlActivity::Hold {
            out.axis = idle_axis_output(&self.cfg.adapt, z);
        }
        if out.axis.z_c.is_finite() && !self.contact_point.x.is_finite() {
            self.contact_point = at_axis_coord(&self.r_task, &reference.p_c, out.axis.z_c);
        }
        out.contact_point = self.contact_point;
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
        let rt = self.r_task.inverse();
        let v_c = rt
            * Vector3::new(
                reference.twist_c[0],
                reference.twist_c[1],
                reference.twist_c[2],
            );
        let a = self
            .axis
            .step(&AxisInput {
                f_hat,
                z: (rt * reference.p_c).z,
                zdot: v_c.z,
            })
            .map_err(|_| ControllerFault::Axis)?;
        out.axis = a;
        if a.sdre_fallback.is_some() {
            self.sdre_fallbacks = self.sdre_fallbacks.saturating_add(1);
        }
        target.stiffness.z = a.k_t;
        target.damping.z = a.d_t;
        target.p_d = at_axis_coord(&self.r_task, &target.p_d, a.z_d);
        let v = self.r_task * Vector3::new(0.0, 0.0, a.zdot_d);
        target.twist_d[0] = v.x;
        target.twist_d[1] = v.y;
        target.twist_d[2] = v.z;
        Ok(())
    }

    /// The coordinate of `v` along the task axis (its z in the task frame): a position's
    /// height (m), a force's component against the approach (N).
    fn axis_coord(&self, p: &Vector3<f64>) -> f64 {
        (self.r_task.inverse() * p).z
    }

    /// `p` moved along the task axis to the coordinate `z`.
    fn at_axis_coord(&self, p: &Vector3<f64>, z: f64) -> Vector3<f64> {
        at_axis_coord(&self.r_task, p, z)
    }

    /// Steps 5-6: the joint reference of eq. (4) from the compliant reference, then the PID and
    /// the dynamics compensation, eqs. (5), (7), into `out.tau_cmd`.
    fn joint_torque(
        &mut self,
        s: &JointState,
        kin: &Kinematics<DOF>,
        jac: &Jacobian,
        target: JointTarget<'_>,
        g_payload: &JointVector,
        out: &mut ControllerOutput,
    ) -> Result<(), ControllerFault> {
        let sp = match target {
            JointTarget::Direct(q_d, dq_d) => *self
                .joint_ref
                .set_setpoint(&q_d, &dq_d)
                .map_err(|_| ControllerFault::JointReference)?,
            JointTarget::Compliant(c) => *self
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
                .map_err(|_| ControllerFault::JointReference)?,
        };
        // From this cycle's kinematics (bit-identical to `torque(q, dq)`): the RNEA reuses the
        // controller's sines and cosines instead of computing its own.
        let comp = self.comp.torque_with(&self.model, kin, &s.dq) + g_payload;
        // The derivative term's velocity (`VelocityFeedback`): the EKF's posterior when asked
        // for and finite, else the measurement.
        let dq_feedback = match (&self.estimator, self.cfg.joint.velocity_feedback) {
            (Estimator::Ekf(ekf), VelocityFeedback::Estimate)
                if ekf.estimate().dq.iter().all(|v| v.is_finite()) =>
            {
                ekf.estimate().dq
            }
            _ => s.dq,
        };
        let torque = *self
            .pid
            .step(&sp, &s.q, &dq_feedback, &comp)
            .map_err(|_| ControllerFault::Pid)?;
        self.comp_prev = comp;
        out.tau_cmd = torque.tau_cmd;
        out.tau_pid = torque.tau_pid;
        Ok(())
    }

    /// A dry run of the next cycle's heaviest pure computations at `q`, `dq` (the last
    /// measured state), the results discarded: the forward kinematics, the TCP Jacobian and
    /// twist, the dynamics compensation (the RNEA), the model's and the added payload's gravity
    /// and the mass matrix (the EKF's CRBA), and one EKF step on a scratch copy of the filter
    /// with the last cycle's input. For the RT loop's spin before a deadline (`[rt]
    /// warm-compute`): the cycle then meets that code and its data warm. Changes nothing the
    /// cycle reads (only the scratch filter); no allocation, no lock, no system call. RT-safe.
    pub fn warm(&mut self, q: &JointVector, dq: &JointVector) {
        // The EKF, the largest part of a cycle: its state copied into the scratch filter (plain
        // data, no allocation) and stepped once on the last input, the result discarded.
        if let (Estimator::Ekf(ekf), Some(scratch), Some(input)) = (
            &self.estimator,
            self.warm_ekf.as_mut(),
            self.last_ekf_input.as_ref(),
        ) {
            scratch.clone_from(ekf);
            let _ = std::hint::black_box(scratch.step(&self.model, input));
        }
        let (q, dq) = (std::hint::black_box(q), std::hint::black_box(dq));
        let kin = self.model.forward_kinematics(q);
        let jac = self.model.tcp_jacobian(&kin);
        std::hint::black_box(jac * dq);
        std::hint::black_box(self.comp.torque_with(&self.model, &kin, dq));
        std::hint::black_box(self.model.gravity_torque_with(&kin));
        std::hint::black_box(self.added_payload_gravity(&kin, &jac));
        std::hint::black_box(self.model.mass_matrix_with(&kin));
        std::hint::black_box(&kin);
    }
}

/// Where this cycle's joint setpoint comes from: eq. (4) from the compliant reference, or a
/// joint move's sample itself.
#[derive(Debug, Clone, Copy)]
enum JointTarget<'a> {
    Compliant(&'a CompliantReference),
    /// q_d, q̇_d.
    Direct(JointVector, JointVector),
}

/// How this cycle's compliant reference comes about.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Tracking {
    /// The impedance of eqs. (1)-(2) towards a target (holds, tasks).
    Impedance(ImpedanceTarget),
    /// A Cartesian move's sample is the reference.
    Reference(CompliantReference),
    /// A joint move's sample is the joint setpoint; the reference follows its kinematics.
    Joint {
        q: JointVector,
        dq: JointVector,
        reference: CompliantReference,
    },
}

fn twist(v: &Vector3<f64>, w: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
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

/// `p` moved along the z axis of the frame `r` (base <- task) to the task-frame coordinate `z`
/// (its other task-frame coordinates kept). Exact for the identity frame.
fn at_axis_coord(r: &Rotation3<f64>, p: &Vector3<f64>, z: f64) -> Vector3<f64> {
    let mut t = r.inverse() * p;
    t.z = z;
    r * t
}

/// The task frame for an approach `direction` (base frame, any length > 0): the rotation
/// (base <- task) whose z axis is `-direction`, the smallest one from the base frame (so the
/// task frame's x, y stay close to the base's); exactly the identity for base -z. `None` for a
/// zero or non-finite direction.
pub fn task_frame(direction: &Vector3<f64>) -> Option<Rotation3<f64>> {
    let n = direction.norm();
    if !(n.is_finite() && n > 1e-9) {
        return None;
    }
    let axis = -direction / n;
    let z = Vector3::z();
    if (axis - z).norm() <= 1e-12 {
        return Some(Rotation3::identity());
    }
    if (axis + z).norm() <= 1e-9 {
        // Straight up: a half turn about x (rotation_between is undefined for opposite vectors).
        return Some(Rotation3::from_axis_angle(
            &Vector3::x_axis(),
            std::f64::consts::PI,
        ));
    }
    Rotation3::rotation_between(&z, &axis)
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
