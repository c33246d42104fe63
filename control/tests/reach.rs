//! Reachability before a move: IK round-trips FK on random reachable poses (with and without the
//! orientation), stays inside the joint limits; unreachable poses, out-of-limit joint targets and
//! a line through an unreachable region are refused with the reason.

use nalgebra::{Rotation3, Vector3};
use osif_control::motion::MotionConfig;
use osif_control::reach::{
    Interpolation, MoveGoal, MovePlan, ReachError, check_joint_target, check_line, plan_move,
    solve_ik,
};
use osif_hal::JointVector;
use osif_hal::model::{ModelConfig, PandaModel};
use osif_hal::panda::{hand_tcp, ready_q};

fn panda() -> PandaModel {
    let mut m =
        PandaModel::from_urdf_file(osif_testkit::paths::panda_urdf(), &ModelConfig::default())
            .unwrap();
    m.set_tcp_in_flange(hand_tcp()).unwrap();
    m
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

fn angle_between(a: &Rotation3<f64>, b: &Rotation3<f64>) -> f64 {
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&(a.inverse() * b));
    2.0 * q.imag().norm().atan2(q.w.abs())
}

#[test]
fn ik_round_trips_fk_on_random_reachable_poses_inside_the_limits() {
    let model = panda();
    let limits = *model.limits();
    let margin = MotionConfig::default().joint_limit_margin_rad;
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let mut solved = 0;
    for case in 0..60 {
        // A reachable pose: FK of a configuration near the ready pose, inside the limits.
        let mut q_true = ready_q();
        for i in 0..7 {
            q_true[i] = (q_true[i] + rng.range(-0.6, 0.6))
                .clamp(limits.lower[i] + 0.1, limits.upper[i] - 0.1);
        }
        let kin = model.forward_kinematics(&q_true);
        let (p, r) = (kin.tcp.translation.vector, kin.tcp.rotation);
        let with_orientation = case % 3 != 0;
        let q = solve_ik(
            &model,
            &ready_q(),
            &p,
            with_orientation.then_some(&r),
            &limits,
            margin,
        )
        .unwrap_or_else(|e| panic!("case {case}: {e}"));
        let back = model.forward_kinematics(&q);
        assert!(
            (back.tcp.translation.vector - p).norm() <= 1e-6,
            "case {case}: position"
        );
        if with_orientation {
            assert!(angle_between(&back.tcp.rotation, &r) <= 1e-6, "case {case}");
        }
        check_joint_target(&q, &limits, margin - 1e-12).unwrap();
        solved += 1;
    }
    assert_eq!(solved, 60);
}

#[test]
fn unreachable_poses_are_refused_with_the_residual() {
    let model = panda();
    let limits = *model.limits();
    let r = model.forward_kinematics(&ready_q()).tcp.rotation;
    // 1.5 m from the base: the arm reaches ~0.95 m.
    let far = Vector3::new(1.5, 0.0, 0.3);
    match solve_ik(&model, &ready_q(), &far, Some(&r), &limits, 0.02) {
        Err(ReachError::Unreachable { residual_mm, .. }) => {
            assert!(residual_mm > 400.0, "residual {residual_mm} mm");
            let text = ReachError::Unreachable {
                residual_mm,
                residual_rad: 0.0,
                iterations: 300,
            }
            .to_string();
            assert!(text.starts_with("pose unreachable: residual"), "{text}");
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        solve_ik(
            &model,
            &ready_q(),
            &Vector3::new(f64::NAN, 0.0, 0.0),
            None,
            &limits,
            0.0
        ),
        Err(ReachError::NonFinite(_))
    ));
}

#[test]
fn out_of_limit_joint_targets_are_refused_naming_the_joint_and_how_far() {
    let model = panda();
    let limits = *model.limits();
    let mut q = ready_q();
    q[3] = limits.lower[3] - 0.1; // J4 0.1 rad below its lower limit
    match check_joint_target(&q, &limits, 0.02) {
        Err(e @ ReachError::JointLimit { joint, by, .. }) => {
            assert_eq!(joint, 4);
            assert!((by - 0.12).abs() < 1e-12, "{by}");
            assert!(e.to_string().contains("joint 4"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    // Inside the limits but inside the margin: refused too.
    let mut q = ready_q();
    q[6] = limits.upper[6] - 0.01;
    assert!(matches!(
        check_joint_target(&q, &limits, 0.02),
        Err(ReachError::JointLimit { joint: 7, .. })
    ));
    check_joint_target(&ready_q(), &limits, 0.02).unwrap();
    let cfg = MotionConfig::default();
    let mut q = ready_q();
    q[0] = 3.0;
    assert!(matches!(
        plan_move(
            &model,
            &cfg,
            &ready_q(),
            &MoveGoal::Joints(q),
            Interpolation::Auto,
            1.0
        ),
        Err(ReachError::JointLimit { joint: 1, .. })
    ));
}

#[test]
fn a_line_through_the_shoulder_is_refused_and_a_short_one_is_planned_cartesian() {
    let model = panda();
    let limits = *model.limits();
    let cfg = MotionConfig::default();
    let q0 = ready_q();
    let kin = model.forward_kinematics(&q0);
    let (p0, r0) = (kin.tcp.translation.vector, kin.tcp.rotation);
    // Two poses beside the shoulder, hand down: their wrist centres are 0.35 m either side of
    // the shoulder (both reachable), the line between them takes the wrist centre through the
    // shoulder itself, which no configuration reaches (the elbow cannot fold that far).
    let wrist_to_tcp =
        kin.tcp.translation.vector - kin.flange.translation.vector + Vector3::new(0.0, 0.0, 0.107);
    let shoulder = Vector3::new(0.0, 0.0, 0.333);
    let start = shoulder + Vector3::new(0.0, 0.35, 0.0) + wrist_to_tcp;
    let p1 = shoulder + Vector3::new(0.0, -0.35, 0.0) + wrist_to_tcp;
    let r1 = r0;
    let mut seed = q0;
    seed[0] = std::f64::consts::FRAC_PI_2;
    let q_start = solve_ik(&model, &seed, &start, Some(&r0), &limits, 0.02).unwrap();
    seed[0] = -std::f64::consts::FRAC_PI_2;
    solve_ik(&model, &seed, &p1, Some(&r1), &limits, 0.02).unwrap();
    let e = check_line(&model, &q_start, &p1, &r1, &limits, 0.02).unwrap_err();
    assert!(matches!(e, ReachError::LineUnreachable { .. }), "{e}");
    assert!(e.to_string().contains("% of the way"), "{e}");
    // A 10 cm move down: Cartesian under `auto`, the line is fine, the end is where asked.
    let goal = MoveGoal::Pose {
        position: p0 - Vector3::new(0.0, 0.0, 0.1),
        orientation: None,
    };
    match plan_move(&model, &cfg, &q0, &goal, Interpolation::Auto, 1.0).unwrap() {
        MovePlan::Cartesian {
            position,
            orientation,
            q_end,
        } => {
            assert!((position - (p0 - Vector3::new(0.0, 0.0, 0.1))).norm() < 1e-12);
            assert!(angle_between(&orientation, &r0) < 1e-12);
            let end = model.forward_kinematics(&q_end);
            assert!((end.tcp.translation.vector - position).norm() < 1e-6);
        }
        other => panic!("{other:?}"),
    }
    // A 0.4 m move: joint space under `auto`.
    let goal = MoveGoal::Pose {
        position: p0 + Vector3::new(0.0, 0.4, -0.1),
        orientation: None,
    };
    assert!(matches!(
        plan_move(&model, &cfg, &q0, &goal, Interpolation::Auto, 1.0).unwrap(),
        MovePlan::Joint { .. }
    ));
    let _ = JointVector::zeros();
}
