//! Scheduled external pushes (`[[push]]`): the arm feels `J_vᵀ f` of the push at the TCP, the
//! ground truth reports it beside the contact, and bad push tables are refused with the key.

mod common;

use osif_hal::{Hal, JointVector};
use osif_sim::push::PushProfile;
use osif_sim::scenario::ScenarioError;

fn with_push(push: &str) -> String {
    format!("{}\n[sim]\nfriction = 0.0\n{push}", common::IDEAL)
}

#[test]
fn a_push_acts_as_j_transpose_f_and_is_in_the_ground_truth() {
    let toml = with_push(
        "[[push]]\nstart = 0.1\nduration = 0.2\nforce = [5.0, -3.0, 8.0]\nprofile = \"step\"\n",
    );
    let sc = common::scenario(&toml);
    assert_eq!(sc.pushes.len(), 1);
    assert_eq!(sc.pushes[0].profile, PushProfile::Step);
    let mut sim = common::sim(&toml);
    // Before the push: nothing external.
    for _ in 0..100 {
        common::cycle(&mut sim, JointVector::zeros());
    }
    assert_eq!(sim.ground_truth().external_wrench().norm(), 0.0);
    // The first cycle of the push, from (almost) rest: the joints accelerate as
    // M⁻¹ (τ_motor − g + J_vᵀ f) predicts, the firmware compensating gravity exactly (no model
    // error, no friction, no command).
    let s = sim.read().unwrap();
    let q = s.q;
    sim.write(&osif_hal::TorqueCommand {
        seq: s.seq,
        tau: JointVector::zeros(),
    })
    .unwrap();
    let g = sim.ground_truth();
    let f = nalgebra::Vector3::new(5.0, -3.0, 8.0);
    assert!((g.push_force - f).norm() < 1e-12, "{}", g.push_force);
    let w = g.external_wrench();
    assert!((nalgebra::Vector3::new(w[0], w[1], w[2]) - f).norm() < 1e-12);
    assert!(!g.in_contact);
    let (_, jv) = common::tcp(&sim, &q);
    let tau_ext = jv.transpose() * f;
    assert!(
        (g.tau_ext - tau_ext).norm() < 1e-6 * tau_ext.norm(),
        "{}",
        g.tau_ext
    );
    let model = sim.nominal_model();
    let ddq = model.mass_matrix(&q).cholesky().unwrap().solve(&tau_ext);
    assert!(
        (g.ddq - ddq).norm() < 0.05 * ddq.norm(),
        "ddq {} vs M⁻¹Jᵀf {}",
        g.ddq,
        ddq
    );
    // After the push: nothing again.
    for _ in 0..250 {
        common::cycle(&mut sim, JointVector::zeros());
    }
    assert_eq!(sim.ground_truth().push_force.norm(), 0.0);
}

#[test]
fn a_half_sine_push_peaks_mid_way() {
    let toml = with_push("[[push]]\nstart = 0.0\nduration = 0.1\nforce = [0.0, 0.0, -10.0]\n");
    let mut sim = common::sim(&toml);
    let mut peak = 0.0_f64;
    for _ in 0..150 {
        common::cycle(&mut sim, JointVector::zeros());
        peak = peak.max(sim.ground_truth().push_force.norm());
    }
    assert!((9.9..=10.0).contains(&peak), "{peak}");
}

#[test]
fn bad_push_tables_are_refused_with_the_key() {
    for (table, key) in [
        (
            "start = -1.0\nduration = 0.1\nforce = [0.0, 0.0, 1.0]",
            "push[0].start",
        ),
        (
            "start = 0.0\nduration = 0.0\nforce = [0.0, 0.0, 1.0]",
            "push[0].duration",
        ),
        (
            "start = 0.0\nduration = 0.1\nforce = [0.0, 0.0, 900.0]",
            "push[0].force[2]",
        ),
        (
            "start = 0.0\nduration = 0.1\nforce = [0.0, 0.0, 1.0]\nprofile = \"trapezoid\"\nramp = 0.2",
            "push[0].ramp",
        ),
    ] {
        let text = with_push(&format!("[[push]]\n{table}\n"));
        let e = osif_sim::Scenario::from_toml_str(&text, std::path::Path::new(".")).unwrap_err();
        assert!(
            matches!(&e, ScenarioError::OutOfRange { key: k, .. } if k == key),
            "{table}: {e}"
        );
    }
    let text =
        with_push("[[push]]\nstart = 0.0\nduration = 0.1\nforce = [0.0, 0.0, 1.0]\nwhen = 3\n");
    assert!(matches!(
        osif_sim::Scenario::from_toml_str(&text, std::path::Path::new(".")),
        Err(ScenarioError::Parse(_))
    ));
}
