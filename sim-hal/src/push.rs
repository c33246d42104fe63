//! Scheduled external pushes at the TCP: a force on the robot (base frame, N) with a time
//! profile, as a person pushing the arm by hand (the paper's §IX-D estimation test). The
//! scenario's `[[push]]` tables; the plant adds `J_vᵀ f` to the joint torques, and the ground
//! truth reports the force beside the contact's.
//!
//! Profiles over `[start, start + duration]`: `half-sine` (smooth onset and release, the
//! default), `trapezoid` (linear ramps of `ramp` s at both ends, flat between) and `step`.

use nalgebra::Vector3;
use serde::Deserialize;

/// Most pushes one scenario may schedule.
pub const MAX_PUSHES: usize = 32;

/// The time profile of a push.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PushProfile {
    #[default]
    HalfSine,
    Trapezoid,
    Step,
}

/// One push: `force` (peak, on the robot at the TCP, base frame, N) from `start_s` for
/// `duration_s`, shaped by `profile` (`ramp_s`: the trapezoid's ramps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Push {
    pub start_s: f64,
    pub duration_s: f64,
    pub force: Vector3<f64>,
    pub profile: PushProfile,
    pub ramp_s: f64,
}

impl Push {
    /// The profile's factor in [0, 1] at time `t`, s.
    fn shape(&self, t: f64) -> f64 {
        let s = t - self.start_s;
        if !(0.0..=self.duration_s).contains(&s) {
            return 0.0;
        }
        match self.profile {
            PushProfile::Step => 1.0,
            PushProfile::HalfSine => (std::f64::consts::PI * s / self.duration_s).sin(),
            PushProfile::Trapezoid => {
                let r = self.ramp_s.max(f64::MIN_POSITIVE);
                (s / r).min((self.duration_s - s) / r).clamp(0.0, 1.0)
            }
        }
    }

    /// The force at time `t`, N. RT-safe.
    pub fn force_at(&self, t: f64) -> Vector3<f64> {
        self.force * self.shape(t)
    }
}

/// The scenario's pushes (at most [`MAX_PUSHES`], checked by the scenario). RT-safe to query.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PushSchedule {
    pushes: Vec<Push>,
}

impl PushSchedule {
    /// A schedule of `pushes` (setup).
    pub fn new(pushes: Vec<Push>) -> Self {
        Self { pushes }
    }

    /// The pushes.
    pub fn pushes(&self) -> &[Push] {
        &self.pushes
    }

    /// The sum of the pushes active at `t`, N. RT-safe (no allocation).
    pub fn force_at(&self, t: f64) -> Vector3<f64> {
        self.pushes
            .iter()
            .fold(Vector3::zeros(), |acc, p| acc + p.force_at(t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn push(profile: PushProfile) -> Push {
        Push {
            start_s: 1.0,
            duration_s: 0.5,
            force: Vector3::new(0.0, 10.0, -20.0),
            profile,
            ramp_s: 0.1,
        }
    }

    #[test]
    fn profiles_peak_at_the_force_and_vanish_outside_their_window() {
        for profile in [
            PushProfile::HalfSine,
            PushProfile::Trapezoid,
            PushProfile::Step,
        ] {
            let p = push(profile);
            assert_eq!(p.force_at(0.999), Vector3::zeros(), "{profile:?}");
            assert_eq!(p.force_at(1.501), Vector3::zeros(), "{profile:?}");
            let mid = p.force_at(1.25);
            assert!((mid - p.force).norm() < 1e-9, "{profile:?}: {mid}");
        }
        let t = push(PushProfile::Trapezoid);
        assert!((t.force_at(1.05) - t.force * 0.5).norm() < 1e-9);
        assert!((t.force_at(1.45) - t.force * 0.5).norm() < 1e-9);
        let h = push(PushProfile::HalfSine);
        assert!((h.force_at(1.125) - h.force * (std::f64::consts::FRAC_PI_4).sin()).norm() < 1e-9);
    }

    #[test]
    fn overlapping_pushes_add() {
        let a = push(PushProfile::Step);
        let b = Push {
            start_s: 1.2,
            ..push(PushProfile::Step)
        };
        let s = PushSchedule::new(vec![a, b]);
        assert!((s.force_at(1.3) - 2.0 * a.force).norm() < 1e-12);
        assert!((s.force_at(1.1) - a.force).norm() < 1e-12);
    }
}
