//! External joint torque estimation by an extended Kalman filter (Sec. IV, eqs. 9-18).
//!
//! ## The default: the observable form (spec §3)
//! State `x = [dq; q; tau_ext]` (21), known input `u` = the joint PID torque actually applied
//! (after anti-windup and saturation, [`crate::joint::JointTorque::tau_pid`]):
//! ```text
//! d dq/dt      = B(q)^-1 [u + tau_ext]     (eq. 8 with the spec's sign: tau_ext acts on the robot)
//! d q/dt       = dq
//! d tau_ext/dt = 0                          (random walk; its process noise sets the bandwidth)
//! ```
//! measured `y = [dq; q]`. Discretised at `dt` with `F = I + A dt`, `A` the Jacobian at the
//! estimate neglecting dB/dq (as the paper allows after eq. 18), so
//! `F = [[I, 0, G], [dt I, I, 0], [0, 0, I]]` with `G = dt B^-1`.
//!
//! ## The paper's form (`ekf_form = "paper"`, eqs. 9-11 corrected)
//! State `[dq; q; ∫q; tau_ext]` (28), inputs `q_d, dq_d, ∫q_d`:
//! `d dq/dt = B^-1 [K_d (dq_d - dq) + K_p (q_d - q) + K_i (∫q_d - ∫q) + tau_ext]`, `d q/dt = dq`,
//! `d ∫q/dt = q` (printed as a zero row: corrected), `d tau_ext/dt = 0`; `K_d` where `K_a` is
//! printed (corrected); `+ tau_ext` with the spec's sign where the paper has `- J^T h_ext`.
//! `∫q` and `tau_ext` are not distinguishable from `[dq; q]` (7 unobservable modes), so the
//! process noise on `∫q` is exactly zero (spec §3) and `∫q` must be initialised to the
//! controller's own `∫q` ([`Ekf::reset`]).
//!
//! ## Structure exploited
//! Every matrix is kept as 7×7 blocks (`P` as a block array, upper blocks computed and mirrored,
//! so `P` is exactly symmetric after every step; the diagonal blocks are averaged with their
//! transposes). The prediction uses only the non-zero blocks of `F`; the update uses
//! `H = [I 0 ..; 0 I ..]` and `R` diagonal: the 14×14 innovation covariance is factorised by a
//! block Cholesky (two 7×7 Cholesky factorisations and a Schur complement) and
//! `P+ = P - V^T V` with `V = L^-1 H P` computed block by block. No 21×21 or 28×28 product is
//! ever formed, and the largest temporaries are two rows of 7×7 blocks (a few KiB of stack).
//!
//! ## Timing convention (a decision; the spec is silent)
//! [`Ekf::step`] at cycle k takes the measurement `y_k` and the input applied over the previous
//! cycle (`u_{k-1}`, and in the paper form the references the PID used for it): predict from
//! k-1 to k, then update with `y_k`. The mean is propagated with the same explicit Euler step
//! as `F` (`q+ = q + dt dq`), so mean and covariance use one discrete model.

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use nalgebra::{Cholesky, SMatrix};
use osif_hal::model::PandaModel;
use osif_hal::{DOF, JointVector};

/// A 7×7 block.
pub type Mat7 = SMatrix<f64, DOF, DOF>;
/// The TCP Jacobian (linear rows first, base frame).
pub type Jacobian = SMatrix<f64, 6, DOF>;

/// Which state-space form the filter runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EkfForm {
    /// `[dq; q; tau_ext]`, 21 states, the applied PID torque as a known input (spec §3 default).
    #[default]
    Observable,
    /// The paper's `[dq; q; ∫q; tau_ext]`, 28 states (eqs. 9-11 corrected), `Q_∫q = 0`.
    Paper,
}

/// Process noise on `dq` (spec §3: "or 0: it barely matters").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum DqProcessNoise {
    /// `dt² B^-1 (K_d² σ_dq² + K_p² σ_q²) B^-1`: the measurement noise the PID feeds into the
    /// applied torque, seen as an acceleration disturbance.
    #[default]
    FromControllerNoise,
    /// No process noise on `dq`.
    Zero,
}

/// EKF parameters. `Default` is the spec's tuning (§3) and gains (§2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfConfig {
    /// State-space form.
    pub form: EkfForm,
    /// Sample time, s.
    pub dt: f64,
    /// Joint position measurement noise (standard deviation), rad.
    pub sigma_q: f64,
    /// Joint velocity measurement noise (standard deviation), rad/s.
    pub sigma_dq: f64,
    /// Encoder quantisation step Δ, rad (adds Δ²/12 to the position variance). Default 0: the
    /// spec gives no encoder step; the Panda's is far below σ_q.
    pub encoder_step: f64,
    /// Per-step random-walk variance of the TCP wrench that drives `tau_ext`:
    /// `Q_tau = J^T diag(w) J + tau_floor I` (N², N² m²).
    pub wrench_walk: [f64; 6],
    /// Per-step random-walk variance added on every joint torque, N² m².
    pub tau_floor: f64,
    /// Process noise on `dq`.
    pub dq_noise: DqProcessNoise,
    /// PID gains (used by `Q_dq` and by the paper form's model).
    pub kp: JointVector,
    /// PID derivative gains.
    pub kd: JointVector,
    /// PID integral gains (paper form only).
    pub ki: JointVector,
    /// Initial variance of `tau_ext`, N² m² (a decision: (10 N m)², so the filter converges in
    /// a few tens of ms from a zero initial guess).
    pub initial_tau_variance: f64,
    /// Health: the normalised innovation squared (NIS, chi-square with 14 degrees of freedom,
    /// mean 14 when the filter is consistent) is low-pass filtered over `nis_window` steps; the
    /// filter is unhealthy while that average exceeds `nis_bound`.
    pub nis_bound: f64,
    /// Length of the NIS average, steps.
    pub nis_window: f64,
}

impl Default for EkfConfig {
    fn default() -> Self {
        Self {
            form: EkfForm::Observable,
            dt: 1e-3,
            sigma_q: 2e-5,
            sigma_dq: 2e-3,
            encoder_step: 0.0,
            wrench_walk: [0.1, 0.1, 0.1, 1e-3, 1e-3, 1e-3],
            tau_floor: 1e-4,
            dq_noise: DqProcessNoise::FromControllerNoise,
            kp: JointVector::from_column_slice(&[
                1000.0, 1500.0, 1500.0, 1500.0, 400.0, 200.0, 150.0,
            ]),
            kd: JointVector::from_column_slice(&[32.0, 40.0, 30.0, 45.0, 20.0, 20.0, 10.0]),
            ki: JointVector::from_column_slice(&[15.0, 15.0, 20.0, 40.0, 40.0, 30.0, 40.0]),
            initial_tau_variance: 100.0,
            // A decision: a consistent filter averages ~14 (measured 13-14 in free space on the
            // simulated Panda, at most 27 through a 30 N step); a 1 mrad jump of one position
            // reading (NIS ~2500 per step) lifts the 50-step average past 200 within a few
            // steps. 200 leaves a wide margin on both sides.
            nis_bound: 200.0,
            nis_window: 50.0,
        }
    }
}

/// Why an [`EkfConfig`] was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EkfConfigError {
    /// A parameter is NaN or infinite.
    #[error("NonFinite: EKF parameter {0} is not finite")]
    NonFinite(&'static str),
    /// A parameter that must be > 0 is not.
    #[error("NotPositive: EKF parameter {0} must be > 0")]
    NotPositive(&'static str),
    /// A parameter that must be >= 0 is negative.
    #[error("Negative: EKF parameter {0} must be >= 0")]
    Negative(&'static str),
}

impl EkfConfig {
    /// Checks every parameter (setup).
    pub fn validate(&self) -> Result<(), EkfConfigError> {
        use EkfConfigError as E;
        let scalars = [
            ("dt", self.dt, true),
            ("sigma_q", self.sigma_q, true),
            ("sigma_dq", self.sigma_dq, true),
            ("encoder_step", self.encoder_step, false),
            ("tau_floor", self.tau_floor, false),
            ("initial_tau_variance", self.initial_tau_variance, true),
            ("nis_bound", self.nis_bound, true),
        ];
        for (name, v, strictly) in scalars {
            if !v.is_finite() {
                return Err(E::NonFinite(name));
            }
            if strictly && v <= 0.0 {
                return Err(E::NotPositive(name));
            }
            if v < 0.0 {
                return Err(E::Negative(name));
            }
        }
        if !self.nis_window.is_finite() || self.nis_window < 1.0 {
            return Err(E::NotPositive("nis_window (>= 1)"));
        }
        for w in self.wrench_walk {
            if !w.is_finite() {
                return Err(E::NonFinite("wrench_walk"));
            }
            if w < 0.0 {
                return Err(E::Negative("wrench_walk"));
            }
        }
        for (name, g) in [("kp", &self.kp), ("kd", &self.kd), ("ki", &self.ki)] {
            if g.iter().any(|v| !v.is_finite()) {
                return Err(E::NonFinite(name));
            }
            if g.iter().any(|v| *v < 0.0) {
                return Err(E::Negative(name));
            }
        }
        Ok(())
    }
}

/// Why an EKF step failed. The estimate and covariance are left as they were (the last good
/// value is held); the variant is the fault code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EkfStepError {
    /// A measurement, input or Jacobian entry was NaN or infinite.
    #[error("NonFiniteInput: EKF input is not finite")]
    NonFiniteInput,
    /// B(q) at the estimate is not positive definite.
    #[error("SingularMassMatrix: B(q) at the estimate is not positive definite")]
    SingularMassMatrix,
    /// The innovation covariance lost positive definiteness.
    #[error("SingularInnovation: innovation covariance is not positive definite")]
    SingularInnovation,
    /// The new estimate or covariance was not finite.
    #[error("NonFiniteResult: EKF result is not finite")]
    NonFiniteResult,
}

/// What one EKF step needs. All joint vectors in joint order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfInput {
    /// Measured joint positions at this cycle, rad.
    pub q: JointVector,
    /// Measured joint velocities at this cycle, rad/s.
    pub dq: JointVector,
    /// The PID torque applied over the previous cycle (after anti-windup and saturation), N m.
    pub tau_pid: JointVector,
    /// TCP Jacobian, for `Q_tau`. The spec asks for J at the estimate; the controller passes
    /// `J(q_measured)`, which differs from `J(q_hat)` by O(σ_q) (a decision: one FK per cycle).
    pub jacobian: Jacobian,
    /// Paper form only: the joint position reference the PID used for `tau_pid`, rad.
    pub q_d: JointVector,
    /// Paper form only: the joint velocity reference the PID used, rad/s.
    pub dq_d: JointVector,
    /// Paper form only: `∫q_d` as the PID used it, rad s.
    pub int_q_d: JointVector,
}

impl EkfInput {
    /// Observable-form input (the paper-form references zero).
    pub fn new(q: JointVector, dq: JointVector, tau_pid: JointVector, jacobian: Jacobian) -> Self {
        Self {
            q,
            dq,
            tau_pid,
            jacobian,
            q_d: JointVector::zeros(),
            dq_d: JointVector::zeros(),
            int_q_d: JointVector::zeros(),
        }
    }

    fn is_finite(&self) -> bool {
        all_finite(self.q.as_slice())
            & all_finite(self.dq.as_slice())
            & all_finite(self.tau_pid.as_slice())
            & all_finite(self.q_d.as_slice())
            & all_finite(self.dq_d.as_slice())
            & all_finite(self.int_q_d.as_slice())
            & all_finite(self.jacobian.as_slice())
    }
}

/// The filter's output after a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfEstimate {
    /// Estimated external joint torque (acting on the robot), N m.
    pub tau_ext: JointVector,
    /// Filtered joint velocities, rad/s.
    pub dq: JointVector,
    /// Filtered joint positions, rad.
    pub q: JointVector,
    /// Normalised innovation squared of this step.
    pub nis: f64,
    /// Low-pass filtered NIS.
    pub nis_average: f64,
    /// `nis_average <= nis_bound`.
    pub healthy: bool,
}

/// Block-structured mean and covariance: block 0 = dq, 1 = q, then (paper) ∫q, last tau_ext.
#[derive(Debug, Clone, Copy)]
struct Blocks<const NB: usize> {
    x: [JointVector; NB],
    p: [[Mat7; NB]; NB],
}

impl<const NB: usize> Blocks<NB> {
    fn new(r_v: &JointVector, r_q: &JointVector, tau_var: f64) -> Self {
        let mut p = [[Mat7::zeros(); NB]; NB];
        p[0][0] = Mat7::from_diagonal(r_v);
        p[1][1] = Mat7::from_diagonal(r_q);
        p[NB - 1][NB - 1] = Mat7::identity() * tau_var;
        Self {
            x: [JointVector::zeros(); NB],
            p,
        }
    }

    fn is_finite(&self) -> bool {
        let mut ok = true;
        for v in &self.x {
            ok &= all_finite(v.as_slice());
        }
        for row in &self.p {
            for b in row {
                ok &= all_finite(b.as_slice());
            }
        }
        ok
    }

    /// Measurement update with `H = [I 0 ..; 0 I ..]`, `R = diag(r_v, r_q)`, by block Cholesky.
    /// Returns the NIS. On error `self` may be partly written: the caller works on a copy.
    fn update(
        &mut self,
        y_v: &JointVector,
        y_q: &JointVector,
        r_v: &JointVector,
        r_q: &JointVector,
    ) -> Result<f64, EkfStepError> {
        let mut s11 = self.p[0][0];
        let mut s22 = self.p[1][1];
        for i in 0..DOF {
            s11[(i, i)] += r_v[i];
            s22[(i, i)] += r_q[i];
        }
        let l11 = Cholesky::new(s11)
            .ok_or(EkfStepError::SingularInnovation)?
            .unpack();
        let li11 = lower_inverse(&l11)?;
        // y = L11^-1 S12; L21 = y^T; Schur complement S22 - y^T y.
        // li11 and li22 are lower triangular: `lower_mul` skips their zero half (same result).
        let y = k7::lower_mul(&li11, &self.p[0][1]);
        // y^T y is needed twice (here and for V2_1, since V1_1 = y): computed once.
        let yty = k7::tr_mul(&y, &y);
        let schur = s22 - yty;
        let l22 = Cholesky::new(schur)
            .ok_or(EkfStepError::SingularInnovation)?
            .unpack();
        let li22 = lower_inverse(&l22)?;
        // V = L^-1 H P, by blocks: V1_b = L11^-1 P_0b, V2_b = L22^-1 (P_1b - y^T V1_b).
        // V1_1 = L11^-1 P_01 is `y` itself: reused, not recomputed.
        let mut v1 = [Mat7::zeros(); NB];
        let mut v2 = [Mat7::zeros(); NB];
        for b in 0..NB {
            v1[b] = if b == 1 {
                y
            } else {
                k7::lower_mul(&li11, &self.p[0][b])
            };
            let ytv = if b == 1 { yty } else { k7::tr_mul(&y, &v1[b]) };
            v2[b] = k7::lower_mul(&li22, &(self.p[1][b] - ytv));
        }
        // Whitened innovation w = L^-1 nu.
        let w1 = li11 * (y_v - self.x[0]);
        let w2 = li22 * ((y_q - self.x[1]) - y.tr_mul(&w1));
        let nis = w1.norm_squared() + w2.norm_squared();
        // x+ = x + P H^T S^-1 nu = x + V^T w.
        for b in 0..NB {
            self.x[b] += v1[b].tr_mul(&w1) + v2[b].tr_mul(&w2);
        }
        // P+ = P - V^T V, upper blocks, mirrored.
        for a in 0..NB {
            for b in a..NB {
                // (Computing only the upper triangle of the exactly symmetric diagonal blocks
                // was tried: bit-identical but more instructions than the vectorised full
                // product, measured.)
                let d = k7::tr_mul2(&v1[a], &v1[b], &v2[a], &v2[b]);
                self.p[a][b] -= d;
            }
        }
        self.symmetrise();
        Ok(nis)
    }

    /// Mirrors the upper blocks into the lower ones and averages each diagonal block with its
    /// transpose: P is exactly symmetric afterwards.
    fn symmetrise(&mut self) {
        for a in 0..NB {
            let d = self.p[a][a];
            self.p[a][a] = (d + d.transpose()) * 0.5;
            for b in a + 1..NB {
                self.p[b][a] = self.p[a][b].transpose();
            }
        }
    }
}

/// Hand-written 7×7 kernels on nalgebra's column-major storage: fixed trip counts the compiler
/// unrolls and vectorises. Replacing nalgebra's generic products and triangular solves by
/// these (the EKF step is ~30 such products) made the step ~30 % faster in one bench session
/// (bench/benches/estimator.rs).
mod k7 {
    use super::Mat7;
    use nalgebra::ArrayStorage;
    use osif_hal::DOF;

    /// `a * b`: column j of the result is the sum over k of column k of a times b(k, j).
    #[inline(always)]
    pub fn mul(a: &Mat7, b: &Mat7) -> Mat7 {
        let (a, b) = (&a.data.0, &b.data.0);
        let mut c = [[0.0; DOF]; DOF];
        for j in 0..DOF {
            for k in 0..DOF {
                let s = b[j][k];
                for i in 0..DOF {
                    c[j][i] += a[k][i] * s;
                }
            }
        }
        Mat7::from_data(ArrayStorage(c))
    }

    /// `l * b` for a lower-triangular `l`: column k of `l` is zero above row k, and those
    /// terms only ever added exact zeros to the sums, so skipping them changes no bit of the
    /// result (same summation order as [`mul`]) and saves ~40 % of the multiply-adds.
    #[inline(always)]
    pub fn lower_mul(l: &Mat7, b: &Mat7) -> Mat7 {
        let (a, b) = (&l.data.0, &b.data.0);
        let mut c = [[0.0; DOF]; DOF];
        for j in 0..DOF {
            for k in 0..DOF {
                let s = b[j][k];
                for i in k..DOF {
                    c[j][i] += a[k][i] * s;
                }
            }
        }
        Mat7::from_data(ArrayStorage(c))
    }

    /// `l^T * l` for a lower-triangular `l` (B^-1 from its inverse Cholesky factor): only the
    /// non-zero terms of [`tr_mul`], in its summation order (bit-identical), ~1/3 of the work.
    #[inline(always)]
    pub fn lower_tr_mul_self(l: &Mat7) -> Mat7 {
        let lt = l.transpose();
        let (at, b) = (&lt.data.0, &l.data.0);
        let mut c = [[0.0; DOF]; DOF];
        for j in 0..DOF {
            for k in j..DOF {
                let s = b[j][k];
                for i in 0..k + 1 {
                    c[j][i] += at[k][i] * s;
                }
            }
        }
        Mat7::from_data(ArrayStorage(c))
    }

    /// `a^T * b`.
    #[inline(always)]
    pub fn tr_mul(a: &Mat7, b: &Mat7) -> Mat7 {
        mul(&a.transpose(), b)
    }

    /// `a^T * b + c^T * d`.
    #[inline(always)]
    pub fn tr_mul2(a: &Mat7, b: &Mat7, c: &Mat7, d: &Mat7) -> Mat7 {
        let (at, ct) = (a.transpose(), c.transpose());
        let (at, b, ct, d) = (&at.data.0, &b.data.0, &ct.data.0, &d.data.0);
        let mut r = [[0.0; DOF]; DOF];
        for j in 0..DOF {
            for k in 0..DOF {
                let (s, t) = (b[j][k], d[j][k]);
                for i in 0..DOF {
                    r[j][i] += at[k][i] * s + ct[k][i] * t;
                }
            }
        }
        Mat7::from_data(ArrayStorage(r))
    }

    /// Inverse of a lower-triangular matrix by forward substitution (`None` on a zero or
    /// non-finite pivot).
    pub fn lower_inverse(l: &Mat7) -> Option<Mat7> {
        let mut inv = Mat7::zeros();
        for j in 0..DOF {
            let d = l[(j, j)];
            if d == 0.0 || !d.is_finite() {
                return None;
            }
            inv[(j, j)] = 1.0 / d;
            for i in j + 1..DOF {
                let mut acc = 0.0;
                for k in j..i {
                    acc += l[(i, k)] * inv[(k, j)];
                }
                inv[(i, j)] = -acc / l[(i, i)];
            }
        }
        Some(inv)
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        fn m(seed: f64) -> Mat7 {
            Mat7::from_fn(|i, j| ((i * 7 + j) as f64 * 0.37 + seed).sin())
        }

        #[test]
        fn kernels_match_nalgebra() {
            let (a, b, c, d) = (m(0.1), m(0.7), m(1.3), m(2.9));
            assert!((mul(&a, &b) - a * b).norm() < 1e-12);
            assert!((tr_mul(&a, &b) - a.tr_mul(&b)).norm() < 1e-12);
            // The triangular kernels are bit-identical to the dense ones on triangular input.
            let low = a.lower_triangle();
            assert_eq!(lower_mul(&low, &b), mul(&low, &b));
            assert_eq!(lower_tr_mul_self(&low), tr_mul(&low, &low));
            assert!((tr_mul2(&a, &b, &c, &d) - (a.tr_mul(&b) + c.tr_mul(&d))).norm() < 1e-12);
            let spd = a * a.transpose() + Mat7::identity();
            let l = nalgebra::Cholesky::new(spd)
                .map(|c| c.unpack())
                .unwrap_or_default();
            let inv = lower_inverse(&l).unwrap_or_default();
            assert!((inv * l - Mat7::identity()).norm() < 1e-12);
        }
    }
}

/// True when every entry is finite. A branch-free loop over the plain storage: the `all()`
/// chains over nalgebra's iterators it replaces cost ~7000 instructions per step (~9 % of
/// `Controller::step`) for the 462 entries of the state.
#[inline(always)]
fn all_finite(xs: &[f64]) -> bool {
    let mut ok = true;
    for x in xs {
        ok &= x.is_finite();
    }
    ok
}

fn lower_inverse(l: &Mat7) -> Result<Mat7, EkfStepError> {
    k7::lower_inverse(l).ok_or(EkfStepError::SingularInnovation)
}

/// `diag(d) * m` (scale rows).
fn scale_rows(d: &JointVector, m: &Mat7) -> Mat7 {
    let mut out = *m;
    for i in 0..DOF {
        out.row_mut(i).scale_mut(d[i]);
    }
    out
}

/// `m * diag(d)` (scale columns).
fn scale_cols(m: &Mat7, d: &JointVector) -> Mat7 {
    let mut out = *m;
    for j in 0..DOF {
        out.column_mut(j).scale_mut(d[j]);
    }
    out
}

/// The state in two buffers: a step reads the current one and writes the other, which becomes
/// current only when the step succeeded. A failed step leaves the current state untouched
/// without the two ~3.5 KiB copies (in, and back) a scratch copy would need (measured: they
/// were most of the step's `memmove`).
#[derive(Debug, Clone, Copy)]
struct DoubleBuffer<T> {
    bufs: [T; 2],
    current: usize,
}

impl<T: Copy> DoubleBuffer<T> {
    fn new(v: T) -> Self {
        Self {
            bufs: [v, v],
            current: 0,
        }
    }

    fn current(&self) -> &T {
        &self.bufs[self.current & 1]
    }

    fn current_mut(&mut self) -> &mut T {
        &mut self.bufs[self.current & 1]
    }

    /// (current, the other buffer to write the next state into).
    fn split(&mut self) -> (&T, &mut T) {
        let [a, b] = &mut self.bufs;
        if self.current & 1 == 0 {
            (a, b)
        } else {
            (b, a)
        }
    }

    /// Makes the other buffer current.
    fn commit(&mut self) {
        self.current ^= 1;
    }
}

// The 28-state variant is 5.6 KiB larger; both live inside the `Ekf`, built once at setup, and
// a `Box` would only add an indirection to the RT path.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
enum FormState {
    Observable(DoubleBuffer<Blocks<3>>),
    Paper(DoubleBuffer<Blocks<4>>),
}

/// The EKF of Sec. IV. Build it with [`Ekf::new`] (setup), initialise it with [`Ekf::reset`],
/// then call [`Ekf::step`] once per cycle (RT-safe).
#[derive(Debug, Clone)]
pub struct Ekf {
    cfg: EkfConfig,
    r_v: JointVector,
    r_q: JointVector,
    /// `K_d² σ_dq² + K_p² σ_q²`, for `Q_dq`.
    dq_noise_diag: JointVector,
    state: FormState,
    last: EkfEstimate,
    faults: u64,
    last_fault: Option<EkfStepError>,
}

impl Ekf {
    /// Validates the configuration and builds a filter at `q0` at rest with `tau_ext = 0`
    /// (setup; call [`Ekf::reset`] with the first measurement before the loop).
    pub fn new(cfg: EkfConfig, q0: &JointVector) -> Result<Self, EkfConfigError> {
        cfg.validate()?;
        if q0.iter().any(|v| !v.is_finite()) {
            return Err(EkfConfigError::NonFinite("q0"));
        }
        // R = diag(σ_dq², σ_q² + Δ²/12) (spec §3).
        let r_v = JointVector::from_element(cfg.sigma_dq * cfg.sigma_dq);
        let r_q = JointVector::from_element(
            cfg.sigma_q * cfg.sigma_q + cfg.encoder_step * cfg.encoder_step / 12.0,
        );
        let dq_noise_diag = cfg.kd.component_mul(&cfg.kd) * (cfg.sigma_dq * cfg.sigma_dq)
            + cfg.kp.component_mul(&cfg.kp) * (cfg.sigma_q * cfg.sigma_q);
        let state = match cfg.form {
            EkfForm::Observable => FormState::Observable(DoubleBuffer::new(Blocks::new(
                &r_v,
                &r_q,
                cfg.initial_tau_variance,
            ))),
            EkfForm::Paper => FormState::Paper(DoubleBuffer::new(Blocks::new(
                &r_v,
                &r_q,
                cfg.initial_tau_variance,
            ))),
        };
        let mut ekf = Self {
            cfg,
            r_v,
            r_q,
            dq_noise_diag,
            state,
            last: EkfEstimate {
                tau_ext: JointVector::zeros(),
                dq: JointVector::zeros(),
                q: *q0,
                nis: 0.0,
                nis_average: DOF as f64 * 2.0,
                healthy: true,
            },
            faults: 0,
            last_fault: None,
        };
        ekf.reset(q0, &JointVector::zeros(), &JointVector::zeros());
        Ok(ekf)
    }

    /// The configuration in use.
    pub fn config(&self) -> &EkfConfig {
        &self.cfg
    }

    /// Restarts the filter at a measured state with `tau_ext = 0` and the initial covariance
    /// (`P_dq = R_dq`, `P_q = R_q`, `P_tau = initial_tau_variance I`, `P_∫q = 0`, no
    /// correlations). `int_q` is the paper form's `∫q`: pass the controller's own integral of
    /// the measured q (`∫q_d - ∫e` of [`crate::joint::JointPid`]) *after* the PID step that
    /// produced the torque the next [`Ekf::step`] receives; any offset becomes a bias of
    /// `K_i · offset` on `tau_ext`. Ignored by the observable form. RT-safe.
    pub fn reset(&mut self, q: &JointVector, dq: &JointVector, int_q: &JointVector) {
        let tau_var = self.cfg.initial_tau_variance;
        match &mut self.state {
            FormState::Observable(b) => {
                let s = b.current_mut();
                *s = Blocks::new(&self.r_v, &self.r_q, tau_var);
                s.x[0] = *dq;
                s.x[1] = *q;
            }
            FormState::Paper(b) => {
                let s = b.current_mut();
                *s = Blocks::new(&self.r_v, &self.r_q, tau_var);
                s.x[0] = *dq;
                s.x[1] = *q;
                s.x[2] = *int_q;
            }
        }
        self.last.tau_ext = JointVector::zeros();
        self.last.dq = *dq;
        self.last.q = *q;
        self.last.nis = 0.0;
        self.last.nis_average = DOF as f64 * 2.0;
        self.last.healthy = true;
    }

    /// The last good estimate (held across failed steps).
    pub fn estimate(&self) -> &EkfEstimate {
        &self.last
    }

    /// Number of failed steps since construction.
    pub fn fault_count(&self) -> u64 {
        self.faults
    }

    /// The most recent failure, if any.
    pub fn last_fault(&self) -> Option<EkfStepError> {
        self.last_fault
    }

    /// The covariance as a dense matrix (block order of the form: dq, q, [∫q,] tau_ext), for
    /// tests and telemetry. Not for the loop: `N` must be 21 (observable) or 28 (paper), any
    /// other `N` gives `None`.
    pub fn covariance<const N: usize>(&self) -> Option<SMatrix<f64, N, N>> {
        fn dense<const NB: usize, const N: usize>(b: &Blocks<NB>) -> Option<SMatrix<f64, N, N>> {
            if N != NB * DOF {
                return None;
            }
            let mut m = SMatrix::<f64, N, N>::zeros();
            for i in 0..NB {
                for j in 0..NB {
                    m.fixed_view_mut::<DOF, DOF>(i * DOF, j * DOF)
                        .copy_from(&b.p[i][j]);
                }
            }
            Some(m)
        }
        match &self.state {
            FormState::Observable(b) => dense(b.current()),
            FormState::Paper(b) => dense(b.current()),
        }
    }

    /// Paper form only: the estimated `∫q` (`None` for the observable form).
    pub fn integral_of_q(&self) -> Option<JointVector> {
        match &self.state {
            FormState::Observable(_) => None,
            FormState::Paper(b) => Some(b.current().x[2]),
        }
    }

    /// One predict + update cycle (see the module docs for the timing). On error the state is
    /// unchanged, the last good estimate is held, and the fault is counted. RT-safe: no
    /// allocation, bounded work, no panic.
    pub fn step(
        &mut self,
        model: &PandaModel,
        input: &EkfInput,
    ) -> Result<&EkfEstimate, EkfStepError> {
        match self.try_step(model, input) {
            Ok(()) => Ok(&self.last),
            Err(e) => {
                self.faults = self.faults.saturating_add(1);
                self.last_fault = Some(e);
                Err(e)
            }
        }
    }

    fn try_step(&mut self, model: &PandaModel, input: &EkfInput) -> Result<(), EkfStepError> {
        if !input.is_finite() {
            return Err(EkfStepError::NonFiniteInput);
        }
        let cfg = &self.cfg;
        // Q_tau = J^T diag(w) J + floor I (spec §3), J as passed.
        let mut wj = input.jacobian;
        for r in 0..6 {
            wj.row_mut(r).scale_mut(cfg.wrench_walk[r]);
        }
        let mut q_tau = input.jacobian.tr_mul(&wj);
        for i in 0..DOF {
            q_tau[(i, i)] += cfg.tau_floor;
        }
        let (nis, est) = match &mut self.state {
            FormState::Observable(b) => {
                let (s, n) = b.split();
                predict_observable(s, n, model, cfg, &self.dq_noise_diag, &q_tau, input)?;
                let nis = n.update(&input.dq, &input.q, &self.r_v, &self.r_q)?;
                if !n.is_finite() || !nis.is_finite() {
                    return Err(EkfStepError::NonFiniteResult);
                }
                let est = (n.x[0], n.x[1], n.x[2]);
                b.commit();
                (nis, est)
            }
            FormState::Paper(b) => {
                let (s, n) = b.split();
                predict_paper(s, n, model, cfg, &self.dq_noise_diag, &q_tau, input)?;
                let nis = n.update(&input.dq, &input.q, &self.r_v, &self.r_q)?;
                if !n.is_finite() || !nis.is_finite() {
                    return Err(EkfStepError::NonFiniteResult);
                }
                let est = (n.x[0], n.x[1], n.x[3]);
                b.commit();
                (nis, est)
            }
        };
        let avg = self.last.nis_average + (nis - self.last.nis_average) / cfg.nis_window;
        self.last = EkfEstimate {
            dq: est.0,
            q: est.1,
            tau_ext: est.2,
            nis,
            nis_average: avg,
            healthy: avg <= cfg.nis_bound,
        };
        Ok(())
    }
}

/// `G = dt B(q)^-1` at the estimate, and `Q_dq` (spec §3).
fn gain_and_q_dq(
    model: &PandaModel,
    cfg: &EkfConfig,
    dq_noise_diag: &JointVector,
    q_hat: &JointVector,
) -> Result<(Mat7, Mat7), EkfStepError> {
    let b = model.mass_matrix(q_hat);
    let l = Cholesky::new(b)
        .ok_or(EkfStepError::SingularMassMatrix)?
        .unpack();
    let li = k7::lower_inverse(&l).ok_or(EkfStepError::SingularMassMatrix)?;
    // B^-1 = L^-T L^-1 (exactly symmetric up to round-off; symmetrised).
    let mut g = k7::lower_tr_mul_self(&li) * cfg.dt;
    g = (g + g.transpose()) * 0.5;
    let q_dq = match cfg.dq_noise {
        // dt² B^-1 D B^-1 = G D G.
        DqProcessNoise::FromControllerNoise => k7::mul(&g, &scale_rows(dq_noise_diag, &g)),
        DqProcessNoise::Zero => Mat7::zeros(),
    };
    Ok((g, q_dq))
}

/// Observable-form prediction, blocks (v, q, t): `F = [[I, 0, G], [dt I, I, 0], [0, 0, I]]`.
fn predict_observable(
    s: &Blocks<3>,
    n: &mut Blocks<3>,
    model: &PandaModel,
    cfg: &EkfConfig,
    dq_noise_diag: &JointVector,
    q_tau: &Mat7,
    input: &EkfInput,
) -> Result<(), EkfStepError> {
    let dt = cfg.dt;
    let (g, q_dq) = gain_and_q_dq(model, cfg, dq_noise_diag, &s.x[1])?;
    // Mean, explicit Euler (same discrete model as F).
    let v = s.x[0];
    n.x[0] = v + g * (input.tau_pid + s.x[2]);
    n.x[1] = s.x[1] + v * dt;
    n.x[2] = s.x[2];
    // Covariance F P F^T + Q, from the old blocks into the new buffer (every block written).
    let p = &s.p;
    let (pvv, pvq, pvt, pqq, pqt, ptt) =
        (&p[0][0], &p[0][1], &p[0][2], &p[1][1], &p[1][2], &p[2][2]);
    let at = pvt + k7::mul(&g, ptt); // (FP)_vt
    let av = pvv + k7::mul(&g, &pvt.transpose()); // (FP)_vv
    let aq = pvq + k7::mul(&g, &pqt.transpose()); // (FP)_vq
    n.p[0][0] = av + k7::mul(&at, &g) + q_dq;
    n.p[0][1] = av * dt + aq;
    n.p[0][2] = at;
    n.p[1][1] = pvv * (dt * dt) + (pvq + pvq.transpose()) * dt + pqq;
    n.p[1][2] = pvt * dt + pqt;
    n.p[2][2] = ptt + q_tau;
    n.symmetrise();
    Ok(())
}

/// Paper-form prediction, blocks (v, q, s = ∫q, t), eqs. (10)-(11) corrected:
/// `F_v = [I - G K_d, -G K_p, -G K_i, G]`, `F_q = [dt I, I, 0, 0]`, `F_s = [0, dt I, I, 0]`,
/// `F_t = [0, 0, 0, I]`.
fn predict_paper(
    s: &Blocks<4>,
    n: &mut Blocks<4>,
    model: &PandaModel,
    cfg: &EkfConfig,
    dq_noise_diag: &JointVector,
    q_tau: &Mat7,
    input: &EkfInput,
) -> Result<(), EkfStepError> {
    let dt = cfg.dt;
    let (g, q_dq) = gain_and_q_dq(model, cfg, dq_noise_diag, &s.x[1])?;
    let (kp, kd, ki) = (&cfg.kp, &cfg.kd, &cfg.ki);
    // Mean: eq. (11) corrected, explicit Euler.
    let [v, q, sq, t] = s.x;
    let tau_pid_model = kd.component_mul(&(input.dq_d - v))
        + kp.component_mul(&(input.q_d - q))
        + ki.component_mul(&(input.int_q_d - sq));
    n.x[0] = v + g * (tau_pid_model + t);
    n.x[1] = q + v * dt;
    n.x[2] = sq + q * dt;
    n.x[3] = t;
    // X = F P, from the old blocks; every block of the new buffer is written below.
    let p = &s.p;
    let mut x = [[Mat7::zeros(); 4]; 4];
    for b in 0..4 {
        let m = p[3][b]
            - scale_rows(kd, &p[0][b])
            - scale_rows(kp, &p[1][b])
            - scale_rows(ki, &p[2][b]);
        x[0][b] = p[0][b] + k7::mul(&g, &m);
        x[1][b] = p[0][b] * dt + p[1][b];
        x[2][b] = p[1][b] * dt + p[2][b];
        x[3][b] = p[3][b];
    }
    // N = X F^T, upper blocks. Column v: X_av + (X_at - X_av K_d - X_aq K_p - X_as K_i) G,
    // needed only for a = v (the rest mirrors).
    let xv = &x[0];
    let mcol = xv[3] - scale_cols(&xv[0], kd) - scale_cols(&xv[1], kp) - scale_cols(&xv[2], ki);
    n.p[0][0] = xv[0] + k7::mul(&mcol, &g) + q_dq;
    for (a, xa) in x.iter().enumerate() {
        for b in a.max(1)..4 {
            n.p[a][b] = match b {
                1 => xa[0] * dt + xa[1],
                2 => xa[1] * dt + xa[2],
                _ => xa[3],
            };
        }
    }
    n.p[3][3] += q_tau;
    n.symmetrise();
    Ok(())
}
