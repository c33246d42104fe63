//! Joint friction of the Panda: the Gaz et al. (RA-L 2019) model, spec §8.
//!
//! `tau_f = phi1 / (1 + exp(-phi2 (dq + phi3))) - phi1 / (1 + exp(-phi2 phi3))` per joint. It is
//! zero at rest and strictly increasing in `dq`, so `dq · tau_f(dq) >= 0`: it always opposes
//! motion (the test `friction_opposes_motion` relies on exactly this property).

use osif_hal::{DOF, JointVector};

/// The identified parameters (spec §8 table), joints 1..7.
pub const GAZ_PHI1: [f64; DOF] = [0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489];
/// See [`GAZ_PHI1`].
pub const GAZ_PHI2: [f64; DOF] = [5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336];
/// See [`GAZ_PHI1`].
pub const GAZ_PHI3: [f64; DOF] = [
    0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526,
];

/// The Gaz friction model, scaled by a factor (0 = frictionless).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GazFriction {
    phi1: [f64; DOF],
    phi2: [f64; DOF],
    phi3: [f64; DOF],
    /// `phi1 / (1 + exp(-phi2 phi3))`, precomputed.
    offset: [f64; DOF],
}

impl GazFriction {
    /// The spec §8 table with every `phi1` multiplied by `scale` (the friction torque scales
    /// linearly with it; the shape of the curve is kept).
    pub fn panda(scale: f64) -> Self {
        let mut phi1 = GAZ_PHI1;
        for p in &mut phi1 {
            *p *= scale;
        }
        let mut offset = [0.0; DOF];
        for i in 0..DOF {
            offset[i] = phi1[i] / (1.0 + (-GAZ_PHI2[i] * GAZ_PHI3[i]).exp());
        }
        Self {
            phi1,
            phi2: GAZ_PHI2,
            phi3: GAZ_PHI3,
            offset,
        }
    }

    /// No friction at all.
    pub fn none() -> Self {
        Self::panda(0.0)
    }

    /// `true` when the model is identically zero (skips the exponentials).
    pub fn is_zero(&self) -> bool {
        self.phi1.iter().all(|p| *p == 0.0)
    }

    /// Friction torque at joint velocity `dq`, N m; it acts against the motor
    /// (`B ddq + C dq + g + tau_f = tau + tau_ext`). RT-safe.
    pub fn torque(&self, dq: &JointVector) -> JointVector {
        if self.is_zero() {
            return JointVector::zeros();
        }
        JointVector::from_fn(|i, _| {
            self.phi1[i] / (1.0 + (-self.phi2[i] * (dq[i] + self.phi3[i])).exp()) - self.offset[i]
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn friction_is_zero_at_rest_and_has_the_sign_of_the_velocity() {
        let f = GazFriction::panda(1.0);
        assert!(f.torque(&JointVector::zeros()).norm() < 1e-15);
        for v in [-2.0, -0.3, -1e-3, 1e-3, 0.3, 2.0] {
            let t = f.torque(&JointVector::repeat(v));
            assert!(t.iter().all(|x| x * v > 0.0), "{v}: {t}");
        }
    }
}
