//! Bad commands and bad scenarios are refused with typed errors that name the culprit.

mod common;

use osif_hal::{Hal, HalError, JointVector, TorqueCommand};
use osif_sim::{Scenario, ScenarioError, SimHal, SimPacing};

#[test]
fn a_non_finite_or_over_limit_command_is_refused_and_changes_nothing() {
    let mut sim = common::sim("");
    for _ in 0..5 {
        common::cycle(&mut sim, JointVector::repeat(0.5));
    }
    let s = sim.read().unwrap();
    let before = sim.ground_truth();
    let mut nan = JointVector::zeros();
    nan[2] = f64::NAN;
    assert_eq!(
        sim.write(&TorqueCommand {
            seq: s.seq,
            tau: nan
        }),
        Err(HalError::NonFiniteCommand { joint: 2 })
    );
    let mut inf = JointVector::zeros();
    inf[0] = f64::INFINITY;
    assert_eq!(
        sim.write(&TorqueCommand {
            seq: s.seq,
            tau: inf
        }),
        Err(HalError::NonFiniteCommand { joint: 0 })
    );
    let mut over = JointVector::zeros();
    over[5] = 12.5;
    assert_eq!(
        sim.write(&TorqueCommand {
            seq: s.seq,
            tau: over
        }),
        Err(HalError::CommandOverLimit {
            joint: 5,
            value: 12.5,
            limit: 12.0
        })
    );
    assert_eq!(sim.ground_truth(), before);
    assert_eq!(sim.time_s(), before.time_s);
    // The refused writes did not count as commands, nor advance time: a good write still
    // answers the same read.
    sim.write(&TorqueCommand {
        seq: s.seq,
        tau: JointVector::zeros(),
    })
    .unwrap();
    assert_eq!(sim.read().unwrap().seq, s.seq + 1);
}

fn err(toml: &str) -> ScenarioError {
    Scenario::from_toml_str(toml, &osif_testkit::paths::repo()).unwrap_err()
}

fn assert_names(toml: &str, key: &str) {
    let e = err(toml);
    assert!(
        e.to_string().contains(key),
        "error '{e}' does not name {key}"
    );
}

#[test]
fn scenario_errors_name_the_key_and_the_limit() {
    assert_names("[robot]\nmass_error = 0.1\n", "mass_error");
    assert_names("[sim]\nphysics_dt = 0.01\n", "sim.physics_dt");
    assert_names("[sim]\nphysics_dt = 3e-4\n", "sim.physics_dt");
    assert_names("[sensors]\nq_noise_std = -1.0\n", "sensors.q_noise_std");
    assert_names(
        "[environment]\nkind = \"surface\"\n[environment.surface]\nstiffness = nan\n",
        "environment.surface.stiffness",
    );
    assert_names(
        "[environment]\nkind = \"surface\"\n[environment.surface]\nnormal = [0.0, 0.0, 0.0]\n",
        "environment.surface.normal",
    );
    assert_names(
        "[environment]\nkind = \"none\"\n[environment.shaft]\ntop = 0.3\n",
        "environment.shaft",
    );
    assert_names("[environment]\nkind = \"table\"\n", "kind");
    assert_names("[robot]\narmature = [0.1, 0.1]\n", "armature");
    let e = err("[robot]\nq0 = [0.0, -0.785, 0.0, 0.5, 0.0, 1.57, 0.785]\n");
    assert!(
        matches!(&e, ScenarioError::OutOfRange { key, max, .. } if key == "robot.q0[3]" && *max == -0.0698),
        "{e}"
    );
    let e = err("[environment]\nkind = \"surface\"\n[environment.surface]\nrestitution = 1.5\n");
    let msg = e.to_string();
    assert!(
        msg.contains("environment.surface.restitution") && msg.contains("[0.01, 1]"),
        "{msg}"
    );
}

#[test]
fn a_missing_or_mismatched_urdf_is_a_clear_error() {
    let e = err("[robot]\nurdf = \"models/no-such-robot.urdf\"\n");
    assert!(matches!(e, ScenarioError::UrdfNotFound { .. }), "{e}");
    // A 6-joint arm: wrong DOF.
    let dir = std::env::temp_dir().join(format!("osif-sim-bad-urdf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(osif_testkit::paths::panda_urdf()).unwrap();
    let six = text
        .replace("type=\"revolute\"", "type=\"fixed\"")
        .replacen("type=\"fixed\"", "type=\"revolute\"", 6);
    std::fs::write(dir.join("six.urdf"), six).unwrap();
    std::fs::write(dir.join("s.toml"), "[robot]\nurdf = \"six.urdf\"\n").unwrap();
    let e = Scenario::from_file(dir.join("s.toml")).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, ScenarioError::Model { .. })
            && msg.contains("robot.urdf")
            && msg.contains("moving joints"),
        "{msg}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_shipped_scenario_loads_and_runs_a_cycle() {
    let dir = osif_testkit::paths::scenario_dir();
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let mut sim = SimHal::from_scenario_file(&path, SimPacing::Lockstep)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            common::cycle(&mut sim, JointVector::zeros());
            assert!(
                !sim.ground_truth().in_contact,
                "{} starts in contact",
                path.display()
            );
            n += 1;
        }
    }
    assert!(n >= 7);
}

#[test]
fn model_error_changes_the_true_model_only() {
    let s = common::scenario(
        "[robot]\nmass_error_frac = 0.03\ncom_error_m = 0.005\npayload_mass = 0.5\n",
    );
    let nominal = s.nominal_model().unwrap();
    let truth = s.true_model().unwrap();
    let hand = 0.73;
    let links = nominal.total_mass() - hand;
    assert!((truth.total_mass() - (links * 1.03 + hand + 0.5)).abs() < 1e-9);
    let gn = nominal.gravity_torque(&s.q0);
    let gt = truth.gravity_torque(&s.q0);
    assert!((gn - gt).norm() > 0.5);
}
