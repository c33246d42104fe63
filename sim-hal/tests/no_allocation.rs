//! read() and write() are RT-safe: after construction a cycle allocates nothing, in free
//! space, in contact, and when a command is refused. A counting global allocator proves it.

use osif_hal::{Hal, JointVector, TorqueCommand};
use osif_sim::{SimHal, SimPacing};
use osif_testkit::alloc::{CountingAllocator, allocations_in};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn a_simulated_cycle_allocates_nothing() {
    let path = osif_testkit::paths::scenario_path("assemble-precollision");
    let mut sim = SimHal::from_scenario_file(path, SimPacing::Lockstep).unwrap();
    let push = nalgebra::Vector3::new(0.0, 0.0, -15.0);
    let mut contact = false;
    let allocations = allocations_in(|| {
        for _ in 0..300 {
            let s = sim.read().unwrap();
            let m = sim.nominal_model();
            let jv = m
                .tcp_jacobian(&m.forward_kinematics(&s.q))
                .fixed_rows::<3>(0)
                .into_owned();
            let tau: JointVector = jv.transpose() * push - s.dq * 3.0;
            let mut bad = tau;
            bad[0] = f64::NAN;
            assert!(
                sim.write(&TorqueCommand {
                    seq: s.seq,
                    tau: bad
                })
                .is_err()
            );
            sim.write(&TorqueCommand { seq: s.seq, tau }).unwrap();
            contact |= sim.ground_truth().in_contact;
        }
    });
    assert_eq!(allocations, 0, "{} allocations in 300 cycles", allocations);
    assert!(contact, "the run should reach the shaft");
}
