//! `FrankaHal` against a real FCI peer: franka-sim 1.1.7 on 127.0.0.1 (spawned per test, each
//! test with a watchdog). Connect and read; hold with zero torque; the typed errors for an
//! unreachable host, a wrong protocol version and a robot already controlled by another
//! client; a client-side stall (50 ms, or 40 of franka-sim's cycles when it runs slower than
//! real time) with enforcement gives the
//! communication-constraints reflex, and `recover` brings torque control back.
//!
//! Without franka-sim these tests print a loud SKIPPED banner and pass; with `CI=true` they
//! fail instead (see `osif_testkit::franka_sim`).

use osif_franka::{Connection, FciChoice, FrankaConfig, FrankaHal, FrankaHalError};
use osif_hal::{Hal, JointVector, Pacing, RobotFault, RobotMode, TorqueCommand};
use osif_testkit::Watchdog;
use osif_testkit::franka_sim::{SimServer, free_port, reflex_stall, sim_env_or_skip};
use std::time::{Duration, Instant};

fn cfg(host: &str) -> FrankaConfig {
    FrankaConfig {
        realtime_enforce: false,
        ..FrankaConfig::new(host)
    }
}

macro_rules! sim_or_skip {
    ($name:expr) => {
        match sim_env_or_skip($name).unwrap() {
            Some(env) => env,
            None => return,
        }
    };
}

fn zero(seq: u64) -> TorqueCommand {
    TorqueCommand {
        seq,
        tau: JointVector::zeros(),
    }
}

#[test]
fn connects_and_reads_the_robot_state_paced_by_the_robot() {
    let _w = Watchdog::arm(
        "connects_and_reads_the_robot_state_paced_by_the_robot",
        Duration::from_secs(120),
    );
    let env = sim_or_skip!("connects_and_reads_the_robot_state_paced_by_the_robot");
    let sim = SimServer::start(&env, true).unwrap();
    let t0 = Instant::now();
    let c = osif_franka::connect(&cfg(&sim.address())).unwrap();
    let connect_ms = t0.elapsed().as_secs_f64() * 1e3;
    assert_eq!(c.fci_version(), 10, "franka-sim is an FR3 (FCI v10)");
    assert!(c.urdf.as_deref().is_some_and(|u| u.contains("<robot")));
    let model = osif_franka::load_model(&cfg(&sim.address()), Some(&c)).unwrap();
    let mut hal = FrankaHal::start(cfg(&sim.address()), Ok(c));
    assert!(hal.is_controlling(), "{:?}", hal.last_error());
    let caps = hal.capabilities();
    assert_eq!(caps.pacing, Pacing::External);
    assert!(caps.has_torque_sensors);

    let n = 2000;
    let first = hal.read().unwrap();
    hal.write(&zero(first.seq)).unwrap();
    let q0 = first.q;
    let t0 = Instant::now();
    let mut last = first;
    let mut lost = 0;
    for _ in 0..n {
        let s = hal.read().unwrap();
        assert!(s.seq > last.seq, "the robot's clock advances");
        lost += s.seq - last.seq - 1;
        assert!(s.q.iter().chain(s.dq.iter()).all(|v| v.is_finite()));
        last = s;
        hal.write(&zero(s.seq)).unwrap();
    }
    let secs = t0.elapsed().as_secs_f64();
    let rate = f64::from(n) / secs;
    let status = hal.robot_status().unwrap();
    let drift = (last.q - q0).abs().max();
    println!(
        "connect {connect_ms:.1} ms; {n} cycles at {rate:.0} Hz, {lost} packets lost, \
         success rate {:.3}, mode {:?}, FCI {}, drift {drift:.2e} rad",
        status.command_success_rate, status.mode, status.protocol_version
    );
    assert_eq!(status.mode, RobotMode::Move);
    assert_eq!(status.protocol_version, 10);
    assert!(
        rate > 300.0,
        "the robot paces the loop near 1 kHz ({rate:.0} Hz)"
    );
    assert!(
        drift < 0.01,
        "zero torque holds the pose (drift {drift} rad)"
    );
    assert!(hal.robot_fault().is_none());
    // The model the robot serves works for osif's dynamics.
    assert!(model.gravity_torque(&last.q).iter().all(|v| v.is_finite()));
}

#[test]
fn a_non_finite_or_over_limit_command_is_refused_and_nothing_is_sent() {
    let _w = Watchdog::arm(
        "a_non_finite_or_over_limit_command_is_refused_and_nothing_is_sent",
        Duration::from_secs(120),
    );
    let env = sim_or_skip!("a_non_finite_or_over_limit_command_is_refused_and_nothing_is_sent");
    let sim = SimServer::start(&env, true).unwrap();
    let mut hal = FrankaHal::connect(cfg(&sim.address()));
    let s = hal.read().unwrap();
    let mut bad = zero(s.seq);
    bad.tau[2] = f64::NAN;
    assert!(matches!(
        hal.write(&bad),
        Err(osif_hal::HalError::NonFiniteCommand { joint: 2 })
    ));
    bad.tau[2] = 0.0;
    bad.tau[5] = 12.5;
    assert!(matches!(
        hal.write(&bad),
        Err(osif_hal::HalError::CommandOverLimit { joint: 5, .. })
    ));
    // The loop goes on: a good command next cycle is accepted.
    let s = hal.read().unwrap();
    hal.write(&zero(s.seq)).unwrap();
    assert!(hal.robot_fault().is_none());
}

#[test]
fn an_unreachable_host_is_a_typed_error_and_a_disconnected_fault() {
    let _w = Watchdog::arm(
        "an_unreachable_host_is_a_typed_error_and_a_disconnected_fault",
        Duration::from_secs(60),
    );
    // Nothing listens on this port.
    let port = free_port().unwrap();
    let c = cfg(&format!("127.0.0.1:{port}"));
    let e = osif_franka::connect(&c).unwrap_err();
    assert!(
        matches!(e, FrankaHalError::Unreachable { .. }),
        "unreachable: {e}"
    );
    let mut hal = FrankaHal::start(c, Err(e));
    assert_eq!(hal.robot_fault(), Some(RobotFault::Disconnected));
    // The HAL keeps its own 1 ms pace, returns its last state, drops commands.
    let t0 = Instant::now();
    for _ in 0..20 {
        let s = hal.read().unwrap();
        hal.write(&zero(s.seq)).unwrap();
    }
    assert!(t0.elapsed() >= Duration::from_millis(19), "no busy loop");
    assert!(hal.recover().is_err(), "recover retries and still fails");
    assert_eq!(hal.robot_fault(), Some(RobotFault::Disconnected));
}

#[test]
fn a_wrong_protocol_version_is_a_typed_error() {
    let _w = Watchdog::arm(
        "a_wrong_protocol_version_is_a_typed_error",
        Duration::from_secs(120),
    );
    let env = sim_or_skip!("a_wrong_protocol_version_is_a_typed_error");
    let sim = SimServer::start(&env, true).unwrap();
    let c = FrankaConfig {
        fci: FciChoice::V5,
        ..cfg(&sim.address())
    };
    let e = osif_franka::connect(&c).unwrap_err();
    println!("{e}");
    assert!(
        matches!(
            e,
            FrankaHalError::IncompatibleVersion {
                server: 10,
                client: 5,
                ..
            }
        ),
        "{e:?}"
    );
    assert_eq!(e.fault(), RobotFault::IncompatibleVersion);
}

#[test]
fn a_robot_controlled_by_another_client_is_busy() {
    let _w = Watchdog::arm(
        "a_robot_controlled_by_another_client_is_busy",
        Duration::from_secs(120),
    );
    let env = sim_or_skip!("a_robot_controlled_by_another_client_is_busy");
    let sim = SimServer::start(&env, true).unwrap();
    let mut first = FrankaHal::connect(cfg(&sim.address()));
    assert!(first.is_controlling(), "{:?}", first.last_error());
    // Keep the first client's loop alive on this thread while the second one tries.
    let second: Result<Connection, FrankaHalError> = std::thread::scope(|s| {
        let h = s.spawn(|| osif_franka::connect(&cfg(&sim.address())));
        while !h.is_finished() {
            let st = first.read().unwrap();
            first.write(&zero(st.seq)).unwrap();
        }
        h.join().unwrap()
    });
    let e = match second {
        Err(e) => e,
        Ok(c) => {
            // Connected: then starting a motion must be refused.
            let hal = FrankaHal::start(cfg(&sim.address()), Ok(c));
            hal.last_error()
                .cloned()
                .expect("a second controller is refused")
        }
    };
    println!("second client: {e}");
    assert!(
        matches!(e, FrankaHalError::Busy { .. }),
        "a second client is told the robot is busy: {e:?}"
    );
}

#[test]
fn a_stall_gives_the_reflex_and_recover_brings_control_back() {
    let _w = Watchdog::arm(
        "a_stall_gives_the_reflex_and_recover_brings_control_back",
        Duration::from_secs(120),
    );
    let env = sim_or_skip!("a_stall_gives_the_reflex_and_recover_brings_control_back");
    let sim = SimServer::start(&env, true).unwrap();
    let mut hal = FrankaHal::connect(cfg(&sim.address()));
    assert!(hal.is_controlling(), "{:?}", hal.last_error());
    let t_run = Instant::now();
    for _ in 0..200 {
        let s = hal.read().unwrap();
        hal.write(&zero(s.seq)).unwrap();
    }
    let rate = 200.0 / t_run.elapsed().as_secs_f64();
    let stall = reflex_stall(rate);
    println!(
        "franka-sim paces the loop at {rate:.0} Hz: stalling {:.0} ms",
        stall.as_secs_f64() * 1e3
    );
    std::thread::sleep(stall);
    let t0 = Instant::now();
    let mut detected = None;
    for _ in 0..2000 {
        let s = hal.read().unwrap();
        let _ = hal.write(&zero(s.seq));
        if hal.robot_fault().is_some() {
            detected = Some(t0.elapsed());
            break;
        }
    }
    let detected = detected.expect("the stall aborts the motion");
    assert_eq!(
        hal.robot_fault(),
        Some(RobotFault::CommunicationConstraintsViolation),
        "{:?}",
        hal.last_error()
    );
    println!("fault after the stall: {}", hal.last_error().unwrap());
    // Still streaming while faulted; commands are dropped.
    let s = hal.read().unwrap();
    hal.write(&zero(s.seq)).unwrap();
    let t1 = Instant::now();
    hal.recover().unwrap();
    let recover = t1.elapsed();
    assert!(hal.robot_fault().is_none());
    assert!(hal.is_controlling());
    for _ in 0..500 {
        let s = hal.read().unwrap();
        hal.write(&zero(s.seq)).unwrap();
    }
    assert!(hal.robot_fault().is_none(), "{:?}", hal.last_error());
    println!(
        "reflex detected {:.1} ms after the stall ended; recover took {:.1} ms",
        detected.as_secs_f64() * 1e3,
        recover.as_secs_f64() * 1e3
    );
}
