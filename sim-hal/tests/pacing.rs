//! Pacing: lockstep, caller-paced and real time give the same simulation; the HAL says which.

mod common;

use osif_hal::{Hal, JointState, JointVector, Pacing, TorqueCommand, TorqueConvention};
use osif_sim::{SimHal, SimPacing};

fn run(pacing: SimPacing) -> (Vec<JointState>, SimHal) {
    let mut sim = SimHal::from_scenario(&common::scenario(""), pacing).unwrap();
    let q0 = *sim.plant().q();
    let states = (0..30)
        .map(|_| {
            let s = sim.read().unwrap();
            let tau = (q0 - s.q) * 100.0 - s.dq * 10.0;
            sim.write(&TorqueCommand { seq: s.seq, tau }).unwrap();
            s
        })
        .collect();
    (states, sim)
}

#[test]
fn every_pacing_runs_the_same_simulation_and_reports_itself() {
    let (lockstep, a) = run(SimPacing::Lockstep);
    let (caller, b) = run(SimPacing::Caller);
    let (realtime, c) = run(SimPacing::RealTime);
    assert_eq!(lockstep, caller);
    assert_eq!(lockstep, realtime);
    assert_eq!(a.capabilities().pacing, Pacing::Lockstep);
    assert_eq!(b.capabilities().pacing, Pacing::Caller);
    assert_eq!(c.capabilities().pacing, Pacing::External);
    let caps = a.capabilities();
    assert_eq!(caps.dof, 7);
    assert_eq!(
        caps.torque_convention,
        TorqueConvention::ExcludesGravityAndFriction
    );
    assert_eq!(caps.cycle_s, 1e-3);
}

#[test]
fn a_read_without_a_write_is_a_missed_cycle_on_the_held_command() {
    let mut sim = common::sim(common::IDEAL);
    let s0 = sim.read().unwrap();
    let s1 = sim.read().unwrap();
    assert_eq!(s1.seq, s0.seq + 1);
    assert_eq!(sim.missed_cycles(), 1);
    sim.write(&TorqueCommand {
        seq: s1.seq,
        tau: JointVector::zeros(),
    })
    .unwrap();
    assert_eq!(sim.read().unwrap().seq, s1.seq + 1);
}
