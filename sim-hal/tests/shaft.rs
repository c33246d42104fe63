//! Gear on shaft: aligned it slides in, misaligned it lands on the chamfer first.

mod common;

use nalgebra::{Vector3, Vector6};
use osif_hal::{Hal, TorqueCommand};

struct Run {
    final_z: f64,
    top: f64,
    bottom: f64,
    max_lateral_before_bottom: f64,
    /// TCP height at the first contact, relative to the shaft's top, m.
    first_contact_below_top: Option<f64>,
    final_offset: f64,
}

/// Lateral stiffness of the test's Cartesian controller, N/m: stiff enough to keep an aligned
/// gear within the 0.1 mm clearance while it moves, soft enough to let the chamfer push a
/// misaligned one 0.6 mm sideways (1.2 N against the ~10 N the chamfer pushes with).
const LATERAL_K: f64 = 2000.0;

/// Pushes the gear down with 15 N under a lateral spring and Cartesian damping (300 N s/m: about 5 cm/s), for 0.8 s.
fn insert(misalignment_x: f64) -> Run {
    let z = common::start_tcp_z(common::IDEAL);
    let (top, depth) = (z - 0.002, 0.006);
    let mut sim = common::sim(&format!(
        "{}\n[environment]\nkind = \"shaft\"\n[environment.shaft]\ntop = {top}\nclearance = 1e-4\nchamfer = 1e-3\ndepth = {depth}\nmisalignment_x = {misalignment_x}\nfriction = 0.1\n",
        common::IDEAL
    ));
    let p0 = sim.ground_truth().tcp_position;
    let mut max_lateral = 0.0_f64;
    let mut bottomed = false;
    let mut first_contact = None;
    for _ in 0..800 {
        let s = sim.read().unwrap();
        let m = sim.nominal_model();
        let kin = m.forward_kinematics(&s.q);
        let j = m.tcp_jacobian(&kin);
        let p = kin.tcp.translation.vector;
        let tw = j * s.dq;
        let f = Vector3::new(
            -LATERAL_K * (p.x - p0.x) - 300.0 * tw[0],
            -LATERAL_K * (p.y - p0.y) - 300.0 * tw[1],
            -15.0 - 300.0 * tw[2],
        );
        let w = Vector6::new(f.x, f.y, f.z, -5.0 * tw[3], -5.0 * tw[4], -5.0 * tw[5]);
        let tau = j.transpose() * w - s.dq * 0.5;
        sim.write(&TorqueCommand { seq: s.seq, tau }).unwrap();
        let g = sim.ground_truth();
        bottomed |= g.tcp_position.z < top - depth;
        if g.in_contact && first_contact.is_none() {
            first_contact = Some(top - g.tcp_position.z);
        }
        if !bottomed {
            max_lateral = max_lateral.max(g.contact_wrench.fixed_rows::<2>(0).norm());
        }
    }
    let g = sim.ground_truth();
    Run {
        final_z: g.tcp_position.z,
        top,
        bottom: top - depth,
        max_lateral_before_bottom: max_lateral,
        first_contact_below_top: first_contact,
        final_offset: ((g.tcp_position.x - p0.x + misalignment_x).powi(2)
            + (g.tcp_position.y - p0.y).powi(2))
        .sqrt(),
    }
}

#[test]
fn an_aligned_gear_slides_onto_the_shaft_and_bottoms_out() {
    let r = insert(0.0);
    // At rest on the stop: 15 N on 10 kN/m is 1.5 mm into it.
    assert!(
        (r.final_z - (r.bottom - 1.5e-3)).abs() < 3e-4,
        "z {} vs bottom {}",
        r.final_z,
        r.bottom
    );
    // Nothing touched before the stop.
    assert!(r.first_contact_below_top.unwrap() > r.top - r.bottom - 1e-4);
    assert!(
        r.max_lateral_before_bottom < 0.5,
        "lateral {} N",
        r.max_lateral_before_bottom
    );
    assert!(r.final_offset <= 1e-4 + 1e-5);
}

#[test]
fn a_misaligned_gear_lands_on_the_chamfer_slides_in_and_bottoms_out() {
    let r = insert(9e-4);
    assert!(
        r.max_lateral_before_bottom > 2.0,
        "no pre-collision: {} N",
        r.max_lateral_before_bottom
    );
    assert!(
        (r.final_z - (r.bottom - 1.5e-3)).abs() < 3e-4,
        "z {} vs bottom {} top {}",
        r.final_z,
        r.bottom,
        r.top
    );
    // First contact on the 1 mm chamfer, not the top face or the bore.
    let first = r.first_contact_below_top.unwrap();
    assert!(
        first > 0.0 && first < 1e-3,
        "first contact {first} m below the top"
    );
    // In the bore, pressed against its wall by the lateral spring that still pulls towards
    // the misaligned start: clearance + K_lat m / K_e at most.
    assert!(
        r.final_offset <= 1e-4 + LATERAL_K * 9e-4 / 1e4 + 2e-5,
        "offset {}",
        r.final_offset
    );
}

#[test]
fn a_gear_beyond_the_chamfer_rests_on_the_top_face() {
    let r = insert(3e-3);
    assert!(
        (r.final_z - (r.top - 1.5e-3)).abs() < 3e-4,
        "z {} top {}",
        r.final_z,
        r.top
    );
}
