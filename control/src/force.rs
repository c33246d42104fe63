//! Optimal (SDRE) force control (Sec. VII, App. B): eqs. (39)-(51) with the corrected, scaled
//! quartic closed form of App. B, guarded by a CARE residual check and a Routh-Hurwitz check.
//!
//! State `η = [ẋ, x, ∫f̂]` (x from the undeformed surface, model force `f = -K_e x`), reference
//! `η_ref = [0, x, ∫f_ref]` (eq. 50).
//!
//! * `A_f = [[-D/M, -K_e/M, 0], [1, 0, 0], [0, -K_e, 0]]` (eq. 40), `A_fU` the same with
//!   `K_e + U` (eq. 43), `b_f = [K_t/M, 0, 0]`, `ΔA = [[0, -U/M, 0], 0, [0, -U, 0]]` (eq. 49).
//! * `F_f = ΔAᵀ (b⁺)ᵀ b⁺ ΔA` (eq. 48 corrected: `b⁻¹` of a 3-vector is its pseudo-inverse;
//!   option [`BInverse`]). Only `F_f(2,2) = (U/K_t)²` is non-zero.
//! * `Q_f` (eq. 45; option [`QLayout`]: the printed indices put the position weight on ẋ;
//!   `Semantic` swaps the first two entries), `r = |f̂|/f_ref` (clamped to 1 with `q_clamp`).
//! * `Q_tot = Q_f + F_f + β² I`; CARE `0 = S A_fU + A_fUᵀ S + Q_tot - S b bᵀ S` (eq. 47).
//! * App. B corrected: with `b1 = K_t/M`, `a11, a12, a32` of `A_fU`, `q1..q3 = diag(Q_tot)`,
//!   `r3 = sqrt(q3)`, `s = S11` solves `F1 s⁴ + F2 s³ + F3 s² + F4 s + F5 = 0`,
//!   `F1 = b1⁶/4`, `F2 = -a11 b1⁴`, `F3 = a11² b1² - b1⁴ q1/2 - a12 b1²`,
//!   `F4 = a11 b1² q1 + 2 a11 a12 + 2 a32 b1 r3`, `F5 = b1² q1²/4 + a12 q1 - 2 a11 a32 r3/b1 - q2`
//!   (eqs. 61-62 as printed are wrong). It is solved scaled, in `t = b1² s` (monic, coefficients
//!   of the size of the closed-loop poles), for the largest real root (the stabilising solution),
//!   then `S31 = -r3/b1`, `S21 = b1² s²/2 - q1/2 - a11 s`, `S32 = S31 (b1² s - a11)`,
//!   `S33 = S31 (b1² S21 - a12)/a32`, `S22 = b1² s S21 - a12 s - a32 S31 - a11 S21`
//!   (eqs. 63-67 corrected).
//! * `K = bᵀS`, `G1 = K1`, `G2 = K2`, `G3 = -K3` (eq. 39 with x_ref = 0),
//!   `u = -bᵀ(S η - η_d)`, `η_d = -((A - b bᵀ S)ᵀ)⁻¹ W η_ref` (eqs. 50-51 corrected; options
//!   [`FfWeight`] for W and [`AclA`] for A), `x_d = x + u`. `u_literal51` is the print: `W = Q_f`,
//!   `A = A_f`.
//!
//! Not solvable (spec §4 rule 4: `K_t` below the floor, 1 N/m by default; or a failed check):
//! the documented fallback `u = 0`, `x_d = x`, with [`SdreSolution::solvable`] false and the
//! reason in [`SdreSolution::reason`]; the caller counts it.
//!
//! [`Sdre::solve`] is RT-safe: fixed-size nalgebra types, no allocation, no panic, bounded
//! iterations.

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use crate::osif::{Handoff, SurfaceLatch};
use crate::param::{Expected, Field, ParamError, non_negative, positive};
use nalgebra::{Matrix3, RowVector3, Vector3};
use serde::Deserialize;
use std::fmt;

/// Layout of the state weights in eq. (45).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QLayout {
    /// The text's meaning (spec default): position weight on x, velocity weight on ẋ.
    Semantic,
    /// The printed indices: `Q(1,1) = q_x(1 - g_x r²)` on ẋ, `Q(2,2) = q_ẋ (ẋ/ẋ_max)²` on x.
    AsPrinted,
}

/// The weight W in eq. (51).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FfWeight {
    /// `W = Q_tot` (spec default): exact integral action.
    QTot,
    /// `W = Q_f` as printed: a steady-state force error (13.5 N for f_ref = 30 N).
    QF,
}

/// How `b⁻¹` of eq. (48) is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BInverse {
    /// Moore-Penrose pseudo-inverse `bᵀ/(bᵀb)`.
    Pinv,
    /// `1/b(1,1)` on the first row (gives the same F_f).
    FirstRow,
}

/// Which A enters the closed-loop matrix of the feed-forward, eq. (51).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AclA {
    /// `A_fU` (eq. 43), the matrix the CARE was solved for (default).
    AU,
    /// `A_f(η)` (eq. 40), as printed in eq. (51).
    ANominal,
}

/// The force controller, the config's `[controller.force]`: the SDRE's parameters (spec §4,
/// §7 defaults), the options the paper leaves open, and how the axis hands over from the
/// impact law to it ([`Handoff`], [`crate::osif`]).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct SdreParams {
    /// Impedance mass M_t, kg (not a key: the impedance's `mass_t`).
    #[serde(skip)]
    pub m: f64,
    /// Environment stiffness model K_e, N/m (the paper gives none).
    pub k_e: f64,
    /// Stiffness uncertainty as a fraction of K_e (spec default 0.2): `u = u_ke_frac k_e`.
    pub u_ke_frac: f64,
    /// Stiffness uncertainty U the design uses, N/m (not a key: `u_ke_frac k_e`, set by
    /// [`crate::controller::ControllerConfig::resolved`]).
    #[serde(skip)]
    pub u: f64,
    /// β_f.
    pub beta: f64,
    /// Position weight q_x.
    pub q_x: f64,
    /// Velocity weight q_ẋ.
    pub q_xdot: f64,
    /// Force-integral weight q_∫f.
    pub q_intf: f64,
    /// Position weight scaling g_%x.
    pub g_x: f64,
    /// Force-integral weight scaling g_%∫f.
    pub g_intf: f64,
    /// Velocity normalisation ẋ_max, m/s.
    pub xdot_max: f64,
    /// f_ref, N (not a key: the default task's; tasks set their own).
    #[serde(skip)]
    pub f_ref: f64,
    /// Weight layout of eq. (45).
    pub q_layout: QLayout,
    /// Clamp the weight ratio `r = min(f̂/f_ref, 1)` (unclamped weights go negative above
    /// 31.6 N and the CARE has no solution above ~45 N).
    pub q_clamp: bool,
    /// The feed-forward weight of eq. (51).
    pub ff_weight: FfWeight,
    /// How `b⁻¹` of eq. (48) is read (not a key: both give the same F_f).
    #[serde(skip)]
    pub b_inverse: BInverse,
    /// The A of eq. (51)'s closed loop (not a key: the golden file's option).
    #[serde(skip)]
    pub acl_a: AclA,
    /// Below this K_t (N/m) the SDRE is not called (spec §4 rule 4). 0 solves for any K_t > 0
    /// (the golden file's convention: only K_t = 0 is unsolvable).
    pub kt_floor: f64,
    /// Largest accepted relative CARE residual of a solution (> 0; a decision: 1e-6, the
    /// closed form gives ~1e-13): above it the state counts as unsolvable.
    pub residual_tol: f64,
    /// The impact → force handoff.
    pub handoff: Handoff,
    /// Blocked-push margin above the switching force, N ([`Handoff::Bumpless`]).
    pub handoff_margin_n: f64,
    /// Rate at which the force reference rises from the switching force to f_ref, N/s
    /// ([`Handoff::Bumpless`]; 0 = a step).
    pub force_ramp_rate: f64,
    /// When the surface position `z_c` of the force model is latched.
    pub surface_latch: SurfaceLatch,
}

impl Default for SdreParams {
    fn default() -> Self {
        Self {
            m: 10.0,
            k_e: 10_000.0,
            u_ke_frac: 0.2,
            u: 2_000.0,
            beta: 0.01,
            q_x: 0.1,
            q_xdot: 10.0,
            q_intf: 1e-4,
            g_x: 0.9,
            g_intf: 0.9,
            xdot_max: 0.1,
            f_ref: 30.0,
            q_layout: QLayout::Semantic,
            q_clamp: true,
            ff_weight: FfWeight::QTot,
            b_inverse: BInverse::Pinv,
            acl_a: AclA::AU,
            kt_floor: 1.0,
            residual_tol: 1e-6,
            handoff: Handoff::Bumpless,
            handoff_margin_n: 2.0,
            force_ramp_rate: 0.0,
            surface_latch: SurfaceLatch::EveryContact,
        }
    }
}

impl SdreParams {
    /// K_e, ẋ_max and the residual tolerance > 0, the weights, β, the floor and the
    /// handoff's margin and rate >= 0, `U = u_ke_frac k_e` finite (setup; the keys only: `m`,
    /// `u` and `f_ref` are checked by [`Sdre::new`]).
    pub fn validate(&self) -> Result<(), ParamError> {
        let f = Field::new;
        positive(f("k_e"), self.k_e)?;
        for (name, v) in [
            ("u_ke_frac", self.u_ke_frac),
            ("beta", self.beta),
            ("q_x", self.q_x),
            ("q_xdot", self.q_xdot),
            ("q_intf", self.q_intf),
            ("g_x", self.g_x),
            ("g_intf", self.g_intf),
            ("kt_floor", self.kt_floor),
            ("handoff_margin_n", self.handoff_margin_n),
            ("force_ramp_rate", self.force_ramp_rate),
        ] {
            non_negative(f(name), v)?;
        }
        positive(f("xdot_max"), self.xdot_max)?;
        positive(f("residual_tol"), self.residual_tol)?;
        if !(self.u_ke_frac * self.k_e).is_finite() {
            let expected = Expected::Text("a fraction whose U = u-ke-frac * k-e is finite");
            return Err(ParamError::number(f("u_ke_frac"), self.u_ke_frac, expected));
        }
        Ok(())
    }
}

/// Why SDRE parameters were refused (setup).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SdreError {
    /// A parameter is out of range (see [`SdreParams::validate`]; `m` and `f_ref` must be
    /// > 0, `u` >= 0).
    Param(ParamError),
}

impl From<ParamError> for SdreError {
    fn from(e: ParamError) -> Self {
        Self::Param(e)
    }
}

impl fmt::Display for SdreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Param(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SdreError {}

/// Why a state was not solvable (the fallback `u = 0`, `x_d = x` was applied).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unsolvable {
    /// An input is NaN or infinite.
    NonFiniteInput,
    /// `K_t` is below the floor (spec §4 rule 4); at `K_t = 0`, `b_f = 0` and the ∫f integrator
    /// (eigenvalue 0) is not stabilizable.
    KtBelowFloor,
    /// `K_t <= 0` or `K_e + U = 0`: (A_fU, b_f) is not stabilizable.
    NotStabilizable,
    /// `Q_tot(3,3) <= 0`: no real S31 (or no integral action).
    NoIntegralWeight,
    /// The quartic has no real root.
    NoRealRoot,
    /// A non-finite S, a singular feed-forward matrix, or the CARE residual above tolerance.
    Residual,
    /// The closed loop `A_fU - b K` fails the Routh-Hurwitz test.
    NotHurwitz,
}

impl fmt::Display for Unsolvable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            Self::NonFiniteInput => "NonFiniteInput: an input is not finite",
            Self::KtBelowFloor => "KtBelowFloor: K_t below the SDRE floor (spec rule 4)",
            Self::NotStabilizable => "NotStabilizable: b_f = 0 or K_e + U = 0",
            Self::NoIntegralWeight => "NoIntegralWeight: Q_tot(3,3) <= 0",
            Self::NoRealRoot => "NoRealRoot: the App. B quartic has no real root",
            Self::Residual => "Residual: the CARE residual check failed",
            Self::NotHurwitz => "NotHurwitz: the closed loop fails Routh-Hurwitz",
        };
        f.write_str(s)
    }
}

/// One state of the force loop.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SdreInput {
    /// Contact force estimate f̂ (>= 0 pressing), N.
    pub f_hat: f64,
    /// ẋ, m/s.
    pub xdot: f64,
    /// x from the undeformed surface, m.
    pub x: f64,
    /// ∫f̂ dt, N s.
    pub int_f_hat: f64,
    /// ∫f_ref dt, N s.
    pub int_f_ref: f64,
    /// Adapted stiffness K_t (eq. 52), N/m.
    pub k_t: f64,
    /// Adapted damping D_t (eq. 53), N s/m.
    pub d_t: f64,
}

/// Everything one SDRE step computed (all fixed-size).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SdreSolution {
    pub solvable: bool,
    /// Why not, when `solvable` is false.
    pub reason: Option<Unsolvable>,
    pub a_f: Matrix3<f64>,
    pub a_fu: Matrix3<f64>,
    pub b_f: Vector3<f64>,
    pub delta_a: Matrix3<f64>,
    pub f_f: Matrix3<f64>,
    pub q_f: Matrix3<f64>,
    pub q_tot: Matrix3<f64>,
    /// `[F1, F2, F3, F4, F5]` of App. B (corrected, unscaled).
    pub quartic: [f64; 5],
    /// The selected root `S11`.
    pub s11: f64,
    pub s: Matrix3<f64>,
    pub k: RowVector3<f64>,
    pub g1: f64,
    pub g2: f64,
    pub g3: f64,
    /// `A_fU - b K`.
    pub a_cl: Matrix3<f64>,
    /// Relative CARE residual `max|R| / max(|SA|, |Q|, |SbbᵀS|)`.
    pub residual: f64,
    pub eta: Vector3<f64>,
    pub eta_ref: Vector3<f64>,
    pub eta_d: Vector3<f64>,
    /// Impedance set-point offset (eq. 50): `x_d = x + u`.
    pub u: f64,
    pub x_d: f64,
    /// `∫f_ref - ∫f̂`.
    pub int_e_f: f64,
    pub eta_d_literal51: Vector3<f64>,
    pub u_literal51: f64,
}

/// The SDRE force controller (parameters validated at construction).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sdre {
    params: SdreParams,
}

/// Monic quartic `t⁴ + c[0] t³ + c[1] t² + c[2] t + c[3]`: all real roots, ascending, and their
/// count. Real-root isolation by the critical points (roots of the derivative, found the same
/// way from the second derivative), then a safeguarded Newton iteration (bisection fallback) on
/// each monotone bracket. Bounded work, no allocation. RT-safe.
pub fn quartic_real_roots(c: [f64; 4]) -> ([f64; 4], usize) {
    let [c3, c2, c1, c0] = c;
    let p = |t: f64| (((t + c3) * t + c2) * t + c1) * t + c0;
    let dp = |t: f64| ((4.0 * t + 3.0 * c3) * t + 2.0 * c2) * t + c1;
    let ddp = |t: f64| (12.0 * t + 6.0 * c3) * t + 2.0 * c2;
    // Fujiwara bound on |roots| of p (and of p'/4, whose coefficients are smaller).
    let bound = 2.0
        * c3.abs()
            .max(c2.abs().sqrt())
            .max(c1.abs().cbrt())
            .max((0.5 * c0.abs()).sqrt().sqrt())
        + 1.0;
    // Critical points of p' (roots of p'').
    let mut crit2 = [0.0; 2];
    let mut n2 = 0;
    let disc = 36.0 * c3 * c3 - 96.0 * c2;
    if disc > 0.0 {
        let sq = disc.sqrt();
        // Cancellation-free quadratic roots of 12 t² + 6 c3 t + 2 c2.
        let qq = -0.5 * (6.0 * c3 + sq.copysign(6.0 * c3));
        let (r1, r2) = if qq != 0.0 {
            (qq / 12.0, 2.0 * c2 / qq)
        } else {
            (0.0, 0.0)
        };
        crit2 = [r1.min(r2), r1.max(r2)];
        n2 = 2;
    }
    // Real roots of p' on the monotone pieces of p'.
    let mut crit1 = [0.0; 3];
    let n1 = roots_on_pieces(&dp, &ddp, &crit2[..n2], bound, &mut crit1);
    let mut roots = [0.0; 4];
    let n = roots_on_pieces(&p, &dp, &crit1[..n1], bound, &mut roots);
    (roots, n)
}

/// Largest real root of the monic cubic `m³ + a m² + b m + c` (one always exists), closed form
/// (trigonometric for three real roots, Cardano otherwise) and two Newton steps. RT-safe.
fn cubic_largest_root(a: f64, b: f64, c: f64) -> f64 {
    // Depressed: m = z - a/3, z³ + P z + Q = 0.
    let a3 = a / 3.0;
    let pp = b - a * a3;
    let qq = 2.0 * a3 * a3 * a3 - a3 * b + c;
    let disc = (qq / 2.0).powi(2) + (pp / 3.0).powi(3);
    let z = if disc < 0.0 {
        // Three real roots: the largest is 2 sqrt(-P/3) cos(θ/3).
        let r = (-pp / 3.0).sqrt();
        let arg = (-qq / (2.0 * r * r * r)).clamp(-1.0, 1.0);
        2.0 * r * (arg.acos() / 3.0).cos()
    } else {
        let sq = disc.sqrt();
        let u = (-qq / 2.0 + sq).cbrt();
        let v = (-qq / 2.0 - sq).cbrt();
        u + v
    };
    let mut m = z - a3;
    for _ in 0..2 {
        let f = ((m + a) * m + b) * m + c;
        let d = (3.0 * m + 2.0 * a) * m + b;
        if d != 0.0 {
            let next = m - f / d;
            if next.is_finite() {
                m = next;
            }
        }
    }
    m
}

/// Largest real root of the monic quartic `t⁴ + c[0] t³ + c[1] t² + c[2] t + c[3]`, or `None`
/// when it has none. Fast path: Ferrari's factorisation into two quadratics through the
/// resolvent cubic, then Newton polish; when the fast path is not finite, or its polished root
/// does not satisfy the quartic to rounding, the bracketing [`quartic_real_roots`] decides.
/// RT-safe.
pub fn quartic_largest_root(c: [f64; 4]) -> Option<f64> {
    let [a, b, cc, d] = c;
    let p = |t: f64| (((t + a) * t + b) * t + cc) * t + d;
    let dp = |t: f64| ((4.0 * t + 3.0 * a) * t + 2.0 * b) * t + cc;
    // |terms| of p(t), the scale its rounding error is judged on.
    let scale = |t: f64| {
        let x = t.abs();
        (((x + a.abs()) * x + b.abs()) * x + cc.abs()) * x + d.abs()
    };
    let slow = || {
        let (r, n) = quartic_real_roots(c);
        if n == 0 { None } else { r.get(n - 1).copied() }
    };
    // Depressed quartic y⁴ + P y² + Q y + R, t = y - a/4.
    let a4 = a / 4.0;
    let a2 = a * a;
    let pp = b - 3.0 * a2 / 8.0;
    let qq = cc - a * b / 2.0 + a2 * a / 8.0;
    let rr = d - a * cc / 4.0 + a2 * b / 16.0 - 3.0 * a2 * a2 / 256.0;
    let mut best = f64::NEG_INFINITY;
    let mut consider = |qa: f64, qb: f64| {
        // Real roots of y² + qa y + qb.
        let disc = qa * qa - 4.0 * qb;
        if disc >= 0.0 {
            let y = (-qa + disc.sqrt()) / 2.0;
            best = best.max(y);
        }
    };
    // Resolvent: m³ + P m² + (P²/4 - R) m - Q²/8 = 0, largest root m >= 0.
    let m = cubic_largest_root(pp, pp * pp / 4.0 - rr, -qq * qq / 8.0);
    let s2 = 2.0 * m;
    if s2 > 1e-12 * (pp.abs() + rr.abs().sqrt() + 1.0) && m.is_finite() {
        let sq = s2.sqrt();
        consider(-sq, pp / 2.0 + m + qq / (2.0 * sq));
        consider(sq, pp / 2.0 + m - qq / (2.0 * sq));
    } else {
        // Biquadratic (Q ≈ 0): y² = (-P ± sqrt(P² - 4R)) / 2.
        let disc = pp * pp - 4.0 * rr;
        if disc >= 0.0 {
            let y2 = (-pp + disc.sqrt()) / 2.0;
            if y2 >= 0.0 {
                best = best.max(y2.sqrt());
            }
        }
    }
    if !best.is_finite() {
        return slow();
    }
    let mut t = best - a4;
    for _ in 0..3 {
        let f = p(t);
        let df = dp(t);
        if df == 0.0 || f == 0.0 {
            break;
        }
        let next = t - f / df;
        if !next.is_finite() {
            return slow();
        }
        t = next;
    }
    // Accept only a root to rounding (a near-double root or a lost branch goes the slow way).
    if p(t).abs() <= 64.0 * f64::EPSILON * scale(t) && dp(t) > 0.0 {
        Some(t)
    } else {
        slow()
    }
}

/// Roots of `f` on the pieces `(-B, x0), (x0, x1), ..., (xk, B)` where f is monotone.
fn roots_on_pieces(
    f: &impl Fn(f64) -> f64,
    df: &impl Fn(f64) -> f64,
    breaks: &[f64],
    bound: f64,
    out: &mut [f64],
) -> usize {
    let mut n = 0;
    let mut lo = -bound;
    for i in 0..=breaks.len() {
        let hi = breaks.get(i).copied().unwrap_or(bound).clamp(-bound, bound);
        if hi > lo {
            let (flo, fhi) = (f(lo), f(hi));
            let root = if flo == 0.0 {
                Some(lo)
            } else if fhi == 0.0 {
                Some(hi)
            } else if (flo < 0.0) != (fhi < 0.0) {
                Some(safe_newton(f, df, lo, hi, flo))
            } else {
                None
            };
            if let Some(r) = root {
                // A root on a break point is found from both sides: keep one.
                let dup = n > 0 && out.get(n - 1).is_some_and(|&prev| prev == r);
                if !dup && let Some(slot) = out.get_mut(n) {
                    *slot = r;
                    n += 1;
                }
            }
        }
        lo = lo.max(hi);
    }
    n
}

/// Newton's method kept inside a sign-change bracket [lo, hi] (bisection when a step leaves
/// it). At most 200 iterations.
fn safe_newton(
    f: &impl Fn(f64) -> f64,
    df: &impl Fn(f64) -> f64,
    mut lo: f64,
    mut hi: f64,
    flo: f64,
) -> f64 {
    let lo_neg = flo < 0.0;
    let mut x = 0.5 * (lo + hi);
    for _ in 0..200 {
        let fx = f(x);
        if fx == 0.0 {
            return x;
        }
        if (fx < 0.0) == lo_neg {
            lo = x;
        } else {
            hi = x;
        }
        let d = df(x);
        let mut next = x - fx / d;
        if !(next > lo && next < hi && next.is_finite()) {
            next = 0.5 * (lo + hi);
        }
        if (next - x).abs() <= 4.0 * f64::EPSILON * x.abs().max(f64::MIN_POSITIVE)
            || hi - lo <= 4.0 * f64::EPSILON * lo.abs().max(hi.abs())
        {
            return next;
        }
        x = next;
    }
    x
}

/// Routh-Hurwitz for a 3x3 matrix: the characteristic polynomial `λ³ + a2 λ² + a1 λ + a0`
/// has all roots in the open left half-plane iff `a2, a1, a0 > 0` and `a2 a1 > a0`. RT-safe.
pub fn hurwitz3(m: &Matrix3<f64>) -> bool {
    let a2 = -m.trace();
    let a1 = m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)] + m[(0, 0)] * m[(2, 2)]
        - m[(0, 2)] * m[(2, 0)]
        + m[(1, 1)] * m[(2, 2)]
        - m[(1, 2)] * m[(2, 1)];
    let a0 = -m.determinant();
    a2 > 0.0 && a1 > 0.0 && a0 > 0.0 && a2 * a1 > a0
}

impl Sdre {
    /// Validates the parameters (setup).
    pub fn new(params: SdreParams) -> Result<Self, SdreError> {
        let f = Field::new;
        params.validate()?;
        positive(f("m"), params.m)?;
        non_negative(f("u"), params.u)?;
        positive(f("f_ref"), params.f_ref)?;
        Ok(Self { params })
    }

    pub fn params(&self) -> &SdreParams {
        &self.params
    }

    /// The App. B quartic coefficients `[F1..F5]` (corrected, unscaled) from `b1`, `A_fU` and
    /// `diag(Q_tot)`. RT-safe.
    pub fn quartic_coefficients(b1: f64, a_fu: &Matrix3<f64>, q: [f64; 3]) -> [f64; 5] {
        let (a11, a12, a32) = (a_fu[(0, 0)], a_fu[(0, 1)], a_fu[(2, 1)]);
        let [q1, q2, q3] = q;
        let r3 = q3.sqrt();
        let b2 = b1 * b1;
        let b4 = b2 * b2;
        [
            b4 * b2 / 4.0,
            -a11 * b4,
            a11 * a11 * b2 - b4 * q1 / 2.0 - a12 * b2,
            a11 * b2 * q1 + 2.0 * a11 * a12 + 2.0 * a32 * b1 * r3,
            b2 * q1 * q1 / 4.0 + a12 * q1 - 2.0 * a11 * a32 * r3 / b1 - q2,
        ]
    }

    /// One SDRE step: gains and set-point for this state, or the documented fallback
    /// (`u = 0`, `x_d = x`, `solvable = false`, `reason`). RT-safe: fixed-size types, no
    /// allocation, no panic, bounded iterations.
    pub fn solve(&self, input: &SdreInput) -> SdreSolution {
        let mut sol = self.linearise(input);
        match self.solve_riccati(input, &mut sol) {
            Ok(()) => {
                sol.solvable = true;
                sol.reason = None;
            }
            Err(why) => {
                // The documented fallback; what was computed before the failure is kept.
                sol.solvable = false;
                sol.reason = Some(why);
                sol.u = 0.0;
                sol.x_d = input.x;
                sol.u_literal51 = 0.0;
            }
        }
        sol
    }

    /// The state-dependent model and weights of eqs. (40)-(49) at this state, in a solution not
    /// yet solved: gains zero, `A_cl = A_fU`, the fallback set-point `u = 0`, `x_d = x`.
    fn linearise(&self, input: &SdreInput) -> SdreSolution {
        let p = &self.params;
        let SdreInput {
            f_hat,
            xdot,
            x,
            int_f_hat,
            int_f_ref,
            k_t,
            d_t,
        } = *input;
        let m = p.m;
        let ke = p.k_e;
        let keu = p.k_e + p.u;
        // Eq. (40).
        let a_f = Matrix3::new(-d_t / m, -ke / m, 0.0, 1.0, 0.0, 0.0, 0.0, -ke, 0.0);
        // Eq. (43).
        let a_fu = Matrix3::new(-d_t / m, -keu / m, 0.0, 1.0, 0.0, 0.0, 0.0, -keu, 0.0);
        let b_f = Vector3::new(k_t / m, 0.0, 0.0);
        // Eq. (49).
        let delta_a = Matrix3::new(0.0, -p.u / m, 0.0, 0.0, 0.0, 0.0, 0.0, -p.u, 0.0);
        let q_f = self.state_weights(f_hat, xdot);
        let f_f = self.model_error_weight(&b_f, &delta_a);
        let beta2 = p.beta * p.beta;
        let q_tot = q_f + f_f + Matrix3::identity() * beta2;
        SdreSolution {
            solvable: false,
            reason: None,
            a_f,
            a_fu,
            b_f,
            delta_a,
            f_f,
            q_f,
            q_tot,
            quartic: [0.0; 5],
            s11: 0.0,
            s: Matrix3::zeros(),
            k: RowVector3::zeros(),
            g1: 0.0,
            g2: 0.0,
            g3: 0.0,
            a_cl: a_fu,
            residual: 0.0,
            eta: Vector3::new(xdot, x, int_f_hat),
            eta_ref: Vector3::new(0.0, x, int_f_ref),
            eta_d: Vector3::zeros(),
            u: 0.0,
            x_d: x,
            int_e_f: int_f_ref - int_f_hat,
            eta_d_literal51: Vector3::zeros(),
            u_literal51: 0.0,
        }
    }

    /// `Q_f`, eq. (45) with the chosen layout and clamp: `r = |f̂|/f_ref`,
    /// `q_x (1 - g_x r²)`, `q_ẋ (ẋ/ẋ_max)²`, `q_∫f (1 - g_∫f r²)` on the diagonal.
    fn state_weights(&self, f_hat: f64, xdot: f64) -> Matrix3<f64> {
        let p = &self.params;
        let mut r = f_hat.abs() / p.f_ref;
        if self.params.q_clamp {
            r = r.min(1.0);
        }
        let q_pos = p.q_x * (1.0 - p.g_x * r * r);
        let v = xdot / p.xdot_max;
        let q_vel = p.q_xdot * v * v;
        let q_int = p.q_intf * (1.0 - p.g_intf * r * r);
        match self.params.q_layout {
            QLayout::AsPrinted => Matrix3::from_diagonal(&Vector3::new(q_pos, q_vel, q_int)),
            QLayout::Semantic => Matrix3::from_diagonal(&Vector3::new(q_vel, q_pos, q_int)),
        }
    }

    /// `F_f = ΔAᵀ (b⁺)ᵀ b⁺ ΔA`, eq. (48) corrected: `b⁻¹` as the pseudo-inverse (or `1/b(1,1)`
    /// on row 1); zero when `b_f = 0`.
    fn model_error_weight(&self, b_f: &Vector3<f64>, delta_a: &Matrix3<f64>) -> Matrix3<f64> {
        let b1 = b_f[0];
        let b_inv = if b1 != 0.0 {
            match self.params.b_inverse {
                BInverse::Pinv => b_f.transpose() / b_f.norm_squared(),
                BInverse::FirstRow => RowVector3::new(1.0 / b1, 0.0, 0.0),
            }
        } else {
            RowVector3::zeros()
        };
        let w = b_inv * delta_a;
        w.transpose() * w
    }

    /// The CARE (eq. 47) in App. B's corrected closed form, its checks, the gains (eq. 39) and
    /// the set-point (eqs. 50-51), into `sol`; or why this state is not solvable.
    fn solve_riccati(&self, input: &SdreInput, sol: &mut SdreSolution) -> Result<(), Unsolvable> {
        let SdreInput {
            f_hat,
            xdot,
            x,
            int_f_hat,
            int_f_ref,
            k_t,
            d_t,
        } = *input;
        let inputs = [f_hat, xdot, x, int_f_hat, int_f_ref, k_t, d_t];
        if inputs.iter().any(|v| !v.is_finite()) {
            return Err(Unsolvable::NonFiniteInput);
        }
        if k_t < self.params.kt_floor {
            return Err(Unsolvable::KtBelowFloor);
        }
        let b1 = sol.b_f[0];
        if b1 <= 0.0 || self.params.k_e + self.params.u == 0.0 {
            return Err(Unsolvable::NotStabilizable);
        }
        let q = [sol.q_tot[(0, 0)], sol.q_tot[(1, 1)], sol.q_tot[(2, 2)]];
        if q[2] <= 0.0 {
            sol.quartic = [f64::NAN; 5];
            return Err(Unsolvable::NoIntegralWeight);
        }
        let (quartic, s11) = Self::stabilising_s11(b1, &sol.a_fu, q);
        sol.quartic = quartic;
        let s11 = s11.ok_or(Unsolvable::NoRealRoot)?;
        let s = Self::riccati_matrix(b1, &sol.a_fu, q, s11);
        sol.s11 = s11;
        sol.s = s;
        // Eq. (39) with x_ref = 0: K = bᵀS, G1 = K1, G2 = K2, G3 = -K3.
        let k = sol.b_f.transpose() * s;
        sol.k = k;
        sol.g1 = k[0];
        sol.g2 = k[1];
        sol.g3 = -k[2];
        let a_cl = sol.a_fu - sol.b_f * k;
        sol.a_cl = a_cl;
        // CARE residual (eq. 47): 0 = S A_fU + A_fUᵀ S + Q_tot - S b bᵀ S.
        let sa = s * sol.a_fu;
        let sbbs = s * sol.b_f * sol.b_f.transpose() * s;
        let res = sa + sa.transpose() + sol.q_tot - sbbs;
        let scale = sa.amax().max(sol.q_tot.amax()).max(sbbs.amax());
        sol.residual = res.amax() / scale.max(f64::MIN_POSITIVE);
        if !(s.iter().all(|v| v.is_finite()) && sol.residual <= self.params.residual_tol) {
            return Err(Unsolvable::Residual);
        }
        if !hurwitz3(&a_cl) {
            return Err(Unsolvable::NotHurwitz);
        }
        self.set_point(x, sol)
    }

    /// App. B corrected: the quartic `[F1..F5]` in `S11` and its largest real root (the
    /// stabilising solution), found on the scaled quartic in `t = b1² s` and polished by Newton
    /// on the unscaled one; `None` without a real root.
    fn stabilising_s11(b1: f64, a_fu: &Matrix3<f64>, q: [f64; 3]) -> ([f64; 5], Option<f64>) {
        let (a11, a12) = (a_fu[(0, 0)], a_fu[(0, 1)]);
        let f = Self::quartic_coefficients(b1, a_fu, q);
        // Scaled quartic in t = b1² s: multiply by 4/b1⁶ after substituting s = t / b1².
        let b2 = b1 * b1;
        let coeffs = [
            -4.0 * a11,
            4.0 * (a11 * a11 - 0.5 * b2 * q[0] - a12),
            4.0 * f[3],
            4.0 * b2 * f[4],
        ];
        let Some(t) = quartic_largest_root(coeffs) else {
            return (f, None);
        };
        // Newton polish on the unscaled quartic (one or two steps; keeps the better point).
        let mut s11 = t / b2;
        for _ in 0..2 {
            let pv = (((f[0] * s11 + f[1]) * s11 + f[2]) * s11 + f[3]) * s11 + f[4];
            let dv = ((4.0 * f[0] * s11 + 3.0 * f[1]) * s11 + 2.0 * f[2]) * s11 + f[3];
            let next = s11 - pv / dv;
            if !next.is_finite() || (next - s11).abs() > 1e-6 * s11.abs() {
                break;
            }
            s11 = next;
        }
        (f, Some(s11))
    }

    /// `S` from `S11`, eqs. (63)-(67) corrected: `S31 = -r3/b1`, `S21 = b1² s²/2 - q1/2 - a11 s`,
    /// `S32 = S31 (b1² s - a11)`, `S33 = S31 (b1² S21 - a12)/a32`,
    /// `S22 = b1² s S21 - a12 s - a32 S31 - a11 S21`.
    fn riccati_matrix(b1: f64, a_fu: &Matrix3<f64>, q: [f64; 3], s11: f64) -> Matrix3<f64> {
        let (a11, a12, a32) = (a_fu[(0, 0)], a_fu[(0, 1)], a_fu[(2, 1)]);
        let b2 = b1 * b1;
        let r3 = q[2].sqrt();
        let s31 = -r3 / b1;
        let s21 = b2 * s11 * s11 / 2.0 - q[0] / 2.0 - a11 * s11;
        let s32 = s31 * (b2 * s11 - a11);
        let s33 = s31 * (b2 * s21 - a12) / a32;
        let s22 = b2 * s11 * s21 - a12 * s11 - a32 * s31 - a11 * s21;
        Matrix3::new(s11, s21, s31, s21, s22, s32, s31, s32, s33)
    }

    /// The set-point of a solved state: eq. (51) corrected, `η_d = -((A - b bᵀ S)ᵀ)⁻¹ W η_ref`
    /// (options [`AclA`], [`FfWeight`]), and eq. (50), `u = -bᵀ(S η - η_d)`, `x_d = x + u`; also
    /// the print's `W = Q_f`, `A = A_f` (`u_literal51`).
    fn set_point(&self, x: f64, sol: &mut SdreSolution) -> Result<(), Unsolvable> {
        let (b_f, k, s) = (sol.b_f, sol.k, sol.s);
        let a_sel = match self.params.acl_a {
            AclA::AU => sol.a_fu,
            AclA::ANominal => sol.a_f,
        };
        let w_ff = match self.params.ff_weight {
            FfWeight::QTot => sol.q_tot,
            FfWeight::QF => sol.q_f,
        };
        let (Some(inv), Some(inv_lit)) = (
            (a_sel - b_f * k).transpose().try_inverse(),
            (sol.a_f - b_f * k).transpose().try_inverse(),
        ) else {
            return Err(Unsolvable::Residual);
        };
        let eta_d = -(inv * (w_ff * sol.eta_ref));
        let u = -(b_f.transpose() * (s * sol.eta - eta_d))[0];
        let eta_d_lit = -(inv_lit * (sol.q_f * sol.eta_ref));
        let u_lit = -(b_f.transpose() * (s * sol.eta - eta_d_lit))[0];
        if !(u.is_finite() && eta_d.iter().all(|v| v.is_finite())) {
            return Err(Unsolvable::Residual);
        }
        sol.eta_d = eta_d;
        sol.u = u;
        sol.x_d = x + u;
        sol.eta_d_literal51 = eta_d_lit;
        sol.u_literal51 = u_lit;
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn quartic_roots_are_found_and_sorted() {
        // (t-1)(t+2)(t-3)(t+4) = t⁴ + 2t³ - 13t² - 14t + 24
        let (r, n) = quartic_real_roots([2.0, -13.0, -14.0, 24.0]);
        assert_eq!(n, 4);
        for (a, b) in r.iter().zip([-4.0, -2.0, 1.0, 3.0]) {
            assert!((a - b).abs() < 1e-12, "{r:?}");
        }
        // t⁴ + 1 has none.
        assert_eq!(quartic_real_roots([0.0, 0.0, 0.0, 1.0]).1, 0);
    }

    #[test]
    fn k_t_zero_gives_the_fallback() {
        let sdre = Sdre::new(SdreParams::default()).unwrap();
        let s = sdre.solve(&SdreInput {
            x: -0.001,
            d_t: 200.0,
            ..SdreInput::default()
        });
        assert!(!s.solvable);
        assert_eq!(s.reason, Some(Unsolvable::KtBelowFloor));
        assert_eq!((s.u, s.x_d), (0.0, -0.001));
    }
}
