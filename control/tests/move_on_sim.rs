//! Moves closed around the simulated Panda through osifd's cycle (controller → guard → write,
//! `osif_testkit::closed_loop::Rig`), judged by the simulator's ground truth: a 0.3 m Cartesian
//! move with the default limits ends at the target within 1 mm and 0.01 rad in ≤ 1.5 s of
//! trajectory (plus the 200 ms tare); a joint move ends at its joint target; the two tracking
//! options compared (the numbers behind `moving`'s decision); a stop brakes and holds; a move
//! into a surface stops on the contact and holds, with the true peak force reported per speed
//! and surface stiffness; with `guard-speed = "impact-model"` the same obstacle, 5 and 50 kN/m,
//! peaks at most the threshold + 5 N, and what the guard costs a 0.3 m move.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use osif_control::controller::{ControlActivity, ControllerConfig};
use osif_control::motion::GuardSpeed;
use osif_control::motion::MotionConfig;
use osif_control::moving::{MoveOutcome, MovePhase, MoveRequest, MoveTracking};
use osif_control::reach::{
    GuardedPlan, Interpolation, MoveGoal, MovePlan, plan_guarded_move, plan_move,
};
use osif_hal::JointVector;
use osif_sim::Scenario;
use osif_testkit::closed_loop::Rig;
use osif_testkit::paths::{scenario, scenario_from_toml};

fn angle(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    let q = UnitQuaternion::from_rotation_matrix(&(a.inverse() * b));
    2.0 * q.imag().norm().atan2(q.w.abs())
}

fn request(plan: MovePlan, scale: f64, tracking: MoveTracking) -> MoveRequest {
    let cfg = MotionConfig::default();
    MoveRequest {
        plan,
        joint_limits: cfg.joint_limits().scaled(scale),
        cartesian_limits: cfg.cartesian_limits().scaled(scale),
        contact_force_n: cfg.contact_force_n,
        tracking,
    }
}

/// What one move did, by the ground truth.
#[derive(Debug)]
struct MoveRun {
    outcome: Option<MoveOutcome>,
    /// Trajectory duration, s.
    duration: f64,
    /// Cycles from the start command to the move's end (tare included).
    cycles: usize,
    /// Largest |true TCP − trajectory sample (the compliant reference)| while moving, m.
    max_lag: f64,
    /// The true TCP against the target at the move's end and 0.5 s later: m, rad.
    end_error: (f64, f64),
    settled_error: (f64, f64),
    /// Peak true TCP speed, m/s; peak true contact force, N.
    peak_speed: f64,
    peak_true_force: f64,
    /// Peak estimated (tared) force norm while moving, N.
    peak_est_force: f64,
    faults: u64,
}

fn run_move(rig: &mut Rig, req: MoveRequest, target: (Vector3<f64>, Rotation3<f64>)) -> MoveRun {
    rig.cycle.controller_mut().start_move(req).unwrap();
    let model = rig.controller().model().clone();
    let mut r = MoveRun {
        outcome: None,
        duration: 0.0,
        cycles: 0,
        max_lag: 0.0,
        end_error: (0.0, 0.0),
        settled_error: (0.0, 0.0),
        peak_speed: 0.0,
        peak_true_force: 0.0,
        peak_est_force: 0.0,
        faults: 0,
    };
    let error = |rig: &Rig| {
        let t = rig.truth();
        let kin = model.forward_kinematics(&t.q);
        (
            (t.tcp_position - target.0).norm(),
            angle(&kin.tcp.rotation, &target.1),
        )
    };
    for k in 0..20_000 {
        let t = rig.step_truth();
        let out = *rig.output();
        r.peak_speed = r.peak_speed.max(t.tcp_velocity.norm());
        r.peak_true_force = r
            .peak_true_force
            .max(t.contact_wrench.fixed_rows::<3>(0).norm());
        let status = out.motion.unwrap();
        if status.phase == MovePhase::Moving {
            r.max_lag = r.max_lag.max((t.tcp_position - out.p_c).norm());
        }
        r.peak_est_force = status.peak_force;
        if status.phase == MovePhase::Finished {
            r.outcome = status.outcome;
            r.duration = status.duration;
            r.cycles = k + 1;
            break;
        }
        assert_eq!(out.activity, ControlActivity::Move);
    }
    r.end_error = error(rig);
    for _ in 0..500 {
        let t = rig.step_truth();
        r.peak_true_force = r
            .peak_true_force
            .max(t.contact_wrench.fixed_rows::<3>(0).norm());
    }
    r.settled_error = error(rig);
    r.faults = rig.events.faults + rig.events.controller_faults;
    r
}

fn cartesian_target(rig: &Rig, offset: Vector3<f64>) -> (MovePlan, (Vector3<f64>, Rotation3<f64>)) {
    let c = rig.controller();
    let q0 = rig.state().q;
    let goal = MoveGoal::Pose {
        position: c.last_output().tcp_position + offset,
        orientation: None,
    };
    let plan = plan_move(
        c.model(),
        &MotionConfig::default(),
        &q0,
        &goal,
        Interpolation::Cartesian,
        1.0,
    )
    .unwrap();
    let MovePlan::Cartesian {
        position,
        orientation,
        ..
    } = plan
    else {
        panic!("{plan:?}")
    };
    (plan, (position, orientation))
}

fn free_rig() -> Rig {
    let mut rig = Rig::new(&scenario("free"), ControllerConfig::default());
    rig.run(300); // settle the idle hold
    rig
}

#[test]
fn a_0_3_m_cartesian_move_reaches_its_target_within_1_mm_and_0_01_rad_in_1_5_s() {
    for tracking in [MoveTracking::Direct, MoveTracking::ImpedanceTarget] {
        let mut rig = free_rig();
        let (plan, target) = cartesian_target(&rig, Vector3::new(0.1, 0.2, -0.2).normalize() * 0.3);
        let r = run_move(&mut rig, request(plan, 1.0, tracking), target);
        println!(
            "0.3 m Cartesian, {tracking:?}: {r:?} {:?}",
            rig.controller().last_move_error()
        );
        assert_eq!(r.outcome, Some(MoveOutcome::Reached), "{tracking:?}");
        assert_eq!(r.faults, 0);
        assert!(r.duration <= 1.5, "{} s", r.duration);
        if tracking == MoveTracking::Direct {
            assert!(r.end_error.0 <= 1e-3, "end error {} m", r.end_error.0);
            assert!(r.end_error.1 <= 0.01, "end error {} rad", r.end_error.1);
            assert!(r.settled_error.0 <= 1e-3 && r.settled_error.1 <= 0.01);
            assert!(r.peak_speed <= MotionConfig::default().linear_velocity * 1.1);
        }
    }
}

#[test]
fn a_joint_move_reaches_its_joint_target() {
    for tracking in [MoveTracking::Direct, MoveTracking::ImpedanceTarget] {
        let mut rig = free_rig();
        let q0 = rig.state().q;
        let q1 = q0 + JointVector::from([0.5, 0.2, -0.3, 0.3, 0.2, -0.2, 0.4]);
        let model = rig.controller().model().clone();
        let plan = plan_move(
            &model,
            &MotionConfig::default(),
            &q0,
            &MoveGoal::Joints(q1),
            Interpolation::Auto,
            1.0,
        )
        .unwrap();
        let end = model.forward_kinematics(&q1);
        let target = (end.tcp.translation.vector, end.tcp.rotation);
        let r = run_move(&mut rig, request(plan, 1.0, tracking), target);
        let joint_error = (rig.truth().q - q1).amax();
        println!("joint move, {tracking:?}: {r:?}, joint error {joint_error:.5} rad");
        assert_eq!(r.outcome, Some(MoveOutcome::Reached));
        assert_eq!(r.faults, 0);
        if tracking == MoveTracking::Direct {
            assert!(joint_error <= 0.005, "joint error {joint_error} rad");
            assert!(r.settled_error.0 <= 1e-3, "{} m", r.settled_error.0);
        }
    }
}

#[test]
fn a_stop_during_a_move_brakes_along_the_line_and_holds() {
    let mut rig = free_rig();
    let p0 = rig.controller().last_output().tcp_position;
    let dir = Vector3::new(0.0, 1.0, 0.0);
    let (plan, _) = cartesian_target(&rig, dir * 0.3);
    rig.cycle
        .controller_mut()
        .start_move(request(plan, 1.0, MoveTracking::Direct))
        .unwrap();
    rig.run(200 + 400); // tare, then 0.4 s of the move
    rig.cycle
        .controller_mut()
        .abort_task(osif_control::task::AbortReason::Stopped);
    let mut outcome = None;
    for _ in 0..2000 {
        rig.step();
        let s = rig.output().motion.unwrap();
        if s.phase == MovePhase::Finished {
            outcome = s.outcome;
            break;
        }
    }
    assert_eq!(outcome, Some(MoveOutcome::Stopped));
    rig.run(500);
    let t = rig.truth();
    let off = t.tcp_position - p0;
    assert!(
        t.tcp_velocity.norm() < 0.005,
        "still moving: {}",
        t.tcp_velocity.norm()
    );
    assert!(off.norm() > 0.05 && off.norm() < 0.3, "stopped at {off}");
    assert!(off.cross(&dir).norm() < 2e-3, "left the line: {off}");
    assert_eq!(rig.output().activity, ControlActivity::Hold);
}

fn surface_scenario(height: f64, stiffness: f64) -> Scenario {
    let text = std::fs::read_to_string(osif_testkit::paths::scenario_path("free")).unwrap();
    let text = text.replace(
        "kind = \"none\"",
        &format!(
            "kind = \"surface\"\n\n[environment.surface]\nheight = {height}\nnormal = [0.0, 0.0, 1.0]\n\
             stiffness = {stiffness}\nrestitution = 0.5\nfriction = 0.3\n"
        ),
    );
    scenario_from_toml(&text)
}

/// A move down into a surface 10 cm below the TCP (the move asks for 20 cm): stops on the
/// contact and holds. Returns the run and the hold's true force.
fn obstacle(scale: f64, stiffness: f64) -> (MoveRun, f64) {
    let mut rig = Rig::new(
        &surface_scenario(0.3869, stiffness),
        ControllerConfig::default(),
    );
    rig.run(300);
    let (plan, target) = cartesian_target(&rig, Vector3::new(0.0, 0.0, -0.2));
    let r = run_move(&mut rig, request(plan, scale, MoveTracking::Direct), target);
    let hold = rig.truth().contact_wrench.fixed_rows::<3>(0).norm();
    (r, hold)
}

#[test]
fn a_move_into_an_obstacle_stops_on_the_contact_and_holds() {
    let cfg = MotionConfig::default();
    println!(
        "| speed scale | v_max m/s | K_e N/m | outcome | guard fault | peak true force N | \
         peak estimate N | hold force N |"
    );
    for (scale, stiffness) in [
        (0.1, 5e3),
        (0.1, 5e4),
        (0.2, 5e3),
        (0.2, 5e4),
        (0.5, 5e3),
        (0.5, 5e4),
        (1.0, 5e3),
        (1.0, 5e4),
    ] {
        let (r, hold) = obstacle(scale, stiffness);
        println!(
            "| {scale} | {:.2} | {stiffness:.0} | {:?} | {} | {:.1} | {:.1} | {hold:.1} |",
            cfg.linear_velocity * scale,
            r.outcome,
            r.faults,
            r.peak_true_force,
            r.peak_est_force
        );
        if scale <= 0.2 || (scale <= 0.5 && stiffness <= 5e3) {
            assert_eq!(
                r.outcome,
                Some(MoveOutcome::ContactStop),
                "scale {scale}, K_e {stiffness}"
            );
            assert_eq!(r.faults, 0, "scale {scale}, K_e {stiffness}");
            // The hold releases the contact (compliant hold on the tared wrench).
            assert!(hold <= cfg.contact_force_n + 5.0, "hold force {hold} N");
        } else {
            // Faster (or stiffer), the impact itself may exceed the guard's force abort (60 N of
            // estimated force): either way the arm stops.
            assert!(r.outcome.is_some());
        }
        // Where the goal holds (control/README.md): peak true force ≤ threshold + 5 N.
        if scale <= 0.2 && stiffness <= 5e3 {
            assert!(
                r.peak_true_force <= cfg.contact_force_n + 5.0,
                "scale {scale}, K_e {stiffness}: peak {} N",
                r.peak_true_force
            );
        }
    }
}

#[test]
fn moves_and_tasks_refuse_each_other_and_a_stop_during_the_tare_ends_the_move_unmoved() {
    use osif_control::controller::CommandError;
    use osif_control::task::TaskParams;
    let mut rig = free_rig();
    let p0 = rig.truth().tcp_position;
    let (plan, _) = cartesian_target(&rig, Vector3::new(0.0, 0.1, 0.0));
    let req = request(plan, 1.0, MoveTracking::Direct);
    rig.cycle.controller_mut().start_move(req).unwrap();
    // While it runs: another move and a task are refused, nothing changes.
    assert_eq!(
        rig.cycle.controller_mut().start_move(req),
        Err(CommandError::Busy)
    );
    assert_eq!(
        rig.cycle.controller_mut().start_task(TaskParams::probe()),
        Err(CommandError::Busy)
    );
    // A hold during the tare: the move ends at once, stopped, without moving.
    rig.run(50);
    assert_eq!(rig.output().motion.unwrap().phase, MovePhase::Tare);
    rig.cycle.controller_mut().hold();
    rig.run(300);
    let s = rig.output().motion.unwrap();
    assert_eq!(
        (s.phase, s.outcome),
        (MovePhase::Finished, Some(MoveOutcome::Stopped))
    );
    assert!((rig.truth().tcp_position - p0).norm() < 1e-3);
    // Refused requests: a non-positive contact threshold, non-finite targets.
    let mut bad = req;
    bad.contact_force_n = 0.0;
    assert!(matches!(
        rig.cycle.controller_mut().start_move(bad),
        Err(CommandError::Move(_))
    ));
    let mut bad = req;
    bad.plan = MovePlan::Joint {
        q_target: JointVector::repeat(f64::NAN),
        speed_scale: 1.0,
    };
    assert!(matches!(
        rig.cycle.controller_mut().start_move(bad),
        Err(CommandError::Move(_))
    ));
    // After the move a task starts.
    rig.cycle
        .controller_mut()
        .start_task(TaskParams::probe())
        .unwrap();
}

fn guarded_config() -> MotionConfig {
    MotionConfig {
        guard_speed: GuardSpeed::ImpactModel,
        ..MotionConfig::default()
    }
}

/// A guarded Cartesian move by `offset` from the rig's TCP: the plan, its request (default
/// limits, default threshold) and the target.
fn guarded_move(
    rig: &Rig,
    cfg: &MotionConfig,
    offset: Vector3<f64>,
) -> (GuardedPlan, MoveRequest, (Vector3<f64>, Rotation3<f64>)) {
    let c = rig.controller();
    let q0 = rig.state().q;
    let goal = MoveGoal::Pose {
        position: c.last_output().tcp_position + offset,
        orientation: None,
    };
    let g = plan_guarded_move(
        c.model(),
        cfg,
        &q0,
        &goal,
        Interpolation::Cartesian,
        1.0,
        cfg.contact_force_n,
    )
    .unwrap();
    let MovePlan::Cartesian {
        position,
        orientation,
        ..
    } = g.plan
    else {
        panic!("not Cartesian: {:?}", g.plan)
    };
    let req = MoveRequest {
        plan: g.plan,
        joint_limits: cfg.joint_limits(),
        cartesian_limits: g.cartesian_limits(&cfg.cartesian_limits()),
        contact_force_n: cfg.contact_force_n,
        tracking: MoveTracking::Direct,
    };
    (g, req, (position, orientation))
}

#[test]
fn a_guarded_move_into_an_obstacle_peaks_at_most_the_threshold_plus_5_n() {
    println!(
        "| threshold N | K_e N/m | m_eff kg | guard speed m/s | outcome | peak true force N | \
         hold force N | peak speed m/s |"
    );
    // The default threshold on both surfaces, and a move's own lower and higher one on the
    // stiffest.
    for (threshold, stiffness) in [(10.0, 5e3), (10.0, 5e4), (5.0, 5e4), (20.0, 5e4)] {
        let cfg = MotionConfig {
            contact_force_n: threshold,
            ..guarded_config()
        };
        let mut rig = Rig::new(
            &surface_scenario(0.3869, stiffness),
            ControllerConfig::default(),
        );
        rig.run(300);
        let (g, req, target) = guarded_move(&rig, &cfg, Vector3::new(0.0, 0.0, -0.2));
        let cap = g.speed_cap.unwrap();
        let r = run_move(&mut rig, req, target);
        let hold = rig.truth().contact_wrench.fixed_rows::<3>(0).norm();
        println!(
            "| {threshold} | {stiffness:.0} | {:.2} | {cap:.4} | {:?} | {:.1} | {hold:.1} | {:.4} |",
            g.m_eff, r.outcome, r.peak_true_force, r.peak_speed
        );
        let case = format!("threshold {threshold} N, K_e {stiffness}");
        assert_eq!(r.outcome, Some(MoveOutcome::ContactStop), "{case}");
        assert_eq!(r.faults, 0, "{case}");
        // The compliant tracking overshoots the slow line speed at the start (the acceleration
        // and jerk are the unguarded ones): the force below is what the guard answers for.
        assert!(r.peak_speed <= cap * 1.5, "{case}: {} m/s", r.peak_speed);
        // The goal, by the ground truth.
        assert!(
            r.peak_true_force <= threshold + 5.0,
            "{case}: peak {} N",
            r.peak_true_force
        );
        assert!(hold <= threshold + 5.0, "{case}: hold force {hold} N");
    }
}

#[test]
fn a_guarded_move_reaches_its_target_slower_and_off_changes_nothing() {
    let guarded = guarded_config();
    println!("| 0.3 m move | guard speed m/s | trajectory s | peak speed m/s | end error mm |");
    for (name, dir) in [
        ("sideways (+y)", Vector3::new(0.0, 1.0, 0.0)),
        ("down (−z)", Vector3::new(0.0, 0.0, -1.0)),
    ] {
        let mut durations = [0.0; 2];
        for (i, cfg) in [MotionConfig::default(), guarded].iter().enumerate() {
            let mut rig = free_rig();
            let (g, req, target) = guarded_move(&rig, cfg, dir * 0.3);
            if cfg.guard_speed == GuardSpeed::Off {
                assert_eq!(g.speed_cap, None);
                assert_eq!(req.cartesian_limits, cfg.cartesian_limits());
            }
            let r = run_move(&mut rig, req, target);
            println!(
                "| {name}, guard {:?} | {} | {:.2} | {:.4} | {:.2} |",
                cfg.guard_speed,
                g.speed_cap.map_or("-".into(), |v| format!("{v:.4}")),
                r.duration,
                r.peak_speed,
                r.settled_error.0 * 1e3
            );
            println!(
                "  end error {:?}, settled {:?}",
                r.end_error, r.settled_error
            );
            assert_eq!(r.outcome, Some(MoveOutcome::Reached), "{name}");
            assert_eq!(r.faults, 0);
            // Unguarded within 1 mm (the goal); a guarded move runs 10-15 s and its
            // compliant end drifts a little further (1.7 mm down, the hold on the tared wrench).
            let tolerance = if g.speed_cap.is_some() { 2e-3 } else { 1e-3 };
            assert!(
                r.settled_error.0 <= tolerance && r.settled_error.1 <= 0.01,
                "{name}: {:?}",
                r.settled_error
            );
            if let Some(cap) = g.speed_cap {
                assert!(r.peak_speed <= cap * 1.5, "{name}: {} m/s", r.peak_speed);
            }
            durations[i] = r.duration;
        }
        assert!(durations[1] > durations[0], "{name}: {durations:?}");
    }
}

#[test]
fn a_guarded_joint_move_keeps_its_tcp_under_the_guard_speed() {
    let rig = free_rig();
    let model = rig.controller().model().clone();
    let q0 = rig.state().q;
    let q1 = q0 + JointVector::from([0.3, 0.1, -0.2, 0.2, 0.1, -0.1, 0.2]);
    let goal = MoveGoal::Joints(q1);
    let cfg = guarded_config();
    let off = plan_guarded_move(
        &model,
        &MotionConfig::default(),
        &q0,
        &goal,
        Interpolation::Auto,
        1.0,
        10.0,
    )
    .unwrap();
    let g = plan_guarded_move(&model, &cfg, &q0, &goal, Interpolation::Auto, 1.0, 10.0).unwrap();
    let (
        MovePlan::Joint {
            speed_scale: k_off, ..
        },
        MovePlan::Joint { speed_scale: k, .. },
    ) = (off.plan, g.plan)
    else {
        panic!("not joint moves")
    };
    let cap = g.speed_cap.unwrap();
    assert!(k < k_off, "guarded {k}, unguarded {k_off}");
    // The trajectory the controller will run, sampled: its TCP speed stays under the cap.
    let mut traj = osif_control::motion::MotionGenerator::new(0.001).unwrap();
    traj.start_joint(&q0, &q1, &cfg.joint_limits().scaled(k))
        .unwrap();
    let mut peak: f64 = 0.0;
    while !traj.is_done() {
        let s = *traj.step();
        let v = model.tcp_jacobian(&model.forward_kinematics(&s.q)) * s.dq;
        peak = peak.max(v.fixed_rows::<3>(0).norm());
    }
    println!(
        "guarded joint move: cap {cap:.4} m/s, peak {peak:.4} m/s, m_eff {:.2} kg, scale \
         {k:.4} (unguarded {k_off:.4}), {:.2} s (unguarded {:.2} s)",
        g.m_eff,
        traj.duration(),
        traj.duration() * k / k_off
    );
    assert!(
        peak <= cap * 1.02,
        "peak {peak} m/s over the guard's {cap} m/s"
    );
}
