//! The motion generator (`cargo bench -p osif-bench --bench motion`): one `step()` of a
//! Cartesian and of a joint move (sampling the Ruckig trajectory: what runs every cycle of a
//! move), and the per-move calculations that run once on the RT thread (`start_cartesian`,
//! `start_joint`, `stop`).
//!
//! Before criterion runs, the tail of `step()` is measured call by call (each call timed with
//! `Instant`, ~20-30 ns of the figure is the clock read) over 200 000 calls of repeated moves,
//! and printed as p50 / p99 / p99.9 / max. The machine is shared: the tail is partly the
//! machine's.

use criterion::{Criterion, criterion_group};
use nalgebra::{Rotation3, Vector3};
use osif_control::motion::{MotionConfig, MotionGenerator};
use osif_hal::JointVector;
use std::hint::black_box;
use std::time::Instant;

fn poses() -> (Vector3<f64>, Rotation3<f64>, Vector3<f64>, Rotation3<f64>) {
    let p0 = Vector3::new(0.31, 0.0, 0.49);
    let r0 = Rotation3::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let p1 = p0 + Vector3::new(0.1, 0.2, -0.2);
    let r1 = r0 * Rotation3::from_euler_angles(0.1, -0.2, 0.4);
    (p0, r0, p1, r1)
}

fn joints() -> (JointVector, JointVector) {
    let q0 = osif_hal::panda::ready_q();
    let q1 = q0 + JointVector::from([0.8, 0.3, -0.4, 0.5, 0.2, -0.3, 0.6]);
    (q0, q1)
}

fn percentiles(name: &str, mut ns: Vec<u64>) {
    ns.sort_unstable();
    let at = |p: f64| ns[((ns.len() as f64 - 1.0) * p) as usize];
    println!(
        "tail: {name}: p50 {} ns, p99 {} ns, p99.9 {} ns, max {} ns ({} calls)",
        at(0.5),
        at(0.99),
        at(0.999),
        ns[ns.len() - 1],
        ns.len()
    );
}

fn report_tail() {
    let cfg = MotionConfig::default();
    let (p0, r0, p1, r1) = poses();
    let (q0, q1) = joints();
    let mut g = MotionGenerator::new(0.001).unwrap();
    for cartesian in [true, false] {
        let mut ns = Vec::with_capacity(200_000);
        while ns.len() < 200_000 {
            if cartesian {
                g.start_cartesian(&p0, &r0, &p1, &r1, &cfg.cartesian_limits())
                    .unwrap();
            } else {
                g.start_joint(&q0, &q1, &cfg.joint_limits()).unwrap();
            }
            while !g.is_done() && ns.len() < 200_000 {
                let t = Instant::now();
                black_box(g.step());
                ns.push(t.elapsed().as_nanos() as u64);
            }
        }
        percentiles(
            if cartesian {
                "step (Cartesian move)"
            } else {
                "step (joint move)"
            },
            ns,
        );
    }
}

fn bench_motion(c: &mut Criterion) {
    let mut grp = c.benchmark_group("motion");
    let cfg = MotionConfig::default();
    let (p0, r0, p1, r1) = poses();
    let (q0, q1) = joints();
    let mut g = MotionGenerator::new(0.001).unwrap();

    // step(): restart the move when it ends, so every timed call samples a moving trajectory.
    g.start_cartesian(&p0, &r0, &p1, &r1, &cfg.cartesian_limits())
        .unwrap();
    grp.bench_function("step_cartesian", |b| {
        b.iter(|| {
            if g.is_done() {
                g.start_cartesian(&p0, &r0, &p1, &r1, &cfg.cartesian_limits())
                    .unwrap();
            }
            black_box(g.step().position)
        })
    });
    g.start_joint(&q0, &q1, &cfg.joint_limits()).unwrap();
    grp.bench_function("step_joint", |b| {
        b.iter(|| {
            if g.is_done() {
                g.start_joint(&q0, &q1, &cfg.joint_limits()).unwrap();
            }
            black_box(g.step().q)
        })
    });
    grp.bench_function("start_cartesian", |b| {
        b.iter(|| {
            g.start_cartesian(
                black_box(&p0),
                &r0,
                black_box(&p1),
                &r1,
                &cfg.cartesian_limits(),
            )
        })
    });
    grp.bench_function("start_joint", |b| {
        b.iter(|| g.start_joint(black_box(&q0), black_box(&q1), &cfg.joint_limits()))
    });
    grp.bench_function("stop_joint_mid_move", |b| {
        b.iter(|| {
            g.start_joint(&q0, &q1, &cfg.joint_limits()).unwrap();
            for _ in 0..300 {
                g.step();
            }
            g.stop();
            black_box(g.stop_duration())
        })
    });
    grp.finish();
}

criterion_group!(benches, bench_motion);

fn main() {
    report_tail();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
