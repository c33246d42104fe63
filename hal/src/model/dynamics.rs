//! Rigid-body dynamics: RNEA, CRBA, ABA and forward dynamics (Featherstone, *Rigid Body
//! Dynamics Algorithms*, 2008, ch. 5-7), written with 3-vectors in body coordinates.
//!
//! All functions are RT-safe: fixed-size stack arrays, no allocation, no panics.

use super::kinematics::{Kinematics, joint_transform};
use super::{JointKind, Model, mat3};
use nalgebra::{Cholesky, Matrix3, SMatrix, SVector, Vector3};

/// Why forward dynamics failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DynamicsError {
    /// The mass matrix was not positive definite at this q (a non-finite q, or a model
    /// without mass). The caller holds its last good value.
    #[error("mass matrix is not positive definite")]
    SingularMassMatrix,
    /// The inputs or the result were not finite (a NaN or infinite q, dq or tau).
    #[error("non-finite input or result")]
    NonFinite,
}

const EZ: Vector3<f64> = Vector3::new(0.0, 0.0, 1.0);

/// A symmetric 3x3 matrix as its six unique entries: half the adds of a `Matrix3` in the
/// CRBA's composite sums, and the parallel-axis shift written out entry by entry.
#[derive(Debug, Clone, Copy, Default)]
struct Sym3 {
    xx: f64,
    xy: f64,
    xz: f64,
    yy: f64,
    yz: f64,
    zz: f64,
}

impl Sym3 {
    /// `r s rᵀ` for a symmetric `s`.
    #[inline(always)]
    fn congruence(r: &Matrix3<f64>, s: &Matrix3<f64>) -> Self {
        let a = mat3::mul(r, s);
        Self {
            xx: a.m11 * r.m11 + a.m12 * r.m12 + a.m13 * r.m13,
            xy: a.m11 * r.m21 + a.m12 * r.m22 + a.m13 * r.m23,
            xz: a.m11 * r.m31 + a.m12 * r.m32 + a.m13 * r.m33,
            yy: a.m21 * r.m21 + a.m22 * r.m22 + a.m23 * r.m23,
            yz: a.m21 * r.m31 + a.m22 * r.m32 + a.m23 * r.m33,
            zz: a.m31 * r.m31 + a.m32 * r.m32 + a.m33 * r.m33,
        }
    }

    /// Moves a rotational inertia from a point P to the base origin O, where `p = P - O`, `h`
    /// is the first moment about P and `m` the mass (parallel axis):
    /// `I_O = I_P - [h]x[p]x - [p]x[h]x - m[p]x[p]x = I_P + k 1 - p (h + m p)ᵀ - h pᵀ`
    /// with `k = 2 h.p + m |p|²`.
    #[inline(always)]
    fn shifted(&self, p: &Vector3<f64>, h: &Vector3<f64>, m: f64) -> Self {
        let k = 2.0 * h.dot(p) + m * p.norm_squared();
        let g = h + p * m;
        Self {
            xx: self.xx + k - p.x * g.x - h.x * p.x,
            xy: self.xy - p.x * g.y - h.x * p.y,
            xz: self.xz - p.x * g.z - h.x * p.z,
            yy: self.yy + k - p.y * g.y - h.y * p.y,
            yz: self.yz - p.y * g.z - h.y * p.z,
            zz: self.zz + k - p.z * g.z - h.z * p.z,
        }
    }

    #[inline(always)]
    fn add(&self, o: &Self) -> Self {
        Self {
            xx: self.xx + o.xx,
            xy: self.xy + o.xy,
            xz: self.xz + o.xz,
            yy: self.yy + o.yy,
            yz: self.yz + o.yz,
            zz: self.zz + o.zz,
        }
    }

    #[inline(always)]
    fn mul_v(&self, v: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(
            self.xx * v.x + self.xy * v.y + self.xz * v.z,
            self.xy * v.x + self.yy * v.y + self.yz * v.z,
            self.xz * v.x + self.yz * v.y + self.zz * v.z,
        )
    }
}

fn all_finite<const N: usize>(
    q: &SVector<f64, N>,
    dq: &SVector<f64, N>,
    tau: &SVector<f64, N>,
) -> Result<(), DynamicsError> {
    let finite = q
        .iter()
        .chain(dq.iter())
        .chain(tau.iter())
        .all(|v| v.is_finite());
    if finite {
        Ok(())
    } else {
        Err(DynamicsError::NonFinite)
    }
}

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
        self.rnea_with(&rot, &pos, dq, ddq, gravity)
    }

    fn rnea_with(
        &self,
        rot: &[Matrix3<f64>; N],
        pos: &[Vector3<f64>; N],
        dq: &SVector<f64, N>,
        ddq: &SVector<f64, N>,
        gravity: &Vector3<f64>,
    ) -> SVector<f64, N> {
        // Forward pass: angular velocity w, angular acceleration dw and linear acceleration a of
        // each body origin, in body coordinates; then the net force f and moment n about the
        // origin that the body needs.
        let mut force = [Vector3::zeros(); N];
        let mut moment = [Vector3::zeros(); N];
        let mut w = Vector3::zeros();
        let mut dw = Vector3::zeros();
        let mut a = -gravity;
        for i in 0..N {
            let r = &rot[i];
            let p = &pos[i];
            // Acceleration of the new origin, still in parent coordinates.
            let a_parent = a + dw.cross(p) + w.cross(&w.cross(p));
            let w_in = mat3::tr_mul_v(r, &w);
            let dw_in = mat3::tr_mul_v(r, &dw);
            match self.joints[i].kind {
                JointKind::Revolute => {
                    w = w_in + EZ * dq[i];
                    dw = dw_in + w_in.cross(&(EZ * dq[i])) + EZ * ddq[i];
                    a = mat3::tr_mul_v(r, &a_parent);
                }
                JointKind::Prismatic => {
                    w = w_in;
                    dw = dw_in;
                    a = mat3::tr_mul_v(r, &a_parent) + EZ * ddq[i] + w.cross(&(EZ * dq[i])) * 2.0;
                }
            }
            let b = &self.bodies[i];
            let a_com = a + dw.cross(&b.com) + w.cross(&w.cross(&b.com));
            let f = a_com * b.mass;
            force[i] = f;
            moment[i] = mat3::mul_v(&b.inertia_com, &dw)
                + w.cross(&mat3::mul_v(&b.inertia_com, &w))
                + b.com.cross(&f);
        }
        // Backward pass: accumulate the forces of the children, project on the joint axes.
        let mut tau = SVector::<f64, N>::zeros();
        for i in (0..N).rev() {
            if i + 1 < N {
                let f_child = mat3::mul_v(&rot[i + 1], &force[i + 1]);
                let n_child = mat3::mul_v(&rot[i + 1], &moment[i + 1]) + pos[i + 1].cross(&f_child);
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

    /// [`Model::gravity_torque`] from this cycle's [`Kinematics`] (no sines and cosines
    /// recomputed; bit-identical to `gravity_torque(q)` for the `q` of `kin`). RT-safe.
    pub fn gravity_torque_with(&self, kin: &Kinematics<N>) -> SVector<f64, N> {
        let zero = SVector::zeros();
        self.rnea_with(&kin.joint_rot, &kin.joint_pos, &zero, &zero, &self.gravity)
    }

    /// [`Model::coriolis_torque`] from this cycle's [`Kinematics`] (bit-identical). RT-safe.
    pub fn coriolis_torque_with(
        &self,
        kin: &Kinematics<N>,
        dq: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        let zero = SVector::zeros();
        self.rnea_with(&kin.joint_rot, &kin.joint_pos, dq, &zero, &Vector3::zeros())
    }

    /// [`Model::nonlinear_effects`] from this cycle's [`Kinematics`] (bit-identical). RT-safe.
    pub fn nonlinear_effects_with(
        &self,
        kin: &Kinematics<N>,
        dq: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        let zero = SVector::zeros();
        self.rnea_with(&kin.joint_rot, &kin.joint_pos, dq, &zero, &self.gravity)
    }

    /// [`Model::mass_matrix`] (CRBA) from this cycle's [`Kinematics`] (bit-identical). RT-safe.
    pub fn mass_matrix_with(&self, kin: &Kinematics<N>) -> SMatrix<f64, N, N> {
        self.crba_with(&kin.joint_rot, &kin.joint_pos)
    }

    /// Joint-space inertia matrix M(q), armature on the diagonal (composite rigid-body
    /// algorithm). RT-safe.
    pub fn crba(&self, q: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        let (rot, pos) = transforms(self, q);
        self.crba_with(&rot, &pos)
    }

    /// CRBA in the base frame (as Pinocchio does): every body inertia is taken about the base
    /// origin, so composite inertias are plain sums and `M(j, i) = S_jᵀ (I_i^c S_i)` needs no
    /// transform down the chain. Measured 2x faster than the body-frame recursion.
    fn crba_with(&self, rot: &[Matrix3<f64>; N], pos: &[Vector3<f64>; N]) -> SMatrix<f64, N, N> {
        // Motion subspace of each joint in the base: angular w and the velocity v of the body
        // point at the base origin; and the composite inertia of the subtree from each body on
        // (mass, first moment h, rotational inertia as 6 unique entries).
        let mut s_w = [Vector3::zeros(); N];
        let mut s_v = [Vector3::zeros(); N];
        let mut mass = [0.0; N];
        let mut h = [Vector3::zeros(); N];
        let mut inertia = [Sym3::default(); N];
        let mut r_w = Matrix3::identity();
        let mut p_w = Vector3::zeros();
        for i in 0..N {
            p_w += mat3::mul_v(&r_w, &pos[i]);
            r_w = mat3::mul(&r_w, &rot[i]);
            let z = Vector3::new(r_w.m13, r_w.m23, r_w.m33);
            (s_w[i], s_v[i]) = match self.joints[i].kind {
                JointKind::Revolute => (z, p_w.cross(&z)),
                JointKind::Prismatic => (Vector3::zeros(), z),
            };
            let b = &self.bodies[i];
            let hr = mat3::mul_v(&r_w, &b.h);
            mass[i] = b.mass;
            h[i] = hr + p_w * b.mass;
            inertia[i] = Sym3::congruence(&r_w, &b.inertia_origin).shifted(&p_w, &hr, b.mass);
        }
        let mut m = SMatrix::<f64, N, N>::zeros();
        for i in (0..N).rev() {
            if i + 1 < N {
                mass[i] += mass[i + 1];
                h[i] += h[i + 1];
                inertia[i] = inertia[i].add(&inertia[i + 1]);
            }
            // Spatial force of the composite body for a unit motion of joint i:
            // n = I w + h x v, f = m v - h x w.
            let n = inertia[i].mul_v(&s_w[i]) + h[i].cross(&s_v[i]);
            let f = s_v[i] * mass[i] - h[i].cross(&s_w[i]);
            for j in 0..i {
                let mji = s_w[j].dot(&n) + s_v[j].dot(&f);
                m[(j, i)] = mji;
                m[(i, j)] = mji;
            }
            m[(i, i)] = s_w[i].dot(&n) + s_v[i].dot(&f) + self.armature[i];
        }
        m
    }

    /// Forward dynamics `ddq = M(q)^-1 (tau - C(q,dq) dq - g(q))`. Uses CRBA + Cholesky, measured
    /// faster than ABA on the Panda (see `cargo bench -p osif-bench --bench model`). RT-safe.
    pub fn forward_dynamics(
        &self,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, DynamicsError> {
        all_finite(q, dq, tau)?;
        // One set of joint transforms (the sines and cosines) serves both.
        let (rot, pos) = transforms(self, q);
        let m = self.crba_with(&rot, &pos);
        let bias = self.rnea_with(&rot, &pos, dq, &SVector::zeros(), &self.gravity);
        let chol = Cholesky::new(m).ok_or(DynamicsError::SingularMassMatrix)?;
        let ddq = chol.solve(&(tau - bias));
        if ddq.iter().all(|v| v.is_finite()) {
            Ok(ddq)
        } else {
            Err(DynamicsError::NonFinite)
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
        all_finite(q, dq, tau)?;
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
            let w_in = mat3::tr_mul_v(&rot[i], &w);
            let v_in = mat3::tr_mul_v(&rot[i], &(v + w.cross(&pos[i])));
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
            let n = mat3::mul_v(&b.inertia_origin, &w) + b.h.cross(&v);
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
            let a = ia_a[i] - mat3::outer(&uw, &(uw * di));
            let b = ia_b[i] - mat3::outer(&uw, &(uv * di));
            let c = ia_c[i] - mat3::outer(&uv, &(uv * di));
            let pn = pa_n[i] + mat3::mul_v(&a, &c_w[i]) + mat3::mul_v(&b, &c_v[i]) + uw * (ui * di);
            let pf =
                pa_f[i] + mat3::tr_mul_v(&b, &c_w[i]) + mat3::mul_v(&c, &c_v[i]) + uv * (ui * di);
            // To the parent frame: Xᵀ Ia X with X = [E 0; -E rx, E], E = Rᵀ, which is
            // A' - B' rx + rx B'ᵀ - rx C' rx, B' + rx C', C' for the rotated blocks ' = R . Rᵀ.
            let r = &rot[i];
            let a2 = mat3::congruence(r, &a);
            let b2 = mat3::mul_t(&mat3::mul(r, &b), r);
            let c2 = mat3::congruence(r, &c);
            let px = pos[i].cross_matrix();
            let pxc = mat3::mul(&px, &c2);
            let b2px = mat3::mul(&b2, &px);
            // rx B'ᵀ = -(B' rx)ᵀ since rxᵀ = -rx.
            ia_a[i - 1] += a2 - b2px - b2px.transpose() - mat3::mul(&pxc, &px);
            ia_b[i - 1] += b2 + pxc;
            ia_c[i - 1] += c2;
            let pf_parent = mat3::mul_v(r, &pf);
            pa_n[i - 1] += mat3::mul_v(r, &pn) + pos[i].cross(&pf_parent);
            pa_f[i - 1] += pf_parent;
        }

        // Pass 3: accelerations from the base (accelerating at -gravity) to the tip.
        let mut ddq = SVector::<f64, N>::zeros();
        let mut aw = Vector3::zeros();
        let mut av = -self.gravity;
        for i in 0..N {
            let aw_i = mat3::tr_mul_v(&rot[i], &aw) + c_w[i];
            let av_i = mat3::tr_mul_v(&rot[i], &(av - pos[i].cross(&aw))) + c_v[i];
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
            Err(DynamicsError::NonFinite)
        }
    }
}
