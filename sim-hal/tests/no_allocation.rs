//! read() and write() are RT-safe: after construction a cycle allocates nothing, in free
//! space, in contact, and when a command is refused. A counting global allocator proves it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use osif_hal::{Hal, JointVector, TorqueCommand};
use osif_sim::{SimHal, SimPacing};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_simulated_cycle_allocates_nothing() {
    let path = common::repo().join("config/scenarios/assemble-precollision.toml");
    let mut sim = SimHal::from_scenario_file(path, SimPacing::Lockstep).unwrap();
    let push = nalgebra::Vector3::new(0.0, 0.0, -15.0);
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    let mut contact = false;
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
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(
        after - before,
        0,
        "{} allocations in 300 cycles",
        after - before
    );
    assert!(contact, "the run should reach the shaft");
}
