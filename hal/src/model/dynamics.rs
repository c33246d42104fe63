//! Rigid-body dynamics: RNEA, CRBA, ABA and forward dynamics (Featherstone, *Rigid Body
//! Dynamics Algorithms*, 2008, ch. 5-7), written with 3-vectors in body coordinates.
//!
//! All functions are RT-safe: fixed-size stack arrays, no allocation, no panics.

use super::kinematics::joint_transform;
use super::{JointKind, Model};
use nalgebra::{Cholesky, Matrix3, SMatrix, SVector, Vector3};

/// Why forward dynamics failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DynamicsError {
    /// The mass matrix was not positive definite at this q (a non-finite q, or a model
    /// without mass). The caller holds its last good value.
    #[error("mass matrix is not positive definite")]
    SingularMassMatrix,
}

const EZ: Vector3<f64> = Vector3::new(0.0, 0.0, 1.0);

/// Joint transforms for the whole chain: rotation parent <- body and body origin in parent.
#[inline(always)]
fn transforms<const N: usize>(
    model: &Model<N>,
    q: &SVector<f64, N>,
) -> ([Matrix3<f64>; N], [Vector3<f64>; N]) {
    let mut rot = [Matrix3::zeros(); N];
    let mut pos = [Vector3::zeros(); N];
    for i in 0..N {
        (rot[i], pos[i]) = joint_transform(&model.joints[i], q[i]);
    }
    (rot, pos)
}

impl<const N: usize> Model<N> {
    /// Recursive Newton-Euler with an explicit gravity (base acceleration `-gravity`).
    fn rnea_impl(
        &self,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        ddq: &SVector<f64, N>,
        gravity: &Vector3<f64>,
    ) -> SVector<f64, N> {
        let (rot, pos) = transforms(self, q);
        // Forward pass: angular velocity w, angular acceleration dw and linear acceleration a of
        // each body origin, in body coordinates; then the net force f and moment n about the
        // origin that the body needs.
        let mut force = [Vector3::zeros(); N];
        let mut moment = [Vector3::zeros(); N];
        let mut w = Vector3::zeros();
        let mut dw = Vector3::zeros();
        let mut a = -gravity;
        for i in 0..N {
            let e = rot[i].transpose();
            let p = &pos[i];
            // Acceleration of the new origin, still in parent coordinates.
            let a_parent = a + dw.cross(p) + w.cross(&w.cross(p));
            let w_in = e * w;
            let dw_in = e * dw;
            match self.joints[i].kind {
                JointKind::Revolute => {
                    w = w_in + EZ * dq[i];
                    dw = dw_in + w_in.cross(&(EZ * dq[i])) + EZ * ddq[i];
                    a = e * a_parent;
                }
                JointKind::Prismatic => {
                    w = w_in;
                    dw = dw_in;
                    a = e * a_parent + EZ * ddq[i] + w.cross(&(EZ * dq[i])) * 2.0;
                }
            }
            let b = &self.bodies[i];
            let a_com = a + dw.cross(&b.com) + w.cross(&w.cross(&b.com));
            let f = a_com * b.mass;
            force[i] = f;
            moment[i] = b.inertia_com * dw + w.cross(&(b.inertia_com * w)) + b.com.cross(&f);
        }
        // Backward pass: accumulate the forces of the children, project on the joint axes.
        let mut tau = SVector::<f64, N>::zeros();
        for i in (0..N).rev() {
            if i + 1 < N {
                let f_child = rot[i + 1] * force[i + 1];
                let n_child = rot[i + 1] * moment[i + 1] + pos[i + 1].cross(&f_child);
                force[i] += f_child;
                moment[i] += n_child;
            }
            tau[i] = match self.joints[i].kind {
                JointKind::Revolute => moment[i].z,
                JointKind::Prismatic => force[i].z,
            } + self.armature[i] * ddq[i];
        }
        tau
    }

    /// Inverse dynamics `tau = M(q) ddq + C(q,dq) dq + g(q)` (RNEA). RT-safe.
    pub fn rnea(
        &self,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        ddq: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        self.rnea_impl(q, dq, ddq, &self.gravity)
    }

    /// Gravity torque `g(q)`: the torque that holds the arm still. RT-safe.
    pub fn gravity_torque(&self, q: &SVector<f64, N>) -> SVector<f64, N> {
        let zero = SVector::zeros();
        self.rnea_impl(q, &zero, &zero, &self.gravity)
    }

    /// Coriolis and centrifugal torque `C(q,dq) dq`. RT-safe.
    pub fn coriolis_torque(&self, q: &SVector<f64, N>, dq: &SVector<f64, N>) -> SVector<f64, N> {
        self.rnea_impl(q, dq, &SVector::zeros(), &Vector3::zeros())
    }

    /// `C(q,dq) dq + g(q)`. RT-safe.
    pub fn nonlinear_effects(&self, q: &SVector<f64, N>, dq: &SVector<f64, N>) -> SVector<f64, N> {
        self.rnea_impl(q, dq, &SVector::zeros(), &self.gravity)
    }

    /// Joint-space inertia matrix M(q), armature on the diagonal (composite rigid-body
    /// algorithm). RT-safe.
    pub fn crba(&self, q: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        let (rot, pos) = transforms(self, q);
        // Composite inertia of the subtree at each body, about the body origin: mass, first
        // moment h = m c, rotational inertia about the origin.
        let mut mass = [0.0; N];
        let mut h = [Vector3::zeros(); N];
        let mut inertia = [Matrix3::zeros(); N];
        for i in 0..N {
            mass[i] = self.bodies[i].mass;
            h[i] = self.bodies[i].h;
            inertia[i] = self.bodies[i].inertia_origin;
        }
        let mut m = SMatrix::<f64, N, N>::zeros();
        for i in (0..N).rev() {
            // Spatial force the composite body needs for a unit motion of joint i, in body i.
            let (mut n, mut f) = match self.joints[i].kind {
                JointKind::Revolute => (inertia[i].column(2).into(), EZ.cross(&h[i])),
                JointKind::Prismatic => (h[i].cross(&EZ), EZ * mass[i]),
            };
            m[(i, i)] = self.project(i, &n, &f) + self.armature[i];
            // Carry it down the chain: M(j, i) for every ancestor j.
            for j in (0..i).rev() {
                let r = &rot[j + 1];
                f = r * f;
                n = r * n + pos[j + 1].cross(&f);
                let mji = self.project(j, &n, &f);
                m[(j, i)] = mji;
                m[(i, j)] = mji;
            }
            // Add this composite body to its parent's (parallel axis, in the parent frame).
            if i > 0 {
                let r = &rot[i];
                let p = &pos[i];
                let hr = r * h[i];
                let px = p.cross_matrix();
                let hx = hr.cross_matrix();
                inertia[i - 1] += r * inertia[i] * r.transpose()
                    - px * hx
                    - hx * px
                    - px * px * mass[i];
                h[i - 1] += hr + p * mass[i];
                mass[i - 1] += mass[i];
            }
        }
        m
    }

    #[inline(always)]
    fn project(&self, i: usize, n: &Vector3<f64>, f: &Vector3<f64>) -> f64 {
        match self.joints[i].kind {
            JointKind::Revolute => n.z,
            JointKind::Prismatic => f.z,
        }
    }

    /// Forward dynamics `ddq = M(q)^-1 (tau - C(q,dq) dq - g(q))`. Uses CRBA + Cholesky, measured
    /// faster than ABA on the Panda (see `cargo bench -p osif-bench --bench model`). RT-safe.
    pub fn forward_dynamics(
        &self,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, DynamicsError> {
        let m = self.crba(q);
        let bias = self.nonlinear_effects(q, dq);
        let chol = Cholesky::new(m).ok_or(DynamicsError::SingularMassMatrix)?;
        let ddq = chol.solve(&(tau - bias));
        if ddq.iter().all(|v| v.is_finite()) {
            Ok(ddq)
        } else {
            Err(DynamicsError::SingularMassMatrix)
        }
    }

    /// Forward dynamics by the articulated-body algorithm (O(N), no matrix inverse). RT-safe.
    ///
    /// Spatial vectors are (angular; linear) pairs of 3-vectors in body coordinates; an
    /// articulated inertia is kept as the blocks `[A B; Bᵀ C]`.
    pub fn aba(
        &self,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, DynamicsError> {
        let (rot, pos) = transforms(self, q);
        let mut ia_a = [Matrix3::zeros(); N];
        let mut ia_b = [Matrix3::zeros(); N];
        let mut ia_c = [Matrix3::zeros(); N];
        let mut pa_n = [Vector3::zeros(); N];
        let mut pa_f = [Vector3::zeros(); N];
        let mut c_w = [Vector3::zeros(); N];
        let mut c_v = [Vector3::zeros(); N];

        // Pass 1: velocities, velocity-product accelerations c, bias forces p = v x* I v.
        let mut w = Vector3::zeros();
        let mut v = Vector3::zeros();
        for i in 0..N {
            let e = rot[i].transpose();
            let w_in = e * w;
            let v_in = e * (v + w.cross(&pos[i]));
            let sq = EZ * dq[i];
            match self.joints[i].kind {
                JointKind::Revolute => {
                    w = w_in + sq;
                    v = v_in;
                    c_w[i] = w.cross(&sq);
                    c_v[i] = v.cross(&sq);
                }
                JointKind::Prismatic => {
                    w = w_in;
                    v = v_in + sq;
                    c_w[i] = Vector3::zeros();
                    c_v[i] = w.cross(&sq);
                }
            }
            let b = &self.bodies[i];
            ia_a[i] = b.inertia_origin;
            ia_b[i] = b.h.cross_matrix();
            ia_c[i] = Matrix3::identity() * b.mass;
            // I v = (I_o w + h x v, m v - h x w); p = (w x n + v x f, w x f).
            let n = b.inertia_origin * w + b.h.cross(&v);
            let f = v * b.mass - b.h.cross(&w);
            pa_n[i] = w.cross(&n) + v.cross(&f);
            pa_f[i] = w.cross(&f);
        }

        // Pass 2: articulated inertias, from the tip to the base.
        let mut u_w = [Vector3::zeros(); N];
        let mut u_v = [Vector3::zeros(); N];
        let mut d_inv = [0.0; N];
        let mut u = [0.0; N];
        for i in (0..N).rev() {
            let (uw, uv, d, ui) = match self.joints[i].kind {
                JointKind::Revolute => {
                    let uw: Vector3<f64> = ia_a[i].column(2).into();
                    let uv: Vector3<f64> = ia_b[i].row(2).transpose();
                    (uw, uv, uw.z, tau[i] - pa_n[i].z)
                }
                JointKind::Prismatic => {
                    let uw: Vector3<f64> = ia_b[i].column(2).into();
                    let uv: Vector3<f64> = ia_c[i].column(2).into();
                    (uw, uv, uv.z, tau[i] - pa_f[i].z)
                }
            };
            let d = d + self.armature[i];
            if !(d > 0.0 && d.is_finite()) {
                return Err(DynamicsError::SingularMassMatrix);
            }
            let di = 1.0 / d;
            u_w[i] = uw;
            u_v[i] = uv;
            d_inv[i] = di;
            u[i] = ui;
            if i == 0 {
                continue;
            }
            // Ia = IA - U Uᵀ / D ; pa = pA + Ia c + U u / D
            let a = ia_a[i] - uw * uw.transpose() * di;
            let b = ia_b[i] - uw * uv.transpose() * di;
            let c = ia_c[i] - uv * uv.transpose() * di;
            let pn = pa_n[i] + a * c_w[i] + b * c_v[i] + uw * (ui * di);
            let pf = pa_f[i] + b.transpose() * c_w[i] + c * c_v[i] + uv * (ui * di);
            // To the parent frame: X^T Ia X with X = [E 0; -E rx E], E = R^T.
            let r = &rot[i];
            let rt = r.transpose();
            let a2 = r * a * rt;
            let b2 = r * b * rt;
            let c2 = r * c * rt;
            let px = pos[i].cross_matrix();
            let pxc = px * c2;
            ia_a[i - 1] += a2 - b2 * px + px * b2.transpose() - pxc * px;
            ia_b[i - 1] += b2 + pxc;
            ia_c[i - 1] += c2;
            let pf_parent = r * pf;
            pa_n[i - 1] += r * pn + pos[i].cross(&pf_parent);
            pa_f[i - 1] += pf_parent;
        }

        // Pass 3: accelerations from the base (accelerating at -gravity) to the tip.
        let mut ddq = SVector::<f64, N>::zeros();
        let mut aw = Vector3::zeros();
        let mut av = -self.gravity;
        for i in 0..N {
            let e = rot[i].transpose();
            let aw_i = e * aw + c_w[i];
            let av_i = e * (av - pos[i].cross(&aw)) + c_v[i];
            let qdd = (u[i] - u_w[i].dot(&aw_i) - u_v[i].dot(&av_i)) * d_inv[i];
            ddq[i] = qdd;
            match self.joints[i].kind {
                JointKind::Revolute => {
                    aw = aw_i + EZ * qdd;
                    av = av_i;
                }
                JointKind::Prismatic => {
                    aw = aw_i;
                    av = av_i + EZ * qdd;
                }
            }
        }
        if ddq.iter().all(|v| v.is_finite()) {
            Ok(ddq)
        } else {
            Err(DynamicsError::SingularMassMatrix)
        }
    }
}
