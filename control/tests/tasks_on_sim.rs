//! The whole controller (Figure 2) closed around the simulated Panda through osifd's cycle
//! (`osif_rt::Cycle`: controller → safety guard → write): probe and assembly tasks end to
//! end, with the simulator's ground truth.

use osif_control::controller::EstimatorKind;
use osif_control::task::{TaskOutcome, TaskParams};
use osif_testkit::closed_loop::run_task;
use osif_testkit::paths::scenario;

fn probe(f_imp: f64) -> TaskParams {
    TaskParams {
        f_imp_max: f_imp,
        hold_s: 1.0,
        max_travel_m: 0.05,
        timeout_s: 20.0,
        ..TaskParams::probe()
    }
}

#[test]
fn sensorless_probe_keeps_the_impact_limit_and_settles_at_f_ref() {
    let p = probe(10.0);
    let r = run_task(&scenario("probe-10n"), EstimatorKind::Ekf, p, 15.0);
    r.print_summary("probe-10n ekf", &p);
    assert_eq!(r.outcome, Some(TaskOutcome::Completed));
    assert_eq!(r.guard_fault, None);
    assert_eq!(r.controller_faults, 0);
    assert!(r.peak_impact_force() <= p.f_imp_max, "impact limit");
    assert!((r.hold_force() - p.f_ref).abs() < 1.5, "hold force");
}

#[test]
fn probe_with_20n_limit_and_each_estimator_completes_within_the_limit() {
    for (scn, f_imp) in [
        ("probe-20n", 20.0),
        ("probe-stiff", 10.0),
        ("probe-soft", 10.0),
    ] {
        for est in [
            EstimatorKind::Ekf,
            EstimatorKind::Observer,
            EstimatorKind::Sensor,
        ] {
            let p = probe(f_imp);
            let r = run_task(&scenario(scn), est, p, 20.0);
            r.print_summary(&format!("{scn} {}", est.as_str()), &p);
            assert_eq!(r.outcome, Some(TaskOutcome::Completed), "{scn} {est:?}");
            assert_eq!(r.guard_fault, None);
            assert!(
                r.peak_impact_force() <= p.f_imp_max,
                "{scn} {est:?}: impact limit"
            );
            assert!(
                (r.hold_force() - p.f_ref).abs() < 2.0,
                "{scn} {est:?}: hold force"
            );
            assert!(r.peak_force() < 1.2 * p.f_ref, "{scn} {est:?}: overshoot");
        }
    }
}

#[test]
fn probe_in_free_space_aborts_at_max_travel_with_its_reason() {
    let p = TaskParams {
        max_travel_m: 0.01,
        ..probe(20.0)
    };
    let r = run_task(&scenario("free"), EstimatorKind::Ekf, p, 10.0);
    r.print_summary("free ekf", &p);
    assert_eq!(
        r.outcome,
        Some(TaskOutcome::Aborted(
            osif_control::task::AbortReason::NoContact
        ))
    );
    assert_eq!(r.peak_force(), 0.0);
}

#[test]
fn assembly_with_precollision_inserts_the_part() {
    for scn in ["assemble-aligned", "assemble-precollision"] {
        let p = TaskParams {
            hold_s: 0.5,
            timeout_s: 30.0,
            ..TaskParams::assemble()
        };
        let r = run_task(&scenario(scn), EstimatorKind::Ekf, p, 40.0);
        r.print_summary(scn, &p);
        assert_eq!(r.outcome, Some(TaskOutcome::Completed), "{scn}");
        assert_eq!(r.guard_fault, None);
        assert!(r.peak_impact_force() <= p.f_imp_max, "{scn}: impact limit");
    }
}

#[test]
#[ignore = "prints a trace"]
fn trace_probe() {
    let p = probe(10.0);
    let r = run_task(&scenario("probe-10n"), EstimatorKind::Ekf, p, 15.0);
    for s in r.log.iter().step_by(20) {
        println!(
            "t {:.3} f {:6.2} fhat {:6.2} a {:.3} {:?} k {:6.0} z {:.5} {:?}",
            s.t, s.f_true, s.f_hat, s.alpha, s.mode, s.k_t, s.tcp_z_true, s.phase
        );
    }
}
