//! Inner joint position loop (Sec. III-B, III-C): the joint reference of eq. (4), the PID of
//! eq. (5) with anti-windup and saturation, and the dynamics compensation of eq. (7) per the
//! HAL's [`TorqueConvention`].
//!
//! ## Joint reference, eq. (4) (corrected: the Panda is redundant, `J^-1` does not exist)
//! `dq_d = J^+ (xd_c + K_pc e) + (I - J^+ J) k_ns (q_ns - q)`, `e = x_c - x` with the orientation
//! error as the rotation vector of `R_c R^T` (base frame, matching the Jacobian's angular rows),
//! `q_d = ∫ dq_d`, `∫q_d = ∫ q_d` (for the paper-form EKF).
//!
//! **Damped least squares** (a decision; the spec asks for DLS without a value):
//! `J^+ = J^T (J J^T + λ² I)^-1` with a constant `λ = 0.01` (m, rad mixed, as J is). Each
//! singular direction σ of J is inverted as `σ / (σ² + λ²)`, never more than `1 / (2λ) = 50`:
//! away from singularities (the Panda's σ_min is ~0.1-0.5 in its workspace) the bias is below
//! 1 % and the `K_pc` feedback removes it; at a singularity the commanded joint speed stays
//! bounded by `|xd_c + K_pc e| / (2λ)`, and the Cartesian error along the singular direction is
//! simply not corrected (it stays, it does not blow up). `I - J^+ J` is then not an exact
//! projector: the posture pull leaks into the task by O(λ²/σ²).
//!
//! The null-space pull (`k_ns`, default 1 1/s, a decision) draws the elbow back to the start
//! posture `q_ns`.
//!
//! ## PID, eq. (5), with anti-windup
//! `tau_PID = K_p (q_d - q) + K_d (dq_d - dq) + K_i ∫(q_d - q)`. The integral is advanced by
//! the rectangle rule; it is not advanced on a joint whose total command saturates in the
//! direction of the error (conditional integration), and `|K_i ∫e|` is clamped to
//! `integral_limit` (default 25 N m on J1-4, 5 N m on J5-7: a decision; the integral must carry
//! the joint torque of the task's contact force (30 N at the ready pose loads J2 with ~9 N m,
//! 50 N with ~15 N m) plus the model error, and the paper-form EKF's `∫q` shadow turns any
//! clamping into a drifting bias, spec §3). The total command `tau_PID + comp` is
//! clamped to `tau_max`; [`JointTorque::tau_pid`] is the PID torque *actually applied*
//! (`clamped - comp`), the EKF's known input.

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use crate::param::{
    Field, ParamError, each_non_negative, each_positive, exact, joint_vector, non_negative,
    positive,
};
use nalgebra::{Rotation3, SMatrix, UnitQuaternion, Vector3, Vector6};
use osif_hal::model::{Kinematics, PandaModel};
use osif_hal::{DOF, JointVector, TorqueConvention};
use serde::Deserialize;

/// The TCP Jacobian (linear rows first, base frame).
pub type Jacobian = SMatrix<f64, 6, DOF>;

/// The joint velocity the PID of eq. (5) damps with (`[controller.joint] velocity-feedback`).
///
/// Beyond the spec, which feeds the measured q̇: the encoders' noise, through K_d, is torque
/// noise, and on a stiff surface torque noise is force noise (at 50 kN/m, 12 µm is 0.6 N). The
/// EKF already estimates q̇ from the measurement and the model of this very loop, so the
/// derivative term acts on that estimate (the posterior of this cycle: no extra lag beyond the
/// filter's own). Measured on the sweep (`docs/sweep/sweep.md`, 288 probes, against
/// `measured` in the same build): the hold's true-force jitter at 50 kN/m with twice the
/// encoder noise 0.189 → 0.138 N RMS, the largest overshoot 5.13 → 4.26 %, the mean
/// steady-state error 0.081 → 0.066 N (nominal plant) and 0.192 → 0.171 N (worst), the mean
/// settling time 2.55 → 1.81 s (worst); the impact peaks, lags and switches unchanged. With
/// another estimator (momentum observer, a sensor) there is no filtered q̇ and the measurement
/// is used; a non-finite estimate falls back to it as well.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VelocityFeedback {
    /// The EKF's estimate of q̇ (the default).
    Estimate,
    /// The measured q̇ (the spec).
    Measured,
}

/// The joint level (spec §2): the joint reference of eq. (4) and the PID of eq. (5), the
/// config's `[controller.joint]`. `Default` is the spec's (§2) with the Panda's torque limits.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct JointConfig {
    /// Cartesian feedback gain K_pc per axis (x, y, z, rx, ry, rz), 1/s. Default 0.25.
    #[serde(deserialize_with = "exact")]
    pub k_pc: [f64; 6],
    /// Damping λ of the least-squares pseudo-inverse of J. Default 0.01.
    pub dls_damping: f64,
    /// Null-space posture gain k_ns, 1/s. Default 1.
    pub k_ns: f64,
    /// Proportional gains K_p, N m/rad (also the EKF's model of the PID).
    #[serde(deserialize_with = "joint_vector")]
    pub kp: JointVector,
    /// Derivative gains K_d, N m s/rad.
    #[serde(deserialize_with = "joint_vector")]
    pub kd: JointVector,
    /// Integral gains K_i, N m/(rad s).
    #[serde(deserialize_with = "joint_vector")]
    pub ki: JointVector,
    /// Anti-windup clamp on `|K_i ∫e|`, N m.
    #[serde(deserialize_with = "joint_vector")]
    pub integral_limit: JointVector,
    /// The joint velocity the PID's derivative term acts on: the EKF's estimate or the
    /// measurement ([`VelocityFeedback`]).
    pub velocity_feedback: VelocityFeedback,
    /// Saturation of the total command, N m (87 J1-4, 12 J5-7; not a key: the safety guard's
    /// torque limit).
    #[serde(skip)]
    pub tau_max: JointVector,
    /// Sample time, s (not a key: the control period).
    #[serde(skip)]
    pub dt: f64,
}

impl Default for JointConfig {
    fn default() -> Self {
        Self {
            k_pc: [0.25; 6],
            dls_damping: 0.01,
            k_ns: 1.0,
            kp: JointVector::from_column_slice(&[
                1000.0, 1500.0, 1500.0, 1500.0, 400.0, 200.0, 150.0,
            ]),
            kd: JointVector::from_column_slice(&[32.0, 40.0, 30.0, 45.0, 20.0, 20.0, 10.0]),
            ki: JointVector::from_column_slice(&[15.0, 15.0, 20.0, 40.0, 40.0, 30.0, 40.0]),
            integral_limit: JointVector::from_column_slice(&[
                25.0, 25.0, 25.0, 25.0, 5.0, 5.0, 5.0,
            ]),
            velocity_feedback: VelocityFeedback::Estimate,
            tau_max: JointVector::from_column_slice(&[87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]),
            dt: 1e-3,
        }
    }
}

impl JointConfig {
    /// Gains and the posture pull >= 0, the pseudo-inverse's damping > 0 (setup; the keys
    /// only: `tau_max` and `dt` are checked by the blocks).
    pub fn validate(&self) -> Result<(), ParamError> {
        each_non_negative(Field::new("k_pc"), &self.k_pc)?;
        positive(Field::new("dls_damping"), self.dls_damping)?;
        non_negative(Field::new("k_ns"), self.k_ns)?;
        each_non_negative(Field::new("kp"), self.kp.iter())?;
        each_non_negative(Field::new("kd"), self.kd.iter())?;
        each_non_negative(Field::new("ki"), self.ki.iter())?;
        each_non_negative(Field::new("integral_limit"), self.integral_limit.iter())
    }
}

/// Why a joint-loop configuration was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum JointConfigError {
    /// A parameter is out of range (see [`JointConfig::validate`]; `tau_max` and `dt` must
    /// be > 0).
    #[error("joint loop: {0}")]
    Param(#[from] ParamError),
    /// The initial joint position is NaN or infinite.
    #[error("NonFinite: the initial joint position is not finite")]
    NonFiniteStart,
}

/// Why a joint-reference step failed (state unchanged; hold the last setpoint).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum JointReferenceError {
    /// An input was NaN or infinite.
    #[error("NonFiniteInput: joint-reference input is not finite")]
    NonFiniteInput,
    /// `J J^T + λ² I` was not positive definite (cannot happen with λ > 0 and finite J).
    #[error("SingularJacobian: damped J J^T is not positive definite")]
    SingularJacobian,
}

/// The joint setpoint the PID tracks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSetpoint {
    /// Joint position reference q_d, rad.
    pub q_d: JointVector,
    /// Joint velocity reference dq_d, rad/s.
    pub dq_d: JointVector,
    /// ∫q_d, rad s (for the paper-form EKF).
    pub int_q_d: JointVector,
}

/// One joint-reference step's inputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointReferenceInput {
    /// Measured joint positions, rad.
    pub q: JointVector,
    /// Measured TCP position in the base, m.
    pub p: Vector3<f64>,
    /// Measured TCP orientation (base <- TCP).
    pub r: Rotation3<f64>,
    /// TCP Jacobian at q.
    pub jacobian: Jacobian,
    /// Compliant reference position x_c, m.
    pub p_c: Vector3<f64>,
    /// Compliant reference orientation R_c.
    pub r_c: Rotation3<f64>,
    /// Compliant reference twist xd_c (linear; angular, base frame).
    pub twist_c: Vector6<f64>,
}

/// Damped least-squares pseudo-inverse `J^T (J J^T + λ² I)^-1` (7×6). RT-safe.
pub fn damped_pseudo_inverse(
    jacobian: &Jacobian,
    damping: f64,
) -> Result<SMatrix<f64, DOF, 6>, JointReferenceError> {
    let mut jjt = jacobian * jacobian.transpose();
    for i in 0..6 {
        jjt[(i, i)] += damping * damping;
    }
    let chol = nalgebra::Cholesky::new(jjt).ok_or(JointReferenceError::SingularJacobian)?;
    Ok(chol.solve(jacobian).transpose())
}

/// `J+ x` with the `J+` of [`damped_pseudo_inverse`], without forming `J+`. RT-safe.
pub fn damped_pseudo_inverse_times(
    jacobian: &Jacobian,
    damping: f64,
    x: &Vector6<f64>,
) -> Result<JointVector, JointReferenceError> {
    let mut jjt = jacobian * jacobian.transpose();
    for i in 0..6 {
        jjt[(i, i)] += damping * damping;
    }
    let chol = nalgebra::Cholesky::new(jjt).ok_or(JointReferenceError::SingularJacobian)?;
    Ok(jacobian.tr_mul(&chol.solve(x)))
}

/// The joint reference generator, eq. (4).
#[derive(Debug, Clone)]
pub struct JointReference {
    cfg: JointConfig,
    q_ns: JointVector,
    last: JointSetpoint,
}

impl JointReference {
    /// Validates the parameters and starts at `q0` (also the null-space posture). Setup.
    pub fn new(cfg: JointConfig, q0: &JointVector) -> Result<Self, JointConfigError> {
        cfg.validate()?;
        positive(Field::new("dt"), cfg.dt)?;
        if q0.iter().any(|v| !v.is_finite()) {
            return Err(JointConfigError::NonFiniteStart);
        }
        let mut s = Self {
            cfg,
            q_ns: *q0,
            last: JointSetpoint {
                q_d: *q0,
                dq_d: JointVector::zeros(),
                int_q_d: JointVector::zeros(),
            },
        };
        s.reset(q0);
        Ok(s)
    }

    /// Restarts at `q0` at rest (`q_d = q0`, `∫q_d = 0`) and takes `q0` as the null-space
    /// posture. RT-safe.
    pub fn reset(&mut self, q0: &JointVector) {
        self.q_ns = *q0;
        self.last = JointSetpoint {
            q_d: *q0,
            dq_d: JointVector::zeros(),
            int_q_d: JointVector::zeros(),
        };
    }

    /// Sets the setpoint itself (`q_d`, `q̇_d`; `∫q_d` integrates on): a joint move's
    /// trajectory sample ([`crate::moving`]), bypassing eq. (4). RT-safe; a non-finite input is
    /// refused and nothing changes.
    pub fn set_setpoint(
        &mut self,
        q_d: &JointVector,
        dq_d: &JointVector,
    ) -> Result<&JointSetpoint, JointReferenceError> {
        let int_q_d = self.last.int_q_d + q_d * self.cfg.dt;
        if !(q_d.iter().chain(dq_d.iter()).chain(int_q_d.iter())).all(|v| v.is_finite()) {
            return Err(JointReferenceError::NonFiniteInput);
        }
        self.last = JointSetpoint {
            q_d: *q_d,
            dq_d: *dq_d,
            int_q_d,
        };
        Ok(&self.last)
    }

    /// Takes `q_ns` as the null-space posture (after a joint move: its target), without
    /// touching the setpoint. RT-safe.
    pub fn set_posture(&mut self, q_ns: &JointVector) {
        if q_ns.iter().all(|v| v.is_finite()) {
            self.q_ns = *q_ns;
        }
    }

    /// The last setpoint (held across failed steps).
    pub fn setpoint(&self) -> &JointSetpoint {
        &self.last
    }

    /// One step of eq. (4) and the integrations `q_d = ∫dq_d`, `∫q_d`. RT-safe.
    pub fn step(
        &mut self,
        input: &JointReferenceInput,
    ) -> Result<&JointSetpoint, JointReferenceError> {
        let finite = input.q.iter().all(|v| v.is_finite())
            && input.p.iter().all(|v| v.is_finite())
            && input.p_c.iter().all(|v| v.is_finite())
            && input.r.matrix().iter().all(|v| v.is_finite())
            && input.r_c.matrix().iter().all(|v| v.is_finite())
            && input.twist_c.iter().all(|v| v.is_finite())
            && input.jacobian.iter().all(|v| v.is_finite());
        if !finite {
            return Err(JointReferenceError::NonFiniteInput);
        }
        // e = x_c - x, orientation error as the rotation vector of R_c R^T (base frame).
        let e_p = input.p_c - input.p;
        // Through the quaternion: `Rotation3::scaled_axis` takes acos of the trace, which is
        // NaN when rounding puts the trace of a near-identity rotation above 3.
        let e_r =
            UnitQuaternion::from_rotation_matrix(&(input.r_c * input.r.inverse())).scaled_axis();
        let mut v = input.twist_c;
        for i in 0..3 {
            v[i] += self.cfg.k_pc[i] * e_p[i];
            v[i + 3] += self.cfg.k_pc[i + 3] * e_r[i];
        }
        // eq. (4), corrected: dq_d = J+ v + (I - J+ J) n = n + J+ (v - J n), with
        // J+ = J^T (J J^T + λ² I)^-1 applied to the one vector it multiplies: one 6×6
        // Cholesky solve of a vector instead of forming the 7×6 J+ (six solves), which was
        // half of this block's cost. Same maths as `damped_pseudo_inverse`, equal to
        // rounding (~1e-16 relative; a test checks <= 1e-12).
        let n = (self.q_ns - input.q) * self.cfg.k_ns;
        let dq_d = n + damped_pseudo_inverse_times(
            &input.jacobian,
            self.cfg.dls_damping,
            &(v - input.jacobian * n),
        )?;
        let q_d = self.last.q_d + dq_d * self.cfg.dt;
        let int_q_d = self.last.int_q_d + q_d * self.cfg.dt;
        if !(dq_d.iter().chain(q_d.iter()).chain(int_q_d.iter())).all(|v| v.is_finite()) {
            return Err(JointReferenceError::NonFiniteInput);
        }
        self.last = JointSetpoint { q_d, dq_d, int_q_d };
        Ok(&self.last)
    }
}

/// Why a PID step failed (integral unchanged; hold the last command).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PidStepError {
    /// An input was NaN or infinite.
    #[error("NonFiniteInput: PID input is not finite")]
    NonFiniteInput,
}

/// One PID step's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTorque {
    /// The command for the HAL (`tau_PID + comp`, saturated), N m.
    pub tau_cmd: JointVector,
    /// The PID torque actually applied (`tau_cmd - comp`): the EKF's known input, N m.
    pub tau_pid: JointVector,
    /// Bit i set: joint i saturated this step.
    pub saturated: u8,
}

/// Errors are clamped to this before the gains multiply them, so any finite input gives a
/// finite torque (a decision; physically meaningless beyond a few rad anyway).
const ERROR_CLAMP: f64 = 1e6;

/// The joint PID of eq. (5) with anti-windup and saturation.
#[derive(Debug, Clone)]
pub struct JointPid {
    cfg: JointConfig,
    /// ∫(q_d - q) dt, rad s.
    int_e: JointVector,
    last: JointTorque,
}

impl JointPid {
    /// Validates the gains. Setup.
    pub fn new(cfg: JointConfig) -> Result<Self, JointConfigError> {
        cfg.validate()?;
        each_positive(Field::new("tau_max"), &cfg.tau_max)?;
        positive(Field::new("dt"), cfg.dt)?;
        Ok(Self {
            cfg,
            int_e: JointVector::zeros(),
            last: JointTorque {
                tau_cmd: JointVector::zeros(),
                tau_pid: JointVector::zeros(),
                saturated: 0,
            },
        })
    }

    /// The gains in use.
    pub fn config(&self) -> &JointConfig {
        &self.cfg
    }

    /// Zeroes the integral (task start). RT-safe.
    pub fn reset(&mut self) {
        self.int_e = JointVector::zeros();
    }

    /// `∫(q_d - q) dt` as used (after anti-windup), rad s.
    pub fn integral(&self) -> &JointVector {
        &self.int_e
    }

    /// The last good output.
    pub fn output(&self) -> &JointTorque {
        &self.last
    }

    /// eq. (5) plus `comp` (eq. 7, from [`DynamicsCompensation::torque`]), saturated, with
    /// anti-windup. RT-safe.
    pub fn step(
        &mut self,
        setpoint: &JointSetpoint,
        q: &JointVector,
        dq: &JointVector,
        comp: &JointVector,
    ) -> Result<&JointTorque, PidStepError> {
        let fin = |v: &JointVector| v.iter().all(|x| x.is_finite());
        if !(fin(&setpoint.q_d) && fin(&setpoint.dq_d) && fin(q) && fin(dq) && fin(comp)) {
            return Err(PidStepError::NonFiniteInput);
        }
        let c = &self.cfg;
        let mut out = JointTorque {
            tau_cmd: JointVector::zeros(),
            tau_pid: JointVector::zeros(),
            saturated: 0,
        };
        let mut int_e = self.int_e;
        for i in 0..DOF {
            let e = (setpoint.q_d[i] - q[i]).clamp(-ERROR_CLAMP, ERROR_CLAMP);
            let de = (setpoint.dq_d[i] - dq[i]).clamp(-ERROR_CLAMP, ERROR_CLAMP);
            let i_lim = if c.ki[i] > 0.0 {
                c.integral_limit[i] / c.ki[i]
            } else {
                0.0
            };
            let candidate = (int_e[i] + e * c.dt).clamp(-i_lim, i_lim);
            let pd = c.kp[i] * e + c.kd[i] * de;
            let raw = pd + c.ki[i] * candidate + comp[i];
            let lim = c.tau_max[i];
            let cmd = raw.clamp(-lim, lim);
            if cmd != raw {
                out.saturated |= 1 << i;
            }
            // Conditional integration: no integration further into the saturation.
            let pushes_further = (raw > lim && e > 0.0) || (raw < -lim && e < 0.0);
            if !pushes_further {
                int_e[i] = candidate;
            }
            out.tau_cmd[i] = cmd;
            out.tau_pid[i] = cmd - comp[i];
        }
        if !(fin(&out.tau_cmd) && fin(&out.tau_pid)) {
            return Err(PidStepError::NonFiniteInput);
        }
        self.int_e = int_e;
        self.last = out;
        Ok(&self.last)
    }
}

/// Joint friction of Gaz et al. (RA-L 2019), per joint:
/// `tau_f = phi1 / (1 + exp(-phi2 (dq + phi3))) - phi1 / (1 + exp(-phi2 phi3))`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointFriction {
    /// phi1, N m.
    pub phi1: JointVector,
    /// phi2, s/rad.
    pub phi2: JointVector,
    /// phi3, rad/s.
    pub phi3: JointVector,
}

impl JointFriction {
    /// The Panda's identified friction (spec §8).
    pub fn panda() -> Self {
        Self {
            phi1: JointVector::from_column_slice(&[
                0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489,
            ]),
            phi2: JointVector::from_column_slice(&[
                5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336,
            ]),
            phi3: JointVector::from_column_slice(&[
                0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526,
            ]),
        }
    }

    /// Friction torque at `dq`. RT-safe.
    pub fn torque(&self, dq: &JointVector) -> JointVector {
        let mut t = JointVector::zeros();
        for i in 0..DOF {
            let s = |x: f64| 1.0 / (1.0 + (-self.phi2[i] * x).exp());
            t[i] = self.phi1[i] * (s(dq[i] + self.phi3[i]) - s(self.phi3[i]));
        }
        t
    }
}

/// Dynamics compensation, eq. (7), per the HAL's torque convention.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynamicsCompensation {
    /// What the HAL expects.
    pub convention: TorqueConvention,
    /// Friction model added under [`TorqueConvention::Full`] (none: no friction term).
    pub friction: Option<JointFriction>,
}

impl DynamicsCompensation {
    /// The compensation torque added to `tau_PID`: `C(q,dq) dq` for
    /// [`TorqueConvention::ExcludesGravityAndFriction`] (the robot adds g and friction itself),
    /// `C(q,dq) dq + g(q) + tau_f(dq)` for [`TorqueConvention::Full`] (eq. 7). RT-safe.
    pub fn torque(&self, model: &PandaModel, q: &JointVector, dq: &JointVector) -> JointVector {
        match self.convention {
            TorqueConvention::ExcludesGravityAndFriction => model.coriolis_torque(q, dq),
            TorqueConvention::Full => {
                let mut t = model.nonlinear_effects(q, dq);
                if let Some(f) = &self.friction {
                    t += f.torque(dq);
                }
                t
            }
        }
    }

    /// [`Self::torque`] from this cycle's forward kinematics at `q` (the controller's): the
    /// RNEA reuses its sines and cosines instead of recomputing them (bit-identical). RT-safe.
    pub fn torque_with(
        &self,
        model: &PandaModel,
        kin: &Kinematics<DOF>,
        dq: &JointVector,
    ) -> JointVector {
        match self.convention {
            TorqueConvention::ExcludesGravityAndFriction => model.coriolis_torque_with(kin, dq),
            TorqueConvention::Full => {
                let mut t = model.nonlinear_effects_with(kin, dq);
                if let Some(f) = &self.friction {
                    t += f.torque(dq);
                }
                t
            }
        }
    }
}
