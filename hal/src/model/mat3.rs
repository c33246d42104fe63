//! Explicit 3x3 products for the hot loops.
//!
//! Why by hand: nalgebra's generic fixed-size product (`Matrix3 * Matrix3`) compiles to about
//! twice the instructions of the written-out formula (measured: a chain of seven products
//! 87 ns vs 48 ns; `R I Rᵀ` x7 148 ns vs 112 ns on this machine), and these products are most
//! of CRBA's and ABA's work. Everything else stays nalgebra.

use nalgebra::{Matrix3, Vector3};

/// `a * b`.
#[inline(always)]
pub(crate) fn mul(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::new(
        a.m11 * b.m11 + a.m12 * b.m21 + a.m13 * b.m31,
        a.m11 * b.m12 + a.m12 * b.m22 + a.m13 * b.m32,
        a.m11 * b.m13 + a.m12 * b.m23 + a.m13 * b.m33,
        a.m21 * b.m11 + a.m22 * b.m21 + a.m23 * b.m31,
        a.m21 * b.m12 + a.m22 * b.m22 + a.m23 * b.m32,
        a.m21 * b.m13 + a.m22 * b.m23 + a.m23 * b.m33,
        a.m31 * b.m11 + a.m32 * b.m21 + a.m33 * b.m31,
        a.m31 * b.m12 + a.m32 * b.m22 + a.m33 * b.m32,
        a.m31 * b.m13 + a.m32 * b.m23 + a.m33 * b.m33,
    )
}

/// `a * bᵀ`.
#[inline(always)]
pub(crate) fn mul_t(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::new(
        a.m11 * b.m11 + a.m12 * b.m12 + a.m13 * b.m13,
        a.m11 * b.m21 + a.m12 * b.m22 + a.m13 * b.m23,
        a.m11 * b.m31 + a.m12 * b.m32 + a.m13 * b.m33,
        a.m21 * b.m11 + a.m22 * b.m12 + a.m23 * b.m13,
        a.m21 * b.m21 + a.m22 * b.m22 + a.m23 * b.m23,
        a.m21 * b.m31 + a.m22 * b.m32 + a.m23 * b.m33,
        a.m31 * b.m11 + a.m32 * b.m12 + a.m33 * b.m13,
        a.m31 * b.m21 + a.m32 * b.m22 + a.m33 * b.m23,
        a.m31 * b.m31 + a.m32 * b.m32 + a.m33 * b.m33,
    )
}

/// `r * s * rᵀ` for a symmetric `s`; the result is exactly symmetric.
#[inline(always)]
pub(crate) fn congruence(r: &Matrix3<f64>, s: &Matrix3<f64>) -> Matrix3<f64> {
    let a = mul(r, s);
    let e11 = a.m11 * r.m11 + a.m12 * r.m12 + a.m13 * r.m13;
    let e12 = a.m11 * r.m21 + a.m12 * r.m22 + a.m13 * r.m23;
    let e13 = a.m11 * r.m31 + a.m12 * r.m32 + a.m13 * r.m33;
    let e22 = a.m21 * r.m21 + a.m22 * r.m22 + a.m23 * r.m23;
    let e23 = a.m21 * r.m31 + a.m22 * r.m32 + a.m23 * r.m33;
    let e33 = a.m31 * r.m31 + a.m32 * r.m32 + a.m33 * r.m33;
    Matrix3::new(e11, e12, e13, e12, e22, e23, e13, e23, e33)
}

/// `a bᵀ`.
#[inline(always)]
pub(crate) fn outer(a: &Vector3<f64>, b: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(
        a.x * b.x,
        a.x * b.y,
        a.x * b.z,
        a.y * b.x,
        a.y * b.y,
        a.y * b.z,
        a.z * b.x,
        a.z * b.y,
        a.z * b.z,
    )
}

/// `a * v`.
#[inline(always)]
pub(crate) fn mul_v(a: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        a.m11 * v.x + a.m12 * v.y + a.m13 * v.z,
        a.m21 * v.x + a.m22 * v.y + a.m23 * v.z,
        a.m31 * v.x + a.m32 * v.y + a.m33 * v.z,
    )
}

/// `aᵀ * v`.
#[inline(always)]
pub(crate) fn tr_mul_v(a: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        a.m11 * v.x + a.m21 * v.y + a.m31 * v.z,
        a.m12 * v.x + a.m22 * v.y + a.m32 * v.z,
        a.m13 * v.x + a.m23 * v.y + a.m33 * v.z,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn explicit_products_equal_nalgebra() {
        let a = Matrix3::from_fn(|r, c| (r * 3 + c) as f64 * 0.7 - 1.3);
        let b = Matrix3::from_fn(|r, c| ((r + 2 * c) % 5) as f64 - 2.1);
        let s = b + b.transpose();
        let v = Vector3::new(0.3, -1.2, 2.5);
        assert!((mul(&a, &b) - a * b).norm() < 1e-12);
        assert!((mul_t(&a, &b) - a * b.transpose()).norm() < 1e-12);
        assert!((congruence(&a, &s) - a * s * a.transpose()).norm() < 1e-12);
        assert!((mul_v(&a, &v) - a * v).norm() < 1e-12);
        assert!((outer(&v, &(v * 2.0)) - v * (v * 2.0).transpose()).norm() < 1e-12);
        assert!((tr_mul_v(&a, &v) - a.transpose() * v).norm() < 1e-12);
    }
}
