//! Cartesian impedance in admittance form, eqs. (1)-(2).
//!
//! Per cycle, per translational axis (eq. 1, top, with the spec's sign: `f_ext_hat` is the
//! wrench the environment exerts on the robot, so a push moves the reference along it):
//! `M xdd_c + D (xd_c - xd_d) + K (x_c - x_d) = f_ext_hat`.
//!
//! Rotation (eq. 1, bottom): `φ` = Euler angles of `R_d^T R_c`,
//! `M_φ φ̈ = -D_φ φ̇ - K_φ φ + S_ω(φ)^T τ_φ`, `τ_φ = R_d^T μ_ext` (the external moment referred to
//! the target frame), `ω = S_ω(φ) φ̇` the angular velocity of the compliant frame relative to the
//! target frame, in the target frame.
//!
//! Decisions where the paper is silent:
//! * **Euler convention**: intrinsic X-Y-Z (`R = Rx(a) Ry(b) Rz(c)`), regular at `φ = 0` (the
//!   equilibrium; Z-Y-Z would be singular exactly there), so
//!   `S_ω = [[1, 0, sin b], [0, cos a, -sin a cos b], [0, sin a, cos a cos b]]`, singular at
//!   `|b| = π/2` only: a 90° compliant deflection (157 N m at the default K), which the step
//!   refuses with [`ImpedanceStepError::EulerSingularity`].
//! * **State**: the compliant pose and twist (`p_c, R_c, xd_c`) are the state; `φ, φ̇` are
//!   recomputed from them and the current target every step, so a moving target needs no
//!   re-initialisation.
//! * **Integration**: semi-implicit (symplectic) Euler at dt: `v += dt a`, then `x += dt v`
//!   (`φ += dt φ̇`, `R_c = R_d R(φ)`), stable for `ω_n dt < 2`.
//! * **Target velocity** `xd_d`: linear and angular (base frame); the target orientation is held
//!   constant over one step.

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use crate::param::{Field, ParamError, non_negative, positive, within};
use nalgebra::{Matrix3, Rotation3, Vector3, Vector6};
use serde::Deserialize;

/// The accepted impedance masses, kg and kg m²: far outside, the impact design's Riccati
/// solution fails (the mass is also the impact and force laws' M).
pub const MASS_RANGE: (f64, f64) = (0.01, 1000.0);

/// Impedance parameters that do not change per step, the config's `[controller.impedance]`.
/// `Default` is the spec's (§2, §7).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ImpedanceConfig {
    /// Translational mass M_t, kg (per axis; also the impact and force laws' M).
    pub mass_t: f64,
    /// Rotational inertia M_φ, kg m² (per axis).
    pub mass_r: f64,
    /// Rotational stiffness K_φ, N m/rad.
    pub stiffness_r: f64,
    /// Rotational damping ratio ζ; `D_φ = 2 ζ sqrt(K_φ M_φ)`.
    pub zeta_r: f64,
    /// Sample time, s (not a key: the control period).
    #[serde(skip)]
    pub dt: f64,
}

impl ImpedanceConfig {
    /// The masses in [`MASS_RANGE`], stiffness and damping ratio >= 0 (setup).
    pub fn validate(&self) -> Result<(), ParamError> {
        let (lo, hi) = MASS_RANGE;
        within(Field::new("mass_t"), self.mass_t, lo, hi)?;
        within(Field::new("mass_r"), self.mass_r, lo, hi)?;
        non_negative(Field::new("stiffness_r"), self.stiffness_r)?;
        non_negative(Field::new("zeta_r"), self.zeta_r)
    }
}

impl Default for ImpedanceConfig {
    fn default() -> Self {
        Self {
            mass_t: 10.0,
            mass_r: 10.0,
            stiffness_r: 100.0,
            zeta_r: 1.0,
            dt: 1e-3,
        }
    }
}

/// Why an [`ImpedanceConfig`] was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ImpedanceConfigError {
    /// A parameter is out of range (see [`ImpedanceConfig::validate`]; `dt` must be > 0).
    #[error("impedance: {0}")]
    Param(#[from] ParamError),
    /// The initial pose is NaN or infinite.
    #[error("NonFinite: the initial pose is not finite")]
    NonFinitePose,
}

/// Why an impedance step failed (the last good reference is held).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ImpedanceStepError {
    /// An input was NaN or infinite.
    #[error("NonFiniteInput: impedance input is not finite")]
    NonFiniteInput,
    /// A per-step stiffness or damping was negative.
    #[error("NegativeGain: impedance stiffness or damping is negative")]
    NegativeGain,
    /// The orientation deflection reached the Euler-angle singularity (|b| = 90°).
    #[error("EulerSingularity: orientation deflection at the Euler singularity")]
    EulerSingularity,
}

/// The target and the per-step gains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpedanceInput {
    /// Target position x_d, m.
    pub p_d: Vector3<f64>,
    /// Target orientation R_d (base <- target).
    pub r_d: Rotation3<f64>,
    /// Target twist xd_d (linear m/s; angular rad/s, base frame).
    pub twist_d: Vector6<f64>,
    /// Estimated external wrench f_ext_hat (force N; moment N m), base frame.
    pub wrench: Vector6<f64>,
    /// The frame the translational gains are diagonal in (base <- task frame): the task frame's
    /// z is the task axis. Identity: the base axes.
    pub frame: Rotation3<f64>,
    /// Translational stiffness K_t per axis of `frame`, N/m (the adaptation law's on z; K_max on
    /// x, y).
    pub stiffness_t: Vector3<f64>,
    /// Translational damping D_t per axis of `frame`, N s/m.
    pub damping_t: Vector3<f64>,
}

/// The compliant reference x_c, xd_c.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompliantReference {
    /// Compliant position, m.
    pub p_c: Vector3<f64>,
    /// Compliant orientation (base <- compliant frame).
    pub r_c: Rotation3<f64>,
    /// Compliant twist (linear m/s; angular rad/s, base frame).
    pub twist_c: Vector6<f64>,
}

/// Intrinsic X-Y-Z Euler angles of `r` (`r = Rx(a) Ry(b) Rz(c)`).
pub fn euler_xyz(r: &Matrix3<f64>) -> Vector3<f64> {
    let b = r[(0, 2)].clamp(-1.0, 1.0).asin();
    let a = (-r[(1, 2)]).atan2(r[(2, 2)]);
    let c = (-r[(0, 1)]).atan2(r[(0, 0)]);
    Vector3::new(a, b, c)
}

/// `Rx(a) Ry(b) Rz(c)`.
pub fn rotation_xyz(phi: &Vector3<f64>) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::x_axis(), phi.x)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), phi.y)
        * Rotation3::from_axis_angle(&Vector3::z_axis(), phi.z)
}

/// `S_ω(φ)` for intrinsic X-Y-Z angles: `ω = S_ω φ̇` (ω in the frame the angles start from).
pub fn s_omega(phi: &Vector3<f64>) -> Matrix3<f64> {
    let (sa, ca) = phi.x.sin_cos();
    let (sb, cb) = phi.y.sin_cos();
    Matrix3::new(1.0, 0.0, sb, 0.0, ca, -sa * cb, 0.0, sa, ca * cb)
}

/// Below this |cos b| the Euler rates are refused.
const EULER_GUARD: f64 = 1e-3;

/// The admittance-form Cartesian impedance, eqs. (1)-(2).
#[derive(Debug, Clone)]
pub struct CartesianImpedance {
    cfg: ImpedanceConfig,
    damping_r: f64,
    state: CompliantReference,
}

impl CartesianImpedance {
    /// Validates the parameters and starts at rest at the given pose. Setup.
    pub fn new(
        cfg: ImpedanceConfig,
        p0: &Vector3<f64>,
        r0: &Rotation3<f64>,
    ) -> Result<Self, ImpedanceConfigError> {
        cfg.validate()?;
        positive(Field::new("dt"), cfg.dt)?;
        if p0.iter().chain(r0.matrix().iter()).any(|v| !v.is_finite()) {
            return Err(ImpedanceConfigError::NonFinitePose);
        }
        Ok(Self {
            cfg,
            // D = 2 ζ sqrt(K M) (Sec. III-A).
            damping_r: 2.0 * cfg.zeta_r * (cfg.stiffness_r * cfg.mass_r).sqrt(),
            state: CompliantReference {
                p_c: *p0,
                r_c: *r0,
                twist_c: Vector6::zeros(),
            },
        })
    }

    /// Restarts at rest at a pose (task start). RT-safe.
    pub fn reset(&mut self, p0: &Vector3<f64>, r0: &Rotation3<f64>) {
        self.state = CompliantReference {
            p_c: *p0,
            r_c: *r0,
            twist_c: Vector6::zeros(),
        };
    }

    /// Sets the compliant reference itself (pose and twist): a move's trajectory sample
    /// ([`crate::moving`]). RT-safe; a non-finite state is refused and nothing changes.
    pub fn set_state(&mut self, state: &CompliantReference) -> Result<(), ImpedanceStepError> {
        let finite = state
            .p_c
            .iter()
            .chain(state.r_c.matrix().iter())
            .chain(state.twist_c.iter())
            .all(|v| v.is_finite());
        if !finite {
            return Err(ImpedanceStepError::NonFiniteInput);
        }
        self.state = *state;
        Ok(())
    }

    /// The current compliant reference.
    pub fn reference(&self) -> &CompliantReference {
        &self.state
    }

    /// The rotational damping `2 ζ sqrt(K M)` in use.
    pub fn rotational_damping(&self) -> f64 {
        self.damping_r
    }

    /// One semi-implicit Euler step of eqs. (1)-(2). RT-safe.
    pub fn step(
        &mut self,
        input: &ImpedanceInput,
    ) -> Result<&CompliantReference, ImpedanceStepError> {
        let finite = input
            .p_d
            .iter()
            .chain(input.r_d.matrix().iter())
            .chain(input.twist_d.iter())
            .chain(input.wrench.iter())
            .chain(input.stiffness_t.iter())
            .chain(input.damping_t.iter())
            .all(|v| v.is_finite());
        if !finite {
            return Err(ImpedanceStepError::NonFiniteInput);
        }
        if input
            .stiffness_t
            .iter()
            .chain(input.damping_t.iter())
            .any(|v| *v < 0.0)
        {
            return Err(ImpedanceStepError::NegativeGain);
        }
        let dt = self.cfg.dt;
        let s = &self.state;

        // Translation, eq. (1) top / eq. (2), per axis of the task frame: with the isotropic
        // mass, that is eq. (1) in the base frame with K = R diag(K_t) Rᵀ, D = R diag(D_t) Rᵀ.
        // (With the identity frame the products are exact: the base-axis loop unchanged.)
        let r = &input.frame;
        let rt = r.inverse();
        let mut p_c = rt * s.p_c;
        let mut v_c = rt * Vector3::new(s.twist_c[0], s.twist_c[1], s.twist_c[2]);
        let p_d = rt * input.p_d;
        let v_d = rt * Vector3::new(input.twist_d[0], input.twist_d[1], input.twist_d[2]);
        let f = rt * Vector3::new(input.wrench[0], input.wrench[1], input.wrench[2]);
        for i in 0..3 {
            let acc = (f[i]
                - input.damping_t[i] * (v_c[i] - v_d[i])
                - input.stiffness_t[i] * (p_c[i] - p_d[i]))
                / self.cfg.mass_t;
            v_c[i] += dt * acc;
            p_c[i] += dt * v_c[i];
        }
        let p_c = r * p_c;
        let v_c = r * v_c;

        // Rotation, eq. (1) bottom.
        let rd_t = input.r_d.inverse();
        let phi = euler_xyz((rd_t * s.r_c).matrix());
        let s_w = s_omega(&phi);
        if phi.y.cos().abs() < EULER_GUARD {
            return Err(ImpedanceStepError::EulerSingularity);
        }
        let w_c = Vector3::new(s.twist_c[3], s.twist_c[4], s.twist_c[5]);
        let w_d = Vector3::new(input.twist_d[3], input.twist_d[4], input.twist_d[5]);
        let w_rel = rd_t * (w_c - w_d);
        let s_inv = s_w
            .try_inverse()
            .ok_or(ImpedanceStepError::EulerSingularity)?;
        let mut dphi = s_inv * w_rel;
        let tau_phi = rd_t * Vector3::new(input.wrench[3], input.wrench[4], input.wrench[5]);
        let ddphi =
            (s_w.transpose() * tau_phi - dphi * self.damping_r - phi * self.cfg.stiffness_r)
                / self.cfg.mass_r;
        dphi += ddphi * dt;
        let phi_new = phi + dphi * dt;
        let r_c = input.r_d * rotation_xyz(&phi_new);
        let w_new = input.r_d * (s_omega(&phi_new) * dphi) + w_d;

        let twist_c = Vector6::new(v_c.x, v_c.y, v_c.z, w_new.x, w_new.y, w_new.z);
        if !(p_c.iter().chain(twist_c.iter()).chain(r_c.matrix().iter())).all(|v| v.is_finite()) {
            return Err(ImpedanceStepError::NonFiniteInput);
        }
        self.state = CompliantReference { p_c, r_c, twist_c };
        Ok(&self.state)
    }
}
