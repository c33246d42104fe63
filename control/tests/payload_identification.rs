//! Payload identification on the simulated Panda: the arm holds each wrist orientation of
//! `identification_poses` (from the ready pose) in lockstep through osifd's cycle
//! (`osif_testkit::closed_loop::Rig`, one rig started at each pose: there is no move command
//! yet), the raw EKF wrench is averaged while it holds still, and `identify_payload` fits the
//! mass and the COM. Payloads 0.2-2 kg with COMs up to 5 cm off the flange axis, the arm's
//! model errors 2 % of the link masses and 2 mm of their COMs: the goal is the mass within 5 %
//! and the COM within 5 mm, with the empty-gripper reference (the estimator's bias cancels);
//! without it the table shows what the bias leaves.

use nalgebra::{Vector3, Vector6};
use osif_control::controller::ControllerConfig;
use osif_control::payload::{
    PayloadEstimate, PayloadSample, identification_poses, identify_payload, identify_payload_with,
};
use osif_hal::JointVector;
use osif_sim::scenario::{EnvironmentConfig, Scenario};
use osif_testkit::closed_loop::Rig;
use osif_testkit::paths::scenario;

/// Settling at a pose before averaging, and the averaging, cycles.
const SETTLE: usize = 1000;
const AVERAGE: usize = 500;

fn at(q: JointVector, mass: f64, com: [f64; 3], mass_error: f64) -> Scenario {
    Scenario {
        environment: EnvironmentConfig::None,
        q0: q,
        mass_error_frac: mass_error,
        payload_mass: mass,
        payload_com: Vector3::from(com),
        ..scenario("probe-10n")
    }
}

/// Holds `q` and averages the raw wrench over `AVERAGE` cycles after `skip` more settling.
fn hold_and_measure(sc: &Scenario, skip: usize) -> (nalgebra::Rotation3<f64>, Vector6<f64>) {
    let mut r = Rig::new(sc, ControllerConfig::default());
    r.run(SETTLE + skip);
    let mut sum = Vector6::zeros();
    for _ in 0..AVERAGE {
        r.step();
        sum += r.output().wrench_raw;
    }
    assert!(!r.faulted(), "fault {:?}", r.guard_fault());
    (r.output().tcp_rotation, sum / AVERAGE as f64)
}

/// The samples of one payload at the identification poses, with the empty-gripper reference
/// (measured over another window: other noise).
fn samples(mass: f64, com: [f64; 3], mass_error: f64) -> Vec<PayloadSample> {
    let ready = scenario("probe-10n").q0;
    identification_poses(&ready)
        .iter()
        .map(|q| {
            let (rot, w) = hold_and_measure(&at(*q, mass, com, mass_error), 0);
            let (_, reference) = hold_and_measure(&at(*q, 0.0, [0.0; 3], mass_error), AVERAGE);
            PayloadSample {
                tcp_rotation: rot,
                wrench: w,
                reference: Some(reference),
            }
        })
        .collect()
}

fn identify(s: &[PayloadSample]) -> PayloadEstimate {
    let sc = scenario("probe-10n");
    let model = sc.nominal_model().unwrap();
    identify_payload(s, &model.tcp_in_flange(), &model.gravity()).unwrap()
}

fn identify_fitting_moment_bias(s: &[PayloadSample]) -> PayloadEstimate {
    let sc = scenario("probe-10n");
    let model = sc.nominal_model().unwrap();
    identify_payload_with(s, &model.tcp_in_flange(), &model.gravity(), true).unwrap()
}

#[test]
fn identification_finds_0_2_to_2_kg_within_5_percent_and_the_com_within_5_mm() {
    let cases: [(f64, [f64; 3]); 7] = [
        (0.2, [0.0, 0.0, 0.05]),
        (0.2, [0.05, 0.0, 0.03]),
        (0.5, [0.0, -0.05, 0.08]),
        (1.0, [0.035, 0.035, 0.05]),
        (1.2, [-0.04, 0.03, 0.02]),
        (2.0, [0.05, 0.0, 0.1]),
        (2.0, [-0.035, -0.035, 0.06]),
    ];
    println!(
        "{:>4} {:>22} | per-pose ref: {:>7} {:>6} {:>6} | one ref: {:>7} {:>6} | raw: {:>7} {:>6} | cond",
        "kg", "COM flange (m)", "dm g", "dm %", "dc mm", "dm %", "dc mm", "dm %", "dc mm"
    );
    for (mass, com) in cases {
        let s = samples(mass, com, 0.02);
        let referenced = identify(&s);
        let with = |reference: Option<Vector6<f64>>| -> Vec<PayloadSample> {
            s.iter()
                .map(|x| PayloadSample { reference, ..*x })
                .collect()
        };
        let raw = identify(&with(None));
        // One reference for every pose: the empty gripper's tare at the start pose.
        let one = identify_fitting_moment_bias(&with(s[0].reference));
        let c = Vector3::from(com);
        let dm = |e: &PayloadEstimate| e.mass_kg - mass;
        let pct = |e: &PayloadEstimate| 100.0 * dm(e) / mass;
        let dc = |e: &PayloadEstimate| (e.com_flange_m - c).norm() * 1e3;
        println!(
            "{mass:4.1} {:>22} | {:>13} {:+7.1} {:+6.2} {:6.2} | {:>8} {:+7.2} {:6.1} | {:>4} {:+7.1} {:6.1} | {:.2}",
            format!("{com:?}"),
            "",
            1e3 * dm(&referenced),
            pct(&referenced),
            dc(&referenced),
            "",
            pct(&one),
            dc(&one),
            "",
            pct(&raw),
            dc(&raw),
            referenced.com_condition
        );
        let what = format!("{mass} kg at {com:?}: {one:?}");
        assert!(dm(&one).abs() <= 0.05 * mass, "mass, one reference: {what}");
        let what = format!("{mass} kg at {com:?}: {referenced:?}");
        assert!(dm(&referenced).abs() <= 0.05 * mass, "mass: {what}");
        assert!(dc(&referenced) <= 5.0, "COM: {what}");
    }
}
