//! Energy conservation of the physics integrator.

mod common;

use osif_hal::JointVector;
use osif_sim::{Environment, EnvironmentKind, GazFriction, Integrator, Plant};

fn released_arm(integrator: Integrator) -> Plant {
    let s = common::scenario("");
    let mut p = Plant::new(
        s.true_model().unwrap(),
        GazFriction::none(),
        Environment::new(EnvironmentKind::None),
        integrator,
        s.physics_dt,
        s.q0,
    );
    // A freely swinging 7-joint pendulum passes the joint limits; this test is about the
    // integrator, not the limits.
    p.set_enforce_limits(false);
    p
}

/// max |E - E0| and the peak kinetic energy over `seconds` of a released arm, `per` physics
/// steps at a time through `Plant::advance` (1: fixed step; 10: whole 1 ms cycles, which in
/// free space take the RK4 macro step).
fn drift_with(integrator: Integrator, seconds: f64, per: usize) -> (f64, f64, f64) {
    let mut p = released_arm(integrator);
    let e0 = p.energy();
    let steps = (seconds / p.dt() / per as f64).round() as usize;
    let (mut worst, mut ke_max) = (0.0_f64, 0.0_f64);
    for _ in 0..steps {
        p.advance(&JointVector::zeros(), per).unwrap();
        worst = worst.max((p.energy() - e0).abs());
        ke_max = ke_max.max(p.model().kinetic_energy(p.q(), p.dq()));
    }
    (e0, worst, ke_max)
}

fn drift(integrator: Integrator, seconds: f64) -> (f64, f64, f64) {
    let mut p = released_arm(integrator);
    p.set_free_space_macro_step(false);
    drift_with_plant(p, seconds)
}

fn drift_with_plant(mut p: Plant, seconds: f64) -> (f64, f64, f64) {
    let e0 = p.energy();
    let steps = (seconds / p.dt()).round() as usize;
    let (mut worst, mut ke_max) = (0.0_f64, 0.0_f64);
    for _ in 0..steps {
        p.step(&JointVector::zeros()).unwrap();
        worst = worst.max((p.energy() - e0).abs());
        ke_max = ke_max.max(p.model().kinetic_energy(p.q(), p.dq()));
    }
    (e0, worst, ke_max)
}

#[test]
fn a_released_frictionless_arm_conserves_energy_to_1e_4_over_5_s() {
    let (e0, worst, ke_max) = drift(Integrator::Rk4, 5.0);
    // Relative to the energy that sloshes between kinetic and potential (the peak kinetic
    // energy): stricter than relative to E0, whose size depends on where U = 0 is.
    let rel = worst / ke_max.max(e0.abs());
    assert!(
        rel < 1e-4,
        "max |dE| = {worst} J, E0 = {e0} J, KE max {ke_max} J"
    );
}

#[test]
fn a_released_frictionless_arm_conserves_energy_over_half_a_second_in_whole_cycles() {
    // The debug-build version of the 5 s test: same tolerance, a tenth of the time, through
    // the simulator's cycle path (free space: one RK4 step per 1 ms cycle).
    let (e0, worst, ke_max) = drift_with(Integrator::Rk4, 0.5, 10);
    let rel = worst / ke_max.max(e0.abs());
    assert!(
        rel < 1e-4,
        "max |dE| = {worst} J, E0 = {e0} J, KE max {ke_max} J"
    );
}

#[test]
#[ignore = "figures for the integrator choice: cargo test --release -p osif-sim --test energy -- --ignored --nocapture"]
fn energy_drift_figures() {
    for (integrator, per) in [
        (Integrator::SemiImplicitEuler, 1),
        (Integrator::Rk4, 1),
        (Integrator::Rk4, 10),
    ] {
        let t0 = std::time::Instant::now();
        let (e0, worst, ke_max) = if per == 1 {
            drift(integrator, 5.0)
        } else {
            drift_with(integrator, 5.0, per)
        };
        println!(
            "{integrator:?} x{per}: E0 {e0:.4} J, KE max {ke_max:.4} J, max |dE| {worst:.3e} J = {:.3e} of KE max, {:.3e} of |E0|; {:.2} s wall",
            worst / ke_max,
            worst / e0.abs(),
            t0.elapsed().as_secs_f64()
        );
    }
}
