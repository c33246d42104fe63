//! Forward kinematics and the geometric Jacobian.

use super::{JointKind, JointModel, Model, mat3};
use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, SMatrix, SVector, Translation3, Vector3};

/// Pose of a body relative to its parent for joint value `q`: rotation parent <- body and
/// the body origin in parent coordinates. The joint moves about/along the body's z axis.
#[inline(always)]
pub(crate) fn joint_transform(j: &JointModel, q: f64) -> (Matrix3<f64>, Vector3<f64>) {
    match j.kind {
        JointKind::Revolute => {
            let (s, c) = q.sin_cos();
            // rot * Rz(q): only the first two columns mix.
            let r = &j.rot;
            let m = Matrix3::new(
                c * r.m11 + s * r.m12,
                c * r.m12 - s * r.m11,
                r.m13,
                c * r.m21 + s * r.m22,
                c * r.m22 - s * r.m21,
                r.m23,
                c * r.m31 + s * r.m32,
                c * r.m32 - s * r.m31,
                r.m33,
            );
            (m, j.pos)
        }
        JointKind::Prismatic => (j.rot, j.pos + j.rot.column(2) * q),
    }
}

/// The result of forward kinematics: every body frame, the flange and the TCP, in the base.
#[derive(Debug, Clone, Copy)]
pub struct Kinematics<const N: usize> {
    /// Rotation base <- body i (body frames: z = joint axis).
    pub(crate) rot: [Matrix3<f64>; N],
    /// Origin of body i in the base.
    pub(crate) pos: [Vector3<f64>; N],
    /// The joint transforms themselves (rotation parent <- body i, body origin in the parent):
    /// kept so the dynamics can reuse this cycle's sines and cosines instead of recomputing
    /// them (`*_with` methods of [`Model`]; the results are bit-identical).
    pub(crate) joint_rot: [Matrix3<f64>; N],
    pub(crate) joint_pos: [Vector3<f64>; N],
    /// Flange pose in the base.
    pub flange: IsometryMatrix3<f64>,
    /// TCP pose in the base.
    pub tcp: IsometryMatrix3<f64>,
}

fn iso(rot: Matrix3<f64>, pos: Vector3<f64>) -> IsometryMatrix3<f64> {
    IsometryMatrix3::from_parts(
        Translation3::from(pos),
        Rotation3::from_matrix_unchecked(rot),
    )
}

impl<const N: usize> Kinematics<N> {
    /// Axis of joint `i` in base coordinates.
    pub fn joint_axis(&self, i: usize) -> Option<Vector3<f64>> {
        (i < N).then(|| self.rot[i].column(2).into())
    }
}

impl<const N: usize> Model<N> {
    /// Forward kinematics: every body frame, the flange and the TCP. RT-safe.
    pub fn forward_kinematics(&self, q: &SVector<f64, N>) -> Kinematics<N> {
        let mut rot = [Matrix3::identity(); N];
        let mut pos = [Vector3::zeros(); N];
        let mut joint_rot = [Matrix3::identity(); N];
        let mut joint_pos = [Vector3::zeros(); N];
        let mut r_prev = Matrix3::identity();
        let mut p_prev = Vector3::zeros();
        for i in 0..N {
            let (r, p) = joint_transform(&self.joints[i], q[i]);
            p_prev += mat3::mul_v(&r_prev, &p);
            r_prev = mat3::mul(&r_prev, &r);
            rot[i] = r_prev;
            pos[i] = p_prev;
            joint_rot[i] = r;
            joint_pos[i] = p;
        }
        let last = iso(rot[N - 1], pos[N - 1]);
        Kinematics {
            rot,
            pos,
            joint_rot,
            joint_pos,
            flange: last * self.flange,
            tcp: last * self.tcp,
        }
    }

    /// Pose in the base of the URDF link moved by joint `i` (0-based). `None` if `i >= N`.
    /// RT-safe.
    pub fn link_pose(&self, kin: &Kinematics<N>, i: usize) -> Option<IsometryMatrix3<f64>> {
        (i < N).then(|| iso(kin.rot[i] * self.joints[i].align.transpose(), kin.pos[i]))
    }

    /// Pose in the base of any named frame (a URDF link of the chain, fixed ones included).
    /// Not for the loop: it compares strings.
    pub fn frame_pose(&self, kin: &Kinematics<N>, name: &str) -> Option<IsometryMatrix3<f64>> {
        let f = self.frames.iter().find(|f| f.name == name)?;
        Some(match f.body {
            None => f.placement,
            Some(b) => iso(kin.rot[b], kin.pos[b]) * f.placement,
        })
    }

    /// Geometric Jacobian of a point rigidly attached to the last body, given in the base, linear
    /// rows first (`LOCAL_WORLD_ALIGNED`). RT-safe.
    fn point_jacobian(&self, kin: &Kinematics<N>, point: &Vector3<f64>) -> SMatrix<f64, 6, N> {
        let mut jac = SMatrix::<f64, 6, N>::zeros();
        for i in 0..N {
            let z: Vector3<f64> = kin.rot[i].column(2).into();
            let (lin, ang) = match self.joints[i].kind {
                JointKind::Revolute => (z.cross(&(point - kin.pos[i])), z),
                JointKind::Prismatic => (z, Vector3::zeros()),
            };
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&ang);
        }
        jac
    }

    /// Geometric Jacobian of the TCP (see [`Model`]'s conventions). RT-safe.
    pub fn tcp_jacobian(&self, kin: &Kinematics<N>) -> SMatrix<f64, 6, N> {
        self.point_jacobian(kin, &kin.tcp.translation.vector)
    }

    /// Geometric Jacobian of the flange origin. RT-safe.
    pub fn flange_jacobian(&self, kin: &Kinematics<N>) -> SMatrix<f64, 6, N> {
        self.point_jacobian(kin, &kin.flange.translation.vector)
    }

    /// Potential energy of the moving bodies (payload included) in gravity, J. RT-safe.
    pub fn potential_energy(&self, q: &SVector<f64, N>) -> f64 {
        let kin = self.forward_kinematics(q);
        (0..N)
            .map(|i| {
                let b = &self.bodies[i];
                let com = kin.rot[i] * b.com + kin.pos[i];
                -b.mass * self.gravity.dot(&com)
            })
            .sum()
    }

    /// Kinetic energy `½ dqᵀ M(q) dq` (armature included), J. RT-safe.
    pub fn kinetic_energy(&self, q: &SVector<f64, N>, dq: &SVector<f64, N>) -> f64 {
        0.5 * dq.dot(&(self.crba(q) * dq))
    }
}
