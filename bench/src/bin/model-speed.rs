//! `model-speed [--batches B] [--calls C]`: times the model algorithms on the Panda with the same
//! method, state and URDF as `bench/pinocchio/pinocchio_speed.cpp`, so that
//! `bench/pinocchio/compare.sh` can put osif and Pinocchio side by side from one run.
//! Prints one line per algorithm: `name median_ns p99_ns` (per call, over batch means).
//! For the statistically careful figures use `cargo bench -p osif-bench --bench model`.

use clap::Parser;
use osif_hal::JointVector;
use osif_hal::model::{ModelConfig, PandaModel};
use std::hint::black_box;
use std::time::Instant;

#[derive(Parser)]
struct Args {
    /// Number of timed batches.
    #[arg(long, default_value_t = 200)]
    batches: usize,
    /// Calls per batch.
    #[arg(long, default_value_t = 5000)]
    calls: usize,
    /// URDF (default: models/panda.urdf of this repository).
    #[arg(long)]
    urdf: Option<String>,
}

fn time(name: &str, batches: usize, calls: usize, mut f: impl FnMut()) {
    for _ in 0..calls {
        f();
    }
    let mut per_call: Vec<f64> = (0..batches)
        .map(|_| {
            let t0 = Instant::now();
            for _ in 0..calls {
                f();
            }
            t0.elapsed().as_nanos() as f64 / calls as f64
        })
        .collect();
    per_call.sort_by(f64::total_cmp);
    let median = per_call[batches / 2];
    let p99 = per_call[((0.99 * batches as f64) as usize).min(batches - 1)];
    println!("{name} {median:.1} {p99:.1}");
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let urdf = args
        .urdf
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../models/panda.urdf").into());
    let m = PandaModel::from_urdf_file(&urdf, &ModelConfig::default())?;
    let q = JointVector::from_column_slice(&[0.3, -0.6, 0.2, -2.1, 0.4, 1.7, 0.9]);
    let dq = JointVector::from_column_slice(&[0.5, -0.4, 0.8, 0.3, -1.1, 0.9, 1.5]);
    let ddq = JointVector::from_column_slice(&[2.0, -1.0, 3.0, 1.5, -4.0, 6.0, 8.0]);
    let tau = m.rnea(&q, &dq, &ddq);
    let (b, c) = (args.batches.max(1), args.calls.max(1));
    time("fk", b, c, || {
        black_box(m.forward_kinematics(black_box(&q)));
    });
    time("fk+jacobian", b, c, || {
        let kin = m.forward_kinematics(black_box(&q));
        black_box(m.flange_jacobian(&kin));
    });
    time("rnea", b, c, || {
        black_box(m.rnea(black_box(&q), black_box(&dq), black_box(&ddq)));
    });
    time("gravity", b, c, || {
        black_box(m.gravity_torque(black_box(&q)));
    });
    time("crba", b, c, || {
        black_box(m.crba(black_box(&q)));
    });
    time("aba", b, c, || {
        black_box(m.aba(black_box(&q), black_box(&dq), black_box(&tau)).ok());
    });
    time("forward_dynamics", b, c, || {
        black_box(
            m.forward_dynamics(black_box(&q), black_box(&dq), black_box(&tau))
                .ok(),
        );
    });
    Ok(())
}
