//! Unit level: a contact lost during force control re-enters the approach with a bounded
//! travel budget (`max_travel_m` from where the contact was lost), never an unbounded one.

use osif_control::adapt::Mode;
use osif_control::task::{AbortReason, TaskInput, TaskOutcome, TaskParams, TaskPhase, TaskRunner};

fn step(t: &mut TaskRunner, z: f64, mode: Mode, f_hat: f64) -> TaskPhase {
    t.step(&TaskInput {
        dt: 1e-3,
        z,
        f_hat,
        mode,
        tare_done: true,
    })
    .phase
}

#[test]
fn a_lost_contact_aborts_with_no_contact_after_max_travel_from_the_loss() {
    let p = TaskParams::probe();
    let mut t = TaskRunner::new(p, 0.0);
    assert_eq!(step(&mut t, 0.0, Mode::Impact, 0.0), TaskPhase::Approach);
    // Contact 3 cm down.
    assert_eq!(step(&mut t, -0.03, Mode::Force, 10.0), TaskPhase::Contact);
    // The surface goes away: impact mode again, the approach resumes.
    assert_eq!(step(&mut t, -0.031, Mode::Impact, 0.0), TaskPhase::Approach);
    let mut z = -0.031;
    while t.outcome() == TaskOutcome::Running {
        z -= 1e-4;
        step(&mut t, z, Mode::Impact, 0.0);
        assert!(z > -0.031 - p.max_travel_m - 1e-3, "no abort at z = {z}");
    }
    assert_eq!(t.outcome(), TaskOutcome::Aborted(AbortReason::NoContact));
    assert!(-0.031 - z > p.max_travel_m);
}

#[test]
fn a_slide_shorter_than_max_travel_keeps_approaching() {
    let p = TaskParams::assemble();
    let mut t = TaskRunner::new(p, 0.0);
    step(&mut t, 0.0, Mode::Impact, 0.0);
    step(&mut t, -0.03, Mode::Force, 10.0);
    step(&mut t, -0.03, Mode::Impact, 0.0);
    // Slides 9 cm (the budget is 10 cm from the loss, not from the start).
    let mut z = -0.03;
    for _ in 0..900 {
        z -= 1e-4;
        assert_eq!(step(&mut t, z, Mode::Impact, 0.0), TaskPhase::Approach);
    }
    assert_eq!(t.outcome(), TaskOutcome::Running);
}
