//! The HAL conformance suite (`osif_testkit::conformance`) for the simulated Panda in each of
//! its pacings, and for the fault-injection wrapper around it (with a noise burst for good:
//! noise keeps the contract; it must forward every part of it, the faults and `recover` too).

use osif_hal::{Hal, JointVector, TorqueCommand};
use osif_sim::faults::{FaultyHal, Injection};
use osif_sim::{SimHal, SimPacing};
use osif_testkit::conformance::Subject;
use osif_testkit::paths::scenario;

/// Drives the wrist (joint 7) at its torque limit until the robot stops it (velocity or
/// position limit): a fault of the robot's own.
fn drive_the_wrist_into_its_limit(hal: &mut impl Hal) {
    let mut tau = JointVector::zeros();
    tau[6] = 12.0;
    for _ in 0..5000 {
        let s = hal.read().unwrap();
        if hal.write(&TorqueCommand { seq: s.seq, tau }).is_err() || hal.robot_fault().is_some() {
            return;
        }
    }
    panic!("the wrist never reached a limit");
}

fn sim(pacing: SimPacing) -> Subject<'static, SimHal> {
    let sc = scenario("probe-10n");
    Subject::new(format!("SimHal {pacing:?}"), move || {
        SimHal::from_scenario(&sc, pacing).unwrap()
    })
    .deterministic()
    .faults_with(drive_the_wrist_into_its_limit)
}

fn faulty() -> Subject<'static, FaultyHal<SimHal>> {
    let sc = scenario("probe-10n");
    Subject::new("FaultyHal<SimHal> with a noise burst", move || {
        let sim = SimHal::from_scenario(&sc, SimPacing::Lockstep).unwrap();
        let tau_max = sim.nominal_model().limits().effort;
        FaultyHal::new(sim, tau_max, 0).inject(
            Injection::NoiseBurst {
                q_amp: 1e-4,
                tau_amp: 0.1,
            },
            0,
            u64::MAX,
        )
    })
    .deterministic()
    .faults_with(drive_the_wrist_into_its_limit)
}

mod sim_hal_in_lockstep {
    osif_testkit::hal_conformance_tests!(super::sim(osif_sim::SimPacing::Lockstep));
}

mod sim_hal_paced_by_the_caller {
    osif_testkit::hal_conformance_tests!(super::sim(osif_sim::SimPacing::Caller));
}

mod sim_hal_in_real_time {
    osif_testkit::hal_conformance_tests!(super::sim(osif_sim::SimPacing::RealTime));
}

mod faulty_hal_around_the_sim {
    osif_testkit::hal_conformance_tests!(super::faulty());
}
