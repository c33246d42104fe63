//! Rigid-body inertia: mass, centre of mass and rotational inertia about the COM.

use nalgebra::{IsometryMatrix3, Matrix3, SymmetricEigen, Vector3};

/// Why an inertia is not physical.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum InertiaProblem {
    /// Mass, COM or a tensor entry is NaN or infinite.
    #[error("a value is not finite")]
    NonFinite,
    /// Mass below zero.
    #[error("negative mass {0} kg")]
    NegativeMass(f64),
    /// A body with mass whose tensor has an eigenvalue <= 0.
    #[error("inertia tensor is not positive definite (smallest principal moment {0} kg m^2)")]
    NotPositiveDefinite(f64),
    /// Principal moments violate `I_a + I_b >= I_c` (no real mass distribution has them).
    #[error("principal moments {0:?} violate the triangle inequality")]
    TriangleInequality([f64; 3]),
    /// Zero mass but a non-zero tensor.
    #[error("zero mass with a non-zero inertia tensor")]
    MasslessWithInertia,
}

/// Inertia of a rigid body, expressed in some frame F: `mass` (kg), `com` (m, in F) and
/// `inertia` (kg m², about the COM, axes of F).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidInertia {
    pub mass: f64,
    pub com: Vector3<f64>,
    pub inertia: Matrix3<f64>,
}

impl Default for RigidInertia {
    fn default() -> Self {
        Self::ZERO
    }
}

impl RigidInertia {
    /// No mass at all.
    pub const ZERO: Self = Self {
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        inertia: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// A body from its mass, COM and the six independent tensor entries about the COM.
    pub fn new(mass: f64, com: Vector3<f64>, inertia: Matrix3<f64>) -> Self {
        Self { mass, com, inertia }
    }

    /// A point mass at `com`.
    pub fn point_mass(mass: f64, com: Vector3<f64>) -> Self {
        Self::new(mass, com, Matrix3::zeros())
    }

    /// Checks that the inertia belongs to a real body: finite, mass >= 0, the tensor
    /// symmetric positive definite when there is mass (zero when there is none), and its
    /// principal moments satisfy the triangle inequality.
    pub fn validate(&self) -> Result<(), InertiaProblem> {
        let finite = self.mass.is_finite()
            && self.com.iter().all(|v| v.is_finite())
            && self.inertia.iter().all(|v| v.is_finite());
        if !finite {
            return Err(InertiaProblem::NonFinite);
        }
        if self.mass < 0.0 {
            return Err(InertiaProblem::NegativeMass(self.mass));
        }
        let scale = self.inertia.abs().max();
        if self.mass == 0.0 {
            return if scale == 0.0 {
                Ok(())
            } else {
                Err(InertiaProblem::MasslessWithInertia)
            };
        }
        // A point mass (zero tensor) is allowed: it is the limit of a small body.
        if scale == 0.0 {
            return Ok(());
        }
        let sym = (self.inertia + self.inertia.transpose()) * 0.5;
        let eig = SymmetricEigen::new(sym).eigenvalues;
        let mut p = [eig[0], eig[1], eig[2]];
        p.sort_by(f64::total_cmp);
        if p[0] <= 0.0 {
            return Err(InertiaProblem::NotPositiveDefinite(p[0]));
        }
        // Relative tolerance: URDF files print 4-6 digits, so equality cases (thin rods,
        // flat plates) come out slightly on either side.
        if p[0] + p[1] < p[2] * (1.0 - 1e-6) {
            return Err(InertiaProblem::TriangleInequality(p));
        }
        Ok(())
    }

    /// The same body expressed in frame G, where `g_t_f` is the pose of F in G.
    pub fn transformed(&self, g_t_f: &IsometryMatrix3<f64>) -> Self {
        let r = g_t_f.rotation.matrix();
        Self {
            mass: self.mass,
            com: g_t_f.rotation * self.com + g_t_f.translation.vector,
            inertia: r * self.inertia * r.transpose(),
        }
    }

    /// Rotational inertia about the frame origin (parallel-axis theorem):
    /// `I_o = I_c - m [c]x [c]x`.
    pub fn inertia_about_origin(&self) -> Matrix3<f64> {
        let cx = self.com.cross_matrix();
        self.inertia - self.mass * cx * cx
    }

    /// Two bodies rigidly joined, both expressed in the same frame.
    pub fn combined(&self, other: &Self) -> Self {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return Self::ZERO;
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let about_origin = self.inertia_about_origin() + other.inertia_about_origin();
        let cx = com.cross_matrix();
        Self {
            mass,
            com,
            inertia: about_origin + mass * cx * cx,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rod() -> RigidInertia {
        RigidInertia::new(
            2.0,
            Vector3::new(0.1, -0.2, 0.3),
            Matrix3::from_diagonal(&Vector3::new(0.01, 0.02, 0.025)),
        )
    }

    #[test]
    fn combining_with_nothing_changes_nothing() {
        let b = rod();
        let c = b.combined(&RigidInertia::ZERO);
        assert!((c.inertia - b.inertia).norm() < 1e-15);
        assert!((c.com - b.com).norm() < 1e-15);
    }

    #[test]
    fn splitting_a_body_in_two_halves_recombines_exactly() {
        // Two point masses 1 kg at +-0.5 m on x: I about the COM = diag(0, 0.5, 0.5).
        let a = RigidInertia::point_mass(1.0, Vector3::new(0.5, 0.0, 0.0));
        let b = RigidInertia::point_mass(1.0, Vector3::new(-0.5, 0.0, 0.0));
        let c = a.combined(&b);
        assert_eq!(c.mass, 2.0);
        assert!(c.com.norm() < 1e-15);
        let expected = Matrix3::from_diagonal(&Vector3::new(0.0, 0.5, 0.5));
        assert!((c.inertia - expected).norm() < 1e-15);
    }

    #[test]
    fn non_physical_tensors_are_refused() {
        let mut b = rod();
        b.mass = -1.0;
        assert_eq!(b.validate(), Err(InertiaProblem::NegativeMass(-1.0)));
        b.mass = f64::NAN;
        assert_eq!(b.validate(), Err(InertiaProblem::NonFinite));
        let mut b = rod();
        b.inertia[(2, 2)] = -0.1;
        assert!(matches!(
            b.validate(),
            Err(InertiaProblem::NotPositiveDefinite(_))
        ));
        let mut b = rod();
        b.inertia = Matrix3::from_diagonal(&Vector3::new(0.01, 0.01, 0.05));
        assert!(matches!(
            b.validate(),
            Err(InertiaProblem::TriangleInequality(_))
        ));
        assert!(rod().validate().is_ok());
    }
}
