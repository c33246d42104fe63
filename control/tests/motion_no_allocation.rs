//! The motion generator on the RT thread allocates nothing after construction: starting a joint
//! or a Cartesian move (Ruckig's whole calculation), stepping it and stopping it (counting global
//! allocator, this thread only).

use nalgebra::{Rotation3, Vector3};
use osif_control::motion::{MotionConfig, MotionGenerator};
use osif_hal::JointVector;
use osif_testkit::alloc::{CountingAllocator, allocations_in};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn start_step_and_stop_allocate_nothing() {
    let cfg = MotionConfig::default();
    let jl = cfg.joint_limits();
    let cl = cfg.cartesian_limits();
    let mut g = MotionGenerator::new(0.001).unwrap();
    let q0 = JointVector::from([0.0, -0.5, 0.0, -2.2, 0.0, 1.8, 0.8]);
    let q1 = JointVector::from([1.0, 0.2, -0.5, -1.5, 0.6, 2.2, 0.0]);
    let p0 = Vector3::new(0.3, 0.0, 0.5);
    let p1 = Vector3::new(0.5, 0.1, 0.3);
    let r0 = Rotation3::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let r1 = r0 * Rotation3::from_euler_angles(0.2, -0.1, 0.6);
    let mut checksum = 0.0;
    let allocations = allocations_in(|| {
        for round in 0..20 {
            let k = 0.3 + 0.035 * round as f64;
            g.start_joint(&q0, &q1, &jl.scaled(k)).unwrap();
            for i in 0..3000 {
                if i == 1500 && round % 2 == 0 {
                    g.stop();
                }
                checksum += g.step().q[0];
            }
            g.start_cartesian(&p0, &r0, &p1, &r1, &cl.scaled(k))
                .unwrap();
            for i in 0..3000 {
                if i == 400 && round % 2 == 1 {
                    g.stop();
                }
                checksum += g.step().position[0];
            }
            checksum += g.progress() + g.duration();
        }
    });
    assert!(checksum.is_finite());
    assert_eq!(allocations, 0, "allocated {allocations} times");
    // The counter counts: construction (setup) does allocate (Ruckig's scratch vectors).
    assert!(allocations_in(|| drop(MotionGenerator::new(0.001).unwrap())) > 0);
}
