//! Optimal impact control (Sec. VI, App. A): the impact model (eqs. 29-30), the LQR design of
//! eqs. (33)-(38) in the corrected closed form of App. A, and the set-point laws.
//!
//! State `η = [ẋ, ∫f̂]` with `∫f̂ = ∫(-c ẋ) dt`, `c = (1+λ) M / Δt_imp` (the modelled impact
//! force, eq. 29); reference `η_ref = [v_ref, ∫f_ref]`.
//!
//! * `A = [[-D/M, 1/M], [-c, 0]]`, `b = [D/M, 0]`, `Q = diag(q_v, q_∫f)`, R = 1 (eqs. 33-36).
//! * CARE (38) solved in closed form (App. A corrected, `d = D/M`):
//!   `S12 = -2 q_∫f / (2/M + sqrt((2/M)² + 4 d² q_∫f))` (eqs. 56-57 corrected: the printed
//!   discriminant `(2/M)² - 4 d² - q_∫f` is negative; this is the minus root of (56) in a
//!   cancellation-free form), `S11 = w / (d (1 + sqrt(1 + w)))` with `w = q_v - 2 c S12` (the
//!   plus root of eq. 58 with eq. 59), `S22 = (S11/M - S12 d - S11 S12 d²) / c` (eq. 60).
//! * `K = bᵀ S`; eq. (32) with `G1 = K1`, `G2 = -K2`.
//! * Laws: `u_pi = K (η_ref - η)` (default, spec §4), `u_lqt = -bᵀ(S η - η_d)` with
//!   `η_d = M_ff η_ref`, `M_ff = -((A - b bᵀ S)ᵀ)⁻¹ Q` (eqs. 54-55 corrected: (55) prints η_d on
//!   both sides, (54) prints η_ref for η_d); `u_eq54_as_printed = -bᵀ(S η - η_ref)`.
//!
//! Gains depend only on the damping used (D_min, spec §4 rule 5) and are computed once in
//! [`ImpactLqr::new`]; the laws are RT-safe.

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use crate::param::{Field, ParamError, non_negative, positive, within};
use nalgebra::{Matrix2, RowVector2, Vector2};
use serde::Deserialize;
use std::fmt;

/// The impact set-point law (spec §4: `u_pi` by default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ImpactLaw {
    /// Eq. (32) with `G1 = K1`, `G2 = -K2`: tracks v_ref exactly.
    #[default]
    UPi,
    /// App. A's LQ tracking law (overshoots v_ref, hence the impact limit, by ~5 % at D = 200).
    ULqt,
}

/// Parameters of the impact controller, the config's `[controller.impact]` (spec §7
/// defaults).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ImpactParams {
    /// Impedance mass M_t, kg (not a key: the impedance's `mass_t`).
    #[serde(skip)]
    pub m: f64,
    /// Impedance damping D_t used by the design, N s/m (not a key: the adaptation's `d_min`,
    /// spec §4 rule 5).
    #[serde(skip)]
    pub d: f64,
    /// Coefficient of restitution λ ∈ [0, 1].
    pub lambda: f64,
    /// Impact duration Δt_imp, s.
    pub dt_imp: f64,
    /// Velocity weight q_v.
    pub q_v: f64,
    /// Impact-force-integral weight q_∫f.
    pub q_intf: f64,
    /// The set-point law the axis runs (the design does not depend on it).
    pub law: ImpactLaw,
    /// How the approach speed is chosen ([`ApproachSpeed`]).
    pub approach: ApproachSpeed,
    /// The stiffest surface the task may meet, K_e,max, N/m (the impact model's; > 0).
    pub k_e_max: f64,
    /// The approach speed with `approach = "fixed"`, m/s (> 0).
    pub approach_speed: f64,
    /// Ceiling of the approach speed, m/s (> 0).
    pub max_approach_speed: f64,
    /// Share of the impact limit the impact model's peak may use, η ∈ (0, 1]
    /// ([`impact_model_speed`]).
    pub impact_margin: f64,
    /// Speed across a task's declared free-space clearance (`--clear`), m/s: no contact is
    /// possible there, so it is crossed at a motion speed rather than the impact-limited one.
    /// The default, 0.25 m/s, is a sixth of the Panda's 1.7 m/s Cartesian limit.
    pub clear_speed: f64,
    /// Acceleration and deceleration across the clearance, m/s² (the Panda's limit is 13).
    pub clear_accel: f64,
}

/// How the impact law's approach speed v_ref is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ApproachSpeed {
    /// From the impact model of the arm at its pose ([`impact_model_speed`], beyond the
    /// paper): the fastest approach whose impact on a `k_e_max` surface stays under the limit.
    #[default]
    ImpactModel,
    /// Eq. (30): `Δt_imp f_imp / ((1+λ) M)` (4.2 mm/s at 10 N with the defaults).
    Eq30,
    /// `approach_speed`, whatever the limit (for experiments).
    Fixed,
}

impl Default for ImpactParams {
    fn default() -> Self {
        Self {
            m: 10.0,
            d: 200.0,
            lambda: 0.2,
            dt_imp: 0.005,
            q_v: 10.0,
            q_intf: 0.01,
            law: ImpactLaw::UPi,
            approach: ApproachSpeed::ImpactModel,
            k_e_max: 50_000.0,
            approach_speed: 0.01,
            max_approach_speed: 0.05,
            impact_margin: 0.7,
            clear_speed: 0.25,
            clear_accel: 1.0,
        }
    }
}

impl ImpactParams {
    /// λ in [0, 1], Δt_imp > 0, the weights >= 0 (setup; the keys only: `m` and `d` are
    /// checked by the design).
    pub fn validate(&self) -> Result<(), ParamError> {
        within(Field::new("lambda"), self.lambda, 0.0, 1.0)?;
        positive(Field::new("dt_imp"), self.dt_imp)?;
        non_negative(Field::new("q_v"), self.q_v)?;
        non_negative(Field::new("q_intf"), self.q_intf)?;
        within(Field::new("k_e_max"), self.k_e_max, 100.0, 1e7)?;
        within(Field::new("approach_speed"), self.approach_speed, 1e-4, 0.5)?;
        within(
            Field::new("max_approach_speed"),
            self.max_approach_speed,
            1e-4,
            0.5,
        )?;
        within(Field::new("impact_margin"), self.impact_margin, 0.05, 1.0)?;
        // Ceilings: the Panda's Cartesian limits (1.7 m/s, 13 m/s²).
        within(Field::new("clear_speed"), self.clear_speed, 1e-3, 1.7)?;
        within(Field::new("clear_accel"), self.clear_accel, 1e-2, 13.0)
    }
}

/// Why an impact design was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImpactError {
    /// A parameter is out of range (see [`ImpactParams::validate`]; `m` and `d` must be > 0).
    Param(ParamError),
    /// The closed-form solution is not finite or does not stabilise the loop.
    NotStabilizing,
}

impl From<ParamError> for ImpactError {
    fn from(e: ParamError) -> Self {
        Self::Param(e)
    }
}

impl fmt::Display for ImpactError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Param(e) => write!(f, "{e}"),
            Self::NotStabilizing => write!(
                f,
                "NotStabilizing: the Riccati solution is not finite or not stabilising"
            ),
        }
    }
}

impl std::error::Error for ImpactError {}

/// Eq. (30): the impact velocity that keeps the impact force (29) at `f_ref_imp`:
/// `v_ref = -Δt_imp f_ref_imp / ((1+λ) M)`. RT-safe.
pub fn v_ref(dt_imp: f64, lambda: f64, m: f64, f_ref_imp: f64) -> f64 {
    -dt_imp * f_ref_imp / ((1.0 + lambda) * m)
}

/// Eq. (29): the modelled impact force of a velocity, `-(1+λ) M ẋ / Δt_imp`. RT-safe.
pub fn impact_force(dt_imp: f64, lambda: f64, m: f64, xdot: f64) -> f64 {
    -(1.0 + lambda) * m * xdot / dt_imp
}

/// The intermediate values of App. A (for the golden comparison).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpactAnalytic {
    /// `(2/M)² + 4 d² q_∫f` (eq. 57 corrected).
    pub delta_12_corrected: f64,
    /// `(2/M)² - 4 d² - q_∫f` (eq. 57 as printed: negative, no real S12).
    pub delta_12_as_printed: f64,
    /// Eq. (59): `4 d² (1 - (2 S12 c - q_v))`.
    pub delta_11: f64,
    /// Eq. (56) corrected, minus root: `(2/M - sqrt(Δ12)) / (2 d²)`.
    pub s12_eq56_minus_root: f64,
    /// Eq. (58), plus root: `(-2 d + sqrt(Δ11)) / (2 d²)`.
    pub s11_eq58_plus_root: f64,
}

/// The impact LQR, designed once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpactLqr {
    pub params: ImpactParams,
    /// `c = (1+λ) M / Δt_imp`.
    pub c: f64,
    pub a: Matrix2<f64>,
    pub b: Vector2<f64>,
    pub q: Matrix2<f64>,
    /// Stabilising CARE solution (App. A corrected).
    pub s: Matrix2<f64>,
    /// `K = bᵀ S`.
    pub k: RowVector2<f64>,
    /// `A - b K`.
    pub a_cl: Matrix2<f64>,
    /// `η_d = M_ff η_ref` (eq. 55 corrected).
    pub m_ff: Matrix2<f64>,
    /// `bᵀ M_ff`.
    pub c_ff: RowVector2<f64>,
}

impl ImpactLqr {
    /// Designs the controller (setup; spec §4 rule 5: once, for D_min).
    pub fn new(p: &ImpactParams) -> Result<Self, ImpactError> {
        p.validate()?;
        positive(Field::new("m"), p.m)?;
        positive(Field::new("d"), p.d)?;
        let m = p.m;
        let c = (1.0 + p.lambda) * m / p.dt_imp;
        let d = p.d / m;
        // Eqs. (33)-(36).
        let a = Matrix2::new(-d, 1.0 / m, -c, 0.0);
        let b = Vector2::new(d, 0.0);
        let q = Matrix2::new(p.q_v, 0.0, 0.0, p.q_intf);
        // App. A corrected closed form.
        let two_m = 2.0 / m;
        let s12 = -2.0 * p.q_intf / (two_m + (two_m * two_m + 4.0 * d * d * p.q_intf).sqrt());
        let w = p.q_v - 2.0 * c * s12;
        let s11 = w / (d * (1.0 + (1.0 + w).sqrt()));
        let s22 = (s11 / m - s12 * d - s11 * s12 * d * d) / c;
        let s = Matrix2::new(s11, s12, s12, s22);
        let k = b.transpose() * s;
        let a_cl = a - b * k;
        // 2x2 Routh-Hurwitz: trace < 0 and det > 0.
        let stable = a_cl.trace() < 0.0 && a_cl.determinant() > 0.0;
        if !(s.iter().all(|v| v.is_finite()) && stable) {
            return Err(ImpactError::NotStabilizing);
        }
        let inv = a_cl
            .transpose()
            .try_inverse()
            .ok_or(ImpactError::NotStabilizing)?;
        let m_ff = -inv * q;
        let c_ff = b.transpose() * m_ff;
        Ok(Self {
            params: *p,
            c,
            a,
            b,
            q,
            s,
            k,
            a_cl,
            m_ff,
            c_ff,
        })
    }

    /// Eq. (30) for this design's M, λ, Δt_imp. RT-safe.
    pub fn v_ref(&self, f_ref_imp: f64) -> f64 {
        v_ref(
            self.params.dt_imp,
            self.params.lambda,
            self.params.m,
            f_ref_imp,
        )
    }

    /// Eq. (32) velocity gain `G1 = K1`. RT-safe.
    pub fn g1(&self) -> f64 {
        self.k[0]
    }

    /// Eq. (32) integral gain `G2 = -K2`. RT-safe.
    pub fn g2(&self) -> f64 {
        -self.k[1]
    }

    /// `η_d = M_ff η_ref` (eq. 55 corrected). RT-safe.
    pub fn eta_d(&self, eta_ref: &Vector2<f64>) -> Vector2<f64> {
        self.m_ff * eta_ref
    }

    /// The default law, eq. (32) with `G1 = K1`, `G2 = -K2`: `u = K (η_ref - η)`. RT-safe.
    pub fn u_pi(&self, eta: &Vector2<f64>, eta_ref: &Vector2<f64>) -> f64 {
        (self.k * (eta_ref - eta))[0]
    }

    /// The LQ-tracking law of App. A, eq. (54) corrected: `u = -bᵀ(S η - η_d)`. RT-safe.
    pub fn u_lqt(&self, eta: &Vector2<f64>, eta_ref: &Vector2<f64>) -> f64 {
        -(self.b.transpose() * (self.s * eta - self.eta_d(eta_ref)))[0]
    }

    /// Eq. (54) as printed (η_ref in place of η_d; drives the velocity to 0). RT-safe.
    pub fn u_eq54_as_printed(&self, eta: &Vector2<f64>, eta_ref: &Vector2<f64>) -> f64 {
        -(self.b.transpose() * (self.s * eta - eta_ref))[0]
    }

    /// App. A's intermediate values (eqs. 56-59), for comparison with the golden file.
    pub fn analytic(&self) -> ImpactAnalytic {
        let p = &self.params;
        let d = p.d / p.m;
        let two_m = 2.0 / p.m;
        let delta_12_corrected = two_m * two_m + 4.0 * d * d * p.q_intf;
        let delta_12_as_printed = two_m * two_m - 4.0 * d * d - p.q_intf;
        let s12 = self.s[(0, 1)];
        let delta_11 = 4.0 * d * d * (1.0 - (2.0 * s12 * self.c - p.q_v));
        ImpactAnalytic {
            delta_12_corrected,
            delta_12_as_printed,
            delta_11,
            s12_eq56_minus_root: (two_m - delta_12_corrected.sqrt()) / (2.0 * d * d),
            s11_eq58_plus_root: (-2.0 * d + delta_11.sqrt()) / (2.0 * d * d),
        }
    }
}

/// The apparent (reflected) mass of the arm at the TCP along the unit direction `n`, kg:
/// `1 / (nᵀ J_v M⁻¹ J_vᵀ n)` (J_v: the translational rows of the geometric Jacobian). `None`
/// when M is not positive definite or the direction is singular. RT-safe (stack Cholesky).
pub fn apparent_mass<const N: usize>(
    mass: &nalgebra::SMatrix<f64, N, N>,
    jacobian: &nalgebra::SMatrix<f64, 6, N>,
    n: &nalgebra::Vector3<f64>,
) -> Option<f64> {
    let jt_n: nalgebra::SVector<f64, N> = jacobian.fixed_rows::<3>(0).transpose() * n;
    let chol = nalgebra::Cholesky::new(*mass)?;
    let x = chol.solve(&jt_n);
    let inv = jt_n.dot(&x);
    let m = 1.0 / inv;
    (inv.is_finite() && inv > 0.0 && m.is_finite()).then_some(m)
}

/// The impact-model approach speed, m/s (beyond the paper; eq. 30's speed assumes the impedance
/// mass M hits the surface, 4.2 mm/s at 10 N, far slower than the arm needs):
///
/// `v = min(η f_imp / √(K_e,max m_eff), η f_imp / (h D_min))`
///
/// * `f_imp / √(K_e,max m_eff)`: a mass m_eff (the arm's apparent mass along the approach,
///   [`apparent_mass`]) meeting a spring K_e at speed v peaks at `v √(K_e m_eff)`. The peak grows
///   with K_e at a given speed, so the stiffest surface the task may meet, K_e,max, sets it.
/// * `η` (`impact-margin`, default 0.7): the share of the limit the modelled peak may use. On
///   the simulated Panda the true peak is 1.10-1.16 × the model on stiff surfaces (the reference
///   keeps pushing while the estimate lags, the impedance mass adds to the arm's) and up to
///   1.3 × on soft ones, where the peak itself is lower (`docs/approach-model.md`); the rest
///   covers model error.
/// * `η f_imp / (h D_min)`: a surface that stops the arm is pushed quasi-statically with the
///   impact law's blocked push, at most `h D_min v` (h = [`crate::osif::APPROACH_HEADROOM`]).
///
/// RT-safe.
pub fn impact_model_speed(f_imp: f64, p: &ImpactParams, m_eff: f64, d_min: f64) -> f64 {
    let inertial = p.impact_margin * f_imp / (p.k_e_max * m_eff).sqrt();
    let blocked = p.impact_margin * f_imp / (crate::osif::APPROACH_HEADROOM * d_min);
    inertial.min(blocked)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_default_design_solves_the_riccati_equation() {
        let l = ImpactLqr::new(&ImpactParams::default()).unwrap();
        let r = l.s * l.a + l.a.transpose() * l.s + l.q - l.s * l.b * l.b.transpose() * l.s;
        assert!(r.abs().max() < 1e-12, "{r}");
        assert!((l.s[(0, 0)] - 0.2408177318931955).abs() < 1e-12);
    }

    #[test]
    fn a_non_positive_mass_is_refused() {
        let p = ImpactParams {
            m: 0.0,
            ..ImpactParams::default()
        };
        assert_eq!(
            ImpactLqr::new(&p),
            Err(ImpactError::Param(ParamError::number(
                Field::new("m"),
                0.0,
                crate::param::Expected::Positive
            )))
        );
    }
}
