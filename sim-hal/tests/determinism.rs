//! Same scenario, seed and commands: bit-identical streams.

mod common;

use osif_hal::{Hal, JointState, JointVector, TorqueCommand};
use osif_sim::{GroundTruth, SimHal, SimPacing};
use std::hash::{DefaultHasher, Hash, Hasher};

fn hash_vec(h: &mut DefaultHasher, v: &JointVector) {
    for x in v.iter() {
        x.to_bits().hash(h);
    }
}

fn hash_cycle(s: &JointState, g: &GroundTruth) -> u64 {
    let mut h = DefaultHasher::new();
    s.seq.hash(&mut h);
    s.time_s.to_bits().hash(&mut h);
    for v in [
        &s.q,
        &s.dq,
        &s.tau_j,
        &s.tau_ext_sensor,
        &g.q,
        &g.dq,
        &g.tau_ext,
        &g.tau_motor,
    ] {
        hash_vec(&mut h, v);
    }
    for x in g.contact_wrench.iter().chain(g.tcp_position.iter()) {
        x.to_bits().hash(&mut h);
    }
    g.penetration.to_bits().hash(&mut h);
    h.finish()
}

/// Runs the pre-collision assembly scenario with a PD pulling the TCP down, hashing every
/// cycle.
fn run(seed: u64) -> (Vec<u64>, bool) {
    let path = osif_testkit::paths::scenario_path("assemble-precollision");
    let mut scenario = osif_sim::Scenario::from_file(path).unwrap();
    scenario.seed = seed;
    let mut sim = SimHal::from_scenario(&scenario, SimPacing::Lockstep).unwrap();
    let q0 = *sim.plant().q();
    let push = nalgebra::Vector3::new(0.0, 0.0, -15.0);
    let mut contact = false;
    let hashes = (0..400)
        .map(|_| {
            let s = sim.read().unwrap();
            let (_, jv) = common::tcp(&sim, &s.q);
            let tau: JointVector = jv.transpose() * push + (q0 - s.q) * 5.0 - s.dq * 3.0;
            sim.write(&TorqueCommand { seq: s.seq, tau }).unwrap();
            contact |= sim.ground_truth().in_contact;
            hash_cycle(&s, &sim.ground_truth())
        })
        .collect();
    (hashes, contact)
}

#[test]
fn the_same_scenario_seed_and_commands_give_bit_identical_streams() {
    let (a, contact) = run(7);
    assert!(
        contact,
        "the run should reach the shaft (contact is part of the stream)"
    );
    let (b, _) = run(7);
    assert_eq!(a, b);
    let (c, _) = run(8);
    assert_ne!(a, c, "a different seed must give a different noise stream");
}
