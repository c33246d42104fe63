//! After construction the model allocates nothing: every per-cycle call is RT-safe.
//! A counting global allocator proves it (the pattern of copper's allocation tests).

use nalgebra::{Matrix3, Vector3};
use osif_hal::JointVector;
use osif_hal::model::{ModelConfig, PandaModel, RigidInertia};
use osif_testkit::alloc::{CountingAllocator, allocations_in};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn model_algorithms_allocate_nothing_after_construction() {
    let urdf = osif_testkit::paths::panda_urdf();
    let mut model = PandaModel::from_urdf_file(urdf, &ModelConfig::default()).unwrap();
    let mut q = JointVector::from_column_slice(&[0.1, -0.7, 0.2, -2.2, 0.3, 1.6, 0.8]);
    let dq = JointVector::from_element(0.3);
    let payload = RigidInertia::new(
        1.0,
        Vector3::new(0.0, 0.0, 0.05),
        Matrix3::identity() * 1e-3,
    );

    let mut checksum = 0.0;
    let allocations = allocations_in(|| {
        for i in 0..1000 {
            q[0] = 0.001 * i as f64;
            let kin = model.forward_kinematics(&q);
            let jac = model.tcp_jacobian(&kin);
            let m = model.crba(&q);
            let tau = model.rnea(&q, &dq, &dq);
            let g = model.gravity_torque(&q);
            let c = model.coriolis_torque(&q, &dq);
            let ddq = model.forward_dynamics(&q, &dq, &tau).unwrap();
            let ddq2 = model.aba(&q, &dq, &tau).unwrap();
            let e = model.kinetic_energy(&q, &dq) + model.potential_energy(&q);
            if i == 500 {
                model.set_payload(payload).unwrap();
            }
            checksum += jac[(0, 0)] + m[(0, 0)] + g[1] + c[2] + ddq[3] + ddq2[4] + e;
            checksum += model.link_pose(&kin, 3).unwrap().translation.x;
        }
    });
    assert!(checksum.is_finite());
    assert_eq!(allocations, 0, "the model allocated {} times", allocations);
}

#[test]
fn the_counting_allocator_sees_an_allocation() {
    let n = allocations_in(|| {
        let v = vec![1u8; 64];
        std::hint::black_box(v);
    });
    assert!(n >= 1, "the counter missed a Vec allocation");
}
