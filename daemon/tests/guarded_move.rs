//! `[motion] guard-speed = "impact-model"` through the daemon's planning of a wire move
//! (`svc::plan_wire_move`, the service thread's): the Cartesian line speed is capped at the
//! guard's speed for the move's own contact threshold (nothing new on the wire), a slower
//! requested speed is kept, a joint move is slowed as a whole; "off" changes nothing.

use osif_control::moving::MoveRequest;
use osif_control::reach::MovePlan;
use osif_daemon::config::DaemonConfig;
use osif_daemon::svc::{MoveSettings, plan_wire_move};
use osif_msgs::{MoveParamsV1, MoveTarget};
use osif_testkit::closed_loop::Rig;
use osif_testkit::paths::scenario;

fn settings(rig: &Rig, text: &str) -> MoveSettings {
    let cfg = DaemonConfig::from_toml_str(text, "test.toml").unwrap();
    MoveSettings {
        model: rig.controller().model().clone(),
        config: cfg.motion_config(),
    }
}

fn down(rig: &Rig, velocity_scale: f64, contact_force_n: f64) -> MoveParamsV1 {
    let p0 = rig.output().tcp_position;
    MoveParamsV1 {
        target: MoveTarget::Position.as_u32(),
        o_p: [p0.x, p0.y, p0.z - 0.1],
        velocity_scale,
        contact_force_n,
        ..MoveParamsV1::zeroed()
    }
}

fn plan(rig: &Rig, s: &MoveSettings, m: &MoveParamsV1) -> MoveRequest {
    let q: [f64; 7] = rig.state().q.into();
    plan_wire_move(s, &q, m).unwrap()
}

#[test]
fn a_guarded_wire_move_is_capped_for_its_own_threshold() {
    let mut rig = Rig::new(&scenario("free"), Default::default());
    rig.run(300);
    let off = settings(&rig, "");
    let on = settings(&rig, "[motion]\nguard-speed = \"impact-model\"\n");

    // Off: the configured limits, as before.
    let r = plan(&rig, &off, &down(&rig, 1.0, 0.0));
    assert_eq!(r.cartesian_limits, off.config.cartesian_limits());

    // On: the default threshold (10 N) gives the guard's speed, ~21 mm/s here (control/README.md).
    let r10 = plan(&rig, &on, &down(&rig, 1.0, 0.0));
    assert_eq!(r10.contact_force_n, 10.0);
    let v10 = r10.cartesian_limits.linear.velocity;
    assert!(v10 > 0.01 && v10 < 0.03, "{v10} m/s");
    // Acceleration and jerk are kept: the move is not slowed as a whole.
    assert_eq!(
        r10.cartesian_limits.linear.acceleration,
        on.config.linear_acceleration
    );
    // A move's own threshold: 20 N + 5 N against 10 N + 5 N.
    let r20 = plan(&rig, &on, &down(&rig, 1.0, 20.0));
    let v20 = r20.cartesian_limits.linear.velocity;
    assert!((v20 / v10 - 25.0 / 15.0).abs() < 1e-9, "{v20} vs {v10}");
    // A move asking for less than the guard keeps its own speed.
    let slow = plan(&rig, &on, &down(&rig, 0.02, 0.0));
    assert_eq!(
        slow.cartesian_limits,
        on.config.cartesian_limits().scaled(0.02)
    );

    // A joint move is slowed as a whole.
    let mut q: [f64; 7] = rig.state().q.into();
    q[0] += 0.5;
    let j = MoveParamsV1 {
        target: MoveTarget::Joints.as_u32(),
        q,
        velocity_scale: 1.0,
        ..MoveParamsV1::zeroed()
    };
    let scale = |s: &MoveSettings| match plan(&rig, s, &j).plan {
        MovePlan::Joint { speed_scale, .. } => speed_scale,
        other => panic!("not a joint move: {other:?}"),
    };
    let (k_off, k_on) = (scale(&off), scale(&on));
    assert!(k_on < 0.2 * k_off, "guarded {k_on}, unguarded {k_off}");
}
