//! The task-axis controller (eq. 20 switch, impact and force laws, adaptation, handoff) on a
//! 1-DoF plant: the admittance of eqs. (1)-(2) on z driven by the axis controller, a robot that
//! follows the compliant reference perfectly, a Kelvin-Voigt surface 1 cm below the start, and
//! a force estimate that lags the true force by a first-order 5 ms filter (the EKF's lag, spec
//! §3). These are the conditions of spec §4's 1-DoF study; the full Panda is in
//! `control/tests/tasks_on_sim.rs`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use osif_control::adapt::Mode;
use osif_control::osif::{AxisInput, Handoff, OsifAxis, OsifConfig};

const DT: f64 = 1e-3;
const M: f64 = 10.0;

#[derive(Debug, Clone, Copy)]
struct Run {
    /// Peak true force before the first switch to force mode, N.
    peak_impact: f64,
    /// Peak true force in the first 150 ms after contact, N.
    peak_early: f64,
    /// Peak true force over the run, N.
    peak: f64,
    /// Mode switches.
    switches: u32,
    /// Mean true force over the last 0.5 s, N.
    final_force: f64,
    /// First time the true force stays within 2 % of f_ref, s after contact.
    settling: Option<f64>,
    contact_time: Option<f64>,
}

fn simulate(cfg: OsifConfig, k_e_true: f64, f_ref_imp: f64, f_ref: f64, seconds: f64) -> Run {
    let mut axis = OsifAxis::new(cfg).unwrap();
    axis.start(f_ref_imp, f_ref).unwrap();
    let surface = -0.01;
    let c_env = 2.0 * 0.05 * (k_e_true * 1.0).sqrt(); // light surface damping
    let (mut z, mut zd) = (0.0_f64, 0.0_f64);
    let mut f_est = 0.0;
    let tau_est = 0.005;
    let mut run = Run {
        peak_impact: 0.0,
        peak_early: 0.0,
        peak: 0.0,
        switches: 0,
        final_force: 0.0,
        settling: None,
        contact_time: None,
    };
    let steps = (seconds / DT) as usize;
    let mut last_outside = 0.0;
    let mut tail = (0.0, 0usize);
    for k in 0..steps {
        let t = k as f64 * DT;
        let pen = surface - z;
        let f_true = if pen > 0.0 {
            (k_e_true * pen - c_env * zd).max(0.0)
        } else {
            0.0
        };
        if f_true > 0.0 && run.contact_time.is_none() {
            run.contact_time = Some(t);
        }
        f_est += DT / tau_est * (f_true - f_est);
        let out = axis
            .step(&AxisInput {
                f_hat: f_est,
                z,
                zdot: zd,
            })
            .unwrap();
        // The admittance on z (eq. 1): M z̈ + D (ż - ż_d) + K (z - z_d) = f̂ (semi-implicit).
        let acc = (f_est - out.d_t * (zd - out.zdot_d) - out.k_t * (z - out.z_d)) / M;
        zd += DT * acc;
        z += DT * zd;
        if let Some(tc) = run.contact_time {
            if t - tc <= 0.15 {
                run.peak_early = run.peak_early.max(f_true);
            }
            if (f_true - f_ref).abs() > 0.02 * f_ref {
                last_outside = t - tc;
            }
        }
        run.peak = run.peak.max(f_true);
        if out.mode == Mode::Impact && axis.counters().phase_switches == 0 {
            run.peak_impact = run.peak_impact.max(f_true);
        }
        if t >= seconds - 0.5 {
            tail.0 += f_true;
            tail.1 += 1;
        }
    }
    run.switches = axis.counters().phase_switches;
    run.final_force = tail.0 / tail.1 as f64;
    if run.contact_time.is_some() && last_outside < seconds - 0.6 {
        run.settling = Some(last_outside);
    }
    assert_eq!(axis.mode(), Mode::Force, "ends in force mode: {run:?}");
    run
}

const STIFFNESSES: [f64; 4] = [5e3, 10e3, 30e3, 50e3];

#[test]
fn bumpless_handoff_switches_once_and_lands_at_f_ref_without_overshoot() {
    for k_e in STIFFNESSES {
        for f_imp in [10.0, 20.0] {
            let r = simulate(OsifConfig::default(), k_e, f_imp, 30.0, 6.0);
            println!(
                "bumpless K_e {k_e:>6} f_imp {f_imp}: impact peak {:.2} N, peak {:.2} N, {} switch(es), final {:.3} N, settled {:?} s after contact",
                r.peak_impact, r.peak, r.switches, r.final_force, r.settling
            );
            assert_eq!(r.switches, 1, "K_e {k_e}, f_imp {f_imp}: {r:?}");
            assert!(r.peak <= 30.0 * 1.05, "overshoot: {r:?}");
            assert!(r.peak_impact <= f_imp, "impact limit: {r:?}");
            assert!((r.final_force - 30.0).abs() < 0.3, "settled force: {r:?}");
            assert!(r.settling.is_some(), "settles in the 2 % band: {r:?}");
        }
    }
}

#[test]
fn paper_handoff_is_kept_for_comparison() {
    for k_e in STIFFNESSES {
        for f_imp in [10.0, 20.0] {
            let cfg = OsifConfig {
                handoff: Handoff::Paper,
                ..OsifConfig::default()
            };
            let r = simulate(cfg, k_e, f_imp, 30.0, 6.0);
            println!(
                "paper    K_e {k_e:>6} f_imp {f_imp}: impact peak {:.2} N, peak {:.2} N, {} switch(es), final {:.3} N, settled {:?} s after contact",
                r.peak_impact, r.peak, r.switches, r.final_force, r.settling
            );
            // The paper's form reaches f_ref too, but only after chattering across α_min.
            assert!((r.final_force - 30.0).abs() < 0.3, "{r:?}");
            assert!(r.switches > 1, "{r:?}");
        }
    }
}
