//! The safety guard: whatever the controller or the robot does, the torque written is finite,
//! within the limits and rate-limited; each limit trips with its own code, latched until
//! recover; 19 missed deadlines in a row do not stop the robot, 20 do.

use osif_control::safety::{FaultCode, Guard, GuardInput, SafetyLimits};
use osif_hal::JointVector;
use osif_hal::panda::ready_q;
use proptest::prelude::*;

fn calm(tau: JointVector) -> GuardInput {
    GuardInput {
        q: ready_q(),
        dq: JointVector::zeros(),
        tau,
        tcp_speed: 0.005,
        contact_force: 10.0,
        estimator_healthy: true,
        missed_run: 0,
        stale_run: 0,
    }
}

fn guard() -> Guard {
    Guard::new(SafetyLimits::default()).unwrap()
}

#[test]
fn a_torque_step_is_spread_at_one_newton_metre_per_cycle() {
    let mut g = guard();
    let want = JointVector::from_element(5.0);
    for k in 1..=5 {
        let out = g.step(&calm(want));
        assert!(
            (out.tau[0] - k as f64).abs() < 1e-12,
            "cycle {k}: {}",
            out.tau[0]
        );
        assert!(out.fault.is_none());
    }
    assert_eq!(g.step(&calm(want)).tau, want);
}

#[test]
fn torques_saturate_at_87_and_12_newton_metres() {
    let mut g = guard();
    let mut out = g.step(&calm(JointVector::from_element(500.0)));
    for _ in 0..200 {
        out = g.step(&calm(JointVector::from_element(500.0)));
    }
    assert_eq!(out.tau[0], 87.0);
    assert_eq!(out.tau[6], 12.0);
    assert!(out.limited);
}

#[test]
fn a_nan_command_is_replaced_by_the_last_good_one_and_trips() {
    let mut g = guard();
    g.step(&calm(JointVector::from_element(0.5)));
    let mut bad = JointVector::from_element(0.5);
    bad[3] = f64::NAN;
    let out = g.step(&calm(bad));
    assert_eq!(out.fault, Some(FaultCode::NonFiniteCommand { joint: 3 }));
    assert!(out.tau.iter().all(|t| t.is_finite()));
}

#[test]
fn each_limit_trips_with_its_own_code_and_stays_latched_until_recover() {
    type Spoil = Box<dyn Fn(&mut GuardInput)>;
    let cases: Vec<(Spoil, FaultCode)> = vec![
        (
            Box::new(|i| i.q[3] = -0.07),
            FaultCode::JointPositionLimit { joint: 3 },
        ),
        (
            Box::new(|i| i.dq[5] = 3.0),
            FaultCode::JointVelocityLimit { joint: 5 },
        ),
        (
            Box::new(|i| i.dq[1] = f64::INFINITY),
            FaultCode::NonFiniteState,
        ),
        (Box::new(|i| i.tcp_speed = 0.8), FaultCode::TcpSpeedLimit),
        (
            Box::new(|i| i.contact_force = 61.0),
            FaultCode::ContactForceLimit,
        ),
        (
            Box::new(|i| i.contact_force = f64::NAN),
            FaultCode::ContactForceLimit,
        ),
        (
            Box::new(|i| i.estimator_healthy = false),
            FaultCode::EstimatorUnhealthy,
        ),
    ];
    for (spoil, code) in cases {
        let mut g = guard();
        let mut input = calm(JointVector::zeros());
        spoil(&mut input);
        assert_eq!(g.step(&input).fault, Some(code));
        // Latched even when the cause is gone.
        assert_eq!(g.step(&calm(JointVector::zeros())).fault, Some(code));
        g.recover();
        assert_eq!(g.step(&calm(JointVector::zeros())).fault, None);
    }
}

#[test]
fn nineteen_missed_deadlines_in_a_row_do_not_stop_the_robot_twenty_do() {
    let mut g = guard();
    for run in 1..=19 {
        let input = GuardInput {
            missed_run: run,
            ..calm(JointVector::zeros())
        };
        assert_eq!(g.step(&input).fault, None, "run {run}");
    }
    let input = GuardInput {
        missed_run: 20,
        ..calm(JointVector::zeros())
    };
    assert_eq!(
        g.step(&input).fault,
        Some(FaultCode::DeadlineMissed { run: 20 })
    );
}

#[test]
fn twenty_stale_samples_stop_the_robot_as_stale_state_and_a_mixed_run_as_a_deadline() {
    let at = |missed_run, stale_run| GuardInput {
        missed_run,
        stale_run,
        ..calm(JointVector::zeros())
    };
    // Stale samples alone: 19 run on, the 20th trips with its own code.
    let mut g = guard();
    for run in 1..=19 {
        assert_eq!(g.step(&at(0, run)).fault, None, "stale run {run}");
    }
    assert_eq!(
        g.step(&at(0, 20)).fault,
        Some(FaultCode::StaleState { run: 20 })
    );
    // Late cycles and stale samples are both lost cycles: 12 + 8 stop the robot at 20, as a
    // missed deadline (neither alone reached the limit); 12 + 7 do not.
    let mut g = guard();
    assert_eq!(g.step(&at(12, 7)).fault, None);
    assert_eq!(
        g.step(&at(12, 8)).fault,
        Some(FaultCode::DeadlineMissed { run: 20 })
    );
}

#[test]
fn a_tripped_guard_damps_motion_without_a_torque_step() {
    let mut g = guard();
    let push = JointVector::from_element(3.0);
    for _ in 0..10 {
        g.step(&calm(push));
    }
    let mut moving = calm(push);
    moving.dq = JointVector::from_element(0.1);
    moving.contact_force = 100.0;
    let out = g.step(&moving);
    assert_eq!(out.fault, Some(FaultCode::ContactForceLimit));
    // From 3 N m towards -D dq, at most 1 N m per cycle.
    assert!((out.tau[0] - 2.0).abs() < 1e-12);
    let mut last = out.tau;
    for _ in 0..20 {
        let out = g.step(&moving);
        assert!((out.tau - last).amax() <= 1.0 + 1e-12);
        last = out.tau;
    }
    assert!((last[0] + 20.0 * 0.1).abs() < 1e-12, "{}", last[0]);
}

#[test]
fn unusable_limits_are_refused() {
    let l = SafetyLimits {
        dtau_max: 0.0,
        ..SafetyLimits::default()
    };
    assert!(Guard::new(l).is_err());
    let l = SafetyLimits {
        q_margin: 2.0,
        ..SafetyLimits::default()
    };
    assert!(Guard::new(l).is_err());
    let mut l = SafetyLimits::default();
    l.tau_max[2] = f64::NAN;
    assert!(Guard::new(l).is_err());
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -1e4..1e4f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e300),
    ]
}

fn any_vector() -> impl Strategy<Value = JointVector> {
    proptest::collection::vec(any_f64(), 7).prop_map(|v| JointVector::from_column_slice(&v))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    #[test]
    fn the_output_is_always_finite_within_limits_and_rate_limited(
        steps in proptest::collection::vec(
            (any_vector(), any_vector(), any_vector(), any_f64(), any_f64(), any::<bool>(), (0u32..40, 0u32..40)),
            1..30,
        )
    ) {
        let mut g = guard();
        let limits = *g.limits();
        let mut last = JointVector::zeros();
        for (q, dq, tau, speed, force, healthy, (missed, stale)) in steps {
            let out = g.step(&GuardInput {
                q, dq, tau, tcp_speed: speed, contact_force: force,
                estimator_healthy: healthy, missed_run: missed, stale_run: stale,
            });
            for i in 0..7 {
                prop_assert!(out.tau[i].is_finite());
                prop_assert!(out.tau[i].abs() <= limits.tau_max[i]);
                prop_assert!((out.tau[i] - last[i]).abs() <= limits.dtau_max * limits.dt + 1e-12);
            }
            last = out.tau;
        }
    }
}
