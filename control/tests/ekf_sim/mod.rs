//! The estimator tests' closed loop on osif-sim's simulated Panda: its true dynamics
//! ([`osif_sim::Plant`]: the default scenario's arm, Franka Hand, armature 0.1 per joint, TCP
//! 0.1034 m along the flange z rotated -π/4; here without model error, friction or contact),
//! the joint PID holding a pose with the FCI torque convention (the "robot" adds the model's
//! gravity once per cycle, held with the command, as `SimHal`'s firmware does), osif-sim's
//! seeded sensor noise ([`osif_sim::SensorChain`]) and an external force at the TCP.
//!
//! Why the plant and sensors rather than `SimHal` itself: these tests prescribe the external
//! force over time (a 30 N/s ramp, a 30 N step, at the TCP along -z) and measure the
//! estimators' lag and rise against it. `SimHal` takes an external force only from a contact
//! (a penetration, not a prescribed force) or added to its torque command, which it rate
//! limits to 1000 N m/s (1 N m per cycle): the 30 N step, 14.2 N m at the elbow at the ready
//! pose, would reach the arm as a 15-cycle ramp and the rise time would measure the rate
//! limiter. The arm underneath is the same.

#![allow(dead_code)]

use nalgebra::Vector6;
use osif_control::ekf::{Ekf, EkfConfig, EkfForm, EkfInput};
use osif_control::joint::{JointConfig, JointPid, JointSetpoint};
use osif_control::observer::{MomentumObserver, MomentumObserverConfig};
use osif_control::wrench::{WrenchConfig, WrenchEstimator};
use osif_hal::JointVector;
use osif_hal::model::PandaModel;
use osif_sim::{
    Environment, EnvironmentKind, GazFriction, Integrator, Plant, Scenario, SensorChain,
    SensorConfig,
};

pub const DT: f64 = 1e-3;
/// Physics steps per control period (the simulator's 0.1 ms).
pub const SUBSTEPS: usize = 10;
pub const SIGMA_Q: f64 = 2e-5;
pub const SIGMA_DQ: f64 = 2e-3;

/// The ready pose.
pub fn ready() -> JointVector {
    osif_hal::panda::ready_q()
}

/// The default scenario: the ready pose, the Franka Hand, no model error.
pub fn scenario() -> Scenario {
    osif_testkit::paths::scenario_from_toml("")
}

/// The model the estimators use (the scenario's nominal one; the plant's true one equals it).
pub fn panda() -> PandaModel {
    scenario().nominal_model().unwrap()
}

/// osif-sim's sensor chain adding Gaussian noise of σ `sigma_q` rad on the positions and
/// `sigma_dq` rad/s on the velocities (no quantisation, no filter), seeded.
pub fn sensors(sigma_q: f64, sigma_dq: f64, seed: u64) -> SensorChain {
    let config = SensorConfig {
        q_noise_std: sigma_q,
        dq_noise_std: sigma_dq,
        ..SensorConfig::IDEAL
    };
    SensorChain::new(config, seed, DT)
}

/// `q`, `dq` as the noisy sensors read them.
pub fn measure(
    sensors: &mut SensorChain,
    q: &JointVector,
    dq: &JointVector,
) -> (JointVector, JointVector) {
    let zero = JointVector::zeros();
    let r = sensors.sample(q, dq, &zero, &zero);
    (r.q, r.dq)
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
/// spec's tuning shows the same deterministic lag and rise without noise). `ekf_cfg`
/// configures the observable form; the paper form uses the same tuning. `pid_cfg` for the PID.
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
    let q0 = ready();
    let mut plant = Plant::new(
        scenario().true_model().unwrap(),
        GazFriction::panda(0.0),
        Environment::new(EnvironmentKind::None),
        Integrator::Rk4,
        DT / SUBSTEPS as f64,
        q0,
    );
    let mut sensors = sensors(noise.0, noise.1, seed);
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
        let (yq, ydq) = measure(&mut sensors, plant.q(), plant.dq());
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
        // The force over the next period (held), at the TCP, along -z; the robot adds its
        // gravity (the FCI convention), both held with the command for the period.
        f_ext = Vector6::new(0.0, 0.0, -force(t + DT), 0.0, 0.0, 0.0);
        let q = *plant.q();
        let j_true = plant
            .model()
            .tcp_jacobian(&plant.model().forward_kinematics(&q));
        let tau = out.tau_cmd + plant.model().gravity_torque(&q) + j_true.transpose() * f_ext;
        plant.advance(&tau, SUBSTEPS).unwrap();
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
