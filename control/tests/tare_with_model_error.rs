//! The free-space tare of spec §3 on a plant the controller's model gets wrong: the
//! `assemble-aligned` scenario carries an undeclared 0.5 kg payload and 2 % link-mass errors,
//! so the sensorless (EKF) wrench estimate is biased by several newtons in free space. After
//! the tare the estimate the task logic uses must be unbiased over the whole approach, while
//! the raw estimate keeps the bias (otherwise the test would prove nothing). Through osifd's
//! cycle (`osif_rt::Cycle`) in lockstep.

use osif_control::controller::EstimatorKind;
use osif_control::task::{TaskParams, TaskPhase};
use osif_testkit::closed_loop::Rig;
use osif_testkit::paths::scenario;

/// Bounds. Measured on this scenario (seed 6): over 8704 free-space approach cycles the tared
/// mean is +0.043 N and the raw mean -5.98 N (the tare is -6.02 N: the 0.5 kg payload's
/// 4.9 N plus the mass errors). Without the tare the first bound fails by 20×; the second
/// fails if the scenario's model error stops biasing the estimate (the test would then prove
/// nothing).
const TARED_BOUND_N: f64 = 0.3;
const RAW_MIN_BIAS_N: f64 = 2.0;

#[test]
fn the_tare_removes_the_model_error_bias_over_the_free_space_approach() {
    let mut r = Rig::with_estimator(&scenario("assemble-aligned"), EstimatorKind::Ekf);
    let params = TaskParams::probe();
    params.validate(&Default::default()).unwrap();
    let (mut tared, mut raw) = (Vec::new(), Vec::new());
    let mut contact_at = None;
    for k in 0..10_000 {
        if k == 50 {
            r.start_task(params);
        }
        let truth = r.step_truth();
        let out = *r.output();
        assert_eq!(out.fault, None, "controller fault at cycle {k}");
        if truth.in_contact || truth.contact_wrench.norm() > 0.0 {
            contact_at = Some(truth.time_s);
            break;
        }
        // Free space, tare done (the approach only starts once it is), before any contact.
        if out.task_phase == Some(TaskPhase::Approach) {
            tared.push(out.wrench[2]);
            raw.push(out.wrench_raw[2]);
        }
    }
    assert!(contact_at.is_some(), "the probe never reached the shaft");
    assert!(
        tared.len() >= 200,
        "only {} free-space approach cycles",
        tared.len()
    );
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (m_tared, m_raw) = (mean(&tared), mean(&raw));
    println!(
        "approach in free space: {} cycles (contact at {:.3} s); mean f_z tared {m_tared:+.4} N, \
         raw {m_raw:+.4} N, tare {:+.4} N",
        tared.len(),
        contact_at.unwrap_or(f64::NAN),
        r.output().tare[2]
    );
    assert!(
        m_tared.abs() <= TARED_BOUND_N,
        "tared mean f_z {m_tared} N is not within ±{TARED_BOUND_N} N"
    );
    assert!(
        m_raw.abs() > RAW_MIN_BIAS_N,
        "raw mean f_z {m_raw} N: the scenario's model error no longer biases the estimate, \
         the test proves nothing"
    );
}
