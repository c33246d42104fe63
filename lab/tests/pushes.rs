//! §IX-D as the paper ran it: pushes by hand on the impedance-controlled arm in free space
//! (`push-free`), the estimated wrench against the true push. Goals: wrench RMSE ≤ 1 N and lag
//! ≤ 10 ms (EKF). The metric can fail: a 100× slower EKF (process noise × 0.01) lags beyond it.

use osif_control::task::TaskKind;
use osif_lab::pushes::push_metrics;
use osif_lab::{Inputs, shipped, sweep};
use osif_testkit::paths::scenario_dir;

fn push_run(estimator: &str, noise_scale: Option<f64>) -> Inputs {
    let mut i = shipped(&scenario_dir(), "push-free", TaskKind::Probe).unwrap();
    i.task = "hold".into();
    i.max_time_s = 7.0;
    i.estimator = Some(estimator.into());
    i.ekf_process_noise_scale = noise_scale;
    i.name = format!("push-free {estimator} x{}", noise_scale.unwrap_or(1.0));
    i
}

#[test]
fn pushes_in_free_space_are_estimated_within_1_n_and_10_ms() {
    let inputs = [
        push_run("ekf", None),
        push_run("observer", None),
        push_run("ekf", Some(0.01)),
    ];
    let runs = sweep::run_parallel(&inputs, 0, false).unwrap();
    let m: Vec<_> = runs.iter().map(|r| push_metrics(r).unwrap()).collect();
    for (i, x) in inputs.iter().zip(&m) {
        println!("{}: {x:?}", i.name);
    }
    for r in &runs {
        assert!(
            r.fault_codes.is_empty(),
            "{}: {:?}",
            r.inputs.name,
            r.fault_codes
        );
    }
    let ekf = &m[0];
    assert_eq!(ekf.pushes, 4);
    assert!(ekf.peak_true_n > 14.0, "the pushes act: {ekf:?}");
    assert!(ekf.wrench_rmse_n <= 1.0, "EKF RMSE {ekf:?}");
    assert!(ekf.lag_s <= 0.010, "EKF lag {ekf:?}");
    // A sluggish estimator fails the lag goal: the metric can show it.
    assert!(m[2].lag_s > 0.010, "slow EKF {:?}", m[2]);
}
