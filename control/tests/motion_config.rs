//! The `[motion]` table: an empty table is the default (which validates and meets the issue's
//! goal), the keys are kebab case, unknown keys and values above the Panda's ceilings are
//! refused naming the key, joint limits are fractions or per-joint values.

use osif_control::motion::{
    JointLimit, MotionConfig, PANDA_JOINT_ACCELERATION, PANDA_JOINT_VELOCITY, PANDA_LINEAR,
};
use osif_control::param::ParamError;

fn parse(text: &str) -> MotionConfig {
    toml::from_str(text).unwrap()
}

fn refused(text: &str) -> ParamError {
    parse(text).validate().unwrap_err()
}

#[test]
fn an_empty_table_is_the_default_and_the_default_is_valid_and_well_inside_the_robot() {
    let d = parse("");
    assert_eq!(d, MotionConfig::default());
    d.validate().unwrap();
    let j = d.joint_limits();
    for i in 0..7 {
        assert!(j.velocity[i] <= 0.5 * PANDA_JOINT_VELOCITY[i]);
        assert!(j.acceleration[i] <= 0.5 * PANDA_JOINT_ACCELERATION[i]);
    }
    let c = d.cartesian_limits();
    assert!(c.linear.velocity <= 0.5 * PANDA_LINEAR.velocity);
    assert!(c.linear.acceleration <= 0.5 * PANDA_LINEAR.acceleration);
}

#[test]
fn keys_reach_their_fields_in_both_joint_forms() {
    let c = parse(
        "joint-velocity = 0.25\njoint-acceleration = [1, 2, 3, 4, 5, 6, 7]\n\
         linear-velocity = 0.3\ncontact-force-n = 15.0\ncartesian-max-distance-m = 0.1\n",
    );
    assert_eq!(c.joint_velocity, JointLimit::Fraction(0.25));
    assert_eq!(
        c.joint_acceleration,
        JointLimit::PerJoint([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    );
    c.validate().unwrap();
    let j = c.joint_limits();
    assert!((j.velocity[4] - 0.25 * 2.61).abs() < 1e-12);
    assert_eq!(j.acceleration[6], 7.0);
    assert_eq!(c.cartesian_limits().linear.velocity, 0.3);
    assert_eq!(c.contact_force_n, 15.0);
    assert!(c.prefers_cartesian(0.1, 0.0) && !c.prefers_cartesian(0.11, 0.0));
}

#[test]
fn unknown_keys_are_refused() {
    let e = toml::from_str::<MotionConfig>("max-speed = 1.0\n").unwrap_err();
    assert!(e.message().contains("unknown field"), "{e}");
}

#[test]
fn values_above_the_robots_ceilings_are_refused_naming_the_key() {
    for (text, key) in [
        ("linear-velocity = 1.8\n", "linear_velocity"),
        ("linear-acceleration = 14.0\n", "linear_acceleration"),
        ("linear-jerk = 7000.0\n", "linear_jerk"),
        ("angular-velocity = 2.6\n", "angular_velocity"),
        ("angular-jerk = 13000.0\n", "angular_jerk"),
        ("joint-velocity = 1.1\n", "joint_velocity"),
        ("joint-jerk = 0.0\n", "joint_jerk"),
        ("contact-force-n = -1.0\n", "contact_force_n"),
        ("linear-velocity = nan\n", "linear_velocity"),
    ] {
        let e = refused(text);
        assert_eq!(e.field().name, key, "{text}: {e}");
    }
    // A per-joint value names the joint: J2's acceleration ceiling is 7.5 rad/s².
    let e = refused("joint-acceleration = [1, 7.6, 1, 1, 1, 1, 1]\n");
    assert_eq!(e.field().name, "joint_acceleration");
    assert_eq!(e.field().index, Some(1));
    assert!(e.to_string().contains("joint_acceleration[1]"), "{e}");
    // At the ceiling is accepted.
    parse(
        "linear-velocity = 1.7\njoint-velocity = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]\n",
    )
    .validate()
    .unwrap();
}
