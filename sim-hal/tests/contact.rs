//! Contact with a surface: statics, restitution, Coulomb friction.

mod common;

use nalgebra::Vector3;
use osif_hal::{Hal, JointVector, TorqueCommand};

fn surface_at(depth_below_tcp: f64, k: f64, lambda: f64, mu: f64) -> String {
    let z = common::start_tcp_z(common::IDEAL);
    format!(
        "{}\n[environment]\nkind = \"surface\"\n[environment.surface]\nheight = {}\nstiffness = {k}\nrestitution = {lambda}\nfriction = {mu}\n",
        common::IDEAL,
        z - depth_below_tcp
    )
}

#[test]
fn a_static_contact_force_is_stiffness_times_penetration_within_1_percent() {
    let mut sim = common::sim(&surface_at(0.001, 1e4, 0.5, 0.3));
    let push = Vector3::new(0.0, 0.0, -20.0);
    for _ in 0..1500 {
        let s = sim.read().unwrap();
        let (_, jv) = common::tcp(&sim, &s.q);
        // A pure TCP force, with a little joint damping for the null space.
        let tau = jv.transpose() * push - s.dq * 2.0 - jv.transpose() * (jv * s.dq) * 100.0;
        sim.write(&TorqueCommand { seq: s.seq, tau }).unwrap();
    }
    let g = sim.ground_truth();
    assert!(g.in_contact);
    let f = g.contact_wrench.z;
    let spring = 1e4 * g.penetration;
    assert!(
        (f - spring).abs() < 0.01 * spring,
        "f {f} N, K delta {spring} N"
    );
    // And it balances the push.
    assert!((f - 20.0).abs() < 0.2, "f {f} N");
    assert!(g.tcp_velocity.norm() < 1e-3);
}

/// Drops the TCP on a surface at `v` m/s (free, gravity-compensated arm) and returns the
/// measured coefficient of restitution.
fn measured_restitution(k: f64, lambda: f64, v: f64) -> f64 {
    let mut sim = common::sim(&surface_at(0.002, k, lambda, 0.0));
    let q0 = *sim.plant().q();
    let dq = common::joint_velocity_for(&sim, &q0, Vector3::new(0.0, 0.0, -v));
    sim.set_state(q0, dq).unwrap();
    let (mut v_in, mut v_out) = (None, None);
    let mut before = sim.ground_truth();
    for _ in 0..500 {
        common::cycle(&mut sim, JointVector::zeros());
        let g = sim.ground_truth();
        if g.in_contact && v_in.is_none() {
            v_in = Some(-before.tcp_velocity.z);
        }
        if !g.in_contact && v_in.is_some() {
            v_out = Some(g.tcp_velocity.z);
            break;
        }
        before = g;
    }
    v_out.unwrap() / v_in.unwrap()
}

#[test]
fn a_drop_on_a_surface_rebounds_with_the_configured_restitution_within_5_percent() {
    for (k, lambda, v) in [(1e4, 0.5, 0.1), (5e4, 0.8, 0.05), (1e4, 0.3, 0.2)] {
        let e = measured_restitution(k, lambda, v);
        assert!(
            (e - lambda).abs() < 0.05 * lambda,
            "K {k}, lambda {lambda}, v {v}: measured {e}"
        );
    }
}

#[test]
#[ignore = "figures: cargo test -p osif-sim --test contact -- --ignored --nocapture"]
fn restitution_figures() {
    for (k, lambda, v) in [
        (1e4, 0.5, 0.1),
        (5e4, 0.8, 0.05),
        (1e4, 0.3, 0.2),
        (5e3, 0.5, 0.1),
    ] {
        let e = measured_restitution(k, lambda, v);
        println!(
            "K {k} N/m, lambda {lambda}, v {v} m/s: e {e:.4} ({:+.2} %)",
            (e / lambda - 1.0) * 100.0
        );
    }
}

#[test]
fn coulomb_friction_opposes_sliding_on_the_surface() {
    let mut sim = common::sim(&surface_at(0.001, 1e4, 0.5, 0.5));
    let push = Vector3::new(0.0, 0.0, -20.0);
    let mut seen = 0;
    for i in 0..600 {
        let s = sim.read().unwrap();
        let (_, jv) = common::tcp(&sim, &s.q);
        // Press, then also drag along +x with 5 N (below mu f_n = 10 N: Coulomb resists it
        // almost fully, the regularised law lets it creep).
        let f = if i > 300 {
            push + Vector3::new(5.0, 0.0, 0.0)
        } else {
            push
        };
        let tau = jv.transpose() * f - s.dq * 2.0;
        sim.write(&TorqueCommand { seq: s.seq, tau }).unwrap();
        let g = sim.ground_truth();
        let vt = Vector3::new(g.tcp_velocity.x, g.tcp_velocity.y, 0.0);
        if g.in_contact && vt.norm() > 1e-5 {
            let ft = Vector3::new(g.contact_wrench.x, g.contact_wrench.y, 0.0);
            assert!(ft.dot(&vt) < 0.0, "friction {ft} along velocity {vt}");
            assert!(ft.norm() <= 0.5 * g.contact_wrench.z * (1.0 + 1e-9));
            seen += 1;
        }
    }
    assert!(seen > 100);
}
