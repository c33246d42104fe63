//! The motion generator of `osif move` (issue 17, item 1): jerk-limited, time-optimal
//! trajectories in joint space (7 DOF) or Cartesian space (a straight line for the TCP position,
//! the SO(3) geodesic for its orientation), stepped once per control period.
//!
//! ## Which Ruckig
//! Two Ruckig implementations are on crates.io; both were read (sources in the cargo registry)
//! and this one, [`rsruckig`] 3.0.1, is used:
//! * **`ruckig` 0.19.4** (the upstream C++ library's own Rust wrapper, through `cxx`): its
//!   `Ruckig::update` copies the C++ state back into Rust `Vec`s on every call
//!   (`OutputParameter::sync`: `.iter().cloned().collect()` into three `Vec<f64>`), so every
//!   cycle allocates three times; the DOF count is a run-time value held in `std::vector`s on the
//!   C++ side; it needs a C++20 compiler in every build and compiles the cloud client (an HTTP
//!   client, `-DWITH_CLOUD_CLIENT=ON`) into the library. Not RT-safe as wrapped.
//! * **`rsruckig` 3.0.1** (a port of the same algorithm to Rust, with upstream's author among its
//!   authors; maintained: releases through 2025, `no_std` support, 60 commits, last in
//!   December 2025): the DOF count is a const generic and the per-DOF data are stack arrays
//!   (`DataArrayOrVec::Stack`); the calculator's scratch `Vec`s are sized once at construction.
//!   Built without `std` (`default-features = false, features = ["alloc", "libm"]`) its
//!   `update` does not read the clock either (with `std` it times itself with `Instant::now`).
//!   Checked here: computing a trajectory ([`MotionGenerator::start_joint`],
//!   [`MotionGenerator::start_cartesian`], [`MotionGenerator::stop`]) and sampling it
//!   ([`MotionGenerator::step`]) allocate nothing after construction (counting allocator,
//!   `control/tests/motion_no_allocation.rs`), and the samples keep every velocity, acceleration
//!   and jerk limit (`control/tests/motion_limits.rs`, first-principles finite differences).
//!   Its error paths format a message (`format!`) before calling the error handler, so they would
//!   allocate: every input is validated here first (finite states, finite positive limits), so
//!   on the RT thread they are not reached; a refusal that still comes back is a typed
//!   [`MotionError::Ruckig`].
//!
//! The trajectory is computed once when a move starts (`calculate`, a few µs: bounded work, no
//! iteration that depends on the data beyond Ruckig's fixed root-finding steps) and then sampled
//! at `t += dt` (`Trajectory::at_time`, closed-form polynomials) each cycle, which is what
//! Ruckig's own `update` does minus its per-cycle comparison of the whole input.
//!
//! ## Joint moves
//! Seven DOF, per-joint velocity, acceleration and jerk limits, phase-synchronised (the joints
//! move along the straight line in joint space when Ruckig can, else time-synchronised: all
//! arrive together). Samples: q, q̇, q̈.
//!
//! ## Cartesian moves
//! Two Ruckig DOF, phase-synchronised: the path length `s ∈ [0, L]` along the straight line from
//! `p0` to `p_target` (linear limits, so the limits bound the TCP's *speed*, the norm, not each
//! axis) and the rotation angle `φ ∈ [0, θ]` about the fixed axis `ω̂` of
//! `R0ᵀ R_target = exp(θ ω̂)` (angular limits). The pose is `p(t) = p0 + s(t) u`,
//! `R(t) = R0 exp(φ(t) ω̂)`: the position never leaves the line, the orientation never leaves the
//! geodesic (its rotation axis relative to `R0` is constant). Base-frame twist:
//! `v = ṡ u`, `ω = R0 ω̂ φ̇` (since `exp(φ ω̂) ω̂ = ω̂`).
//!
//! ## Stop
//! [`MotionGenerator::stop`] replaces the trajectory by Ruckig's velocity-control trajectory
//! from the current state (position, velocity, acceleration of every DOF) to zero velocity and
//! acceleration: the fastest stop the limits allow, jerk-limited, along the same path (a
//! Cartesian stop stays on the line and on the geodesic).
//!
//! ## Limits and the config
//! [`MotionConfig`] is the daemon's `[motion]` table. Joint limits are fractions of the Panda's
//! published limits ([`PANDA_JOINT_VELOCITY`], ...) or absolute per-joint values; Cartesian
//! limits are absolute; values above the robot's ceilings are refused naming the key. A
//! velocity scale `k ∈ (0, 1]` ([`JointMotionLimits::scaled`]) scales velocity, acceleration and
//! jerk by `k`, `k²`, `k³`: the same path, `1/k` times slower.

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use crate::param::{Field, ParamError, positive, within};
use nalgebra::{Rotation3, Vector3};
use osif_hal::{DOF, JointVector};
use rsruckig::prelude::{
    ControlInterface, InputParameter, Ruckig, RuckigError, RuckigErrorHandler, RuckigResult,
    Synchronization, Trajectory,
};
use serde::Deserialize;

/// The Panda's published joint velocity limits, rad/s (the ceilings of [`MotionConfig`]).
pub const PANDA_JOINT_VELOCITY: [f64; DOF] = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61];
/// The Panda's published joint acceleration limits, rad/s².
pub const PANDA_JOINT_ACCELERATION: [f64; DOF] = [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0];
/// The Panda's published joint jerk limits, rad/s³.
pub const PANDA_JOINT_JERK: [f64; DOF] = [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0];
/// The Panda's published Cartesian translation limits: velocity m/s, acceleration m/s², jerk
/// m/s³.
pub const PANDA_LINEAR: AxisLimits = AxisLimits {
    velocity: 1.7,
    acceleration: 13.0,
    jerk: 6500.0,
};
/// The Panda's published Cartesian rotation limits: rad/s, rad/s², rad/s³.
pub const PANDA_ANGULAR: AxisLimits = AxisLimits {
    velocity: 2.5,
    acceleration: 25.0,
    jerk: 12500.0,
};

/// Velocity, acceleration and jerk limits of one DOF (or of a path: the speed along it).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct AxisLimits {
    pub velocity: f64,
    pub acceleration: f64,
    pub jerk: f64,
}

impl AxisLimits {
    /// Velocity × k, acceleration × k², jerk × k³: the same path, 1/k times slower.
    pub fn scaled(&self, k: f64) -> Self {
        Self {
            velocity: self.velocity * k,
            acceleration: self.acceleration * k * k,
            jerk: self.jerk * k * k * k,
        }
    }

    /// Every limit finite and > 0.
    pub fn is_valid(&self) -> bool {
        [self.velocity, self.acceleration, self.jerk]
            .iter()
            .all(|v| v.is_finite() && *v > 0.0)
    }
}

/// Per-joint velocity (rad/s), acceleration (rad/s²) and jerk (rad/s³) limits of a joint move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMotionLimits {
    pub velocity: JointVector,
    pub acceleration: JointVector,
    pub jerk: JointVector,
}

impl JointMotionLimits {
    /// The Panda's published limits.
    pub fn panda() -> Self {
        Self {
            velocity: JointVector::from(PANDA_JOINT_VELOCITY),
            acceleration: JointVector::from(PANDA_JOINT_ACCELERATION),
            jerk: JointVector::from(PANDA_JOINT_JERK),
        }
    }

    /// Velocity × k, acceleration × k², jerk × k³ (see [`AxisLimits::scaled`]).
    pub fn scaled(&self, k: f64) -> Self {
        Self {
            velocity: self.velocity * k,
            acceleration: self.acceleration * (k * k),
            jerk: self.jerk * (k * k * k),
        }
    }

    /// Every limit finite and > 0.
    pub fn is_valid(&self) -> bool {
        self.velocity
            .iter()
            .chain(self.acceleration.iter())
            .chain(self.jerk.iter())
            .all(|v| v.is_finite() && *v > 0.0)
    }
}

/// The limits of a Cartesian move: the TCP's speed along the line (m/s, m/s², m/s³) and the
/// rotation rate about the geodesic's axis (rad/s, rad/s², rad/s³).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianMotionLimits {
    pub linear: AxisLimits,
    pub angular: AxisLimits,
}

impl CartesianMotionLimits {
    /// Every limit finite and > 0.
    pub fn is_valid(&self) -> bool {
        self.linear.is_valid() && self.angular.is_valid()
    }

    /// Both scaled by k (see [`AxisLimits::scaled`]).
    pub fn scaled(&self, k: f64) -> Self {
        Self {
            linear: self.linear.scaled(k),
            angular: self.angular.scaled(k),
        }
    }
}

/// A joint limit in the config: a fraction of the Panda's published limit (one number for every
/// joint) or absolute values, one per joint.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum JointLimit {
    Fraction(f64),
    PerJoint([f64; DOF]),
}

impl JointLimit {
    fn resolve(&self, ceiling: &[f64; DOF]) -> JointVector {
        match self {
            Self::Fraction(f) => JointVector::from(*ceiling) * *f,
            Self::PerJoint(v) => JointVector::from(*v),
        }
    }

    fn validate(&self, field: Field, ceiling: &[f64; DOF]) -> Result<(), ParamError> {
        match self {
            Self::Fraction(f) => {
                positive(field, *f)?;
                within(field, *f, 0.0, 1.0)
            }
            Self::PerJoint(v) => v
                .iter()
                .zip(ceiling)
                .enumerate()
                .try_for_each(|(i, (x, c))| {
                    positive(field.at(i), *x)?;
                    within(field.at(i), *x, 0.0, *c)
                }),
        }
    }
}

/// The daemon's `[motion]` table: the limits of `osif move`, the unexpected-contact threshold
/// and the rule that picks joint or Cartesian interpolation. `Default` is the shipped config.
///
/// The defaults (decisions): Cartesian 0.4 m/s, 2 m/s², 20 m/s³ (24 %, 15 % and 0.3 % of the
/// Panda's; the speed 20 % below the safety guard's TCP speed limit of 0.5 m/s, which a
/// 0.5 m/s move tripped in simulation), rotation 1 rad/s, 4 rad/s², 40 rad/s³: a 0.3 m straight
/// move takes 1.05 s (goal ≤ 1.5 s). Joint moves: 25 % of the Panda's velocity, 20 % of its
/// acceleration, 1 % of its jerk (75 rad/s³ on J1), slowed as a whole when the TCP would pass
/// 0.4 m/s. Jerk far below the robot's keeps the torque rates small for the joint PID (the
/// guard limits them to 1000 N m/s). Contact: 10 N.
/// Moves whose TCP travels at most 0.2 m and turns at most 0.5 rad are Cartesian (straight, as
/// near a workpiece one expects), longer ones joint-space (no singularity on the way, the
/// joints' own limits).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct MotionConfig {
    /// Joint velocity limit: a fraction of the Panda's or 7 values, rad/s.
    pub joint_velocity: JointLimit,
    /// Joint acceleration limit: a fraction or 7 values, rad/s².
    pub joint_acceleration: JointLimit,
    /// Joint jerk limit: a fraction or 7 values, rad/s³.
    pub joint_jerk: JointLimit,
    /// TCP speed along a Cartesian move, m/s (at most 1.7).
    pub linear_velocity: f64,
    /// m/s² (at most 13).
    pub linear_acceleration: f64,
    /// m/s³ (at most 6500).
    pub linear_jerk: f64,
    /// Rotation rate of a Cartesian move, rad/s (at most 2.5).
    pub angular_velocity: f64,
    /// rad/s² (at most 25).
    pub angular_acceleration: f64,
    /// rad/s³ (at most 12500).
    pub angular_jerk: f64,
    /// Unexpected contact while moving: the tared estimated force norm above this stops the
    /// move and holds, N.
    pub contact_force_n: f64,
    /// `auto` interpolation: Cartesian when the TCP travels at most this far, m...
    pub cartesian_max_distance_m: f64,
    /// ...and turns at most this much, rad; joint-space otherwise.
    pub cartesian_max_rotation_rad: f64,
    /// A joint target must be at least this far inside the joint limits, rad.
    pub joint_limit_margin_rad: f64,
    /// The TCP's speed cap on a joint move, m/s: a joint move whose path would be faster is
    /// slowed down as a whole ([`crate::reach::joint_speed_scale`]). Keep it, and
    /// `linear-velocity`, below the safety guard's `tcp-speed-max` (0.5 m/s by default).
    pub max_tcp_speed_m_s: f64,
    /// `guard-speed`: `"off"` (default) or `"impact-model"`: every move's TCP speed limited at
    /// planning time so that an obstacle of stiffness `guard_k_e_max` met on the way peaks at
    /// most the move's contact threshold + [`crate::reach::GUARD_HEADROOM_N`]
    /// ([`crate::reach::guard_speed`]).
    pub guard_speed: GuardSpeed,
    /// The guard's stiffest surface, N/m (not a `[motion]` key: the daemon copies
    /// `controller.impact.k-e-max`).
    #[serde(skip)]
    pub guard_k_e_max: f64,
    /// The guard's share of the force budget the modelled peak may use, in (0, 1] (not a key:
    /// the daemon copies `controller.impact.impact-margin`).
    #[serde(skip)]
    pub guard_margin: f64,
}

/// Whether moves are slowed for an unexpected obstacle (`[motion] guard-speed`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GuardSpeed {
    /// The configured limits only.
    #[default]
    Off,
    /// The impact model's speed: `η (f_threshold + 5 N) / √(K_e,max m_eff)`.
    ImpactModel,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            joint_velocity: JointLimit::Fraction(0.25),
            joint_acceleration: JointLimit::Fraction(0.2),
            joint_jerk: JointLimit::Fraction(0.01),
            linear_velocity: 0.4,
            linear_acceleration: 2.0,
            linear_jerk: 20.0,
            angular_velocity: 1.0,
            angular_acceleration: 4.0,
            angular_jerk: 40.0,
            contact_force_n: 10.0,
            cartesian_max_distance_m: 0.2,
            cartesian_max_rotation_rad: 0.5,
            joint_limit_margin_rad: 0.02,
            max_tcp_speed_m_s: 0.4,
            guard_speed: GuardSpeed::Off,
            guard_k_e_max: crate::impact::ImpactParams::default().k_e_max,
            guard_margin: crate::impact::ImpactParams::default().impact_margin,
        }
    }
}

impl MotionConfig {
    /// Every limit finite, > 0 and at most the Panda's ceiling; the thresholds > 0 (the first
    /// failure names the key).
    pub fn validate(&self) -> Result<(), ParamError> {
        self.joint_velocity
            .validate(Field::new("joint_velocity"), &PANDA_JOINT_VELOCITY)?;
        self.joint_acceleration
            .validate(Field::new("joint_acceleration"), &PANDA_JOINT_ACCELERATION)?;
        self.joint_jerk
            .validate(Field::new("joint_jerk"), &PANDA_JOINT_JERK)?;
        let capped = |name: &'static str, v: f64, cap: f64| {
            positive(Field::new(name), v)?;
            within(Field::new(name), v, 0.0, cap)
        };
        capped(
            "linear_velocity",
            self.linear_velocity,
            PANDA_LINEAR.velocity,
        )?;
        capped(
            "linear_acceleration",
            self.linear_acceleration,
            PANDA_LINEAR.acceleration,
        )?;
        capped("linear_jerk", self.linear_jerk, PANDA_LINEAR.jerk)?;
        capped(
            "angular_velocity",
            self.angular_velocity,
            PANDA_ANGULAR.velocity,
        )?;
        capped(
            "angular_acceleration",
            self.angular_acceleration,
            PANDA_ANGULAR.acceleration,
        )?;
        capped("angular_jerk", self.angular_jerk, PANDA_ANGULAR.jerk)?;
        positive(Field::new("contact_force_n"), self.contact_force_n)?;
        positive(
            Field::new("cartesian_max_distance_m"),
            self.cartesian_max_distance_m,
        )?;
        positive(
            Field::new("cartesian_max_rotation_rad"),
            self.cartesian_max_rotation_rad,
        )?;
        within(
            Field::new("joint_limit_margin_rad"),
            self.joint_limit_margin_rad,
            0.0,
            0.5,
        )?;
        positive(Field::new("max_tcp_speed_m_s"), self.max_tcp_speed_m_s)?;
        within(
            Field::new("max_tcp_speed_m_s"),
            self.max_tcp_speed_m_s,
            0.0,
            PANDA_LINEAR.velocity,
        )?;
        within(Field::new("guard_k_e_max"), self.guard_k_e_max, 100.0, 1e7)?;
        within(Field::new("guard_margin"), self.guard_margin, 0.05, 1.0)
    }

    /// The joint limits (resolved against the Panda's).
    pub fn joint_limits(&self) -> JointMotionLimits {
        JointMotionLimits {
            velocity: self.joint_velocity.resolve(&PANDA_JOINT_VELOCITY),
            acceleration: self.joint_acceleration.resolve(&PANDA_JOINT_ACCELERATION),
            jerk: self.joint_jerk.resolve(&PANDA_JOINT_JERK),
        }
    }

    /// The Cartesian limits.
    pub fn cartesian_limits(&self) -> CartesianMotionLimits {
        CartesianMotionLimits {
            linear: AxisLimits {
                velocity: self.linear_velocity,
                acceleration: self.linear_acceleration,
                jerk: self.linear_jerk,
            },
            angular: AxisLimits {
                velocity: self.angular_velocity,
                acceleration: self.angular_acceleration,
                jerk: self.angular_jerk,
            },
        }
    }

    /// The `auto` rule: is a move of the TCP by `distance` m and `rotation` rad Cartesian?
    pub fn prefers_cartesian(&self, distance: f64, rotation: f64) -> bool {
        distance <= self.cartesian_max_distance_m && rotation <= self.cartesian_max_rotation_rad
    }
}

/// Why a move could not start (nothing changed).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum MotionError {
    #[error("non-finite {0}")]
    NonFinite(&'static str),
    #[error("{0}: every limit must be finite and > 0")]
    BadLimits(&'static str),
    #[error("the rotation is not a rotation matrix: {0}")]
    NotARotation(&'static str),
    #[error("the trajectory generator refused the move (Ruckig result {0})")]
    Ruckig(i32),
}

/// The kind of the current (or last) move.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionKind {
    Joint,
    Cartesian,
}

/// Where the generator is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionPhase {
    /// No move since construction.
    Idle,
    /// Following the trajectory to the target.
    Moving,
    /// Braking to rest after [`MotionGenerator::stop`].
    Stopping,
    /// At the target, at rest.
    Reached,
    /// At rest after a stop (short of the target).
    Stopped,
}

/// One sample of the trajectory (one control period).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionSample {
    pub kind: MotionKind,
    /// Time since the move (or the stop) started, s.
    pub time: f64,
    /// Joint moves: position, velocity, acceleration (rad, rad/s, rad/s²). Cartesian moves:
    /// zeros.
    pub q: JointVector,
    pub dq: JointVector,
    pub ddq: JointVector,
    /// Cartesian moves: the TCP pose, twist and its derivative in the base frame. Joint moves:
    /// not computed (no kinematics here), zeros and the identity.
    pub position: Vector3<f64>,
    pub orientation: Rotation3<f64>,
    pub linear_velocity: Vector3<f64>,
    pub angular_velocity: Vector3<f64>,
    pub linear_acceleration: Vector3<f64>,
    pub angular_acceleration: Vector3<f64>,
    /// The Ruckig DOFs themselves: the 7 joints, or `[s, φ]` of a Cartesian move (the rest 0):
    /// position, velocity, acceleration, jerk.
    pub dof_position: [f64; DOF],
    pub dof_velocity: [f64; DOF],
    pub dof_acceleration: [f64; DOF],
    pub dof_jerk: [f64; DOF],
}

impl MotionSample {
    fn rest(kind: MotionKind) -> Self {
        Self {
            kind,
            time: 0.0,
            q: JointVector::zeros(),
            dq: JointVector::zeros(),
            ddq: JointVector::zeros(),
            position: Vector3::zeros(),
            orientation: Rotation3::identity(),
            linear_velocity: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
            linear_acceleration: Vector3::zeros(),
            angular_acceleration: Vector3::zeros(),
            dof_position: [0.0; DOF],
            dof_velocity: [0.0; DOF],
            dof_acceleration: [0.0; DOF],
            dof_jerk: [0.0; DOF],
        }
    }
}

/// The straight line and the geodesic of a Cartesian move.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Line {
    p0: Vector3<f64>,
    p_target: Vector3<f64>,
    /// Unit direction (zero for a pure rotation).
    u: Vector3<f64>,
    r0: Rotation3<f64>,
    r_target: Rotation3<f64>,
    /// Unit rotation axis in R0's frame (zero for a pure translation).
    axis: Vector3<f64>,
}

/// Ruckig's error handler here: ignore (Ruckig then returns its error result, which
/// [`MotionGenerator`] turns into [`MotionError::Ruckig`]); inputs are validated first, so its
/// message-formatting error paths are not reached. `Clone`, unlike rsruckig's
/// `IgnoreErrorHandler`, so the controller that owns the generator stays `Clone`.
#[derive(Debug, Clone, Copy, Default)]
pub struct RtErrors;

impl RuckigErrorHandler for RtErrors {
    fn handle_validation_error(_message: &str) -> Result<(), RuckigError> {
        Ok(())
    }
    fn handle_calculator_error(_message: &str) -> Result<(), RuckigError> {
        Ok(())
    }
}

/// Ruckig on the RT thread: errors are results, never formatted (inputs are validated first).
type Otg<const N: usize> = Ruckig<N, RtErrors>;

/// The generator (built at setup; every other method is RT-safe: no allocation, bounded work).
#[derive(Debug, Clone)]
#[allow(
    clippy::disallowed_types,
    reason = "the Ruckig instances are boxed once at setup; stepping only borrows them"
)]
pub struct MotionGenerator {
    dt: f64,
    /// Boxed: 35 KiB and 16 KiB of Ruckig state each, which would otherwise sit on (and be
    /// copied through) the RT thread's stack wherever the generator or its owner moves.
    joint_otg: Box<Otg<DOF>>,
    joint_input: InputParameter<DOF>,
    joint_traj: Trajectory<DOF>,
    cart_otg: Box<Otg<2>>,
    cart_input: InputParameter<2>,
    cart_traj: Trajectory<2>,
    kind: MotionKind,
    phase: MotionPhase,
    /// Time on the current trajectory (the move's or the stop's), s.
    t: f64,
    /// The move's duration (to the target) and the stop's, once stopped.
    move_duration: f64,
    stop_duration: f64,
    /// [`Self::progress`] when the stop began.
    stopped_progress: f64,
    q_target: JointVector,
    line: Line,
    sample: MotionSample,
}

/// Ruckig's result as a number, for [`MotionError::Ruckig`].
fn code(r: &RuckigResult) -> i32 {
    match r {
        RuckigResult::Working => 0,
        RuckigResult::Finished => 1,
        RuckigResult::Error => -1,
        RuckigResult::ErrorInvalidInput => -100,
        RuckigResult::ErrorTrajectoryDuration => -101,
        RuckigResult::ErrorPositionalLimits => -102,
        RuckigResult::ErrorZeroLimits => -104,
        RuckigResult::ErrorExecutionTimeCalculation => -110,
        RuckigResult::ErrorSynchronizationCalculation => -111,
    }
}

fn finite3(v: &Vector3<f64>) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// A proper rotation (orthonormal, det +1) to 1e-6.
fn is_rotation(r: &Rotation3<f64>) -> bool {
    let m = r.matrix();
    m.iter().all(|x| x.is_finite())
        && (m.transpose() * m - nalgebra::Matrix3::identity()).amax() <= 1e-6
        && (m.determinant() - 1.0).abs() <= 1e-6
}

impl MotionGenerator {
    /// A generator for control period `dt` (s, finite and > 0). Setup: allocates.
    #[allow(
        clippy::disallowed_types,
        reason = "the Ruckig instances are boxed once at setup"
    )]
    pub fn new(dt: f64) -> Result<Self, MotionError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(MotionError::BadLimits("dt"));
        }
        let mut joint_input = InputParameter::new(None);
        joint_input.synchronization = Synchronization::Phase;
        let mut cart_input = InputParameter::new(None);
        cart_input.synchronization = Synchronization::Phase;
        Ok(Self {
            dt,
            joint_otg: Box::new(Otg::new(None, dt)),
            joint_input,
            joint_traj: Trajectory::new(None),
            cart_otg: Box::new(Otg::new(None, dt)),
            cart_input,
            cart_traj: Trajectory::new(None),
            kind: MotionKind::Joint,
            phase: MotionPhase::Idle,
            t: 0.0,
            move_duration: 0.0,
            stop_duration: 0.0,
            stopped_progress: 0.0,
            q_target: JointVector::zeros(),
            line: Line {
                p0: Vector3::zeros(),
                p_target: Vector3::zeros(),
                u: Vector3::zeros(),
                r0: Rotation3::identity(),
                r_target: Rotation3::identity(),
                axis: Vector3::zeros(),
            },
            sample: MotionSample::rest(MotionKind::Joint),
        })
    }

    /// Starts a joint move from rest at `q0` to `q_target` (both checked against the joint
    /// limits by the caller, [`crate::reach`]). RT-safe; on error nothing changes.
    pub fn start_joint(
        &mut self,
        q0: &JointVector,
        q_target: &JointVector,
        limits: &JointMotionLimits,
    ) -> Result<f64, MotionError> {
        if !q0.iter().all(|v| v.is_finite()) {
            return Err(MotionError::NonFinite("q0"));
        }
        if !q_target.iter().all(|v| v.is_finite()) {
            return Err(MotionError::NonFinite("q_target"));
        }
        if !limits.is_valid() {
            return Err(MotionError::BadLimits("joint limits"));
        }
        let inp = &mut self.joint_input;
        inp.control_interface = ControlInterface::Position;
        for i in 0..DOF {
            inp.current_position[i] = q0[i];
            inp.current_velocity[i] = 0.0;
            inp.current_acceleration[i] = 0.0;
            inp.target_position[i] = q_target[i];
            inp.target_velocity[i] = 0.0;
            inp.target_acceleration[i] = 0.0;
            inp.max_velocity[i] = limits.velocity[i];
            inp.max_acceleration[i] = limits.acceleration[i];
            inp.max_jerk[i] = limits.jerk[i];
        }
        let duration = Self::calculate(&mut self.joint_otg, inp, &mut self.joint_traj)?;
        self.kind = MotionKind::Joint;
        self.q_target = *q_target;
        self.begin(duration);
        self.sample = MotionSample::rest(MotionKind::Joint);
        self.sample.q = *q0;
        self.sample.dof_position.copy_from_slice(q0.as_slice());
        Ok(duration)
    }

    /// Starts a Cartesian move from rest at the TCP pose `(p0, r0)` to `(p_target, r_target)`
    /// (base frame): the straight line and the geodesic of the module docs. RT-safe; on error
    /// nothing changes. Returns the duration, s.
    pub fn start_cartesian(
        &mut self,
        p0: &Vector3<f64>,
        r0: &Rotation3<f64>,
        p_target: &Vector3<f64>,
        r_target: &Rotation3<f64>,
        limits: &CartesianMotionLimits,
    ) -> Result<f64, MotionError> {
        if !finite3(p0) {
            return Err(MotionError::NonFinite("p0"));
        }
        if !finite3(p_target) {
            return Err(MotionError::NonFinite("p_target"));
        }
        if !is_rotation(r0) {
            return Err(MotionError::NotARotation("r0"));
        }
        if !is_rotation(r_target) {
            return Err(MotionError::NotARotation("r_target"));
        }
        if !limits.is_valid() {
            return Err(MotionError::BadLimits("Cartesian limits"));
        }
        let d = p_target - p0;
        let length = d.norm();
        let u = if length > 1e-12 {
            d / length
        } else {
            Vector3::zeros()
        };
        let rel = r0.inverse() * r_target;
        let scaled_axis = rel.scaled_axis();
        let theta = scaled_axis.norm();
        let axis = if theta > 1e-12 {
            scaled_axis / theta
        } else {
            Vector3::zeros()
        };
        if !(length.is_finite() && theta.is_finite() && finite3(&axis)) {
            return Err(MotionError::NonFinite("the path"));
        }
        let inp = &mut self.cart_input;
        inp.control_interface = ControlInterface::Position;
        let lim = [limits.linear, limits.angular];
        let target = [length, theta];
        for i in 0..2 {
            inp.current_position[i] = 0.0;
            inp.current_velocity[i] = 0.0;
            inp.current_acceleration[i] = 0.0;
            inp.target_position[i] = target[i];
            inp.target_velocity[i] = 0.0;
            inp.target_acceleration[i] = 0.0;
            inp.max_velocity[i] = lim[i].velocity;
            inp.max_acceleration[i] = lim[i].acceleration;
            inp.max_jerk[i] = lim[i].jerk;
        }
        let duration = Self::calculate(&mut self.cart_otg, inp, &mut self.cart_traj)?;
        self.kind = MotionKind::Cartesian;
        self.line = Line {
            p0: *p0,
            p_target: *p_target,
            u,
            r0: *r0,
            r_target: *r_target,
            axis,
        };
        self.begin(duration);
        self.sample = MotionSample::rest(MotionKind::Cartesian);
        self.sample.position = *p0;
        self.sample.orientation = *r0;
        Ok(duration)
    }

    fn calculate<const N: usize>(
        otg: &mut Otg<N>,
        input: &InputParameter<N>,
        traj: &mut Trajectory<N>,
    ) -> Result<f64, MotionError> {
        match otg.calculate(input, traj) {
            Ok(RuckigResult::Working) | Ok(RuckigResult::Finished) => {
                let d = traj.get_duration();
                if d.is_finite() && d >= 0.0 {
                    Ok(d)
                } else {
                    Err(MotionError::Ruckig(-101))
                }
            }
            Ok(r) => Err(MotionError::Ruckig(code(&r))),
            Err(_) => Err(MotionError::Ruckig(-100)),
        }
    }

    fn begin(&mut self, duration: f64) {
        self.phase = MotionPhase::Moving;
        self.t = 0.0;
        self.move_duration = duration;
        self.stop_duration = 0.0;
    }

    /// Advances one control period and returns the new sample. At the end of the move the
    /// sample is the target exactly, at rest; after that (and before any move) it repeats.
    /// RT-safe.
    pub fn step(&mut self) -> &MotionSample {
        let duration = match self.phase {
            MotionPhase::Moving => self.move_duration,
            MotionPhase::Stopping => self.stop_duration,
            MotionPhase::Idle | MotionPhase::Reached | MotionPhase::Stopped => {
                return &self.sample;
            }
        };
        self.t += self.dt;
        let end = self.t >= duration;
        let t = if end { duration } else { self.t };
        self.sample_at(t);
        if end {
            self.phase = match self.phase {
                MotionPhase::Moving => {
                    self.snap_to_target();
                    MotionPhase::Reached
                }
                _ => {
                    self.snap_to_rest();
                    MotionPhase::Stopped
                }
            };
        }
        &self.sample
    }

    /// The sample of the current trajectory at `t` into `self.sample`.
    fn sample_at(&mut self, t: f64) {
        let s = &mut self.sample;
        s.time = t;
        match self.kind {
            MotionKind::Joint => {
                let (p, v, a, j) = at_time(&self.joint_traj, t);
                s.dof_position = p;
                s.dof_velocity = v;
                s.dof_acceleration = a;
                s.dof_jerk = j;
                s.q = JointVector::from(p);
                s.dq = JointVector::from(v);
                s.ddq = JointVector::from(a);
            }
            MotionKind::Cartesian => {
                let (p, v, a, j) = at_time(&self.cart_traj, t);
                let l = &self.line;
                let world_axis = l.r0 * l.axis;
                s.position = l.p0 + l.u * p[0];
                s.orientation = l.r0 * Rotation3::from_scaled_axis(l.axis * p[1]);
                s.linear_velocity = l.u * v[0];
                s.angular_velocity = world_axis * v[1];
                s.linear_acceleration = l.u * a[0];
                s.angular_acceleration = world_axis * a[1];
                s.dof_position = [p[0], p[1], 0.0, 0.0, 0.0, 0.0, 0.0];
                s.dof_velocity = [v[0], v[1], 0.0, 0.0, 0.0, 0.0, 0.0];
                s.dof_acceleration = [a[0], a[1], 0.0, 0.0, 0.0, 0.0, 0.0];
                s.dof_jerk = [j[0], j[1], 0.0, 0.0, 0.0, 0.0, 0.0];
            }
        }
    }

    fn snap_to_rest(&mut self) {
        let s = &mut self.sample;
        s.dq = JointVector::zeros();
        s.ddq = JointVector::zeros();
        s.linear_velocity = Vector3::zeros();
        s.angular_velocity = Vector3::zeros();
        s.linear_acceleration = Vector3::zeros();
        s.angular_acceleration = Vector3::zeros();
        s.dof_velocity = [0.0; DOF];
        s.dof_acceleration = [0.0; DOF];
        s.dof_jerk = [0.0; DOF];
    }

    fn snap_to_target(&mut self) {
        self.snap_to_rest();
        match self.kind {
            MotionKind::Joint => {
                self.sample.q = self.q_target;
                self.sample
                    .dof_position
                    .copy_from_slice(self.q_target.as_slice());
            }
            MotionKind::Cartesian => {
                self.sample.position = self.line.p_target;
                self.sample.orientation = self.line.r_target;
            }
        }
    }

    /// Brings the trajectory to rest as fast as the limits allow (Ruckig's velocity control to
    /// zero velocity and acceleration from the current state, along the same path). A no-op
    /// unless moving. RT-safe.
    pub fn stop(&mut self) {
        if self.phase != MotionPhase::Moving {
            return;
        }
        self.stopped_progress = self.progress();
        let s = self.sample;
        let result = match self.kind {
            MotionKind::Joint => {
                Self::brake_input(&mut self.joint_input, &s);
                Self::calculate(&mut self.joint_otg, &self.joint_input, &mut self.joint_traj)
            }
            MotionKind::Cartesian => {
                Self::brake_input(&mut self.cart_input, &s);
                Self::calculate(&mut self.cart_otg, &self.cart_input, &mut self.cart_traj)
            }
        };
        self.t = 0.0;
        match result {
            Ok(d) => {
                self.stop_duration = d;
                self.phase = MotionPhase::Stopping;
            }
            Err(_) => {
                // Unreachable with valid limits (the move itself was computed with them); the
                // safe fallback is to stop the reference where it is.
                self.snap_to_rest();
                self.phase = MotionPhase::Stopped;
            }
        }
    }

    fn brake_input<const N: usize>(inp: &mut InputParameter<N>, s: &MotionSample) {
        inp.control_interface = ControlInterface::Velocity;
        for i in 0..N {
            inp.current_position[i] = s.dof_position[i];
            inp.current_velocity[i] = s.dof_velocity[i];
            inp.current_acceleration[i] = s.dof_acceleration[i];
            inp.target_velocity[i] = 0.0;
            inp.target_acceleration[i] = 0.0;
        }
    }

    /// The current phase.
    pub fn phase(&self) -> MotionPhase {
        self.phase
    }

    /// The current (or last) move's kind.
    pub fn kind(&self) -> MotionKind {
        self.kind
    }

    /// At rest: reached, stopped, or never started.
    pub fn is_done(&self) -> bool {
        !matches!(self.phase, MotionPhase::Moving | MotionPhase::Stopping)
    }

    /// The fraction of the move's time elapsed, 0..1 (1 once reached; a stopped move keeps the
    /// fraction where the stop began).
    pub fn progress(&self) -> f64 {
        match self.phase {
            MotionPhase::Idle => 0.0,
            MotionPhase::Reached => 1.0,
            MotionPhase::Moving => {
                if self.move_duration > 0.0 {
                    (self.t / self.move_duration).clamp(0.0, 1.0)
                } else {
                    1.0
                }
            }
            MotionPhase::Stopping | MotionPhase::Stopped => self.stopped_progress,
        }
    }

    /// The move's duration to the target, s.
    pub fn duration(&self) -> f64 {
        self.move_duration
    }

    /// The stop's duration (0 unless stopped), s.
    pub fn stop_duration(&self) -> f64 {
        self.stop_duration
    }

    /// The last sample.
    pub fn sample(&self) -> &MotionSample {
        &self.sample
    }

    /// The target of the current joint move.
    pub fn joint_target(&self) -> &JointVector {
        &self.q_target
    }

    /// The target pose of the current Cartesian move.
    pub fn cartesian_target(&self) -> (Vector3<f64>, Rotation3<f64>) {
        (self.line.p_target, self.line.r_target)
    }
}

/// Position, velocity, acceleration and jerk of every DOF of `traj` at `t` (the first N of 7).
fn at_time<const N: usize>(
    traj: &Trajectory<N>,
    t: f64,
) -> ([f64; DOF], [f64; DOF], [f64; DOF], [f64; DOF]) {
    let mut p = rsruckig::prelude::DataArrayOrVec::<f64, N>::new(None, 0.0);
    let mut v = rsruckig::prelude::DataArrayOrVec::<f64, N>::new(None, 0.0);
    let mut a = rsruckig::prelude::DataArrayOrVec::<f64, N>::new(None, 0.0);
    let mut j = rsruckig::prelude::DataArrayOrVec::<f64, N>::new(None, 0.0);
    let mut section = None;
    traj.at_time(
        t,
        &mut Some(&mut p),
        &mut Some(&mut v),
        &mut Some(&mut a),
        &mut Some(&mut j),
        &mut section,
    );
    let mut out = ([0.0; DOF], [0.0; DOF], [0.0; DOF], [0.0; DOF]);
    for i in 0..N.min(DOF) {
        out.0[i] = p[i];
        out.1[i] = v[i];
        out.2[i] = a[i];
        out.3[i] = j[i];
    }
    out
}
