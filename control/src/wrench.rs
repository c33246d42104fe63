//! The external wrench from the external joint torques, eq. (3), and the free-space tare (spec §3).
//!
//! ## eq. (3), corrected for a redundant arm
//! `f_ext_hat = (J^T)^+ tau_ext_hat` with `(J^T)^+ = (J J^T + λ² I)^-1 J` (6×7: J is not
//! square, the printed `J^-T` does not exist). Away from singularities λ = 0 and this is the
//! exact least-squares inverse: `(J J^T)^-1 J J^T f = f` for any `f` (round trip).
//!
//! ## Singularity guard (a decision: the variable damping of Maciejewski and Klein)
//! The smallest singular value σ_min of J (the square root of the smallest eigenvalue of
//! `J J^T`) is computed every step. Below `sigma_threshold` (default 0.05) the guard trips
//! ([`WrenchEstimate::near_singular`]) and the damping rises smoothly,
//! `λ² = λ_max² (1 - (σ_min / σ_threshold)²)`, up to `λ_max` (default 0.05) at the singularity:
//! the wrench component along the singular direction (which the joints cannot feel) is
//! attenuated as `σ / (σ² + λ²)` instead of blowing up as `1/σ`; the output stays finite.
//!
//! ## A payload at the tare
//! A rejected tare ([`TareLimits`]) is tested for an undeclared payload ([`PayloadCheck`]): a
//! force along gravity with the moment of a weight hanging near the TCP, judged against the
//! last accepted tare when there is one. [`WrenchTare::payload_diagnosis`] then gives its mass
//! and the COM's horizontal offset (`docs/payload.md`).

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use nalgebra::{Cholesky, SMatrix, Vector3, Vector6};
use osif_hal::{DOF, JointVector};

/// The TCP Jacobian (linear rows first, base frame).
pub type Jacobian = SMatrix<f64, 6, DOF>;

/// Wrench-estimation parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchConfig {
    /// σ_min of J below which the guard trips and damping is added.
    pub sigma_threshold: f64,
    /// Damping at σ_min = 0.
    pub max_damping: f64,
}

impl Default for WrenchConfig {
    fn default() -> Self {
        Self {
            sigma_threshold: 0.05,
            max_damping: 0.05,
        }
    }
}

/// Why a [`WrenchConfig`] was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum WrenchConfigError {
    /// A parameter is NaN, infinite or not > 0.
    #[error("NotPositive: wrench parameter {0} must be finite and > 0")]
    NotPositive(&'static str),
    /// A limit is NaN or not > 0 (infinity is allowed: it disables the check).
    #[error("NotPositive: wrench parameter {0} must be > 0 (inf disables the check)")]
    NotPositiveLimit(&'static str),
}

/// Why a wrench step failed (the last good wrench is held).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WrenchStepError {
    /// J or tau_ext had a NaN or infinite entry.
    #[error("NonFiniteInput: wrench input is not finite")]
    NonFiniteInput,
    /// `J J^T + λ² I` was not positive definite (J rank-deficient exactly where no damping was
    /// added; cannot happen with a positive threshold).
    #[error("Singular: J J^T is not positive definite")]
    Singular,
}

/// One wrench estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchEstimate {
    /// `f_ext_hat` (force N; moment N m), the wrench the environment exerts on the robot, in O.
    pub wrench: Vector6<f64>,
    /// Smallest singular value of J.
    pub sigma_min: f64,
    /// Damping λ used.
    pub damping: f64,
    /// The singularity guard tripped (σ_min below the threshold).
    pub near_singular: bool,
}

/// eq. (3) with the singularity guard.
#[derive(Debug, Clone)]
pub struct WrenchEstimator {
    cfg: WrenchConfig,
    last: WrenchEstimate,
    /// Warm start of the inverse iteration for σ_min (the eigenvector of the smallest
    /// eigenvalue of J Jᵀ at the last step).
    v_min: Vector6<f64>,
}

/// Inverse-iteration steps per call (warm-started, so the Jacobian's slow change is tracked in
/// one or two; more on a cold start), and the relative change that ends them early.
const INVERSE_ITERATIONS: usize = 12;
const INVERSE_ITERATION_TOL: f64 = 1e-10;

impl WrenchEstimator {
    /// Validates the parameters. Setup.
    pub fn new(cfg: WrenchConfig) -> Result<Self, WrenchConfigError> {
        for (name, v) in [
            ("sigma_threshold", cfg.sigma_threshold),
            ("max_damping", cfg.max_damping),
        ] {
            if !v.is_finite() || v <= 0.0 {
                return Err(WrenchConfigError::NotPositive(name));
            }
        }
        Ok(Self {
            cfg,
            last: WrenchEstimate {
                wrench: Vector6::zeros(),
                sigma_min: 0.0,
                damping: 0.0,
                near_singular: false,
            },
            v_min: Vector6::repeat(1.0 / 6f64.sqrt()),
        })
    }

    /// The last good estimate.
    pub fn estimate(&self) -> &WrenchEstimate {
        &self.last
    }

    /// `f_ext_hat = (J^T)^+ tau_ext` (eq. 3). RT-safe.
    pub fn step(
        &mut self,
        jacobian: &Jacobian,
        tau_ext: &JointVector,
    ) -> Result<&WrenchEstimate, WrenchStepError> {
        if !(jacobian.iter().all(|v| v.is_finite()) && tau_ext.iter().all(|v| v.is_finite())) {
            return Err(WrenchStepError::NonFiniteInput);
        }
        let mut jjt = jacobian * jacobian.transpose();
        // σ_min² = λ_min(J Jᵀ) by inverse iteration on the Cholesky factor, warm-started from
        // the last step's eigenvector: ~10× cheaper than a symmetric eigen-decomposition
        // (2.5 µs here), and exact to the tolerance. Not positive definite: σ_min = 0.
        let eig_min = match Cholesky::new(jjt) {
            None => 0.0,
            Some(chol) => {
                let mut v = self.v_min;
                let mut lambda = f64::INFINITY;
                for _ in 0..INVERSE_ITERATIONS {
                    let w = chol.solve(&v);
                    let n = w.norm();
                    if !(n.is_finite() && n > 0.0) {
                        break;
                    }
                    v = w / n;
                    let next = 1.0 / n;
                    let done = (lambda - next).abs() <= INVERSE_ITERATION_TOL * next;
                    lambda = next;
                    if done {
                        break;
                    }
                }
                if v.iter().all(|x| x.is_finite()) {
                    self.v_min = v;
                }
                // The Rayleigh quotient is the eigenvalue estimate once converged.
                let rq = (v.transpose() * jjt * v)[0];
                if rq.is_finite() { rq.max(0.0) } else { 0.0 }
            }
        };
        let sigma_min = eig_min.sqrt();
        let s = self.cfg.sigma_threshold;
        let (lambda2, near) = if sigma_min < s {
            let r = sigma_min / s;
            (
                self.cfg.max_damping * self.cfg.max_damping * (1.0 - r * r),
                true,
            )
        } else {
            (0.0, false)
        };
        for i in 0..6 {
            jjt[(i, i)] += lambda2;
        }
        let chol = Cholesky::new(jjt).ok_or(WrenchStepError::Singular)?;
        let wrench = chol.solve(&(jacobian * tau_ext));
        if !wrench.iter().all(|v| v.is_finite()) {
            return Err(WrenchStepError::Singular);
        }
        self.last = WrenchEstimate {
            wrench,
            sigma_min,
            damping: lambda2.sqrt(),
            near_singular: near,
        };
        Ok(&self.last)
    }
}

/// Phase of the [`WrenchTare`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TarePhase {
    /// Waiting for the estimator to converge; output = input.
    Settling,
    /// Averaging; output = input.
    Averaging,
    /// Tare fixed; output = input - tare.
    Done,
    /// The average looked like contact ([`TareRejection`]): the tare stays zero and the output
    /// is the raw wrench until the next [`WrenchTare::reset`].
    Rejected,
}

/// Why a tare was rejected (forces in N, the first three components of the averaged wrench).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TareRejection {
    /// `|f| > max_force_n`: the absolute check.
    Force { force_n: f64 },
    /// `|f - f_accepted| > max_shift_n`: the relative check against the last accepted tare.
    Shift { shift_n: f64 },
    /// The average is not finite (the sum overflowed).
    NonFinite,
}

/// What a rejected tare's wrench looks like when it is a payload (see [`PayloadCheck`]).
///
/// The wrench judged is the rejected average minus the last accepted tare's (force and
/// moment) when one was accepted since [`WrenchTare::clear_history`] (a part picked up since:
/// the estimator's pose-dependent model-error bias cancels), else the average itself (the
/// bias stays in: measured +0.11 kg at 2 % arm mass error, +0.32 kg at 6 %, the offset off by
/// up to 8-13 cm for 0.2 kg, 1-2 cm for 2 kg).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadDiagnosis {
    /// `|f · ĝ| / |g|`, kg.
    pub mass_kg: f64,
    /// Horizontal offset of the payload's COM from the TCP, base frame, m (⟂ gravity: the
    /// offset along gravity is not observable at one orientation).
    pub com_offset_m: Vector3<f64>,
    /// Force across gravity, N (what the check bounded).
    pub cross_force_n: f64,
    /// Moment about the gravity axis, N m (what the check bounded).
    pub vertical_moment_nm: f64,
    /// Judged against the last accepted tare (`true`) or absolutely (`false`).
    pub relative: bool,
}

/// When a rejected tare is a payload rather than a contact: the force points along gravity
/// and the moment is that of a weight hanging at a point near the TCP. With `w = f · ĝ`
/// (ĝ the unit gravity vector, base −z):
/// * `w >= min_mass_kg |g|` (it pulls down: a surface under the TCP pushes up);
/// * `|f - w ĝ| <= cross_force_n + cross_force_frac w` (a push has a horizontal part);
/// * `|m · ĝ| <= vertical_moment_nm` (a weight has no moment about the vertical);
/// * the COM's horizontal offset `|ĝ × m| / w <= max_offset_m`.
///
/// Judged against the last accepted tare (a part picked up since, [`PayloadDiagnosis`]) the
/// estimator's bias cancels and the `relative_*` bounds apply.
///
/// ## Defaults (a decision, from measurements on the simulated Panda)
/// `control/tests/payload.rs` (`measure_free_space_wrench_bias`, ignored, prints them): the
/// free-space tare (100-cycle average) without payload, EKF, the ready pose and 29 random
/// reachable poses, 2 tares each, arm mass errors 2 / 4 / 6 % (COM errors 2 mm): `|f|` ≤
/// 1.90 / 3.47 / 5.04 N, the force across gravity ≤ 1.13 / 2.05 / 2.96 N, the moment about
/// the vertical ≤ 0.30 / 0.54 / 0.79 N m. The bias scales with the arm's model error, not
/// with the payload.
/// * `cross_force_n` = 4.5 N and `vertical_moment_nm` = 1.2 N m: 1.5× the bias at 6 %;
///   `cross_force_frac` = 0.1 (5.7°, margin for the estimate's direction);
/// * `relative_cross_force_n` = 1.5 N, `relative_vertical_moment_nm` = 0.3 N m: the change
///   from tare to tare is ≤ 0.93 N also after the arm moved 10 cm
///   ([`TareLimits`]' measurements); with the part the relative estimate's mass is within
///   10 g, its offset within 3 mm (the test's table);
/// * `max_offset_m` = 0.25 m (a part in the gripper, plus the absolute bias: the moment bias
///   ≤ 1.7 N m at 6 % over the smallest rejected weight, 10 N; a longer lever is a contact),
///   `min_mass_kg` = 0.1.
///
/// So a push at the TCP within ~6° (+ 4.5 N) of straight down cannot be told from a payload
/// (1.5 N against an accepted tare). From below, in free space, nothing pushes down, and the
/// task does not run either way: it is refused, only under another name.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadCheck {
    /// Gravity in the base frame, m/s² (the model's).
    pub gravity: Vector3<f64>,
    pub min_mass_kg: f64,
    pub cross_force_n: f64,
    pub cross_force_frac: f64,
    pub vertical_moment_nm: f64,
    pub relative_cross_force_n: f64,
    pub relative_vertical_moment_nm: f64,
    pub max_offset_m: f64,
}

impl Default for PayloadCheck {
    fn default() -> Self {
        Self {
            gravity: Vector3::new(0.0, 0.0, -9.81),
            min_mass_kg: 0.1,
            cross_force_n: 4.5,
            cross_force_frac: 0.1,
            vertical_moment_nm: 1.2,
            relative_cross_force_n: 1.5,
            relative_vertical_moment_nm: 0.3,
            max_offset_m: 0.25,
        }
    }
}

/// The payload test of [`PayloadCheck`] on one wrench (on the robot, at the TCP, base frame;
/// `relative`: the change since an accepted tare): `Some` when it looks like a weight hanging
/// near the TCP. Pure, RT-safe; NaN never passes.
pub fn diagnose_payload(
    wrench: &Vector6<f64>,
    check: &PayloadCheck,
    relative: bool,
) -> Option<PayloadDiagnosis> {
    let g = check.gravity.norm();
    if !(g.is_finite() && g > 0.0 && wrench.iter().all(|v| v.is_finite())) {
        return None;
    }
    let (cross_n, vertical_nm) = if relative {
        (
            check.relative_cross_force_n,
            check.relative_vertical_moment_nm,
        )
    } else {
        (check.cross_force_n, check.vertical_moment_nm)
    };
    let down = check.gravity / g;
    let f = Vector3::new(wrench[0], wrench[1], wrench[2]);
    let m = Vector3::new(wrench[3], wrench[4], wrench[5]);
    let w = f.dot(&down);
    // (w is finite: the wrench is.)
    if w < check.min_mass_kg * g {
        return None;
    }
    let cross_force_n = (f - down * w).norm();
    let vertical_moment_nm = m.dot(&down).abs();
    // m = r × (w ĝ) ⇒ ĝ × m = w r⊥.
    let com_offset_m = down.cross(&m) / w;
    let plausible = cross_force_n <= cross_n + check.cross_force_frac * w
        && vertical_moment_nm <= vertical_nm
        && com_offset_m.norm() <= check.max_offset_m;
    plausible.then_some(PayloadDiagnosis {
        mass_kg: w / g,
        com_offset_m,
        cross_force_n,
        vertical_moment_nm,
        relative,
    })
}

/// The tare's contact checks, N. Both are `> 0`; infinity disables a check.
///
/// ## Defaults (a decision, from measurements on the simulated Panda)
/// Free-space tares (`|f|` of the 100-cycle average of the raw wrench after the 100-cycle
/// settling) with the sim's model errors (2 % link masses, 2 mm COMs, 1.1× friction), from
/// `control/tests/tare_in_contact.rs` (`measure_free_space_tares`, ignored, prints them):
/// * the 7 shipped scenarios at the ready pose, EKF, momentum observer and torque sensors, 5
///   tares each (105): `|f|` 1.0-1.39 N without payload (EKF, observer), 5.9-6.05 N with the
///   undeclared 0.5 kg part of `assemble-*` (its weight alone is 4.9 N), ≤ 0.06 N from the
///   sensors; tare to tare ≤ 0.14 N, also across a completed probe or assembly;
/// * 150 random reachable poses (seeded; joints 0.3 rad inside their limits, TCP 0.15-0.9 m
///   high, σ_min(J) ≥ 0.1), 4 tares each: `|f|` ≤ 2.23 N without payload, ≤ 6.79 N with the
///   0.5 kg part; tare to tare ≤ 0.93 N, the largest after the arm went 10 cm down (a probe
///   that found nothing), ≤ 0.28 N at the same pose.
///
/// The task side: contact is detected at the switching force (α crosses α_min at ~4.9 N);
/// f_ref is 6..60 N. A tare that absorbs a contact force F leaves the task pressing f_ref + F.
/// * `max_force_n` = 10 N: 1.5× the largest free-space `|f|` (6.8 N), so an undeclared part up
///   to ~0.8 kg still tares; a push above ~2× the switching force (and the default impact
///   limit) is refused even on the first task after start-up, when there is nothing to compare
///   with. It cannot see a smaller contact: without history a tare absorbs a push up to
///   `max_force_n` plus the downward free-space bias (~11 N on the probe scenarios, ~16 N with
///   the 0.5 kg part).
/// * `max_shift_n` = 2 N: 2× the largest free-space change (0.93 N), so the arm may move
///   between tasks; a contact that appeared since the last accepted tare is refused from 2 N,
///   40 % of the switching force: what it can absorb (< 2 N) is a third of the smallest f_ref.
///   A payload really changed since (the arm picked up a part) is refused too, until
///   [`WrenchTare::clear_history`] (the controller's `reset_to`) or with `max_shift_n = inf`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TareLimits {
    pub max_force_n: f64,
    pub max_shift_n: f64,
}

/// See [`TareLimits`].
pub const DEFAULT_TARE_MAX_FORCE_N: f64 = 10.0;
/// See [`TareLimits`].
pub const DEFAULT_TARE_MAX_SHIFT_N: f64 = 2.0;

impl Default for TareLimits {
    fn default() -> Self {
        Self {
            max_force_n: DEFAULT_TARE_MAX_FORCE_N,
            max_shift_n: DEFAULT_TARE_MAX_SHIFT_N,
        }
    }
}

/// The free-space tare of spec §3: after `settle_steps` (estimator start-up, default 100 =
/// 100 ms) average the whole wrench over `average_steps` (default 100) and subtract it from
/// then on. Until it is done the output is the raw wrench (a decision: the task should not
/// start its contact logic before [`WrenchTare::phase`] is `Done`).
///
/// The tare assumes free space; a tare taken in contact would absorb the contact force and the
/// task would press `f_ref` on top of it. So the average is checked when it completes (a
/// decision, see [`TareLimits`]) and [`TarePhase::Rejected`] when `|f| > max_force_n`, or when
/// a tare was accepted since [`WrenchTare::clear_history`] and `|f - f_accepted| >
/// max_shift_n` (f_accepted: the last accepted tare's force, kept across [`WrenchTare::reset`]).
/// NaN never passes a check.
#[derive(Debug, Clone)]
pub struct WrenchTare {
    settle_steps: u32,
    average_steps: u32,
    limits: TareLimits,
    count: u32,
    sum: Vector6<f64>,
    tare: Vector6<f64>,
    rejection: Option<TareRejection>,
    /// Force of the last accepted tare (the relative check's reference).
    accepted: Option<Vector3<f64>>,
    /// Moment of the last accepted tare (the payload diagnosis' reference).
    accepted_moment: Vector3<f64>,
    payload_check: PayloadCheck,
    /// The rejected average judged as a payload ([`PayloadCheck`]).
    payload: Option<PayloadDiagnosis>,
    /// The last completed average that was rejected (for [`WrenchTare::accept_payload`]).
    rejected_average: Vector6<f64>,
}

impl WrenchTare {
    /// Setup, with the default [`TareLimits`]. `average_steps` must be at least 1.
    pub fn new(settle_steps: u32, average_steps: u32) -> Result<Self, WrenchConfigError> {
        if average_steps == 0 {
            return Err(WrenchConfigError::NotPositive("average_steps"));
        }
        Ok(Self {
            settle_steps,
            average_steps,
            limits: TareLimits::default(),
            count: 0,
            sum: Vector6::zeros(),
            tare: Vector6::zeros(),
            rejection: None,
            accepted: None,
            accepted_moment: Vector3::zeros(),
            payload_check: PayloadCheck::default(),
            payload: None,
            rejected_average: Vector6::zeros(),
        })
    }

    /// Replaces the contact checks: each limit must be `> 0` (infinity disables it). Setup.
    pub fn with_limits(mut self, limits: TareLimits) -> Result<Self, WrenchConfigError> {
        for (name, v) in [
            ("tare_max_force_n", limits.max_force_n),
            ("tare_max_shift_n", limits.max_shift_n),
        ] {
            if v.is_nan() || v <= 0.0 {
                return Err(WrenchConfigError::NotPositiveLimit(name));
            }
        }
        self.limits = limits;
        Ok(self)
    }

    /// Replaces the payload test of a rejected tare (its gravity: the model's). Setup.
    pub fn with_payload_check(mut self, check: PayloadCheck) -> Self {
        self.payload_check = check;
        self
    }

    /// The contact checks.
    pub fn limits(&self) -> &TareLimits {
        &self.limits
    }

    /// Restarts the tare (task start); the last accepted force is kept for the relative check.
    /// RT-safe.
    pub fn reset(&mut self) {
        self.count = 0;
        self.sum = Vector6::zeros();
        self.tare = Vector6::zeros();
        self.rejection = None;
        self.payload = None;
    }

    /// Forgets the last accepted tare: the next one gets the absolute check only (after a
    /// recover: the estimator restarts, the arm may have been moved). RT-safe.
    pub fn clear_history(&mut self) {
        self.accepted = None;
    }

    /// Where the tare is.
    pub fn phase(&self) -> TarePhase {
        if self.rejection.is_some() {
            TarePhase::Rejected
        } else if self.count < self.settle_steps {
            TarePhase::Settling
        } else if self.count < self.settle_steps.saturating_add(self.average_steps) {
            TarePhase::Averaging
        } else {
            TarePhase::Done
        }
    }

    /// The tare (zero until done, and when rejected), for telemetry.
    pub fn tare(&self) -> &Vector6<f64> {
        &self.tare
    }

    /// Why the current tare was rejected.
    pub fn rejection(&self) -> Option<TareRejection> {
        self.rejection
    }

    /// The rejected tare looked like a payload, not a contact ([`PayloadCheck`]).
    pub fn payload_diagnosis(&self) -> Option<&PayloadDiagnosis> {
        self.payload.as_ref()
    }

    /// Takes a rejected average that was diagnosed as a payload as this tare after all (a move
    /// carries the part: its weight is not a contact, and the move's contact watch then sees
    /// changes from it). It does not become the free-space reference of the relative check or
    /// of the payload diagnosis (a task's tare still refuses or applies the part). False, and
    /// nothing changes, unless the tare is rejected with a payload diagnosis. RT-safe.
    pub fn accept_payload(&mut self) -> bool {
        if self.rejection.is_none() || self.payload.is_none() {
            return false;
        }
        self.tare = self.rejected_average;
        self.rejection = None;
        true
    }

    /// The force of the last accepted tare since [`WrenchTare::clear_history`].
    pub fn accepted_force(&self) -> Option<&Vector3<f64>> {
        self.accepted.as_ref()
    }

    /// Feeds one raw wrench, returns the tared one. A non-finite wrench is not accumulated.
    /// RT-safe.
    pub fn step(&mut self, wrench: &Vector6<f64>) -> Vector6<f64> {
        match self.phase() {
            TarePhase::Settling => {
                self.count += 1;
                *wrench
            }
            TarePhase::Averaging => {
                if wrench.iter().all(|v| v.is_finite()) {
                    self.sum += wrench;
                    self.count += 1;
                    if self.phase() == TarePhase::Done {
                        let tare = self.sum / f64::from(self.average_steps);
                        match self.check(&tare) {
                            Ok(force) => {
                                self.tare = tare;
                                self.accepted = Some(force);
                                self.accepted_moment = Vector3::new(tare[3], tare[4], tare[5]);
                                // Tared from the cycle it completes on: the caller switches
                                // its logic on `phase() == Done` after this call.
                                return wrench - self.tare;
                            }
                            Err(r) => {
                                self.rejection = Some(r);
                                self.payload = self.diagnose(&tare);
                                self.rejected_average = tare;
                            }
                        }
                    }
                }
                *wrench
            }
            TarePhase::Done => wrench - self.tare,
            TarePhase::Rejected => *wrench,
        }
    }

    /// The payload test on a rejected average: against the last accepted tare when there is
    /// one (its model-error bias cancels), else absolutely.
    fn diagnose(&self, tare: &Vector6<f64>) -> Option<PayloadDiagnosis> {
        let (wrench, relative) = match &self.accepted {
            Some(f) => {
                let m = &self.accepted_moment;
                let reference = Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z);
                (tare - reference, true)
            }
            None => (*tare, false),
        };
        diagnose_payload(&wrench, &self.payload_check, relative)
    }

    /// The contact checks on a completed average; the accepted force on success.
    fn check(&self, tare: &Vector6<f64>) -> Result<Vector3<f64>, TareRejection> {
        if !tare.iter().all(|v| v.is_finite()) {
            return Err(TareRejection::NonFinite);
        }
        let force = Vector3::new(tare[0], tare[1], tare[2]);
        let force_n = force.norm();
        // NaN rejects explicitly (it cannot come from a finite average; defence in depth).
        if force_n.is_nan() || force_n > self.limits.max_force_n {
            return Err(TareRejection::Force { force_n });
        }
        if let Some(previous) = &self.accepted {
            let shift_n = (force - previous).norm();
            if shift_n.is_nan() || shift_n > self.limits.max_shift_n {
                return Err(TareRejection::Shift { shift_n });
            }
        }
        Ok(force)
    }
}

/// Samples the drift fit waits before it takes one in (see [`TareDrift`]): a contact that has
/// begun but is not yet suspected never enters the fit.
const DRIFT_DELAY_STEPS: usize = 400;
/// Samples per point of the drift fit (see [`TareDrift`]).
const DRIFT_BATCH_STEPS: u32 = 50;

/// The tare following the estimator's free-space bias along the approach (beyond the spec's
/// start-of-task tare; a decision measured in lab/EXPERIMENTS.md).
///
/// Why: the estimate's model error (the links' masses, an undeclared part) is a function of the
/// pose, so the tare taken at the start is right there and drifts as the arm travels: 0.12 N
/// over a 5 cm approach with a 6 % mass error, 0.06 N with an undeclared 0.5 kg part, and the
/// same trend continues to the contact (0.19 and 0.15 N there), where the force law regulates
/// the estimate and the true force is short by as much. Free space is the only place the bias
/// can be seen, so while the task approaches, a line is fitted to the tared force against the
/// TCP's coordinate along the task axis, and its **slope only** is applied, from the tare's own
/// position: `f_corrected = f − g (s − s_tare)`. Not its offset: at the approach speed the
/// estimate also carries the friction model's error (0.19 N with friction × 1.3), which is gone
/// when the arm stands pressed, and a constant does not vary with s.
///
/// The slope of a noisy estimate extrapolated over the approach is itself noisy (twice the
/// Panda's encoder noise gave ±3 N/m over 4 cm, as large as a 6 % mass error's drift), so it
/// is fitted to 50 ms means (their scatter about the line gives its standard error honestly,
/// slow noise included) and shrunk by its significance: `g (1 − k se²/g²)`, zero when
/// `|g| < √k se` ([`DRIFT_SHRINK`]). A slope that is not measurably there is not applied.
///
/// A sample enters the fit [`DRIFT_DELAY_STEPS`] cycles after it was measured, and the fit
/// freezes (for the rest of the task) as soon as contact is suspected: the task left the
/// approach, the axis switched to force mode, or the 20 ms mean of the axis force rose
/// [`DRIFT_ONSET_SIGMAS`] of its noise above its 0.5 s mean. The samples still waiting are
/// dropped then, so a slow contact (1 kN/m at 4 mm/s crosses 1 N in 250 ms) is not taken for
/// drift. The first
/// `DRIFT_SKIP_STEPS` of the approach (its acceleration) are left out, and the slope is used
/// only from `DRIFT_MIN_POINTS` points on. Forces only: the moments keep the start tare.
/// Fixed storage: RT-safe.
#[derive(Debug, Clone)]
pub struct TareDrift {
    /// Position of the tare (the correction is zero there), m.
    s0: f64,
    /// Delay line of (s − s0, force) samples not yet in the fit.
    pending: [(f64, Vector3<f64>); DRIFT_DELAY_STEPS],
    head: usize,
    len: usize,
    /// The 50 ms mean being summed.
    batch_n: u32,
    batch_s: f64,
    batch_f: Vector3<f64>,
    /// Least-squares sums over the points (50 ms means; s relative to s0).
    points: f64,
    sum_s: f64,
    sum_ss: f64,
    sum_f: Vector3<f64>,
    sum_sf: Vector3<f64>,
    sum_ff: Vector3<f64>,
    /// Approach cycles seen (for the skipped start).
    approach_steps: u32,
    /// The contact watch: 20 ms and 0.5 s means of the axis force.
    fast: f64,
    slow: f64,
    /// The variance of `fast − slow` in free space.
    var_d: f64,
    active: bool,
    frozen: bool,
    /// The least-squares slope and the shrunk one in use, N/m.
    fitted: Vector3<f64>,
    slope: Vector3<f64>,
}

/// See [`TareDrift`]: the shrinkage k. Measured on synthetic 4.9 cm approaches
/// (`control/tests/tare_drift.rs`, 40 seeds, a -5 N/m drift = 0.25 N at the contact; no drift):
/// k = 1 leaves 0.098 / 0.169 N RMS of the drift (the Panda's noise / twice it) and injects
/// 0.061 / 0.122 N RMS where there is none; k = 2 leaves 0.108 / 0.184 N and injects 0.047 /
/// 0.094 N; k = 4 leaves 0.132 N and injects 0.029 / 0.058 N. k = 2: most of a real drift goes,
/// and a well-modelled arm loses little.
pub const DRIFT_SHRINK: f64 = 2.0;
/// See [`TareDrift`]: cycles of approach left out at its start (its acceleration and the
/// LQR velocity loop's settling, whose dynamic model error is not the pose's).
pub const DRIFT_SKIP_STEPS: u32 = 300;
/// See [`TareDrift`]: points (50 ms means, 0.5 s) before the slope is used: six points over a
/// 1 cm approach fitted -37 N/m to a drift of about -2, their scatter no guide with four
/// degrees of freedom.
pub const DRIFT_MIN_POINTS: f64 = 10.0;
/// See [`TareDrift`]: contact is suspected when the 20 ms mean exceeds the 0.5 s mean by this
/// many of the difference's standard deviations (as measured over the approach), and by at
/// least `DRIFT_ONSET_MIN_N`. 3.5 σ tripped on noise alone (seed 2, twice the encoder noise:
/// 0.67 N with σ 0.17 N); 6 σ is 1.0 N there, 0.5 N with the Panda's own noise.
pub const DRIFT_ONSET_SIGMAS: f64 = 6.0;
/// See [`DRIFT_ONSET_SIGMAS`], N.
pub const DRIFT_ONSET_MIN_N: f64 = 0.4;

impl Default for TareDrift {
    fn default() -> Self {
        Self {
            s0: 0.0,
            pending: [(0.0, Vector3::zeros()); DRIFT_DELAY_STEPS],
            head: 0,
            len: 0,
            batch_n: 0,
            batch_s: 0.0,
            batch_f: Vector3::zeros(),
            points: 0.0,
            sum_s: 0.0,
            sum_ss: 0.0,
            sum_f: Vector3::zeros(),
            sum_sf: Vector3::zeros(),
            sum_ff: Vector3::zeros(),
            approach_steps: 0,
            fast: 0.0,
            slow: 0.0,
            var_d: 0.0,
            active: false,
            frozen: false,
            fitted: Vector3::zeros(),
            slope: Vector3::zeros(),
        }
    }
}

impl TareDrift {
    /// Off: no correction (between tasks, during moves). RT-safe. Called every cycle without a
    /// tare, so an inactive drift returns at once (its correction is zero, and
    /// [`TareDrift::start`] resets it fully): resetting it would copy the 13 KiB delay line
    /// each cycle.
    pub fn clear(&mut self) {
        if self.active {
            self.reset();
        }
    }

    /// Every field at its default but the delay line's storage (emptied by `len = 0`).
    fn reset(&mut self) {
        *self = Self {
            pending: self.pending,
            ..Self::default()
        };
    }

    /// Starts following from a tare taken at axis coordinate `s0`. RT-safe.
    pub fn start(&mut self, s0: f64) {
        self.reset();
        if s0.is_finite() {
            self.s0 = s0;
            self.active = true;
        }
    }

    /// Whether it corrects (a task's tare is done and it was started).
    pub fn active(&self) -> bool {
        self.active
    }

    /// The slope in use (shrunk by its significance), N/m.
    pub fn slope(&self) -> &Vector3<f64> {
        &self.slope
    }

    /// The least-squares slope before shrinking, N/m.
    pub fn fitted_slope(&self) -> &Vector3<f64> {
        &self.fitted
    }

    /// Points (50 ms means) in the fit.
    pub fn points(&self) -> f64 {
        self.points
    }

    /// Whether the fit stopped taking samples.
    pub fn frozen(&self) -> bool {
        self.frozen
    }

    /// The force correction at axis coordinate `s`, to subtract from the tared force.
    pub fn correction(&self, s: f64) -> Vector3<f64> {
        let ds = s - self.s0;
        if self.active && ds.is_finite() {
            self.slope * ds
        } else {
            Vector3::zeros()
        }
    }

    /// One approach cycle: the tared (uncorrected) force `f`, its component along the task
    /// axis `f_axis`, at axis coordinate `s`. RT-safe.
    pub fn observe_approach(&mut self, s: f64, f: &Vector3<f64>, f_axis: f64) {
        if !self.active || self.frozen {
            return;
        }
        if !(s.is_finite() && f_axis.is_finite() && f.iter().all(|v| v.is_finite())) {
            return;
        }
        self.approach_steps = self.approach_steps.saturating_add(1);
        // Exponential means, time constants 20 and 500 cycles; the slow one starts as the plain
        // mean of the skipped start's second half (one noisy sample would trip the watch).
        let k = self.approach_steps;
        self.fast += (f_axis - self.fast) / 20.0;
        if k <= DRIFT_SKIP_STEPS {
            let half = DRIFT_SKIP_STEPS / 2;
            if k <= half {
                self.fast = f_axis;
            } else {
                let n = f64::from(k - half);
                self.slow += (f_axis - self.slow) / n;
                let d = self.fast - self.slow;
                self.var_d += (d * d - self.var_d) / n;
            }
            return;
        }
        self.slow += (f_axis - self.slow) / 500.0;
        // The watch's threshold from the noise it sees: DRIFT_ONSET_SIGMAS standard deviations
        // of the difference (its variance a 1 s mean; seeded over the skip's second half).
        let d = self.fast - self.slow;
        let threshold = (DRIFT_ONSET_SIGMAS * self.var_d.sqrt()).max(DRIFT_ONSET_MIN_N);
        if d > threshold {
            self.freeze();
            return;
        }
        // Only differences well inside the threshold update it, so that a slow rise cannot
        // carry the threshold up with it.
        if d.abs() < 0.5 * threshold {
            self.var_d += (d * d - self.var_d) / 1000.0;
        }
        let sample = (s - self.s0, *f);
        if self.len == DRIFT_DELAY_STEPS {
            let (ds, fo) = self.pending[self.head];
            self.take_in(ds, &fo);
            self.pending[self.head] = sample;
            self.head = (self.head + 1) % DRIFT_DELAY_STEPS;
        } else {
            self.pending[(self.head + self.len) % DRIFT_DELAY_STEPS] = sample;
            self.len += 1;
        }
    }

    /// Contact is suspected (or the approach is over): the fit keeps what it has and drops the
    /// samples still waiting. RT-safe.
    pub fn freeze(&mut self) {
        self.frozen = true;
        self.len = 0;
    }

    fn take_in(&mut self, ds: f64, f: &Vector3<f64>) {
        self.batch_n += 1;
        self.batch_s += ds;
        self.batch_f += f;
        if self.batch_n < DRIFT_BATCH_STEPS {
            return;
        }
        let k = f64::from(self.batch_n);
        let (s, f) = (self.batch_s / k, self.batch_f / k);
        self.batch_n = 0;
        self.batch_s = 0.0;
        self.batch_f = Vector3::zeros();
        self.points += 1.0;
        self.sum_s += s;
        self.sum_ss += s * s;
        self.sum_f += f;
        self.sum_sf += f * s;
        self.sum_ff += f.component_mul(&f);
        let m = self.points;
        if m < DRIFT_MIN_POINTS {
            return;
        }
        // Centred sums; slope Sxy / Sxx, its variance (RSS / (m − 2)) / Sxx.
        let s_ss = self.sum_ss - self.sum_s * self.sum_s / m;
        if !(s_ss.is_finite() && s_ss > 0.0) {
            return;
        }
        let mut used = Vector3::zeros();
        let mut fitted = Vector3::zeros();
        for i in 0..3 {
            let s_sf = self.sum_sf[i] - self.sum_s * self.sum_f[i] / m;
            let s_ff = self.sum_ff[i] - self.sum_f[i] * self.sum_f[i] / m;
            let g = s_sf / s_ss;
            let rss = (s_ff - g * s_sf).max(0.0);
            let se2 = rss / (m - 2.0) / s_ss;
            fitted[i] = g;
            // Shrunk by significance: g (1 − k se²/g²), zero when |g| < √k se.
            let k = DRIFT_SHRINK;
            used[i] = if g * g > k * se2 {
                g - k * se2 / g
            } else {
                0.0
            };
        }
        if used.iter().chain(fitted.iter()).all(|v| v.is_finite()) {
            self.fitted = fitted;
            self.slope = used;
        }
    }
}
