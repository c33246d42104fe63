//! Tasks along any direction (issue 17, item 2): the OSIF axis laws run along the task
//! direction, the other translations and the orientation are held compliantly. Closed loop
//! through osifd's cycle on the simulated Panda, ground truth from the simulator:
//!
//! * a wall (surface normal +x) probed along -x;
//! * a surface tilted 10° about y probed along its normal, and along base -z, where the
//!   contact carries a tangential load the normal probe does not.
//!
//! Each run is judged by the shipped probe goals (`docs/sweep`): hold-force error ≤ 0.3 N,
//! overshoot ≤ 5 % over f_ref, one impact → force switch, impact peak ≤ f_imp.

use nalgebra::Vector3;
use osif_control::adapt::Mode;
use osif_control::controller::EstimatorKind;
use osif_control::task::{DirectionFrame, TaskOutcome, TaskParams, TaskPhase};
use osif_sim::Scenario;
use osif_testkit::closed_loop::{RunResult, run_task};
use osif_testkit::paths::scenario_dir;

/// The TCP at the ready pose (flange (0.3069, 0, 0.5903) pointing down, hand 0.1034 m).
const TCP0: [f64; 3] = [0.3069, 0.0, 0.4869];

/// The shipped probe scenario with its surface replaced by the plane `normal · p = height`
/// placed `gap` m from the TCP along the normal.
fn plane_scenario(normal: Vector3<f64>, gap: f64) -> Scenario {
    let n = normal.normalize();
    let height = n.dot(&Vector3::from(TCP0)) - gap;
    let base = std::fs::read_to_string(scenario_dir().join("probe-10n.toml")).unwrap();
    let mut text = String::new();
    let mut in_surface = false;
    for line in base.lines() {
        if line.starts_with('[') {
            in_surface = line.trim() == "[environment.surface]";
        }
        let key = line.split('=').next().unwrap_or("").trim();
        if in_surface && (key == "height" || key == "normal") {
            continue;
        }
        text.push_str(line);
        text.push('\n');
        if line.trim() == "[environment.surface]" {
            text.push_str(&format!(
                "height = {height}\nnormal = [{}, {}, {}]\n",
                n.x, n.y, n.z
            ));
        }
    }
    Scenario::from_toml_str(&text, &scenario_dir()).unwrap()
}

fn probe_along(direction: Vector3<f64>) -> TaskParams {
    TaskParams {
        hold_s: 2.0,
        max_travel_m: 0.06,
        timeout_s: 20.0,
        ..TaskParams::probe().along(direction.normalize().into(), DirectionFrame::Base)
    }
}

/// The shipped probe goals, measured on the ground truth along the task axis.
struct Goals {
    hold_error_n: f64,
    overshoot: f64,
    switches: u32,
    impact_n: f64,
}

/// As the lab's metrics (`lab/src/metrics.rs`): the steady-state error is the mean |f − f_ref|
/// over the last second of the hold, the overshoot the largest force over contact and hold.
fn goals(r: &RunResult, p: &TaskParams) -> Goals {
    let hold: Vec<_> = r
        .log
        .iter()
        .filter(|s| s.phase == Some(TaskPhase::Hold))
        .collect();
    let end = hold.last().map_or(0.0, |s| s.t);
    let last: Vec<f64> = hold
        .iter()
        .filter(|s| s.t >= end - 1.0)
        .map(|s| (s.f_true - p.f_ref).abs())
        .collect();
    let peak = r
        .log
        .iter()
        .filter(|s| matches!(s.phase, Some(TaskPhase::Contact | TaskPhase::Hold)))
        .map(|s| s.f_true)
        .fold(0.0, f64::max);
    Goals {
        hold_error_n: last.iter().sum::<f64>() / last.len().max(1) as f64,
        overshoot: (peak - p.f_ref).max(0.0) / p.f_ref,
        switches: r.switches,
        impact_n: r.peak_impact_force(),
    }
}

fn assert_probe_goals(name: &str, r: &RunResult, p: &TaskParams) {
    let g = goals(r, p);
    let hold: Vec<_> = r
        .log
        .iter()
        .filter(|s| s.phase == Some(TaskPhase::Hold))
        .collect();
    let n = hold.len().max(1) as f64;
    println!(
        "{name}: over the hold, mean estimate {:.3} N, mean true {:.3} N",
        hold.iter().map(|s| s.f_hat).sum::<f64>() / n,
        hold.iter().map(|s| s.f_true).sum::<f64>() / n
    );
    println!(
        "{name}: outcome {:?}, hold error {:.3} N, overshoot {:.2} %, switches {}, impact {:.2} N",
        r.outcome,
        g.hold_error_n,
        100.0 * g.overshoot,
        g.switches,
        g.impact_n
    );
    assert_eq!(r.outcome, Some(TaskOutcome::Completed), "{name}");
    assert_eq!(r.guard_fault, None, "{name}");
    assert_eq!(r.controller_faults, 0, "{name}");
    assert!(
        g.hold_error_n <= 0.3,
        "{name}: hold error {}",
        g.hold_error_n
    );
    assert!(g.overshoot <= 0.05, "{name}: overshoot {}", g.overshoot);
    assert_eq!(g.switches, 1, "{name}: impact/force switches");
    assert!(g.impact_n <= p.f_imp_max, "{name}: impact {}", g.impact_n);
}

/// The component tangential to the surface (normal `n`) of the true contact force averaged
/// over the hold, N.
fn hold_tangential(r: &RunResult, n: &Vector3<f64>) -> f64 {
    let hold: Vec<Vector3<f64>> = r
        .log
        .iter()
        .filter(|s| s.phase == Some(TaskPhase::Hold))
        .map(|s| Vector3::from(s.f_true_xyz))
        .collect();
    let f = hold.iter().sum::<Vector3<f64>>() / hold.len().max(1) as f64;
    (f - n * n.dot(&f)).norm()
}

/// The largest TCP displacement off the task axis over the whole run, m: the other
/// translations are held.
fn max_off_axis(r: &RunResult, direction: &Vector3<f64>) -> f64 {
    let d = direction.normalize();
    let p0 = Vector3::from(r.log[0].tcp_true);
    r.log
        .iter()
        .map(|s| {
            let dp = Vector3::from(s.tcp_true) - p0;
            (dp - d * d.dot(&dp)).norm()
        })
        .fold(0.0, f64::max)
}

#[test]
fn a_wall_is_probed_along_minus_x_with_the_probe_goals() {
    let normal = Vector3::x();
    let direction = -Vector3::x();
    let p = probe_along(direction);
    let r = run_task(&plane_scenario(normal, 0.03), EstimatorKind::Ekf, p, 25.0);
    assert_probe_goals("wall along -x", &r, &p);
    // It pressed the wall, not the air: the true force is along +x (the wall pushes back).
    let hold = r
        .log
        .iter()
        .rfind(|s| s.phase == Some(TaskPhase::Hold))
        .unwrap();
    assert!(hold.f_true_xyz[0] > 25.0, "{:?}", hold.f_true_xyz);
    assert!(hold.f_true_xyz[2].abs() < 3.0, "{:?}", hold.f_true_xyz);
    let off = max_off_axis(&r, &direction);
    println!("wall: largest off-axis excursion {:.2} mm", off * 1e3);
    assert!(off < 3e-3, "off-axis excursion {off} m");
    // It went back to where it started.
    let (first, last) = (r.log[0].tcp_true, r.log.last().unwrap().tcp_true);
    let back = (Vector3::from(first) - Vector3::from(last)).norm();
    println!("wall: end {:.2} mm from the start", back * 1e3);
    assert!(back < 3e-3, "{back}");
    assert!(r.log.iter().any(|s| s.mode == Mode::Force));
}

#[test]
fn a_tilted_surface_probed_along_its_normal_meets_the_goals_and_along_z_loads_it_sideways() {
    let tilt = 10f64.to_radians();
    let normal = Vector3::new(tilt.sin(), 0.0, tilt.cos());
    let scn = plane_scenario(normal, 0.03);

    let p = probe_along(-normal);
    let r = run_task(&scn, EstimatorKind::Ekf, p, 25.0);
    assert_probe_goals("tilted, along the normal", &r, &p);
    let tangential_normal = hold_tangential(&r, &normal);

    // Along base -z the axis controls the force's z component; the surface's reaction is along
    // its normal, so its x part must be carried by the held x axis (and friction).
    let pz = probe_along(-Vector3::z());
    let rz = run_task(&scn, EstimatorKind::Ekf, pz, 25.0);
    println!(
        "tilted, along -z: outcome {:?}, switches {}, hold {:.2} N",
        rz.outcome,
        rz.switches,
        rz.hold_force()
    );
    assert_eq!(rz.outcome, Some(TaskOutcome::Completed));
    let tangential_z = hold_tangential(&rz, &normal);
    println!(
        "tangential force over the hold: along the normal {tangential_normal:.2} N, along -z \
         {tangential_z:.2} N (f_ref {} N, tan 10° f_ref = {:.2} N)",
        p.f_ref,
        p.f_ref * tilt.tan()
    );
    assert!(tangential_normal < 0.5, "{tangential_normal}");
    assert!(tangential_z > tangential_normal + 1.0, "{tangential_z}");
}

#[test]
fn the_default_direction_is_base_minus_z_and_a_tool_direction_follows_the_tcp() {
    // The TCP points down at the ready pose: its z axis is base -z, so "tool" (0, 0, 1) probes
    // the shipped surface as the default does.
    let scn = plane_scenario(Vector3::z(), 0.03);
    let p = TaskParams {
        hold_s: 0.5,
        ..probe_along(-Vector3::z())
    };
    let tool = TaskParams {
        direction: [0.0, 0.0, 1.0],
        direction_frame: DirectionFrame::Tool,
        ..p
    };
    let a = run_task(&scn, EstimatorKind::Ekf, p, 20.0);
    let b = run_task(&scn, EstimatorKind::Ekf, tool, 20.0);
    assert_eq!(a.outcome, Some(TaskOutcome::Completed));
    assert_eq!(b.outcome, Some(TaskOutcome::Completed));
    assert!((a.hold_force() - b.hold_force()).abs() < 0.2);
}

/// First cycle of the approach phase and first true contact, s.
fn approach_and_contact(r: &RunResult) -> (f64, f64) {
    let approach = r
        .log
        .iter()
        .find(|s| s.phase == Some(TaskPhase::Approach))
        .map_or(f64::NAN, |s| s.t);
    let contact = r
        .log
        .iter()
        .find(|s| s.f_true > 0.1)
        .map_or(f64::NAN, |s| s.t);
    (approach, contact)
}

#[test]
fn a_declared_clearance_is_crossed_fast_and_a_contact_inside_it_stops_the_task() {
    // Issue 16's case: 5 cm above the surface, 3 cm declared free, the last 2 cm under impact
    // control (f_imp 10 N, K_e,max 50 kN/m: the default approach speed). Goals: contact within
    // 5 s of the tare without the clearance, within 2.5 s with it.
    let scn = plane_scenario(Vector3::z(), 0.05);
    let p = TaskParams {
        hold_s: 0.5,
        ..probe_along(-Vector3::z())
    };
    let slow = run_task(&scn, EstimatorKind::Ekf, p, 25.0);
    let fast = run_task(
        &scn,
        EstimatorKind::Ekf,
        TaskParams { clear_m: 0.03, ..p },
        25.0,
    );
    let (a0, c0) = approach_and_contact(&slow);
    let (a1, c1) = approach_and_contact(&fast);
    let tare_end = slow
        .log
        .iter()
        .find(|s| s.phase != Some(TaskPhase::Tare) && s.phase.is_some())
        .map_or(f64::NAN, |s| s.t);
    println!(
        "5 cm standoff: contact {:.2} s after the tare without a clearance, {:.2} s with 3 cm \
         declared (approach starts {:.2} s / {:.2} s)",
        c0 - tare_end,
        c1 - tare_end,
        a0,
        a1
    );
    for (name, r) in [("no clearance", &slow), ("3 cm clearance", &fast)] {
        assert_eq!(r.outcome, Some(TaskOutcome::Completed), "{name}");
        assert!(r.peak_impact_force() <= p.f_imp_max, "{name}");
        assert_eq!(r.switches, 1, "{name}");
    }
    assert!(c0 - tare_end <= 5.0, "time to contact {} s", c0 - tare_end);
    assert!(
        c1 - tare_end <= 2.5,
        "time to contact with the clearance {} s",
        c1 - tare_end
    );

    // A clearance that reaches into the surface: stopped as an unexpected contact, and the
    // hold then lets go of what it pressed.
    let wrong = run_task(
        &scn,
        EstimatorKind::Ekf,
        TaskParams {
            clear_m: 0.055,
            ..p
        },
        6.0,
    );
    assert_eq!(
        wrong.outcome,
        Some(TaskOutcome::Aborted(
            osif_control::task::AbortReason::UnexpectedContact
        ))
    );
    let end = wrong.log.last().unwrap();
    println!(
        "clearance into the surface: peak {:.1} N, {:.2} N at the end",
        wrong.peak_force(),
        end.f_true
    );
    assert!(end.f_true < 2.0, "the hold kept pressing: {} N", end.f_true);
}
