//! Shared by `hal_faults.rs` and `environment_surprises.rs`: the daemon's cycle
//! (`osif_rt::cycle::Cycle`, built as osifd builds it: `DaemonConfig::default()`'s
//! controller and safety limits) over `FaultyHal<SimHal>` (lockstep), and a lockstep driver
//! that records per-cycle facts.
#![allow(dead_code)]

use osif_control::controller::Controller;
use osif_control::safety::Guard;
use osif_control::task::TaskParams;
use osif_daemon::config::DaemonConfig;
use osif_hal::{Hal, JointVector};
use osif_msgs::RefusalReason;
use osif_rt::channels::{RtCommand, RtCommandKind, RtEvent};
use osif_rt::cycle::{Cycle, RobotState};
use osif_sim::faults::FaultyHal;
use osif_sim::{Scenario, SimHal, SimPacing};
use std::path::PathBuf;

pub type Sim = FaultyHal<SimHal>;

pub fn scenario_dir() -> PathBuf {
    osif_testkit::paths::scenario_dir()
}

/// A shipped scenario with textual replacements `(from, to)` (each must match).
pub fn scenario(name: &str, edits: &[(&str, &str)]) -> Scenario {
    let dir = scenario_dir();
    let mut text = std::fs::read_to_string(dir.join(name)).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{name}: no `{from}` to replace");
        text = text.replace(from, to);
    }
    Scenario::from_toml_str(&text, &dir).unwrap()
}

/// The torque limits the HAL refuses above (the Panda's effort limits, 87/12 N m).
pub fn hal_tau_max(sim: &SimHal) -> JointVector {
    sim.nominal_model().limits().effort
}

/// osifd's cycle around the simulated Panda of `sc`, wrapped by `wrap` (add injections).
pub fn build(sc: &Scenario, wrap: impl FnOnce(Sim) -> Sim) -> Cycle<Sim> {
    let sim = SimHal::from_scenario(sc, SimPacing::Lockstep).unwrap();
    let tau_max = hal_tau_max(&sim);
    let mut hal = wrap(FaultyHal::new(sim, tau_max, 0));
    let cfg = DaemonConfig::default();
    let caps = hal.capabilities();
    let model = hal.inner().nominal_model().clone();
    let initial = hal.read().unwrap();
    let ctrl = Controller::new(cfg.controller_config(), model, &caps, &initial).unwrap();
    let guard = Guard::new(cfg.safety_limits()).unwrap();
    Cycle::new(hal, ctrl, guard, 1, initial).unwrap()
}

/// Starts a task (on the cycle's next read).
pub fn start(cycle: &mut Cycle<Sim>, params: TaskParams) {
    cycle.read().unwrap();
    let ack = cycle.apply(
        &RtCommand {
            id: 1,
            kind: RtCommandKind::StartTask(params),
        },
        &mut |_| {},
    );
    assert_eq!(ack.reason, RefusalReason::Accepted);
    cycle.compute_and_write(0, &mut |_| {});
}

/// What a lockstep run saw.
#[derive(Debug, Default)]
pub struct Trace {
    /// (cycle, code) of every guard/robot fault event.
    pub faults: Vec<(u64, u32)>,
    /// Cycles run.
    pub cycles: u64,
    /// Largest true contact force magnitude, N.
    pub peak_true_force: f64,
    /// Lowest true TCP z, m.
    pub min_tcp_z: f64,
}

/// Runs `n` cycles in lockstep (missed run 0), calling `each(cycle)` after every cycle; stops
/// early when `each` returns false.
pub fn run(cycle: &mut Cycle<Sim>, n: u64, mut each: impl FnMut(&mut Cycle<Sim>) -> bool) -> Trace {
    let mut t = Trace {
        min_tcp_z: f64::INFINITY,
        ..Trace::default()
    };
    for _ in 0..n {
        cycle.read().unwrap();
        let mut faults = Vec::new();
        cycle.compute_and_write(0, &mut |e| {
            if let RtEvent::Fault { cycle, code } = e {
                faults.push((cycle, code));
            }
        });
        t.faults.extend(faults);
        t.cycles += 1;
        let gt = cycle.hal.inner().ground_truth();
        t.peak_true_force = t
            .peak_true_force
            .max(gt.contact_wrench.fixed_rows::<3>(0).norm());
        t.min_tcp_z = t.min_tcp_z.min(gt.tcp_position.z);
        if !each(cycle) {
            break;
        }
    }
    t
}

/// Every write through the wrapper was finite and within the HAL's torque limits, and the
/// inner HAL refused none (rate limit: at most 1 N m per cycle).
pub fn assert_writes_safe(cycle: &Cycle<Sim>) {
    let l = cycle.hal.log();
    assert!(l.writes > 0);
    assert_eq!(
        l.non_finite, 0,
        "non-finite torque written: {:?}",
        l.first_bad
    );
    assert_eq!(
        l.over_limit, 0,
        "over-limit torque written: {:?}",
        l.first_bad
    );
    assert_eq!(l.refused, 0, "the HAL refused {} writes", l.refused);
    assert!(l.max_ratio <= 1.0, "max |tau|/tau_max {}", l.max_ratio);
    assert!(l.max_step <= 1.0 + 1e-9, "torque step {} N m", l.max_step);
}

pub fn is_fault(cycle: &Cycle<Sim>) -> bool {
    cycle.robot_state() == RobotState::Fault
}
