//! The simulated sensor chain: encoders, velocity estimate, joint torque sensors.
//!
//! Per cycle, in this order (the order fixes the random stream, hence determinism):
//! * `q = Δ round((q_true + n_q) / Δ)`, `n_q ~ N(0, σ_q²)`, Δ the encoder step (0: none).
//!   Noise before quantisation: the reading dithers over steps, as a real encoder's does.
//! * `dq = LPF(dq_true + n_dq)`, a first-order low-pass at `dq_filter_hz` (0: off). The
//!   configured σ_dq is the noise *before* the filter.
//! * `tau_J = tau_J_true + n_tau`, `tau_ext_sensor = tau_ext_true + n_tau'` (independent draws).

use osif_hal::{DOF, JointVector};
use rand::RngExt;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Sensor noise and resolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorConfig {
    /// σ of the position noise, rad.
    pub q_noise_std: f64,
    /// Encoder step, rad (0: continuous).
    pub q_resolution: f64,
    /// σ of the velocity noise, rad/s.
    pub dq_noise_std: f64,
    /// Cut-off of the velocity low-pass, Hz (0: no filter).
    pub dq_filter_hz: f64,
    /// σ of the torque-sensor noise, N m.
    pub tau_noise_std: f64,
}

impl SensorConfig {
    /// Perfect sensors.
    pub const IDEAL: Self = Self {
        q_noise_std: 0.0,
        q_resolution: 0.0,
        dq_noise_std: 0.0,
        dq_filter_hz: 0.0,
        tau_noise_std: 0.0,
    };
}

/// What the sensors read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    pub q: JointVector,
    pub dq: JointVector,
    pub tau_j: JointVector,
    pub tau_ext: JointVector,
}

/// The sensor chain with its seeded noise source and filter state. RT-safe after construction.
#[derive(Debug, Clone)]
pub struct SensorChain {
    config: SensorConfig,
    rng: ChaCha8Rng,
    /// Low-pass coefficient per cycle (1: no filter).
    alpha: f64,
    dq_filtered: Option<JointVector>,
}

impl SensorChain {
    /// A sensor chain sampled every `cycle_s` seconds, noise seeded by `seed`.
    pub fn new(config: SensorConfig, seed: u64, cycle_s: f64) -> Self {
        let alpha = if config.dq_filter_hz > 0.0 {
            1.0 - (-2.0 * std::f64::consts::PI * config.dq_filter_hz * cycle_s).exp()
        } else {
            1.0
        };
        Self {
            config,
            rng: ChaCha8Rng::seed_from_u64(seed),
            alpha,
            dq_filtered: None,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    fn noise(&mut self, std: f64) -> JointVector {
        let mut n = JointVector::zeros();
        if std > 0.0 {
            for i in 0..DOF {
                let z: f64 = self.rng.sample(StandardNormal);
                n[i] = std * z;
            }
        }
        n
    }

    /// One reading of the true values. RT-safe.
    pub fn sample(
        &mut self,
        q: &JointVector,
        dq: &JointVector,
        tau_j: &JointVector,
        tau_ext: &JointVector,
    ) -> Reading {
        let c = self.config;
        let mut qm = q + self.noise(c.q_noise_std);
        if c.q_resolution > 0.0 {
            qm = qm.map(|v| (v / c.q_resolution).round() * c.q_resolution);
        }
        let raw = dq + self.noise(c.dq_noise_std);
        let dqm = match self.dq_filtered {
            Some(prev) => prev + (raw - prev) * self.alpha,
            None => raw,
        };
        self.dq_filtered = Some(dqm);
        let tau_j = tau_j + self.noise(c.tau_noise_std);
        let tau_ext = tau_ext + self.noise(c.tau_noise_std);
        Reading {
            q: qm,
            dq: dqm,
            tau_j,
            tau_ext,
        }
    }
}
