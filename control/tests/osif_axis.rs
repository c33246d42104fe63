//! The task-axis controller (eq. 20 switch, impact and force laws, adaptation, handoff) on a
//! 1-DoF plant: the admittance of eqs. (1)-(2) on z driven by the axis controller, a robot that
//! follows the compliant reference perfectly, a Kelvin-Voigt surface 1 cm below the start, and
//! a force estimate that lags the true force by a first-order 5 ms filter (the EKF's lag, spec
//! §3). These are the conditions of spec §4's 1-DoF study; the full Panda is in
//! `control/tests/tasks_on_sim.rs`.
//!
//! The second plant ([`simulate_panda_like`]) adds what the simulated Panda shows and spec §4's
//! study leaves out: the robot follows the compliant reference through the inner loop's finite
//! stiffness (4.8 kN/m on z at the ready pose: 7 mm behind the reference at 33 N) that converges
//! only slowly (K_pc = 0.25 1/s), and the estimate carries 0.37 N RMS of noise.

use osif_control::adapt::Mode;
use osif_control::force::SdreParams;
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

/// A deterministic standard normal sequence (xorshift64* + Box-Muller), no dependency.
struct Gauss(u64);

impl Gauss {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d);
        ((v >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn next(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[derive(Debug, Clone, Copy)]
struct PandaLike {
    switches: u32,
    /// Mean |f - f_ref| over [2.5 s, 3.5 s] after the first switch (the last second of a 2 s
    /// hold that starts ~1 s after the switch), N.
    ss_error: f64,
    /// Peak true force after the first switch, N.
    peak: f64,
    exit_force: f64,
}

/// The admittance driven by the axis, a robot that lags the compliant reference through the
/// inner loop (`x_r = y + f/K_r`, `ẏ = ż_c + K_pc (z_c - x_r)`, eq. 4), the surface 1 cm
/// below, and an estimate = true force through a 5 ms lag plus white noise (`sigma`, N).
fn simulate_panda_like(cfg: OsifConfig, k_e: f64, sigma: f64, seed: u64) -> PandaLike {
    simulate_panda_like_at(cfg, k_e, sigma, seed, 30.0)
}

/// [`simulate_panda_like`] with the force reference `f_ref` (the impact limit 10 N).
fn simulate_panda_like_at(
    cfg: OsifConfig,
    k_e: f64,
    sigma: f64,
    seed: u64,
    f_ref: f64,
) -> PandaLike {
    let (k_r, k_pc) = (4800.0, 0.25);
    let mut axis = OsifAxis::new(cfg).unwrap();
    axis.start(10.0, f_ref).unwrap();
    let surface = -0.01;
    let (mut z, mut zd, mut y) = (0.0_f64, 0.0_f64, 0.0_f64);
    let mut x_r: f64;
    let (mut f_lag, mut noise) = (0.0, Gauss(seed));
    let mut first_switch = None;
    let (mut err, mut n, mut peak) = (0.0, 0usize, 0.0_f64);
    for k in 0..8000 {
        let t = k as f64 * DT;
        // Quasi-static contact: robot and surface springs in series with the inner loop.
        let free = y;
        let f_true = if free < surface {
            k_e * k_r / (k_e + k_r) * (surface - free)
        } else {
            0.0
        };
        x_r = y + f_true / k_r;
        f_lag += DT / 0.005 * (f_true - f_lag);
        let f_hat = f_lag + sigma * noise.next();
        let out = axis.step(&AxisInput { f_hat, z, zdot: zd }).unwrap();
        let acc = (f_hat - out.d_t * (zd - out.zdot_d) - out.k_t * (z - out.z_d)) / M;
        zd += DT * acc;
        z += DT * zd;
        y += DT * (zd + k_pc * (z - x_r));
        if first_switch.is_none() && out.mode == Mode::Force {
            first_switch = Some(t);
        }
        if let Some(ts) = first_switch {
            peak = peak.max(f_true);
            if (2.5..3.5).contains(&(t - ts)) {
                err += (f_true - f_ref).abs();
                n += 1;
            }
        }
    }
    PandaLike {
        switches: axis.counters().phase_switches,
        ss_error: err / n.max(1) as f64,
        peak,
        exit_force: axis.exit_force(),
    }
}

#[test]
fn force_law_rejects_the_inner_loop_creep_and_the_exit_band_stops_noise_chatter() {
    for k_e in STIFFNESSES {
        for seed in [1, 2, 3] {
            let r = simulate_panda_like(OsifConfig::default(), k_e, 0.37, seed);
            println!("panda-like K_e {k_e:>6} seed {seed}: {r:?}");
            // The experiment goals (lab/EXPERIMENTS.md): ≤ 0.3 N steady-state error, ≤ 5 %
            // overshoot, one switch. (With the reference-only position term: ~1 N; with the α
            // hysteresis alone: 2-5 switches.)
            assert!(r.ss_error <= 0.3, "K_e {k_e} seed {seed}: {r:?}");
            assert!(r.peak <= 30.0 * 1.05, "K_e {k_e} seed {seed}: {r:?}");
            assert_eq!(r.switches, 1, "K_e {k_e} seed {seed}: {r:?}");
            // The exit force is sized from the measured noise: 4 σ above zero.
            assert!((r.exit_force - 4.0 * 0.37).abs() < 0.15, "exit band: {r:?}");
        }
    }
}

#[test]
fn the_exit_band_is_capped_so_a_lost_contact_always_leaves_force_mode() {
    let mut axis = OsifAxis::new(OsifConfig::default()).unwrap();
    axis.start(10.0, 30.0).unwrap();
    let mut noise = Gauss(7);
    // A very noisy estimate in free space (3 N RMS) for the first approach ...
    for _ in 0..1000 {
        let f_hat = 3.0 * noise.next();
        axis.step(&AxisInput {
            f_hat: f_hat.clamp(-4.0, 4.0),
            z: 0.0,
            zdot: -0.004,
        })
        .unwrap();
    }
    let f_switch = axis.switching_force();
    assert!((axis.exit_force() - 0.5 * f_switch).abs() < 1e-12);
    // ... then a contact and its loss: force mode is left once the force is gone.
    let mut left = false;
    for k in 0..400 {
        let f_hat = if k < 100 { 8.0 } else { 0.0 };
        let out = axis
            .step(&AxisInput {
                f_hat,
                z: -0.001,
                zdot: 0.0,
            })
            .unwrap();
        if k >= 100 && out.mode == Mode::Impact {
            left = true;
        }
    }
    assert!(left, "force mode kept after the contact was lost");
    assert_eq!(axis.counters().phase_switches, 2);
}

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
                sdre: SdreParams {
                    handoff: Handoff::Paper,
                    ..SdreParams::default()
                },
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

/// Rule 9 (`control/src/osif.rs`): the impact-dominated task of the sweep, f_ref 6 N (in the
/// middle of eq. 52's ramp) with twice the estimate noise (0.74 N RMS, the sweep's worst
/// plant). With K_t scheduled on α(f̂) the force law had no gain below the switching force
/// and a noise-rectifying one above it: on the simulated Panda 61-77 switches and a timeout,
/// on this plant 17 switches and 0.88 N error (K_e 5 kN/m, seed 1).
#[test]
fn an_impact_dominated_task_on_a_noisy_estimate_switches_once_and_settles() {
    for k_e in STIFFNESSES {
        for seed in [1, 2, 3] {
            let r = simulate_panda_like_at(OsifConfig::default(), k_e, 0.74, seed, 6.0);
            println!("panda-like f_ref 6 N, K_e {k_e:>6} seed {seed}: {r:?}");
            assert_eq!(r.switches, 1, "K_e {k_e} seed {seed}: {r:?}");
            assert!(r.ss_error <= 0.3, "K_e {k_e} seed {seed}: {r:?}");
            assert!(r.peak <= 10.0, "the impact limit: {r:?}");
        }
    }
}

/// The axis in force mode after a contact at `f_contact` for 0.3 s (past the impact
/// transient), the first approach's noise measured on a quiet estimate (exit band 0.98 N).
fn in_force_mode(f_ref: f64, f_contact: f64) -> OsifAxis {
    let mut axis = OsifAxis::new(OsifConfig::default()).unwrap();
    axis.start(10.0, f_ref).unwrap();
    let mut noise = Gauss(3);
    for _ in 0..1000 {
        let f_hat = 0.1 * noise.next();
        axis.step(&AxisInput {
            f_hat,
            z: 0.0,
            zdot: -0.004,
        })
        .unwrap();
    }
    for _ in 0..300 {
        let out = axis
            .step(&AxisInput {
                f_hat: f_contact,
                z: -0.001,
                zdot: 0.0,
            })
            .unwrap();
        assert_eq!(out.mode, Mode::Force);
    }
    axis
}

/// Rules 9 and 10: a force that sags below the switching force but stays in contact (above
/// the exit band, the position still) is pushed back up by the force integral (with α(f̂)
/// scheduling K_t was 0 there and the push was held for ever); the same force while the
/// reference travels into the surface (a sliding part) does not raise the push, nor does an
/// estimate that reads zero force while the loss is confirmed (10 ms, then force mode is
/// left).
#[test]
fn a_sagging_force_is_restored_and_a_lost_contact_does_not_wind_the_push_up() {
    let f_switch = OsifAxis::new(OsifConfig::default())
        .unwrap()
        .switching_force();
    // Sagging: 3.5 N (below f_switch 4.92 N, above the band) at the same position.
    let mut axis = in_force_mode(6.0, 6.0);
    assert!(3.5 < f_switch && 3.5 > axis.exit_force());
    let mut pushes = Vec::new();
    for _ in 0..500 {
        let out = axis
            .step(&AxisInput {
                f_hat: 3.5,
                z: -0.001,
                zdot: 0.0,
            })
            .unwrap();
        assert_eq!(out.mode, Mode::Force);
        pushes.push(out.push);
    }
    let rise = pushes[499] - pushes[0];
    println!("sagging at 3.5 N for 0.5 s: the push rose by {rise:.3} N");
    assert!(rise > 1.0, "the push is held on a sagging force: +{rise} N");
    // Sliding: the same 3.5 N while the reference travels into the surface at 30 mm/s (faster
    // than the approach speed: travel without force).
    let mut axis = in_force_mode(6.0, 6.0);
    let mut last = f64::NAN;
    for k in 0..100 {
        let out = axis
            .step(&AxisInput {
                f_hat: 3.5,
                z: -0.001 - 0.03e-3 * f64::from(k),
                zdot: -0.03,
            })
            .unwrap();
        assert_eq!(out.mode, Mode::Force);
        if last.is_finite() {
            assert!(
                out.push <= last + 1e-12,
                "push raised while sliding: {out:?}"
            );
        }
        last = out.push;
    }
    // Lost: the estimate at 0.2 N (inside the band).
    let mut axis = in_force_mode(30.0, 30.0);
    let mut last = f64::NAN;
    let mut left_at = None;
    for k in 0..20 {
        let out = axis
            .step(&AxisInput {
                f_hat: 0.2,
                z: -0.001,
                zdot: 0.0,
            })
            .unwrap();
        if out.mode == Mode::Impact {
            left_at.get_or_insert(k);
            continue;
        }
        if last.is_finite() {
            assert!(out.push <= last + 1e-12, "push raised while lost: {out:?}");
        }
        last = out.push;
    }
    // Confirmed after 10 ms of loss (rule 8 after the impact transient).
    assert!(
        left_at.is_some_and(|k| (9..=11).contains(&k)),
        "left force mode at cycle {left_at:?}"
    );
}
