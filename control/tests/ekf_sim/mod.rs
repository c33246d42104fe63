//! A small closed-loop Panda simulation for the estimator tests (the simulator crate is being
//! written in parallel): the PandaModel (armature 0.1 per joint, Franka Hand as a flange
//! payload, TCP 0.1034 m along the flange z, rotated -π/4) integrated with forward dynamics at
//! 0.1 ms substeps, the joint PID holding a pose with the FCI torque convention (the "robot"
//! adds its own, here exact, gravity at every substep), Gaussian sensor noise from a seeded
//! xorshift PRNG, and an external force at the TCP.

#![allow(dead_code)]

use nalgebra::Vector6;
use osif_control::ekf::{Ekf, EkfConfig, EkfForm, EkfInput};
use osif_control::joint::{JointConfig, JointPid, JointSetpoint};
use osif_control::observer::{MomentumObserver, MomentumObserverConfig};
use osif_control::wrench::{WrenchConfig, WrenchEstimator};
use osif_hal::JointVector;
use osif_hal::model::{ModelConfig, PandaModel};

pub const DT: f64 = 1e-3;
pub const SUBSTEPS: usize = 10;
pub const SIGMA_Q: f64 = 2e-5;
pub const SIGMA_DQ: f64 = 2e-3;

/// The ready pose.
pub fn ready() -> JointVector {
    osif_hal::panda::ready_q()
}

pub fn panda() -> PandaModel {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/panda.urdf");
    // The Franka Hand as a fixed body, its TCP (spec §8).
    let hand = osif_hal::panda::hand_inertia();
    let tcp = osif_hal::panda::hand_tcp();
    let cfg = ModelConfig {
        tcp_offset: tcp,
        armature: vec![0.1; 7],
        payload: hand,
        ..ModelConfig::default()
    };
    PandaModel::from_urdf_file(urdf, &cfg).unwrap()
}

/// xorshift64* with Box-Muller normals.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
    spare: Option<f64>,
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            spare: None,
        }
    }

    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.state;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.state = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }

    pub fn normal_vec(&mut self, sigma: f64) -> JointVector {
        JointVector::from_fn(|_, _| sigma * self.normal())
    }
}

/// The true plant.
#[derive(Debug, Clone)]
pub struct Plant {
    pub q: JointVector,
    pub dq: JointVector,
}

impl Plant {
    /// One control period with the command held: `B ddq + C dq + g = tau_cmd + g + J^T f`.
    pub fn advance(&mut self, model: &PandaModel, tau_cmd: &JointVector, f_ext: &Vector6<f64>) {
        let h = DT / SUBSTEPS as f64;
        for _ in 0..SUBSTEPS {
            let kin = model.forward_kinematics(&self.q);
            let j = model.tcp_jacobian(&kin);
            let tau = tau_cmd + model.gravity_torque(&self.q) + j.transpose() * f_ext;
            let ddq = model.forward_dynamics(&self.q, &self.dq, &tau).unwrap();
            self.dq += ddq * h;
            self.q += self.dq * h;
        }
    }
}

/// One logged cycle.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    pub t: f64,
    /// True contact force along -z (N, >= 0 pressing down).
    pub f_true: f64,
    /// Contact force estimates `-f_ext_hat.z`: observable EKF, paper EKF, momentum observer.
    pub f_ekf: f64,
    pub f_paper: f64,
    pub f_obs: f64,
    /// EKF NIS average and health.
    pub nis_avg: f64,
    pub healthy: bool,
    /// Bit mask of joints whose integral is at the clamp.
    pub clamped: u8,
}

/// Runs the closed loop for `steps` cycles with the contact force `force(t)` (N along -z) and
/// returns the log. `noise` is the sensor noise actually added, (σ_q rad, σ_dq rad/s); the
/// estimators are tuned by `ekf_cfg` (its σ's need not match: a noise-free run with the
/// spec's tuning shows the same deterministic lag and rise without noise). `ekf_cfg` configures the observable form; the paper form uses the same
/// tuning. `pid_cfg` for the PID.
pub fn run(
    steps: usize,
    seed: u64,
    noise: (f64, f64),
    force: impl Fn(f64) -> f64,
    ekf_cfg: EkfConfig,
    pid_cfg: JointConfig,
    k_o: f64,
) -> Vec<Sample> {
    let model = panda();
    let mut rng = Rng::new(seed);
    let q0 = ready();
    let mut plant = Plant {
        q: q0,
        dq: JointVector::zeros(),
    };
    let mut ekf = Ekf::new(ekf_cfg, &q0).unwrap();
    let mut paper = Ekf::new(
        EkfConfig {
            form: EkfForm::Paper,
            ..ekf_cfg
        },
        &q0,
    )
    .unwrap();
    let mut obs = MomentumObserver::new(
        MomentumObserverConfig {
            k_o: JointVector::from_element(k_o),
            dt: DT,
        },
        &model,
        &q0,
        &JointVector::zeros(),
    )
    .unwrap();
    let mut pid = JointPid::new(pid_cfg).unwrap();
    let mut wrench = WrenchEstimator::new(WrenchConfig::default()).unwrap();
    let mut sp = JointSetpoint {
        q_d: q0,
        dq_d: JointVector::zeros(),
        int_q_d: JointVector::zeros(),
    };
    let mut prev_sp = sp;
    let mut u_prev = JointVector::zeros();
    let mut tau_m_prev = JointVector::zeros();
    let mut log = Vec::with_capacity(steps);
    let mut f_ext = Vector6::<f64>::zeros();
    for k in 0..steps {
        let t = k as f64 * DT;
        let yq = plant.q + rng.normal_vec(noise.0);
        let ydq = plant.dq + rng.normal_vec(noise.1);
        let kin = model.forward_kinematics(&yq);
        let jac = model.tcp_jacobian(&kin);
        let mut sample = Sample {
            t,
            f_true: -f_ext[2],
            f_ekf: 0.0,
            f_paper: 0.0,
            f_obs: 0.0,
            nis_avg: 0.0,
            healthy: true,
            clamped: 0,
        };
        if k == 0 {
            ekf.reset(&yq, &ydq, &JointVector::zeros());
            obs.reset(&model, &yq, &ydq);
        } else {
            let input = EkfInput {
                q: yq,
                dq: ydq,
                tau_pid: u_prev,
                jacobian: jac,
                q_d: prev_sp.q_d,
                dq_d: prev_sp.dq_d,
                int_q_d: prev_sp.int_q_d,
            };
            let e = *ekf.step(&model, &input).unwrap();
            let ep = *paper.step(&model, &input).unwrap();
            let r = *obs.step(&model, &yq, &ydq, &tau_m_prev).unwrap();
            sample.f_ekf = -wrench.step(&jac, &e.tau_ext).unwrap().wrench[2];
            sample.f_paper = -wrench.step(&jac, &ep.tau_ext).unwrap().wrench[2];
            sample.f_obs = -wrench.step(&jac, &r).unwrap().wrench[2];
            sample.nis_avg = e.nis_average;
            sample.healthy = e.healthy;
        }
        // The PID holds the pose; ∫q_d accumulates for the paper form.
        sp.int_q_d += sp.q_d * DT;
        let comp = model.coriolis_torque(&yq, &ydq);
        let out = *pid.step(&sp, &yq, &ydq, &comp).unwrap();
        for i in 0..7 {
            let lim = pid_cfg.integral_limit[i] / pid_cfg.ki[i];
            if pid.integral()[i].abs() >= lim * (1.0 - 1e-12) {
                sample.clamped |= 1 << i;
            }
        }
        if k == 0 {
            // The paper form's ∫q starts at the controller's own ∫q (after this PID step).
            paper.reset(&yq, &ydq, &(sp.int_q_d - pid.integral()));
        }
        u_prev = out.tau_pid;
        tau_m_prev = out.tau_cmd + model.gravity_torque(&yq);
        prev_sp = sp;
        log.push(sample);
        // The force over the next period (held), at the TCP, along -z.
        f_ext = Vector6::new(0.0, 0.0, -force(t + DT), 0.0, 0.0, 0.0);
        plant.advance(&model, &out.tau_cmd, &f_ext);
    }
    log
}

/// First time after `t0` at which `f` crosses `level` upwards, linearly interpolated.
pub fn crossing(log: &[Sample], t0: f64, level: f64, f: impl Fn(&Sample) -> f64) -> Option<f64> {
    let mut prev: Option<&Sample> = None;
    for s in log.iter().filter(|s| s.t >= t0) {
        if let Some(p) = prev {
            let (a, b) = (f(p), f(s));
            if a < level && b >= level {
                return Some(p.t + (level - a) / (b - a) * (s.t - p.t));
            }
        }
        prev = Some(s);
    }
    None
}

/// Mean and RMS deviation of `f` over `[t0, t1)`.
pub fn mean_rms(log: &[Sample], t0: f64, t1: f64, f: impl Fn(&Sample) -> f64) -> (f64, f64) {
    let v: Vec<f64> = log
        .iter()
        .filter(|s| s.t >= t0 && s.t < t1)
        .map(f)
        .collect();
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let rms = (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n).sqrt();
    (mean, rms)
}
