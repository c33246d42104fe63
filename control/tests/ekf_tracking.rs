//! The EKF (both forms) and the momentum observer against ground truth on a simulated Panda
//! holding the ready pose: free space, a 30 N/s force ramp, release, a 30 N step, all at the
//! TCP along -z. Prints the lag at the switching force (4.92 N), the 90 % rise time of the
//! step and the free-space noise beside the spec's figures
//! (`cargo test -p osif-control --test ekf_tracking -- --nocapture`).

mod ekf_sim;

use ekf_sim::{DT, SIGMA_DQ, SIGMA_Q, Sample, crossing, mean_rms, run};
use osif_control::ekf::EkfConfig;
use osif_control::joint::JointConfig;
use std::sync::OnceLock;

const RAMP_START: f64 = 0.6;
const RAMP_RATE: f64 = 30.0;
const RELEASE: f64 = 2.2;
const STEP: f64 = 2.7;
const END: f64 = 3.3;
const F: f64 = 30.0;
const F_SWITCH: f64 = 4.92;

/// Contact force (N along -z) in effect over the period starting at `t` is `profile(t + dt/2)`.
fn profile(t: f64) -> f64 {
    if t < RAMP_START {
        0.0
    } else if t < RELEASE {
        (RAMP_RATE * (t - RAMP_START)).min(F)
    } else if t < STEP {
        0.0
    } else {
        F
    }
}

/// The run with the spec's sensor noise (`noisy`) or without any (the estimators keep the
/// spec's tuning: same gains, so the same deterministic lag and rise, free of noise).
fn log(noisy: bool) -> &'static [Sample] {
    static NOISY: OnceLock<Vec<Sample>> = OnceLock::new();
    static CLEAN: OnceLock<Vec<Sample>> = OnceLock::new();
    let cell = if noisy { &NOISY } else { &CLEAN };
    cell.get_or_init(|| simulate(noisy, SIGMA_DQ))
}

/// One closed-loop run; the EKF tuned for σ_q = 2e-5 and `sigma_dq`, the sensor noise that
/// (`noisy`) or none.
fn simulate(noisy: bool, sigma_dq: f64) -> Vec<Sample> {
    let steps = (END / DT).round() as usize;
    let noise = if noisy {
        (SIGMA_Q, sigma_dq)
    } else {
        (0.0, 0.0)
    };
    // Sample k applies the force over [t_k, t_k + dt]; `run` asks for force(t + dt), so
    // shift by half a period to sample the profile at the period's midpoint.
    run(
        steps,
        7,
        noise,
        |t| profile(t - 0.5 * DT),
        EkfConfig {
            sigma_dq,
            ..EkfConfig::default()
        },
        JointConfig::default(),
        100.0,
    )
}

/// The figures of one estimator. Lag and rise are taken on the noise-free run (the crossing of
/// a slow ramp by a signal with 0.35 N of noise is decided by the noise: up to 20 ms early);
/// the noisy run gives the noise, the held forces and a second lag, `(f_true - f_est) / slope`
/// averaged over the ramp while the true force is within 2 N of the switching force (a steady
/// ramp lag is constant), and the noisy rise time.
#[derive(Debug, Clone, Copy)]
struct Figures {
    lag_ms: f64,
    lag_noisy_ms: f64,
    rise_ms: f64,
    rise_noisy_ms: f64,
    noise_rms: f64,
    bias: f64,
    ramp_hold: f64,
    step_hold: f64,
}

fn figures(f: impl Fn(&Sample) -> f64 + Copy) -> Figures {
    figures_of(log(false), log(true), f)
}

fn figures_of(clean: &[Sample], log: &[Sample], f: impl Fn(&Sample) -> f64 + Copy) -> Figures {
    let (bias, noise_rms) = mean_rms(log, 0.2, RAMP_START, f);
    let t_true = RAMP_START + F_SWITCH / RAMP_RATE;
    let lag_ms = (crossing(clean, RAMP_START, F_SWITCH, f).unwrap() - t_true) * 1e3;
    let rise_ms = (crossing(clean, STEP, 0.9 * F, f).unwrap() - STEP) * 1e3;
    let rise_noisy_ms = (crossing(log, STEP, 0.9 * F, f).unwrap() - STEP) * 1e3;
    let t0 = t_true - 2.0 / RAMP_RATE;
    let t1 = t_true + 2.0 / RAMP_RATE;
    let (err, _) = mean_rms(log, t0, t1, |s| profile(s.t - 0.5 * DT) - f(s));
    let lag_noisy_ms = err / RAMP_RATE * 1e3;
    let (ramp_hold, _) = mean_rms(log, RELEASE - 0.3, RELEASE, f);
    let (step_hold, _) = mean_rms(log, END - 0.3, END, f);
    Figures {
        lag_ms,
        lag_noisy_ms,
        rise_ms,
        rise_noisy_ms,
        noise_rms,
        bias,
        ramp_hold,
        step_hold,
    }
}

fn print(name: &str, f: &Figures, spec: &str) {
    println!(
        "{name:>22}: lag at {F_SWITCH} N {:5.2} ms (noisy {:5.2}) | 90 % rise ({F} N step) {:5.2} \
         ms (noisy {:5.2}) | free-space noise {:.3} N RMS (bias {:+.3} N) | held {:.3} N / {:.3} N \
         [spec: {spec}]",
        f.lag_ms,
        f.lag_noisy_ms,
        f.rise_ms,
        f.rise_noisy_ms,
        f.noise_rms,
        f.bias,
        f.ramp_hold,
        f.step_hold
    );
}

#[test]
fn ekf_tracks_a_force_ramp_and_step_at_the_tcp_and_reports_its_figures() {
    let ekf = figures(|s| s.f_ekf);
    let paper = figures(|s| s.f_paper);
    let obs = figures(|s| s.f_obs);
    print("EKF observable (21)", &ekf, "5.1 ms, 9.5 ms, 0.35 N");
    print(
        "EKF paper (28)",
        &paper,
        "agrees with the default within 0.01 N, 0.1 ms",
    );
    print("momentum obs. K_o=100", &obs, "lag 9.3 ms, 0.47 N");
    let log = log(true);
    let nis_free = log
        .iter()
        .filter(|s| s.t > 0.2 && s.t < RAMP_START)
        .map(|s| s.nis_avg)
        .fold(0.0, f64::max);
    let nis_all = log.iter().skip(200).map(|s| s.nis_avg).fold(0.0, f64::max);
    let clamped = log.iter().fold(0u8, |m, s| m | s.clamped);
    println!(
        "NIS average: max {nis_free:.1} in free space, {nis_all:.1} overall; integral clamp \
         mask {clamped:#09b}"
    );
    for (name, f) in [("ekf", ekf), ("observer", obs)] {
        // Sign and steady state: the plant is the model, so the held force is exact up to noise.
        assert!(f.step_hold > 0.0, "{name}: pressing down reads positive");
        assert!(
            (f.step_hold - F).abs() < 0.3,
            "{name}: step held at {}",
            f.step_hold
        );
        assert!(
            (f.ramp_hold - F).abs() < 0.3,
            "{name}: ramp held at {}",
            f.ramp_hold
        );
        assert!(f.bias.abs() < 0.2, "{name}: free-space bias {}", f.bias);
        assert!(
            f.lag_ms > 0.0 && f.lag_ms < 20.0,
            "{name}: lag {} ms",
            f.lag_ms
        );
        assert!(
            (f.lag_noisy_ms - f.lag_ms).abs() < 3.0,
            "{name}: noisy lag {} ms",
            f.lag_noisy_ms
        );
        assert!(
            f.rise_ms > 0.0 && f.rise_ms < 40.0,
            "{name}: rise {} ms",
            f.rise_ms
        );
        assert!(f.noise_rms < 1.0, "{name}: noise {} N", f.noise_rms);
    }
    assert!(
        log.iter().skip(200).all(|s| s.healthy),
        "the EKF stays healthy"
    );
}

#[test]
fn paper_form_agrees_with_the_observable_form_at_the_recommended_tuning() {
    let max_diff = log(true)
        .iter()
        .skip(1)
        .map(|s| (s.f_ekf - s.f_paper).abs())
        .fold(0.0, f64::max);
    let ekf = figures(|s| s.f_ekf);
    let paper = figures(|s| s.f_paper);
    let clean_diff = log(false)
        .iter()
        .skip(1)
        .map(|s| (s.f_ekf - s.f_paper).abs())
        .fold(0.0, f64::max);
    println!(
        "paper vs observable: noise {:+.4} N, bias {:+.4} N, held {:+.4} N / {:+.4} N, lag {:+.3} \
         ms, rise {:+.3} ms; sample-wise max |df| {max_diff:.3} N with noise, {clean_diff:.2e} N \
         without",
        paper.noise_rms - ekf.noise_rms,
        paper.bias - ekf.bias,
        paper.ramp_hold - ekf.ramp_hold,
        paper.step_hold - ekf.step_hold,
        paper.lag_ms - ekf.lag_ms,
        paper.rise_ms - ekf.rise_ms
    );
    // The spec's "within 0.01 N and 0.1 ms" read as the figures (noise, bias, held force; lag,
    // rise): sample by sample the two filters see the PID's measurement noise differently (a
    // known input in one, a model mismatch in the other), so single samples differ by more.
    for (what, d) in [
        ("noise", paper.noise_rms - ekf.noise_rms),
        ("bias", paper.bias - ekf.bias),
        ("ramp hold", paper.ramp_hold - ekf.ramp_hold),
        ("step hold", paper.step_hold - ekf.step_hold),
    ] {
        assert!(d.abs() < 0.01, "{what} differs by {d} N");
    }
    assert!((paper.lag_ms - ekf.lag_ms).abs() < 0.1);
    assert!((paper.rise_ms - ekf.rise_ms).abs() < 0.1);
}

/// The spec's second operating point: σ_dq doubled to 4e-3 rad/s (the EKF retuned for it):
/// 0.41 N, 7.1 ms for the EKF; the observer at K_o = 100 keeps its lag and gets noisier.
#[test]
fn with_doubled_velocity_noise_the_ekf_trades_lag_for_noise() {
    let (clean, noisy) = (simulate(false, 4e-3), simulate(true, 4e-3));
    let ekf = figures_of(&clean, &noisy, |s| s.f_ekf);
    let obs = figures_of(&clean, &noisy, |s| s.f_obs);
    print("EKF, σ_dq = 4e-3", &ekf, "0.41 N, 7.1 ms");
    print("observer, σ_dq = 4e-3", &obs, "misses 10 ms");
    let base = figures(|s| s.f_ekf);
    assert!(ekf.lag_ms > base.lag_ms, "more noise, slower filter");
    assert!(ekf.noise_rms > base.noise_rms);
    assert!((ekf.step_hold - F).abs() < 0.3 && (obs.step_hold - F).abs() < 0.3);
}
