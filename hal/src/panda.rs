//! Facts about the Franka Panda that several crates need (osif-spec §8): the ready pose and
//! the Franka Hand as a fixed body on the flange. One definition, so the simulator, the
//! controller and the tests agree.

use crate::model::RigidInertia;
use crate::{DOF, JointVector};
use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Vector3};

/// The shipped Panda model, `models/panda.urdf`, built into every binary: a scenario without
/// `robot.urdf` simulates it, so installed binaries need no checkout beside them.
pub const URDF: &str = include_str!("../../models/panda.urdf");

/// Franka's "ready" pose, rad: flange at (0.3069, 0, 0.5903) m, flange z pointing down.
pub const READY_Q: [f64; DOF] = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

/// Franka Hand mass, kg.
pub const HAND_MASS: f64 = 0.73;
/// Franka Hand COM in the hand frame, m.
pub const HAND_COM: [f64; 3] = [-0.01, 0.0, 0.03];
/// Franka Hand principal inertia about its COM (hand axes), kg m².
pub const HAND_INERTIA: [f64; 3] = [0.001, 0.0025, 0.0017];
/// The hand's TCP along the hand (= flange) z axis, m.
pub const HAND_TCP_Z: f64 = 0.1034;

/// The ready pose as a joint vector.
pub fn ready_q() -> JointVector {
    JointVector::from_column_slice(&READY_Q)
}

/// Pose of the hand frame in the flange frame: Rz(-π/4).
pub fn flange_t_hand() -> IsometryMatrix3<f64> {
    IsometryMatrix3::from_parts(
        Translation3::identity(),
        Rotation3::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_4),
    )
}

/// The Franka Hand as a rigid body in the flange frame (a `ModelConfig::payload`).
pub fn hand_inertia() -> RigidInertia {
    RigidInertia::new(
        HAND_MASS,
        Vector3::from(HAND_COM),
        Matrix3::from_diagonal(&Vector3::from(HAND_INERTIA)),
    )
    .transformed(&flange_t_hand())
}

/// The hand's TCP in the flange frame: Rz(-π/4), then 0.1034 m along z.
pub fn hand_tcp() -> IsometryMatrix3<f64> {
    flange_t_hand() * Translation3::new(0.0, 0.0, HAND_TCP_Z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_urdf_loads_as_a_seven_joint_arm() {
        let model =
            crate::model::PandaModel::from_urdf_str(URDF, &crate::model::ModelConfig::default())
                .unwrap();
        assert_eq!(model.joint_names().len(), DOF);
    }

    #[test]
    fn the_hand_tcp_is_0_1034_m_below_the_flange_along_its_z() {
        let tcp = hand_tcp();
        assert!((tcp.translation.vector - Vector3::new(0.0, 0.0, HAND_TCP_Z)).norm() < 1e-15);
        assert!((hand_inertia().mass - HAND_MASS).abs() < 1e-15);
        assert!(hand_inertia().validate().is_ok());
    }
}
