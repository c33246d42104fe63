//! The controller's parameter types as the tables of the daemon's config: an empty table is
//! the default, every value from another key is set by `resolved`, a refused value names its
//! field in its table.

use osif_control::controller::{ControllerConfig, SWITCHING_FORCE_INPUTS};
use osif_control::param::{Expected, Field, ParamError};
use osif_control::safety::SafetyLimits;
use osif_hal::JointVector;
use std::time::Duration;

fn parse(text: &str) -> ControllerConfig {
    toml::from_str(text).unwrap()
}

#[test]
fn the_default_is_resolved_for_1_khz() {
    // The blocks' own defaults agree with each other: the default configuration is what
    // resolving it for the default period, torque limit and reference gives.
    let d = ControllerConfig::default();
    let r = d.resolved(Duration::from_millis(1), &d.joint.tau_max, d.force.f_ref);
    assert_eq!(r, d);
    assert_eq!(d.joint.tau_max, SafetyLimits::default().tau_max);
}

#[test]
fn an_empty_table_is_the_default_and_a_key_reaches_its_field() {
    assert_eq!(parse(""), ControllerConfig::default());
    let c = parse("sigma-q = 1e-4\n[joint]\nk-ns = 2.0\n[force]\nq-layout = \"as-printed\"\n");
    assert_eq!(c.sigma_q, 1e-4);
    assert_eq!(c.joint.k_ns, 2.0);
    assert_eq!(c.force.q_layout, osif_control::force::QLayout::AsPrinted);
}

#[test]
fn a_value_that_is_not_a_key_is_refused_as_unknown() {
    for text in ["dt = 0.001\n", "[impact]\nm = 5.0\n", "[force]\nu = 1.0\n"] {
        let e = toml::from_str::<ControllerConfig>(text).unwrap_err();
        assert!(e.message().contains("unknown field"), "{text}: {e}");
    }
}

#[test]
fn resolved_sets_every_value_that_comes_from_another_key() {
    let mut c = parse(
        "observer-k-o = [50, 50, 50, 50, 50, 50, 50]\ntare-settle-ms = 50\n\
         [impedance]\nmass-t = 5.0\n[adapt]\nd-min = 300.0\n[force]\nk-e = 20000.0\n\
         [joint]\nkp = [1, 2, 3, 4, 5, 6, 7]\n",
    );
    let tau_max = JointVector::from_element(40.0);
    c = c.resolved(Duration::from_micros(500), &tau_max, 25.0);
    for dt in [
        c.dt,
        c.impedance.dt,
        c.joint.dt,
        c.ekf.dt,
        c.observer.dt,
        c.osif().dt,
    ] {
        assert_eq!(dt, 5e-4);
    }
    assert_eq!((c.impact.m, c.force.m), (5.0, 5.0));
    assert_eq!(c.impact.d, 300.0);
    assert_eq!(c.force.u, 4000.0);
    assert_eq!(c.force.f_ref, 25.0);
    assert_eq!(c.joint.tau_max, tau_max);
    assert_eq!(c.ekf.kp, c.joint.kp);
    assert_eq!(c.observer.k_o, JointVector::from_element(50.0));
    assert_eq!((c.tare_settle_steps, c.tare_average_steps), (100, 200));
    c.validate().unwrap();
    c.check_design().unwrap();
}

#[test]
fn a_refused_value_names_its_field_in_its_table() {
    let mut c = ControllerConfig::default();
    c.joint.kd[3] = -1.0;
    assert_eq!(
        c.validate(),
        Err(ParamError::number(
            Field::new("kd").at(3).in_table("joint"),
            -1.0,
            Expected::NonNegative
        ))
    );
    let c = parse("[adapt]\nd-min = 3000.0\n");
    match c.validate() {
        Err(ParamError::Order { lo, hi, .. }) => {
            assert_eq!(lo, Field::new("d_min").in_table("adapt"));
            assert_eq!(hi, Field::new("d_max").in_table("adapt"));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn the_default_switching_force_is_below_the_smallest_reference() {
    let f = ControllerConfig::default().check_design().unwrap();
    assert!((4.9..5.0).contains(&f), "{f}");
    // Every input of the switching force is a field of its table.
    assert!(SWITCHING_FORCE_INPUTS.iter().all(|f| !f.table.is_empty()));
}
