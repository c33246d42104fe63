//! Sensor noise statistics and quantisation.

mod common;

use osif_hal::{Hal, JointVector, TorqueCommand};

fn std_of(samples: &[f64]) -> (f64, f64) {
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<f64>() / n;
    let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[test]
fn sensor_noise_has_the_configured_standard_deviation_within_10_percent() {
    let (sq, sdq, stau) = (2e-5, 2e-3, 0.05);
    let mut sim = common::sim(&format!(
        "[sensors]\nq_noise_std = {sq}\nq_resolution = 0.0\ndq_noise_std = {sdq}\ntau_noise_std = {stau}\n"
    ));
    let (mut eq, mut edq, mut etau) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..1500 {
        let truth = sim.ground_truth();
        let s = sim.read().unwrap();
        for i in 0..7 {
            eq.push(s.q[i] - truth.q[i]);
            edq.push(s.dq[i] - truth.dq[i]);
            etau.push(s.tau_ext_sensor[i] - truth.tau_ext[i]);
        }
        sim.write(&TorqueCommand {
            seq: s.seq,
            tau: JointVector::zeros(),
        })
        .unwrap();
    }
    for (name, e, want) in [("q", &eq, sq), ("dq", &edq, sdq), ("tau_ext", &etau, stau)] {
        let (mean, std) = std_of(e);
        println!("{name}: std {std:.4e} (configured {want:.1e}), mean {mean:.2e}");
        assert!(
            (std / want - 1.0).abs() < 0.1,
            "{name}: std {std} vs {want}"
        );
        assert!(mean.abs() < 0.1 * want, "{name}: mean {mean}");
    }
}

#[test]
fn encoder_readings_are_multiples_of_the_resolution_within_half_a_step() {
    let step = 1e-4;
    let mut sim = common::sim(&format!(
        "[sensors]\nq_noise_std = 0.0\nq_resolution = {step}\ndq_noise_std = 0.0\ntau_noise_std = 0.0\n"
    ));
    let truth = sim.ground_truth();
    let s = sim.read().unwrap();
    for i in 0..7 {
        let k = s.q[i] / step;
        assert!((k - k.round()).abs() < 1e-6);
        assert!((s.q[i] - truth.q[i]).abs() <= 0.5 * step + 1e-12);
    }
}

#[test]
fn the_torque_sensors_read_the_contact_torque() {
    // No noise: tau_ext_sensor is exactly the ground truth J^T f.
    let z = common::start_tcp_z(common::IDEAL);
    let mut sim = common::sim(&format!(
        "{}\n[environment]\nkind = \"surface\"\n[environment.surface]\nheight = {}\n",
        common::IDEAL,
        z - 0.0005
    ));
    let push = nalgebra::Vector3::new(0.0, 0.0, -10.0);
    let mut s = sim.read().unwrap();
    for _ in 0..300 {
        let (_, jv) = common::tcp(&sim, &s.q);
        sim.write(&TorqueCommand {
            seq: s.seq,
            tau: jv.transpose() * push - s.dq * 2.0,
        })
        .unwrap();
        s = sim.read().unwrap();
    }
    let g = sim.ground_truth();
    assert!(g.in_contact);
    assert_eq!(s.tau_ext_sensor, g.tau_ext);
    assert!(g.tau_ext.norm() > 1.0);
    assert!(sim.capabilities().has_torque_sensors);
}
