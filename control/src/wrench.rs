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

use nalgebra::{Cholesky, SMatrix, Vector6};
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
}

/// The free-space tare of spec §3: after `settle_steps` (estimator start-up, default 100 =
/// 100 ms) average the whole wrench over `average_steps` (default 100) and subtract it from
/// then on. Until it is done the output is the raw wrench (a decision: the task should not
/// start its contact logic before [`WrenchTare::phase`] is `Done`).
#[derive(Debug, Clone)]
pub struct WrenchTare {
    settle_steps: u32,
    average_steps: u32,
    count: u32,
    sum: Vector6<f64>,
    tare: Vector6<f64>,
}

impl WrenchTare {
    /// Setup. `average_steps` must be at least 1.
    pub fn new(settle_steps: u32, average_steps: u32) -> Result<Self, WrenchConfigError> {
        if average_steps == 0 {
            return Err(WrenchConfigError::NotPositive("average_steps"));
        }
        Ok(Self {
            settle_steps,
            average_steps,
            count: 0,
            sum: Vector6::zeros(),
            tare: Vector6::zeros(),
        })
    }

    /// Restarts the tare (task start). RT-safe.
    pub fn reset(&mut self) {
        self.count = 0;
        self.sum = Vector6::zeros();
        self.tare = Vector6::zeros();
    }

    /// Where the tare is.
    pub fn phase(&self) -> TarePhase {
        if self.count < self.settle_steps {
            TarePhase::Settling
        } else if self.count < self.settle_steps + self.average_steps {
            TarePhase::Averaging
        } else {
            TarePhase::Done
        }
    }

    /// The tare (zero until done), for telemetry.
    pub fn tare(&self) -> &Vector6<f64> {
        &self.tare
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
                        self.tare = self.sum / f64::from(self.average_steps);
                        // Tared from the cycle it completes on: the caller switches its logic
                        // on `phase() == Done` after this call.
                        return wrench - self.tare;
                    }
                }
                *wrench
            }
            TarePhase::Done => wrench - self.tare,
        }
    }
}
