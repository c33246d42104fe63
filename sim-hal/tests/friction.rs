//! Joint friction (Gaz model) in the plant.

mod common;

use osif_hal::JointVector;
use osif_sim::{Environment, EnvironmentKind, GazFriction, Integrator, Plant};

#[test]
fn friction_opposes_motion_and_only_removes_energy() {
    let s = common::scenario("");
    let mut p = Plant::new(
        s.true_model().unwrap(),
        GazFriction::panda(1.0),
        Environment::new(EnvironmentKind::None),
        Integrator::Rk4,
        s.physics_dt,
        s.q0,
    );
    p.set_state(
        s.q0,
        JointVector::from_column_slice(&[0.5, -0.3, 0.4, 0.3, -0.5, 0.6, 0.8]),
    )
    .unwrap();
    // With gravity held by the motors, what friction removes is kinetic energy.
    let ke = |p: &Plant| p.model().kinetic_energy(p.q(), p.dq());
    let mut e_prev = ke(&p);
    let dq0 = p.dq().norm();
    for _k in 0..3000 {
        // Hold gravity exactly, so only friction changes the energy.
        let g = p.model().gravity_torque(p.q());
        let dq = *p.dq();
        p.step(&g).unwrap();
        let f = p.output().tau_friction;
        for i in 0..7 {
            assert!(
                f[i] * dq[i] >= 0.0,
                "joint {i}: friction {} at dq {}",
                f[i],
                dq[i]
            );
        }
        let e = ke(&p);
        assert!(
            e <= e_prev + 1e-9,
            "energy rose {e_prev} -> {e} at step {_k}, dq {dq}"
        );
        e_prev = e;
    }
    assert!(p.dq().norm() < 0.9 * dq0);
}

#[test]
fn friction_beyond_the_firmware_model_slows_a_free_joint() {
    // sim.friction = 2: the plant has twice the friction the firmware compensates.
    let mut sim = common::sim(&format!("{}\n[sim]\nfriction = 2.0\n", common::IDEAL));
    let q0 = *sim.plant().q();
    let mut dq = JointVector::zeros();
    dq[0] = 0.5;
    sim.set_state(q0, dq).unwrap();
    for _ in 0..300 {
        common::cycle(&mut sim, JointVector::zeros());
    }
    let v = sim.ground_truth().dq[0];
    assert!(v > 0.0 && v < 0.45, "joint 1 at {v} rad/s");
}
