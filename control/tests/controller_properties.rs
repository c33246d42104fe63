//! `Controller::step` as the RT thread uses it: zero allocations per cycle through a whole
//! probe on the simulated Panda in osifd's cycle (counting global allocator), and a finite
//! command for any finite input (proptest), with bad input reported as a fault and the last
//! good command held.

use osif_control::controller::{
    Controller, ControllerConfig, ControllerFault, ControllerInput, EstimatorKind,
};
use osif_control::task::TaskParams;
use osif_hal::{Hal, JointState, JointVector};
use osif_sim::{SimHal, SimPacing};
use osif_testkit::alloc::CountingAllocator;
use osif_testkit::closed_loop::Rig;
use osif_testkit::paths::scenario;
use proptest::prelude::*;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn sim(name: &str) -> SimHal {
    SimHal::from_scenario(&scenario(name), SimPacing::Lockstep).unwrap()
}

#[test]
fn a_probe_allocates_nothing_per_cycle_with_every_estimator() {
    for est in [
        EstimatorKind::Ekf,
        EstimatorKind::Observer,
        EstimatorKind::Sensor,
    ] {
        let mut r = Rig::with_estimator(&scenario("probe-20n"), est);
        // 12 s: tare, approach, contact, hold, retract (the 20 N probe is 1.5 cm above).
        for k in 0..12_000 {
            if k == 10 {
                r.start_task(TaskParams::probe());
            }
            if k == 100 {
                // After the warm-up: the controller's first cycles may size nothing, but the
                // count starts here, as before.
                r.allocations = 0;
            }
            r.step();
        }
        assert_eq!(r.allocations, 0, "{est:?}");
        assert!(!r.faulted(), "{est:?}: fault {:?}", r.events);
        assert!(
            r.controller().axis().counters().phase_switches >= 1,
            "{est:?}: it made contact"
        );
    }
}

fn finite_vec(range: f64) -> impl Strategy<Value = JointVector> {
    proptest::array::uniform7(-range..range).prop_map(|a| JointVector::from_column_slice(&a))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn the_command_is_finite_for_any_finite_input(
        q_offset in finite_vec(0.5),
        dqs in proptest::collection::vec(finite_vec(3.0), 30),
        taus in proptest::collection::vec(finite_vec(100.0), 30),
        tau_ext in finite_vec(50.0),
        start_at in 0usize..30,
        est in 0u8..3,
    ) {
        let hal = sim("probe-20n");
        let q0 = osif_hal::panda::ready_q() + q_offset;
        let caps = osif_hal::Capabilities { has_torque_sensors: true, ..hal.capabilities() };
        let estimator = [EstimatorKind::Ekf, EstimatorKind::Observer, EstimatorKind::Sensor][est as usize];
        let cfg = ControllerConfig { estimator, ..ControllerConfig::default() };
        let mut ctrl = Controller::new(cfg, hal.nominal_model().clone(), &caps, &JointState::at_rest(q0)).unwrap();
        let mut out = *ctrl.last_output();
        for k in 0..30 {
            if k == start_at {
                ctrl.start_task(TaskParams::probe()).unwrap();
            }
            let mut state = JointState::at_rest(q0 + dqs[k] * 1e-3 * k as f64);
            state.dq = dqs[k];
            state.tau_ext_sensor = tau_ext;
            ctrl.step(&ControllerInput { state, tau_written_prev: taus[k] }, &mut out);
            prop_assert!(out.tau_cmd.iter().all(|v| v.is_finite()));
            prop_assert!(out.f_hat.is_finite());
        }
    }
}

#[test]
fn a_non_finite_state_is_a_fault_and_the_last_good_command_is_held() {
    let mut hal = sim("free");
    let state = hal.read().unwrap();
    let mut ctrl = Controller::new(
        ControllerConfig::default(),
        hal.nominal_model().clone(),
        &hal.capabilities(),
        &state,
    )
    .unwrap();
    let mut out = *ctrl.last_output();
    let input = ControllerInput {
        state,
        tau_written_prev: JointVector::zeros(),
    };
    for _ in 0..10 {
        ctrl.step(&input, &mut out);
    }
    assert_eq!(out.fault, None);
    let good = out.tau_cmd;
    let mut bad = input;
    bad.state.q[3] = f64::NAN;
    ctrl.step(&bad, &mut out);
    assert_eq!(out.fault, Some(ControllerFault::NonFiniteInput));
    assert_eq!(out.tau_cmd, good);
    // The next good cycle runs again.
    ctrl.step(&input, &mut out);
    assert_eq!(out.fault, None);
}
