//! High-level controller maths (`cargo bench -p osif-bench --bench control`): fuzzy α, impact
//! gains, SDRE gains.
//!
//! Anchors (bench/data/osif_math.json `timing`, CPython on this 2-core machine): SciPy's
//! `solve_continuous_are` ~482 us (2x2) / ~513 us (3x3); Python closed forms ~1.8 us (impact)
//! and ~130 us (SDRE quartic). Goal: SDRE gains <= 1 us.

use criterion::{Criterion, criterion_group, criterion_main};
use osif_control::adapt::AdaptParams;
use osif_control::force::{Sdre, SdreInput, SdreParams, quartic_real_roots};
use osif_control::fuzzy::{Engine, SwitchingParams};
use osif_control::impact::{ImpactLqr, ImpactParams};
use std::hint::black_box;

fn bench_control(c: &mut Criterion) {
    let mut g = c.benchmark_group("control");

    let fuzzy = Engine::osif_force_only(&SwitchingParams::default()).unwrap();
    g.bench_function("fuzzy_alpha_force_only", |b| {
        b.iter(|| fuzzy.evaluate1(black_box(&[6.0])))
    });
    let two = Engine::osif_two_input(&SwitchingParams::default()).unwrap();
    g.bench_function("fuzzy_alpha_two_input", |b| {
        b.iter(|| two.evaluate1(black_box(&[6.0, 0.002])))
    });

    let adapt = AdaptParams::default();
    g.bench_function("adaptation", |b| {
        b.iter(|| adapt.impedance(black_box(0.55)))
    });

    let ip = ImpactParams::default();
    g.bench_function("impact_gains", |b| {
        b.iter(|| ImpactLqr::new(black_box(&ip)))
    });

    // A typical in-contact state: 20 N of 30 N, pressing slowly, full contact impedance.
    let sdre = Sdre::new(SdreParams::default()).unwrap();
    let input = SdreInput {
        f_hat: 20.0,
        xdot: -0.01,
        x: -0.002,
        int_f_hat: 12.0,
        int_f_ref: 24.0,
        k_t: 2000.0,
        d_t: 2000.0,
    };
    assert!(sdre.solve(&input).solvable);
    g.bench_function("sdre_gains", |b| b.iter(|| sdre.solve(black_box(&input))));
    let partial = SdreInput {
        f_hat: 6.0,
        k_t: 437.36,
        d_t: 593.624,
        x: -0.0006,
        ..input
    };
    g.bench_function("sdre_gains_partial_contact", |b| {
        b.iter(|| sdre.solve(black_box(&partial)))
    });
    g.bench_function("quartic_real_roots", |b| {
        b.iter(|| quartic_real_roots(black_box([800.0, 1.3e5, 8.0e6, -4.0e6])))
    });
    g.finish();
}

/// The whole Figure-2 chain on a recorded probe (every phase: tare, approach, contact, hold).
fn bench_controller_step(c: &mut Criterion) {
    use osif_control::controller::EstimatorKind;
    let mut g = c.benchmark_group("controller");
    for est in [
        EstimatorKind::Ekf,
        EstimatorKind::Observer,
        EstimatorKind::Sensor,
    ] {
        let rec = osif_bench::probe_recording::record_probe(est, 6000).unwrap();
        let mut ctrl = rec.controller.clone();
        let mut out = *ctrl.last_output();
        let mut k = 0;
        g.bench_function(format!("step_{}", est.as_str()), |b| {
            b.iter(|| {
                if k == rec.inputs.len() {
                    k = 0;
                    ctrl = rec.controller.clone();
                }
                if k == rec.start_cycle {
                    ctrl.start_task(rec.task).unwrap();
                }
                ctrl.step(black_box(&rec.inputs[k]), &mut out);
                k += 1;
            })
        });
        if est == EstimatorKind::Ekf {
            // The `[rt] warm-compute` dry pass at a recorded state (what the spin runs before a
            // deadline): the step beside it shows the share of the cycle it touches.
            let mut ctrl = rec.controller.clone();
            ctrl.start_task(rec.task).unwrap();
            for input in &rec.inputs[..rec.inputs.len().min(3000)] {
                ctrl.step(input, &mut out);
            }
            let s = rec.inputs[rec.inputs.len().min(3000) - 1].state;
            g.bench_function("warm_ekf", |b| {
                b.iter(|| ctrl.warm(black_box(&s.q), black_box(&s.dq)))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_control, bench_controller_step);
criterion_main!(benches);
