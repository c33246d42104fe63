//! Baselines beside the EKF (spec §3): De Luca's generalized-momentum observer and the
//! `sensor` passthrough. Neither is in the paper.
//!
//! ## Momentum observer (`estimator = "observer"`)
//! `r = K_o (p(t) - ∫(tau_m + C^T dq - g + r) dt - p(0))`, `p = B(q) dq`, where `tau_m` is the
//! torque the motors actually apply *net of the friction they overcome*: for an FCI-convention
//! HAL (the robot adds its own g and friction compensation) that is `tau_cmd + g(q)`, for a
//! full-torque HAL `tau_cmd - tau_f(dq)`. `r` converges to `tau_ext` as a first-order filter of
//! bandwidth `K_o` (default 100 1/s per joint).
//!
//! **`C^T dq` without a Coriolis matrix** (a decision): with a Christoffel-consistent C,
//! `Ḃ = C + C^T`, so `C^T dq = Ḃ dq - C dq`. `C dq` is one RNEA
//! ([`PandaModel::coriolis_torque`]); `Ḃ dq` is the directional derivative of B along dq,
//! taken by a central difference `Ḃ dq = (B(q + h u) - B(q - h u)) dq |dq| / (2h)` with
//! `u = dq/|dq|` and `h = 1e-6` rad: truncation O(h²) ~ 1e-12, round-off ~1e-16/h ~ 1e-10
//! relative. It costs two CRBAs (~0.4 µs each) instead of building C (O(N³)) and it is exact
//! for whatever B the model has (armature, payload). Unlike a difference of B over time it
//! does not pick up measurement noise on q.
//!
//! **Discretisation** (a decision): rectangle rule with the integrand of the previous sample,
//! `I_k = I_{k-1} + dt (tau_m,k-1 + C^T dq_{k-1} - g_{k-1} + r_{k-1})`,
//! `r_k = K_o (B(q_k) dq_k - I_k - p(0))`; `tau_m,k-1` is the torque applied over the previous
//! cycle, as for the EKF. Stable for `K_o dt < 2` (default 0.1).

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use osif_hal::JointVector;
use osif_hal::model::PandaModel;

/// Momentum-observer parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MomentumObserverConfig {
    /// Observer gain K_o per joint, 1/s. Default 100 (spec §3).
    pub k_o: JointVector,
    /// Sample time, s.
    pub dt: f64,
}

impl Default for MomentumObserverConfig {
    fn default() -> Self {
        Self {
            k_o: JointVector::from_element(100.0),
            dt: 1e-3,
        }
    }
}

/// Why a [`MomentumObserverConfig`] was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ObserverConfigError {
    /// A parameter is NaN or infinite.
    #[error("NonFinite: observer parameter {0} is not finite")]
    NonFinite(&'static str),
    /// A parameter must be > 0.
    #[error("NotPositive: observer parameter {0} must be > 0")]
    NotPositive(&'static str),
    /// `K_o dt >= 2`: the discrete observer would be unstable.
    #[error("Unstable: K_o dt = {0} must be < 2")]
    Unstable(f64),
}

/// Why an observer step failed (the last good residual is held; state unchanged).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ObserverStepError {
    /// An input was NaN or infinite.
    #[error("NonFiniteInput: observer input is not finite")]
    NonFiniteInput,
    /// The result was not finite.
    #[error("NonFiniteResult: observer result is not finite")]
    NonFiniteResult,
}

/// Central-difference step of the directional derivative of B, rad.
const FD_STEP: f64 = 1e-6;

/// `C(q,dq)^T dq = Ḃ dq - C dq` (see the module docs). RT-safe.
pub fn coriolis_transpose_times_dq(
    model: &PandaModel,
    q: &JointVector,
    dq: &JointVector,
) -> JointVector {
    let speed = dq.norm();
    let c_dq = model.coriolis_torque(q, dq);
    if speed == 0.0 || !speed.is_finite() {
        return -c_dq;
    }
    let u = dq / speed;
    let bp = model.mass_matrix(&(q + u * FD_STEP));
    let bm = model.mass_matrix(&(q - u * FD_STEP));
    let bdot_dq = (bp - bm) * dq * (speed / (2.0 * FD_STEP));
    bdot_dq - c_dq
}

/// De Luca's momentum observer.
#[derive(Debug, Clone)]
pub struct MomentumObserver {
    cfg: MomentumObserverConfig,
    integral: JointVector,
    p0: JointVector,
    /// `C^T dq - g` at the previous sample.
    beta_prev: JointVector,
    r: JointVector,
}

impl MomentumObserver {
    /// Validates the parameters and starts at `q0`, `dq0` with `r = 0`. Setup.
    pub fn new(
        cfg: MomentumObserverConfig,
        model: &PandaModel,
        q0: &JointVector,
        dq0: &JointVector,
    ) -> Result<Self, ObserverConfigError> {
        if !cfg.dt.is_finite() {
            return Err(ObserverConfigError::NonFinite("dt"));
        }
        if cfg.dt <= 0.0 {
            return Err(ObserverConfigError::NotPositive("dt"));
        }
        for k in cfg.k_o.iter() {
            if !k.is_finite() {
                return Err(ObserverConfigError::NonFinite("k_o"));
            }
            if *k <= 0.0 {
                return Err(ObserverConfigError::NotPositive("k_o"));
            }
            if k * cfg.dt >= 2.0 {
                return Err(ObserverConfigError::Unstable(k * cfg.dt));
            }
        }
        if q0.iter().chain(dq0.iter()).any(|v| !v.is_finite()) {
            return Err(ObserverConfigError::NonFinite("initial state"));
        }
        let mut o = Self {
            cfg,
            integral: JointVector::zeros(),
            p0: JointVector::zeros(),
            beta_prev: JointVector::zeros(),
            r: JointVector::zeros(),
        };
        o.reset(model, q0, dq0);
        Ok(o)
    }

    /// Restarts at a measured state with `r = 0`. RT-safe.
    pub fn reset(&mut self, model: &PandaModel, q: &JointVector, dq: &JointVector) {
        self.integral = JointVector::zeros();
        self.p0 = model.mass_matrix(q) * dq;
        self.beta_prev = coriolis_transpose_times_dq(model, q, dq) - model.gravity_torque(q);
        self.r = JointVector::zeros();
    }

    /// The residual `r ≈ tau_ext` (last good).
    pub fn residual(&self) -> &JointVector {
        &self.r
    }

    /// One observer step with the measurement at this cycle and the motor torque (net of
    /// friction, see the module docs) applied over the previous cycle. RT-safe.
    pub fn step(
        &mut self,
        model: &PandaModel,
        q: &JointVector,
        dq: &JointVector,
        tau_m_prev: &JointVector,
    ) -> Result<&JointVector, ObserverStepError> {
        if q.iter()
            .chain(dq.iter())
            .chain(tau_m_prev.iter())
            .any(|v| !v.is_finite())
        {
            return Err(ObserverStepError::NonFiniteInput);
        }
        let integral = self.integral + (tau_m_prev + self.beta_prev + self.r) * self.cfg.dt;
        let p = model.mass_matrix(q) * dq;
        let r = self.cfg.k_o.component_mul(&(p - integral - self.p0));
        let beta = coriolis_transpose_times_dq(model, q, dq) - model.gravity_torque(q);
        if r.iter()
            .chain(integral.iter())
            .chain(beta.iter())
            .any(|v| !v.is_finite())
        {
            return Err(ObserverStepError::NonFiniteResult);
        }
        self.integral = integral;
        self.r = r;
        self.beta_prev = beta;
        Ok(&self.r)
    }
}

/// Why a sensor sample was refused (the last good one is held).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SensorStepError {
    /// The measured external torque had a NaN or infinite entry.
    #[error("NonFiniteInput: sensor torque is not finite")]
    NonFiniteInput,
}

/// `estimator = "sensor"`: the HAL's measured external torque
/// ([`osif_hal::JointState::tau_ext_sensor`]), passed through with a finite check.
#[derive(Debug, Clone, Default)]
pub struct SensorPassthrough {
    last: JointVector,
}

impl SensorPassthrough {
    /// Setup.
    pub fn new() -> Self {
        Self::default()
    }

    /// The last good sample.
    pub fn tau_ext(&self) -> &JointVector {
        &self.last
    }

    /// Takes this cycle's sensor sample. RT-safe.
    pub fn step(&mut self, tau_ext_sensor: &JointVector) -> Result<&JointVector, SensorStepError> {
        if tau_ext_sensor.iter().any(|v| !v.is_finite()) {
            return Err(SensorStepError::NonFiniteInput);
        }
        self.last = *tau_ext_sensor;
        Ok(&self.last)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SMatrix;
    use osif_hal::DOF;
    use osif_hal::model::ModelConfig;

    /// C(q,dq) from the Christoffel symbols of B, by finite differences of B (test only).
    fn christoffel_c(model: &PandaModel, q: &JointVector, dq: &JointVector) -> SMatrix<f64, 7, 7> {
        let h = 1e-6;
        let mut db = [SMatrix::<f64, 7, 7>::zeros(); DOF];
        for k in 0..DOF {
            let mut e = JointVector::zeros();
            e[k] = h;
            db[k] = (model.mass_matrix(&(q + e)) - model.mass_matrix(&(q - e))) / (2.0 * h);
        }
        let mut c = SMatrix::<f64, 7, 7>::zeros();
        for i in 0..DOF {
            for j in 0..DOF {
                for k in 0..DOF {
                    c[(i, j)] += 0.5 * (db[k][(i, j)] + db[j][(i, k)] - db[i][(j, k)]) * dq[k];
                }
            }
        }
        c
    }

    #[test]
    #[allow(
        clippy::disallowed_macros,
        reason = "test setup: the model config holds a Vec"
    )]
    fn coriolis_transpose_matches_the_christoffel_matrix() {
        let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/panda.urdf");
        let cfg = ModelConfig {
            armature: vec![0.1; 7],
            ..ModelConfig::default()
        };
        let model = PandaModel::from_urdf_file(urdf, &cfg).unwrap();
        let q = JointVector::from_column_slice(&[0.3, -0.6, 0.2, -2.1, 0.4, 1.7, 0.9]);
        let dq = JointVector::from_column_slice(&[0.5, -0.4, 0.8, 0.3, -1.1, 0.9, 1.5]);
        let c = christoffel_c(&model, &q, &dq);
        let c_dq = model.coriolis_torque(&q, &dq);
        assert!(
            (c * dq - c_dq).norm() < 1e-6 * (1.0 + c_dq.norm()),
            "C dq vs RNEA"
        );
        let ours = coriolis_transpose_times_dq(&model, &q, &dq);
        let want = c.transpose() * dq;
        assert!(
            (ours - want).norm() < 1e-6 * (1.0 + want.norm()),
            "{ours} vs {want}"
        );
    }
}
