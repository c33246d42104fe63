//! The environment surprises the controller. The daemon's `Cycle` (as osifd
//! builds it) over the simulated Panda, lockstep, in-process:
//! * the surface vanishes while the probe holds its force (`SimHal::set_environment`): the arm
//!   travels a bounded distance, then the task aborts with "no contact within max travel";
//! * the true surface is 5× stiffer than the controller's nominal K_e (10 kN/m): the true
//!   contact force stays below the guard's abort limit (the peak is printed);
//! * the part jams on the shaft's top face (misaligned beyond the chamfer): the assembly
//!   times out with the reason "timeout", after retracting.
//!
//! No test may end in a guard fault, and no write may be non-finite or over the limits.

mod fault_harness;

use fault_harness::*;
use osif_control::task::{AbortReason, TaskOutcome, TaskParams, TaskPhase};
use osif_rt::cycle::{Cycle, RobotState};
use osif_sim::{ContactMaterial, EnvironmentKind};

fn outcome(c: &Cycle<Sim>) -> TaskOutcome {
    c.controller().task().map(|t| t.outcome()).unwrap()
}

fn phase(c: &Cycle<Sim>) -> TaskPhase {
    c.controller().task().map(|t| t.phase()).unwrap()
}

fn running(c: &mut Cycle<Sim>) -> bool {
    outcome(c) == TaskOutcome::Running
}

#[test]
fn surface_vanishing_in_force_control_gives_bounded_travel_then_no_contact() {
    let sc = scenario("probe-10n.toml", &[]);
    let mut c = build(&sc, |h| h);
    // The surface is 3 cm below the start; 5 cm of travel without contact is the budget, and
    // a 30 s timeout far beyond it, so the travel budget, not the timeout, must end the task.
    let params = TaskParams {
        timeout_s: 30.0,
        max_travel_m: 0.05,
        ..TaskParams::probe()
    };
    start(&mut c, params);
    // Into contact, settled, holding 30 N.
    let t = run(&mut c, 20_000, |c| phase(c) != TaskPhase::Hold);
    assert_eq!(phase(&c), TaskPhase::Hold, "never reached the hold");
    assert!(t.faults.is_empty(), "{:?}", t.faults);
    let gt = c.hal.inner().ground_truth();
    assert!(gt.in_contact);
    let z_lost = gt.tcp_position.z;
    let f_before = gt.contact_wrench.fixed_rows::<3>(0).norm();
    let lost_at = c.cycles();
    c.hal.inner_mut().set_environment(EnvironmentKind::None);
    let t = run(&mut c, 40_000, running);
    let travel = z_lost - t.min_tcp_z;
    let secs = (c.cycles() - lost_at) as f64 * 1e-3;
    println!(
        "surface vanished at {f_before:.1} N (cycle {lost_at}): travel {:.1} mm, outcome \
         {:?} after {secs:.2} s",
        travel * 1e3,
        outcome(&c)
    );
    assert!(t.faults.is_empty(), "{:?}", t.faults);
    assert_eq!(
        outcome(&c),
        TaskOutcome::Aborted(AbortReason::NoContact),
        "reason: {}",
        match outcome(&c) {
            TaskOutcome::Aborted(r) => r.as_str(),
            _ => "not aborted",
        }
    );
    assert_eq!(
        AbortReason::NoContact.as_str(),
        "no contact within max travel"
    );
    assert!(
        // The budget counts the compliant reference; the true TCP also drops when the 30 N it
        // pressed with is released, and settles into the hold after the abort.
        travel <= params.max_travel_m + 0.01,
        "travelled {travel} m after the surface vanished"
    );
    assert_eq!(c.robot_state(), RobotState::Holding);
    assert_writes_safe(&c);
}

fn probe_peak(stiffness: &str) -> (f64, f64, TaskOutcome) {
    let sc = scenario(
        "probe-10n.toml",
        &[("stiffness = 1e4", &format!("stiffness = {stiffness}"))],
    );
    let mut c = build(&sc, |h| h);
    start(&mut c, TaskParams::probe());
    let t = run(&mut c, 40_000, running);
    assert!(
        t.faults.is_empty(),
        "K_e {stiffness}: faults {:?}",
        t.faults
    );
    assert_writes_safe(&c);
    let est = c.controller().task().unwrap().report().peak_force_n;
    (t.peak_true_force, est, outcome(&c))
}

#[test]
fn five_times_the_nominal_stiffness_keeps_the_force_bounded() {
    let (nominal, nominal_est, nominal_outcome) = probe_peak("1e4");
    let (stiff, stiff_est, stiff_outcome) = probe_peak("5e4");
    println!(
        "peak true contact force: {nominal:.1} N at K_e = 10 kN/m ({nominal_outcome:?}, \
         estimated peak {nominal_est:.1} N); {stiff:.1} N at 50 kN/m ({stiff_outcome:?}, \
         estimated peak {stiff_est:.1} N)"
    );
    assert_eq!(nominal_outcome, TaskOutcome::Completed);
    // Bounded: below the guard's contact-force abort (60 N) and the task's (2 f_ref = 60 N).
    assert!(stiff < 60.0, "peak {stiff} N at 5x stiffness");
    assert!(
        matches!(
            stiff_outcome,
            TaskOutcome::Completed | TaskOutcome::Aborted(AbortReason::ForceLimit)
        ),
        "{stiff_outcome:?}"
    );
}

#[test]
fn a_jammed_part_times_out_with_the_reason() {
    // 5 mm off the shaft axis: beyond the 2 mm chamfer and the 0.1 mm clearance, so the gear
    // sits on the shaft's top face and never goes down.
    let sc = scenario(
        "assemble-aligned.toml",
        &[("misalignment_x = 0.0", "misalignment_x = 0.005")],
    );
    let mut c = build(&sc, |h| h);
    let params = TaskParams {
        timeout_s: 8.0,
        ..TaskParams::assemble()
    };
    start(&mut c, params);
    let t = run(&mut c, 30_000, running);
    let o = outcome(&c);
    let r = c.controller().task().unwrap().report();
    let reason = match o {
        TaskOutcome::Aborted(r) => r.as_str(),
        _ => "not aborted",
    };
    println!(
        "jammed: {o:?} ({reason}) after {:.2} s of task, first contact at z = {:?}, peak true \
         force {:.1} N, state message outcome {}",
        r.elapsed_s,
        r.first_contact_z,
        t.peak_true_force,
        c.message().task_outcome
    );
    assert!(t.faults.is_empty(), "{:?}", t.faults);
    assert_eq!(o, TaskOutcome::Aborted(AbortReason::Timeout));
    assert_eq!(reason, "timeout");
    assert_eq!(c.message().task_outcome, 103);
    assert!(r.first_contact_z.is_some(), "it touched the shaft");
    assert!(r.elapsed_s >= params.timeout_s && r.elapsed_s < params.timeout_s + 0.01);
    assert!(t.peak_true_force < 60.0);
    assert_eq!(c.robot_state(), RobotState::Holding);
    assert_writes_safe(&c);
}

#[test]
fn the_surface_stiffening_5x_during_the_hold_keeps_the_force_bounded() {
    let sc = scenario("probe-10n.toml", &[]);
    let mut c = build(&sc, |h| h);
    start(&mut c, TaskParams::probe());
    run(&mut c, 20_000, |c| phase(c) != TaskPhase::Hold);
    assert_eq!(phase(&c), TaskPhase::Hold, "never reached the hold");
    let EnvironmentKind::Surface(mut s) = *c.hal.inner().plant().environment().kind() else {
        panic!("probe-10n has a surface");
    };
    let m = s.material;
    s.material = ContactMaterial::new(5.0 * m.stiffness, m.restitution, m.friction);
    c.hal
        .inner_mut()
        .set_environment(EnvironmentKind::Surface(s));
    let t = run(&mut c, 20_000, running);
    println!(
        "K_e 10 -> 50 kN/m during the hold: peak true force {:.1} N after the change, {:?}",
        t.peak_true_force,
        outcome(&c)
    );
    assert!(t.faults.is_empty(), "{:?}", t.faults);
    assert!(t.peak_true_force < 60.0, "peak {} N", t.peak_true_force);
    assert_eq!(outcome(&c), TaskOutcome::Completed);
    assert_writes_safe(&c);
}
