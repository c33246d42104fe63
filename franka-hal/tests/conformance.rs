//! The HAL conformance suite (`osif_testkit::conformance`) for `FrankaHal` against franka-sim
//! 1.1.7 on 127.0.0.1: one server for the whole suite (a 1 kHz Python server per check would
//! crowd a small machine), a fresh connection per check. The robot's own fault is the
//! communication-constraints reflex of a stalled loop; the same reflex caused by the host
//! (this machine stalling the test for 20 ms) repeats the check that met it.
//!
//! Without franka-sim: a loud SKIPPED banner (and a failure when `CI=true`).

use osif_franka::{FrankaConfig, FrankaHal};
use osif_hal::{Hal, JointVector, RobotFault, TorqueCommand};
use osif_testkit::Watchdog;
use osif_testkit::conformance::{Subject, conformance};
use osif_testkit::franka_sim::{SimServer, reflex_stall, sim_env_or_skip};
use std::time::{Duration, Instant};

/// A controlling `FrankaHal` on franka-sim at `address` (after an error recovery when the last
/// check left the robot in a reflex).
fn connect(address: &str) -> FrankaHal {
    let cfg = FrankaConfig {
        realtime_enforce: false,
        ..FrankaConfig::new(address)
    };
    let mut hal = FrankaHal::connect(cfg);
    if !hal.is_controlling() {
        hal.recover()
            .unwrap_or_else(|e| panic!("connecting: {e}; {:?}", hal.last_error()));
    }
    assert!(hal.is_controlling(), "{:?}", hal.last_error());
    hal
}

/// Stalls the loop long enough, in franka-sim's own cycles, for its communication-constraints
/// reflex, then runs until the HAL reports it.
fn stall_until_the_reflex(hal: &mut FrankaHal) {
    let zero = |seq| TorqueCommand {
        seq,
        tau: JointVector::zeros(),
    };
    let start = Instant::now();
    for _ in 0..200 {
        let s = hal.read().unwrap();
        let _ = hal.write(&zero(s.seq));
    }
    std::thread::sleep(reflex_stall(200.0 / start.elapsed().as_secs_f64()));
    for _ in 0..2000 {
        let s = hal.read().unwrap();
        let _ = hal.write(&zero(s.seq));
        if hal.robot_fault().is_some() {
            return;
        }
    }
    panic!("a stall gave no reflex");
}

#[test]
fn franka_hal_keeps_the_hal_contract_against_franka_sim() {
    let name = "franka_hal_keeps_the_hal_contract_against_franka_sim";
    let _w = Watchdog::arm(name, Duration::from_secs(900));
    let Some(env) = sim_env_or_skip(name).unwrap() else {
        return;
    };
    let server = SimServer::start(&env, true).unwrap();
    let address = server.address();
    let mut subject = Subject::new("FrankaHal on franka-sim", || connect(&address))
        .faults_with(stall_until_the_reflex)
        .host_may_cause(RobotFault::CommunicationConstraintsViolation);
    conformance(&mut subject);
}
