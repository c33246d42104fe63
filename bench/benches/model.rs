//! Model algorithms on the Panda (`cargo bench -p osif-bench --bench model`).
//!
//! Anchor: Pinocchio 4.1, C++ -O3, on the 2-core development machine, same URDF:
//! RNEA 0.81-0.85 us, CRBA 0.38-0.43 us, ABA 1.85-1.92 us.

use criterion::{Criterion, criterion_group, criterion_main};
use osif_hal::JointVector;
use osif_hal::model::{ModelConfig, PandaModel};
use std::hint::black_box;

fn model() -> PandaModel {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/panda.urdf");
    PandaModel::from_urdf_file(urdf, &ModelConfig::default()).expect("panda.urdf loads")
}

fn state() -> (JointVector, JointVector, JointVector) {
    let q = JointVector::from_column_slice(&[0.3, -0.6, 0.2, -2.1, 0.4, 1.7, 0.9]);
    let dq = JointVector::from_column_slice(&[0.5, -0.4, 0.8, 0.3, -1.1, 0.9, 1.5]);
    let ddq = JointVector::from_column_slice(&[2.0, -1.0, 3.0, 1.5, -4.0, 6.0, 8.0]);
    (q, dq, ddq)
}

fn bench_model(c: &mut Criterion) {
    let m = model();
    let (q, dq, ddq) = state();
    let tau = m.rnea(&q, &dq, &ddq);
    let mut g = c.benchmark_group("model");
    g.bench_function("fk", |b| b.iter(|| m.forward_kinematics(black_box(&q))));
    g.bench_function("fk+jacobian", |b| {
        b.iter(|| {
            let kin = m.forward_kinematics(black_box(&q));
            m.tcp_jacobian(&kin)
        })
    });
    g.bench_function("rnea", |b| {
        b.iter(|| m.rnea(black_box(&q), black_box(&dq), black_box(&ddq)))
    });
    g.bench_function("gravity", |b| b.iter(|| m.gravity_torque(black_box(&q))));
    g.bench_function("coriolis", |b| {
        b.iter(|| m.coriolis_torque(black_box(&q), black_box(&dq)))
    });
    g.bench_function("crba", |b| b.iter(|| m.crba(black_box(&q))));
    g.bench_function("forward_dynamics(crba+cholesky)", |b| {
        b.iter(|| m.forward_dynamics(black_box(&q), black_box(&dq), black_box(&tau)))
    });
    g.bench_function("aba", |b| {
        b.iter(|| m.aba(black_box(&q), black_box(&dq), black_box(&tau)))
    });
    g.finish();
}

criterion_group!(benches, bench_model);
criterion_main!(benches);
