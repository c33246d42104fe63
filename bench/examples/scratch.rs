#![allow(clippy::unwrap_used)]
use osif_hal::JointVector;
use osif_hal::model::{ModelConfig, PandaModel};
use std::hint::black_box;
fn time<F: FnMut()>(name: &str, mut f: F) {
    if let Ok(o) = std::env::var("ONLY") { if o != name { return; } }
    let n: u64 = std::env::var("N").map(|s| s.parse().unwrap()).unwrap_or(2_000_000);
    for _ in 0..10000 { f(); }
    let t = std::time::Instant::now();
    for _ in 0..n { f(); }
    println!("{name:30} {:.1} ns", t.elapsed().as_nanos() as f64 / n as f64);
}
fn main() {
    let m = PandaModel::from_urdf_file("models/panda.urdf", &ModelConfig::default()).unwrap();
    let q = JointVector::from_column_slice(&[0.3, -0.6, 0.2, -2.1, 0.4, 1.7, 0.9]);
    let dq = JointVector::from_column_slice(&[0.5, -0.4, 0.8, 0.3, -1.1, 0.9, 1.5]);
    time("fk", || { black_box(m.forward_kinematics(black_box(&q))); });
    time("crba", || { black_box(m.crba(black_box(&q))); });
    time("rnea", || { black_box(m.rnea(black_box(&q), black_box(&dq), black_box(&dq))); });
    extra();
    extra2();
    time("sincos7", || { let q = black_box(&q); let mut a = 0.0; for i in 0..7 { let (s,c) = q[i].sin_cos(); a += s*c; } black_box(a); });
}
#[allow(dead_code)]
fn extra() {
    use nalgebra::{Matrix3, Vector3};
    let a: [Matrix3<f64>; 7] = std::array::from_fn(|i| Matrix3::from_fn(|r, c| (r * 3 + c + i) as f64 * 0.1));
    time("7 matmul chain", || { let a = black_box(&a); let mut r = Matrix3::<f64>::identity(); for i in 0..7 { r *= a[i]; } black_box(r); });
    time("7 matvec", || { let a = black_box(&a); let mut v = Vector3::new(1.0,2.0,3.0); for i in 0..7 { v = a[i] * v; } black_box(v); });
    time("7 RIRt", || { let a = black_box(&a); let mut s = Matrix3::<f64>::zeros(); for i in 0..7 { s += a[i] * a[(i+1)%7] * a[i].transpose(); } black_box(s); });
}
#[inline(always)]
fn mm(a: &nalgebra::Matrix3<f64>, b: &nalgebra::Matrix3<f64>) -> nalgebra::Matrix3<f64> {
    let a = a.as_slice(); let b = b.as_slice();
    // column-major: a[r + 3c]
    let mut o = [0.0; 9];
    for c in 0..3 { for r in 0..3 { o[r + 3*c] = a[r]*b[3*c] + a[r+3]*b[3*c+1] + a[r+6]*b[3*c+2]; } }
    nalgebra::Matrix3::from_column_slice(&o)
}
#[allow(dead_code)]
fn extra2() {
    use nalgebra::Matrix3;
    let a: [Matrix3<f64>; 7] = std::array::from_fn(|i| Matrix3::from_fn(|r, c| (r * 3 + c + i) as f64 * 0.1));
    time("7 mm chain explicit", || { let a = black_box(&a); let mut r = Matrix3::<f64>::identity(); for i in 0..7 { r = mm(&r, &a[i]); } black_box(r); });
    time("7 RIRt explicit", || { let a = black_box(&a); let mut s = Matrix3::<f64>::zeros(); for i in 0..7 { s += mm(&mm(&a[i], &a[(i+1)%7]), &a[i].transpose()); } black_box(s); });
}
