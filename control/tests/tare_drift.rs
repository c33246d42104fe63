//! The tare following the estimate's free-space drift along the approach
//! (`osif_control::wrench::TareDrift`): a drift that is there is measured and removed, one that
//! is not (noise, a constant friction error at the approach speed) is not invented, and a
//! contact that starts during the approach does not enter the fit. Synthetic approaches at
//! 29 mm/s from the tare's position (0.486 m) downwards, with a deterministic Gaussian-like
//! noise of the worst plant's level (0.74 N per cycle).

use nalgebra::Vector3;
use osif_control::wrench::TareDrift;

/// A small deterministic generator (xorshift) and a sum of uniforms for Gaussian-like noise.
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Zero mean, standard deviation `sd` (Irwin-Hall of 12).
    fn gauss(&mut self, sd: f64) -> f64 {
        ((0..12).map(|_| self.uniform()).sum::<f64>() - 6.0) * sd
    }
}

const S0: f64 = 0.486;
const SPEED: f64 = 0.029;
const DT: f64 = 1e-3;

/// Runs an approach of `cycles`; the axis force at axis coordinate s is `force(s, k)` (z
/// only). Returns the drift after the approach is frozen (as the controller does on contact).
fn approach(cycles: u32, mut force: impl FnMut(f64, u32) -> f64) -> (TareDrift, f64) {
    let mut d = TareDrift::default();
    d.start(S0);
    let mut s = S0;
    for k in 0..cycles {
        s = S0 - SPEED * DT * f64::from(k);
        let fz = force(s, k);
        d.observe_approach(s, &Vector3::new(0.0, 0.0, fz), fz);
    }
    d.freeze();
    (d, s)
}

/// The residual bias at the contact, N, over `seeds` approaches of 1.7 s at 29 mm/s (4.9 cm)
/// with a drift of `slope` N/m, a constant 0.45 N (friction at speed, which must not count) and
/// noise `sd` per cycle: (uncorrected bias, RMS of what is left, largest left).
fn residuals(slope: f64, sd: f64, seeds: u64) -> (f64, f64, f64) {
    let (mut sum_sq, mut worst, mut bias) = (0.0, 0.0f64, 0.0);
    for seed in 1..=seeds {
        let mut n = Noise(0x9e37_79b9_7f4a_7c15 ^ seed.wrapping_mul(0x1234_5679));
        let (d, s_end) = approach(1700, |s, _| 0.45 + slope * (s - S0) + n.gauss(sd));
        bias = slope * (s_end - S0);
        let left = bias - d.correction(s_end).z;
        // The constant never leaks in: the correction is zero at the tare's position.
        assert_eq!(d.correction(S0).z, 0.0);
        sum_sq += left * left;
        worst = worst.max(left.abs());
    }
    (bias, (sum_sq / seeds as f64).sqrt(), worst)
}

#[test]
fn a_real_drift_along_the_approach_is_measured_and_removed_at_the_contact() {
    // A 6 % mass error measured on the simulated Panda drifts about -5 N/m (the estimate
    // reads higher as the arm descends): 0.25 N over this approach.
    for (sd, rms_share) in [(0.37, 0.55), (0.74, 0.85)] {
        let (bias, rms, worst) = residuals(-5.0, sd, 40);
        println!(
            "drift -5 N/m, noise {sd} N: bias at contact {bias:.3} N, left RMS {rms:.3} N, largest {worst:.3} N"
        );
        // With the Panda's noise most of it goes; with twice that it still more than halves
        // in the mean square, and no approach ends much worse than without the correction.
        assert!(rms <= rms_share * bias.abs(), "noise {sd}: RMS left {rms}");
        assert!(
            worst <= 1.5 * bias.abs(),
            "noise {sd}: largest left {worst}"
        );
    }
}

#[test]
fn noise_and_a_constant_offset_alone_give_almost_no_correction() {
    for (sd, rms_max) in [(0.37, 0.065), (0.74, 0.13)] {
        let (_, rms, worst) = residuals(0.0, sd, 40);
        println!("no drift, noise {sd} N: correction RMS {rms:.3} N, largest {worst:.3} N");
        // A slope is applied only where it is significant (shrunk by its standard error): the
        // noise's own correction stays a fraction of the 0.25 N a real drift gives here.
        assert!(rms <= rms_max, "noise {sd}: {rms}");
    }
}

#[test]
fn a_slow_contact_during_the_approach_does_not_enter_the_fit() {
    // No drift; a soft surface (1 kN/m) met at cycle 1000 at 4 mm/s (eq. 30's speed): 4 N/s.
    // The fit is frozen here only when the watch suspects it (the controller also freezes on the
    // switch, later); what it took in before must not read the ramp as drift.
    let mut n = Noise(42);
    let mut d = TareDrift::default();
    d.start(S0);
    let mut frozen_at = None;
    let mut s = S0;
    for k in 0..3000u32 {
        s = S0 - 0.004 * DT * f64::from(k);
        let contact = if k > 1000 {
            4.0 * DT * f64::from(k - 1000)
        } else {
            0.0
        };
        let fz = 0.2 + contact + n.gauss(0.37);
        d.observe_approach(s, &Vector3::new(0.0, 0.0, fz), fz);
        if d.frozen() && frozen_at.is_none() {
            frozen_at = Some(k);
        }
    }
    let frozen_at = frozen_at.expect("the watch never suspected the contact");
    let c = d.correction(s).z;
    println!("contact at cycle 1000, watch froze the fit at {frozen_at}; correction {c:+.3} N");
    // Before the delay line (400 cycles) has let the ramp's first sample in.
    assert!(
        frozen_at > 1000 && frozen_at < 1000 + 400,
        "froze at {frozen_at}"
    );
    assert!(c.abs() <= 0.05, "the ramp leaked into the correction: {c}");
}

#[test]
fn non_finite_samples_are_ignored_and_an_unstarted_drift_corrects_nothing() {
    let mut d = TareDrift::default();
    d.observe_approach(0.4, &Vector3::new(0.0, 0.0, 1.0), 1.0);
    assert!(!d.active());
    assert_eq!(d.correction(0.3), Vector3::zeros());
    d.start(S0);
    for k in 0..2000u32 {
        let s = S0 - SPEED * DT * f64::from(k);
        let f = if k % 3 == 0 {
            f64::NAN
        } else {
            -5.0 * (s - S0)
        };
        d.observe_approach(s, &Vector3::new(0.0, 0.0, f), f);
        d.observe_approach(f64::INFINITY, &Vector3::new(0.0, 0.0, 1.0), 1.0);
    }
    assert!(d.correction(0.44).iter().all(|v| v.is_finite()));
    assert!((d.slope().z + 5.0).abs() < 0.2, "{}", d.slope().z);
    d.clear();
    assert_eq!(d.correction(0.44), Vector3::zeros());
}
