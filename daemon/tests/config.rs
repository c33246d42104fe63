//! The daemon configuration: the reference file, defaults, refusals that name the key, the
//! built control-crate configurations.

use osif_control::controller::{ControllerConfig, EstimatorKind};
use osif_control::osif::{Handoff, ImpactLaw};
use osif_control::safety::SafetyLimits;
use osif_control::task::{TaskKind, TaskLimits, TaskParams};
use osif_daemon::config::{
    ClockKind, ConfigError, DaemonConfig, HalKind, LogLevel, RealtimePolicy,
};
use proptest::prelude::*;
use std::path::PathBuf;

fn reference_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../config/osifd.toml")
}

fn parse(text: &str) -> Result<DaemonConfig, ConfigError> {
    DaemonConfig::from_toml_str(text, "test.toml")
}

/// Parses text that must be refused; returns the error and its display.
fn refused(text: &str) -> (ConfigError, String) {
    match parse(text) {
        Ok(cfg) => panic!("accepted:\n{text}\n{cfg:#?}"),
        Err(e) => {
            let shown = e.to_string();
            (e, shown)
        }
    }
}

fn assert_names(text: &str, key: &str) -> ConfigError {
    let (e, shown) = refused(text);
    assert_eq!(e.key(), Some(key), "{shown}");
    assert!(shown.contains(key), "`{key}` not in: {shown}");
    assert!(shown.contains("test.toml"), "file not in: {shown}");
    e
}

#[test]
fn the_reference_file_equals_the_defaults() {
    let cfg = DaemonConfig::from_file(reference_path()).unwrap();
    assert_eq!(cfg, DaemonConfig::default());
}

#[test]
fn the_reference_file_writes_every_key() {
    // Every key except the optional `rt.cpu` (absent = the last core) and
    // `rt.cpu-dma-latency-us` (absent = the kernel's default) is written: changing
    // any value in the file must change the config, so a key the file forgot would show up
    // here as a line that cannot be found.
    let text = std::fs::read_to_string(reference_path()).unwrap();
    let keys = [
        "priority",
        "realtime",
        "stack-kib",
        "clock",
        "period-us",
        "max-missed-run",
        "timer-slack-ns",
        "service-priority",
        "isolate-non-rt",
        "spin-us",
        "idle-poll",
        "warm-cache",
        "warm-compute",
        "kind",
        "scenario",
        "host",
        "estimator",
        "ekf-form",
        "sigma-q",
        "sigma-dq",
        "encoder-step",
        "ekf-nis-bound",
        "ekf-nis-window",
        "observer-k-o",
        "tare-settle-ms",
        "tare-average-ms",
        "tare-max-force-n",
        "tare-max-shift-n",
        "tare-payload",
        "tare-follows-approach",
        "payload-mass-kg",
        "payload-com-m",
        "mass-t",
        "mass-r",
        "stiffness-r",
        "zeta-r",
        "k-pc",
        "dls-damping",
        "k-ns",
        "kp",
        "kd",
        "ki",
        "integral-limit",
        "velocity-feedback",
        "f-l1",
        "f-l2",
        "f-h1",
        "f-h2",
        "alpha-m1",
        "alpha-m2",
        "alpha-c1",
        "alpha-c2",
        "v-l1",
        "v-l2",
        "v-h1",
        "v-h2",
        "resolution",
        "fuzzy-inputs",
        "hysteresis",
        "min-force-dwell-s",
        "min-contact-loss-s",
        "lambda",
        "dt-imp",
        "q-v",
        "q-intf",
        "law",
        "approach",
        "k-e-max",
        "impact-margin",
        "approach-speed",
        "max-approach-speed",
        "k-e",
        "u-ke-frac",
        "beta",
        "q-x",
        "q-xdot",
        "g-x",
        "g-intf",
        "xdot-max",
        "q-layout",
        "q-clamp",
        "ff-weight",
        "kt-floor",
        "residual-tol",
        "handoff",
        "handoff-margin-n",
        "force-ramp-rate",
        "surface-latch",
        "alpha-min",
        "alpha-max",
        "k-min",
        "k-max",
        "d-min",
        "d-max",
        "tau-max",
        "dtau-max",
        "q-margin",
        "dq-max",
        "tcp-speed-max",
        "force-abort-n",
        "hold-damping",
        "f-imp-max",
        "f-ref",
        "hold-s",
        "max-travel-m",
        "timeout-s",
        "depth-m",
        "default-f-imp-max",
        "default-f-ref",
        "default-hold-s",
        "default-max-travel-m",
        "default-timeout-s",
        "default-depth-m",
        "timeout-ms",
        "state-event-hz",
        "node-name",
        "level",
    ];
    for key in keys {
        assert!(
            text.lines().any(|l| l.starts_with(&format!("{key} = "))),
            "{key} missing from the reference file"
        );
    }
    // ... and each is preceded by a comment.
    let lines: Vec<&str> = text.lines().collect();
    for (i, l) in lines.iter().enumerate() {
        if l.contains(" = ") && !l.starts_with('#') {
            let above = lines[..i]
                .iter()
                .rev()
                .find(|p| !p.contains(" = ") || p.starts_with('#'));
            assert!(
                above.is_some_and(|p| p.starts_with('#')),
                "no comment above line {}: {l}",
                i + 1
            );
        }
    }
}

#[test]
fn an_empty_file_equals_the_defaults() {
    assert_eq!(parse("").unwrap(), DaemonConfig::default());
    assert_eq!(
        parse("# nothing\n\n[rt]\n[controller.force]\n").unwrap(),
        DaemonConfig::default()
    );
}

#[test]
fn the_defaults_are_valid() {
    DaemonConfig::default().validate().unwrap();
    let d = DaemonConfig::default();
    assert_eq!(d.rt.priority, 80);
    assert_eq!(d.rt.realtime, RealtimePolicy::Ignore);
    assert_eq!(d.rt.stack_kib, 1024);
    assert_eq!(d.rt.clock, ClockKind::Auto);
    assert_eq!(d.rt.cpu, None);
    assert_eq!(d.rt.cpu_or_last(2), 1);
    assert_eq!(d.rt.period(), std::time::Duration::from_millis(1));
    assert_eq!(d.rt.max_missed_run, 20);
    assert_eq!(d.rt.timer_slack_ns, 1);
    assert_eq!(d.hal.kind, HalKind::Sim);
    assert_eq!(d.hal.scenario, PathBuf::from("probe-10n"));
    assert_eq!(d.hal.franka.realtime, RealtimePolicy::Enforce);
    assert_eq!(d.lease.timeout(), std::time::Duration::from_millis(250));
    assert_eq!(d.ipc.state_event_hz, 100);
    assert_eq!(d.ipc.node_name, "osifd");
    assert_eq!(d.log.level, LogLevel::Info);
}

#[test]
fn the_default_file_builds_the_control_crates_defaults() {
    let d = DaemonConfig::default();
    assert_eq!(d.controller_config(), ControllerConfig::default());
    assert_eq!(d.safety_limits(), SafetyLimits::default());
    assert_eq!(d.tasks, TaskLimits::default());
    assert_eq!(
        TaskParams::defaults(TaskKind::Probe, &d.tasks),
        TaskParams::probe()
    );
    assert_eq!(
        TaskParams::defaults(TaskKind::Assemble, &d.tasks),
        TaskParams::assemble()
    );
}

#[test]
fn a_changed_key_reaches_its_field() {
    let cfg = parse(
        r#"
[rt]
period-us = 500
max-missed-run = 5
[controller]
estimator = "observer"
tare-settle-ms = 50
[controller.impedance]
mass-t = 5.0
[controller.joint]
kp = [1, 2, 3, 4, 5, 6, 7]
[controller.impact]
law = "u-lqt"
lambda = 0.3
[controller.force]
k-e = 20000.0
handoff = "paper"
[controller.adapt]
d-min = 300.0
[safety]
tau-max = [80.0, 80.0, 80.0, 80.0, 10.0, 10.0, 10.0]
force-abort-n = 70.0
[tasks]
default-f-ref = 25.0
"#,
    )
    .unwrap();
    let c = cfg.controller_config();
    assert_eq!(c.dt, 5e-4);
    for dt in [
        c.ekf.dt,
        c.observer.dt,
        c.impedance.dt,
        c.joint.dt,
        c.osif().dt,
    ] {
        assert_eq!(dt, 5e-4);
    }
    assert_eq!(c.tare_settle_steps, 100); // 50 ms at 2 kHz
    assert_eq!(c.tare_average_steps, 200);
    assert_eq!(c.estimator, EstimatorKind::Observer);
    // One mass for the impedance, the impact and the force laws.
    assert_eq!(c.impedance.mass_t, 5.0);
    assert_eq!(c.impact.m, 5.0);
    assert_eq!(c.force.m, 5.0);
    // The PID's gains are the EKF's model.
    let kp = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
    assert_eq!(c.joint.kp.as_slice(), &kp);
    assert_eq!(c.ekf.kp.as_slice(), &kp);
    assert_eq!(c.impact.law, ImpactLaw::ULqt);
    assert_eq!(c.impact.lambda, 0.3);
    assert_eq!(c.force.k_e, 20000.0);
    assert_eq!(c.force.u, 4000.0);
    assert_eq!(c.force.handoff, Handoff::Paper);
    // D_min is the impact design's D.
    assert_eq!(c.adapt.d_min, 300.0);
    assert_eq!(c.impact.d, 300.0);
    assert_eq!(c.force.f_ref, 25.0);
    // The guard's torque limit is the PID's saturation.
    assert_eq!(c.joint.tau_max[0], 80.0);
    let s = cfg.safety_limits();
    assert_eq!(s.tau_max[6], 10.0);
    assert_eq!(s.force_abort_n, 70.0);
    assert_eq!(s.max_missed_run, 5);
    assert_eq!(s.dt, 5e-4);
}

#[test]
fn the_tare_contact_limits_reach_the_controller_and_are_checked() {
    let d = ControllerConfig::default();
    assert_eq!(d.tare_max_force_n, 10.0);
    assert_eq!(d.tare_max_shift_n, 2.0);
    let c = parse("[controller]\ntare-max-force-n = 12.5\ntare-max-shift-n = 1.5\n")
        .unwrap()
        .controller_config();
    assert_eq!((c.tare_max_force_n, c.tare_max_shift_n), (12.5, 1.5));
    // inf disables a check: accepted.
    let c = parse("[controller]\ntare-max-force-n = inf\ntare-max-shift-n = inf\n")
        .unwrap()
        .controller_config();
    assert!(c.tare_max_force_n.is_infinite() && c.tare_max_shift_n.is_infinite());
    for key in ["tare-max-force-n", "tare-max-shift-n"] {
        for bad in ["0.0", "-1.0", "nan", "-inf"] {
            let e = assert_names(
                &format!("[controller]\n{key} = {bad}\n"),
                &format!("controller.{key}"),
            );
            assert!(e.to_string().contains("> 0"), "{e}");
        }
    }
    // A number, not a string.
    let (e, shown) = refused("[controller]\ntare-max-shift-n = \"2\"\n");
    assert!(matches!(e, ConfigError::Schema { .. }), "{shown}");
}

#[test]
fn the_payload_keys_reach_the_controller_and_are_checked() {
    use osif_control::controller::TarePayload;
    let d = ControllerConfig::default();
    assert_eq!(d.tare_payload, TarePayload::Refuse);
    assert_eq!((d.payload_mass_kg, d.payload_com_m), (0.0, [0.0; 3]));
    let c = parse(
        "[controller]\ntare-payload = \"apply\"\npayload-mass-kg = 1.2\n\
         payload-com-m = [0.01, -0.02, 0.05]\n",
    )
    .unwrap()
    .controller_config();
    assert_eq!(c.tare_payload, TarePayload::Apply);
    assert_eq!(
        (c.payload_mass_kg, c.payload_com_m),
        (1.2, [0.01, -0.02, 0.05])
    );
    for (text, key) in [
        ("payload-mass-kg = -0.1", "controller.payload-mass-kg"),
        ("payload-mass-kg = 3.5", "controller.payload-mass-kg"),
        ("payload-mass-kg = nan", "controller.payload-mass-kg"),
        (
            "payload-com-m = [0.0, 0.4, 0.0]",
            "controller.payload-com-m[1]",
        ),
    ] {
        assert_names(&format!("[controller]\n{text}\n"), key);
    }
    let (e, shown) = refused("[controller]\ntare-payload = \"ignore\"\n");
    assert!(matches!(e, ConfigError::Schema { .. }), "{shown}");
}

#[test]
fn the_sdre_residual_tolerance_reaches_the_force_law_and_is_checked() {
    let c = parse("[controller.force]\nresidual-tol = 1e-9\n")
        .unwrap()
        .controller_config();
    assert_eq!(c.force.residual_tol, 1e-9);
    for bad in ["0.0", "-1e-6", "nan", "inf"] {
        let e = assert_names(
            &format!("[controller.force]\n\nresidual-tol = {bad}\n"),
            "controller.force.residual-tol",
        );
        assert_eq!(e.line(), Some(3), "{e}");
        assert!(e.to_string().contains("> 0"), "{e}");
    }
}

#[test]
fn the_approach_keys_reach_the_impact_law_and_are_checked() {
    use osif_control::impact::ApproachSpeed;
    let c = parse(
        "[controller.impact]\napproach = \"eq30\"\nk-e-max = 2e4\nimpact-margin = 0.5\n\
         approach-speed = 0.02\nmax-approach-speed = 0.03\n",
    )
    .unwrap()
    .controller_config();
    assert_eq!(c.impact.approach, ApproachSpeed::Eq30);
    assert_eq!(c.impact.k_e_max, 2e4);
    assert_eq!(c.impact.impact_margin, 0.5);
    assert_eq!(c.impact.approach_speed, 0.02);
    assert_eq!(c.impact.max_approach_speed, 0.03);
    for (key, bad) in [
        ("k-e-max", "0.0"),
        ("k-e-max", "nan"),
        ("impact-margin", "0.0"),
        ("impact-margin", "1.5"),
        ("approach-speed", "-0.01"),
        ("max-approach-speed", "2.0"),
    ] {
        let e = assert_names(
            &format!("[controller.impact]\n\n{key} = {bad}\n"),
            &format!("controller.impact.{key}"),
        );
        assert_eq!(e.line(), Some(3), "{e}");
    }
    let (e, shown) = refused("[controller.impact]\napproach = \"fast\"\n");
    assert!(matches!(e, ConfigError::Schema { .. }), "{shown}");
}

#[test]
fn an_impact_limit_the_switch_cannot_meet_is_refused_with_its_key() {
    // The switching force (4.92 N) plus the handoff margin (2 N): 6.92 N.
    let e = assert_names("[tasks]\nf-imp-max = [5.0, 30.0]\n", "tasks.f-imp-max");
    assert!(e.to_string().contains("6.92"), "{e}");
    assert!(e.to_string().contains("cannot be met"), "{e}");
    // A smaller handoff margin lowers the minimum; the paper's handoff has no blocked push.
    assert!(
        parse("[tasks]\nf-imp-max = [6.0, 30.0]\n[controller.force]\nhandoff-margin-n = 1.0\n")
            .is_ok()
    );
    assert!(
        parse("[tasks]\nf-imp-max = [5.0, 30.0]\n[controller.force]\nhandoff = \"paper\"\n")
            .is_ok()
    );
    assert!(parse("[tasks]\nf-imp-max = [7.0, 30.0]\n").is_ok());
}

#[test]
fn the_move_speed_guard_is_a_motion_key_refused_with_its_name() {
    let cfg = parse("[motion]\nguard-speed = \"impact-model\"\n").unwrap();
    assert_eq!(
        cfg.motion.guard_speed,
        osif_control::motion::GuardSpeed::ImpactModel
    );
    // The guard designs for the impact model's surface and margin.
    let m = parse("[motion]\nguard-speed = \"impact-model\"\n[controller.impact]\nk-e-max = 20000.0\nimpact-margin = 0.5\n")
        .unwrap()
        .motion_config();
    assert_eq!((m.guard_k_e_max, m.guard_margin), (20_000.0, 0.5));
    assert_eq!(
        DaemonConfig::default().motion.guard_speed,
        osif_control::motion::GuardSpeed::Off
    );
    let e = assert_names("[motion]\nguard-speed = \"fast\"\n", "motion.guard-speed");
    assert!(e.to_string().contains("impact-model"), "{e}");
    assert_names("[motion]\nguard-speed = true\n", "motion.guard-speed");
}

#[test]
fn a_missing_file_is_named() {
    let e = DaemonConfig::from_file("/nonexistent/osifd.toml").unwrap_err();
    assert!(matches!(e, ConfigError::Io { .. }), "{e:?}");
    assert!(e.to_string().contains("/nonexistent/osifd.toml"), "{e}");
}

#[test]
fn bad_toml_gives_its_line() {
    let (e, shown) = refused("[rt]\npriority = 80\nclock = \n");
    assert!(matches!(e, ConfigError::Syntax { .. }), "{e:?}");
    assert_eq!(e.line(), Some(3), "{shown}");
    assert!(shown.starts_with("test.toml:3:"), "{shown}");
}

#[test]
fn an_unknown_key_is_refused_and_named() {
    let e = assert_names("[rt]\npriority = 80\nprioirty = 81\n", "rt.prioirty");
    assert_eq!(e.line(), Some(3));
    assert!(
        e.to_string().contains("priority"),
        "expected keys listed: {e}"
    );
    assert_names(
        "\n[controller.joint]\nkpp = [1.0]\n",
        "controller.joint.kpp",
    );
    assert_names("[hal.franka]\nport = 1\n", "hal.franka.port");
    assert_names("[bogus]\nx = 1\n", "bogus");
    let e = assert_names("verbose = true\n", "verbose");
    assert_eq!(e.line(), Some(1));
}

#[test]
fn a_wrong_type_names_the_key_and_the_line() {
    let e = assert_names("[rt]\n\npriority = \"high\"\n", "rt.priority");
    assert_eq!(e.line(), Some(3));
    assert!(matches!(e, ConfigError::Schema { .. }));
    assert!(e.to_string().contains("test.toml:3:"), "{e}");
    let e = assert_names(
        "[controller.impedance]\nmass-t = \"10\"\n",
        "controller.impedance.mass-t",
    );
    assert_eq!(e.line(), Some(2));
    // A float for an integer, an unknown enum value, a wrong array entry.
    assert_names("[lease]\ntimeout-ms = 250.5\n", "lease.timeout-ms");
    let e = assert_names("[rt]\nclock = \"rdtsc\"\n", "rt.clock");
    assert!(e.to_string().contains("nanosleep"), "{e}");
    assert_names(
        "[controller.joint]\nkd = [1.0, 2.0, \"x\", 4.0, 5.0, 6.0, 7.0]\n",
        "controller.joint.kd[2]",
    );
    assert_names("[controller]\nimpedance = 3\n", "controller.impedance");
}

#[test]
fn a_joint_vector_needs_seven_entries() {
    let e = assert_names(
        "[controller.joint]\nkp = [1000.0, 1500.0, 1500.0, 1500.0, 400.0, 200.0]\n",
        "controller.joint.kp",
    );
    assert_eq!(e.line(), Some(2));
    assert!(e.to_string().contains('7'), "{e}");
    assert_names(
        "[safety]\ntau-max = [1, 2, 3, 4, 5, 6, 7, 8]\n",
        "safety.tau-max",
    );
    assert_names(
        "[controller.joint]\nk-pc = [0.25]\n",
        "controller.joint.k-pc",
    );
    assert_names("[tasks]\nf-ref = [6.0]\n", "tasks.f-ref");
}

#[test]
fn nan_and_infinity_are_refused_naming_the_key() {
    for (table, key) in [
        ("controller", "sigma-q"),
        ("controller.impedance", "mass-t"),
        ("controller.force", "k-e"),
        ("controller.force", "beta"),
        ("controller.impact", "lambda"),
        ("controller.switching", "hysteresis"),
        ("controller.switching", "f-h2"),
        ("controller.adapt", "k-max"),
        ("safety", "dtau-max"),
        ("tasks", "default-f-ref"),
    ] {
        for v in ["nan", "inf", "-inf", "+nan"] {
            let e = assert_names(
                &format!("[{table}]\n{key} = {v}\n"),
                &format!("{table}.{key}"),
            );
            assert_eq!(e.line(), Some(2), "{e}");
            assert!(matches!(e, ConfigError::Invalid { .. }), "{e:?}");
        }
    }
    assert_names(
        "[controller.joint]\nkp = [1, 2, 3, nan, 5, 6, 7]\n",
        "controller.joint.kp[3]",
    );
    assert_names(
        "[safety]\ndq-max = [1, 2, 3, 4, 5, 6, inf]\n",
        "safety.dq-max[6]",
    );
    assert_names("[tasks]\nhold-s = [0.0, inf]\n", "tasks.hold-s");
}

#[test]
fn negative_gains_are_refused_naming_the_key() {
    assert_names(
        "[controller.joint]\nkd = [32, 40, 30, -45, 20, 20, 10]\n",
        "controller.joint.kd[3]",
    );
    assert_names("[controller.joint]\nk-ns = -1.0\n", "controller.joint.k-ns");
    assert_names("[controller.force]\nq-x = -0.1\n", "controller.force.q-x");
    assert_names(
        "[controller.impact]\nq-v = -10.0\n",
        "controller.impact.q-v",
    );
    assert_names(
        "[controller.impedance]\nstiffness-r = -1.0\n",
        "controller.impedance.stiffness-r",
    );
    assert_names(
        "[controller]\nobserver-k-o = [100, 100, 100, 100, 100, 100, -1]\n",
        "controller.observer-k-o[6]",
    );
    assert_names(
        "[safety]\nhold-damping = [20, 20, 20, 20, 5, 5, 0]\n",
        "safety.hold-damping[6]",
    );
    assert_names(
        "[controller.impedance]\nmass-t = 0.0\n",
        "controller.impedance.mass-t",
    );
}

#[test]
fn integers_out_of_range_are_refused_naming_the_key() {
    let e = assert_names("[rt]\npriority = 0\n", "rt.priority");
    assert!(e.to_string().contains("[1, 99]"), "{e}");
    assert_names("[rt]\npriority = 100\n", "rt.priority");
    assert_names("[rt]\npriority = -3\n", "rt.priority");
    assert_names("[rt]\nstack-kib = 64\n", "rt.stack-kib");
    assert_names("[rt]\nperiod-us = 0\n", "rt.period-us");
    assert_names("[rt]\nmax-missed-run = 0\n", "rt.max-missed-run");
    assert_names("[rt]\ntimer-slack-ns = 0\n", "rt.timer-slack-ns");
    assert_names("[rt]\ntimer-slack-ns = 1000000\n", "rt.timer-slack-ns");
    assert_names("[rt]\nservice-priority = 99\n", "rt.service-priority");
    assert_names("[lease]\ntimeout-ms = 0\n", "lease.timeout-ms");
    assert_names("[ipc]\nstate-event-hz = 0\n", "ipc.state-event-hz");
    assert_names("[ipc]\nstate-event-hz = 2000\n", "ipc.state-event-hz");
    assert_names(
        "[controller.switching]\nresolution = 1\n",
        "controller.switching.resolution",
    );
    assert_names(
        "[controller]\ntare-average-ms = 0\n",
        "controller.tare-average-ms",
    );
    for p in [1, 99] {
        let rt = parse(&format!("[rt]\npriority = {p}\n")).unwrap().rt;
        assert_eq!(rt.priority, p);
        // The service thread always stays below the control loop.
        assert!(rt.service_priority() < rt.priority, "{rt:?}");
    }
}

#[test]
fn inconsistent_bounds_are_refused_naming_the_key_in_the_file() {
    let e = assert_names(
        "[controller.adapt]\nd-min = 3000.0\n",
        "controller.adapt.d-min",
    );
    assert!(e.to_string().contains("d-max"), "{e}");
    assert_names(
        "[controller.adapt]\nd-max = 100.0\n",
        "controller.adapt.d-max",
    );
    assert_names(
        "[controller.adapt]\nd-min = 500.0\nd-max = 400.0\n",
        "controller.adapt.d-max",
    );
    assert_names(
        "[controller.adapt]\nalpha-min = 0.8\n",
        "controller.adapt.alpha-min",
    );
    assert_names(
        "[controller.adapt]\nk-min = 3000.0\n",
        "controller.adapt.k-min",
    );
    assert_names(
        "[controller.switching]\nf-l2 = 20.0\n",
        "controller.switching.f-l2",
    );
    assert_names(
        "[controller.switching]\nalpha-m2 = 0.1\n",
        "controller.switching.alpha-m2",
    );
    assert_names("[tasks]\nf-ref = [40.0, 30.0]\n", "tasks.f-ref");
    assert_names("[tasks]\ndefault-f-ref = 70.0\n", "tasks.default-f-ref");
    // Below the switching force (4.92 N) force mode would never be entered.
    let e = assert_names(
        "[tasks]\nf-ref = [4.0, 60.0]\ndefault-f-ref = 5.0\n",
        "tasks.f-ref",
    );
    assert!(e.to_string().contains("switching force"), "{e}");
    // Above the guard's abort a task would abort itself.
    let e = assert_names("[safety]\nforce-abort-n = 50.0\n", "safety.force-abort-n");
    assert!(e.to_string().contains("tasks.f-ref"), "{e}");
    assert_names(
        "[safety]\nforce-abort-n = 50.0\n[tasks]\nf-ref = [6.0, 55.0]\n",
        "tasks.f-ref",
    );
    assert_names("[rt]\nperiod-us = 20000\n", "rt.period-us");
}

#[test]
fn hal_choices_are_checked() {
    let e = assert_names("[hal]\nkind = \"franka\"\n", "hal.franka.host");
    assert!(e.to_string().contains("required"), "{e}");
    let cfg = parse("[hal]\nkind = \"franka\"\n[hal.franka]\nhost = \"172.16.0.2\"\n").unwrap();
    assert_eq!(cfg.hal.kind, HalKind::Franka);
    assert_eq!(cfg.hal.franka.host, "172.16.0.2");
    assert_names(
        "[rt]\nclock = \"lockstep\"\n[hal]\nkind = \"franka\"\n[hal.franka]\nhost = \"fci\"\n",
        "rt.clock",
    );
    assert_eq!(
        parse("[rt]\nclock = \"lockstep\"\n").unwrap().rt.clock,
        ClockKind::Lockstep
    );
    assert_names("[hal]\nscenario = \"\"\n", "hal.scenario");
    assert_names("[ipc]\nnode-name = \"\"\n", "ipc.node-name");
    assert_names("[ipc]\nnode-name = \"os if\"\n", "ipc.node-name");
    let cfg = parse("[rt]\ncpu = 0\nrealtime = \"enforce\"\n[log]\nlevel = \"trace\"\n").unwrap();
    assert_eq!(cfg.rt.cpu, Some(0));
    assert_eq!(cfg.rt.cpu_or_last(8), 0);
    assert_eq!(cfg.rt.realtime, RealtimePolicy::Enforce);
    assert_eq!(cfg.log.level, LogLevel::Trace);
}

#[test]
fn validate_refuses_a_config_built_in_code() {
    let mut cfg = DaemonConfig::default();
    cfg.controller.joint.kp[2] = -1.0;
    let e = cfg.validate().unwrap_err();
    assert_eq!(e.key(), Some("controller.joint.kp[2]"));
    assert_eq!(e.line(), None);
}

/// Rust's float formatting, in TOML's spelling of the non-finite values.
fn toml_float(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf".into() } else { "-inf".into() }
    } else {
        format!("{v:?}")
    }
}

const FLOAT_KEYS: [(&str, &str); 12] = [
    ("controller", "sigma-q"),
    ("controller.impedance", "mass-t"),
    ("controller.impedance", "zeta-r"),
    ("controller.joint", "dls-damping"),
    ("controller.switching", "f-l2"),
    ("controller.switching", "hysteresis"),
    ("controller.impact", "dt-imp"),
    ("controller.force", "k-e"),
    ("controller.force", "xdot-max"),
    ("controller.adapt", "d-min"),
    ("safety", "force-abort-n"),
    ("tasks", "default-f-ref"),
];

fn any_float() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>(),
        -10.0..100.0f64,
        0.0..1.0f64,
        (-300i32..300).prop_map(|e| 10f64.powi(e)),
        Just(0.0),
        Just(-0.0),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MIN_POSITIVE),
        Just(f64::MAX),
    ]
}

proptest! {
    // No regression file: the test must not write into the source tree.
    #![proptest_config(ProptestConfig {
        cases: 400,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn a_float_key_parses_and_validates_or_is_named(
        which in 0..FLOAT_KEYS.len(),
        v in any_float(),
    ) {
        let (table, key) = FLOAT_KEYS[which];
        let text = format!("[{table}]\n{key} = {}\n", toml_float(v));
        match parse(&text) {
            Ok(cfg) => {
                prop_assert!(v.is_finite());
                cfg.validate().unwrap();
                // The value reached the config (spot check through the built configs).
                let c = cfg.controller_config();
                let got = match (table, key) {
                    ("controller", _) => c.ekf.sigma_q,
                    (_, "mass-t") => c.impedance.mass_t,
                    (_, "zeta-r") => c.impedance.zeta_r,
                    (_, "dls-damping") => c.joint.dls_damping,
                    (_, "f-l2") => c.switching.f_l2,
                    (_, "hysteresis") => c.switching.hysteresis,
                    (_, "dt-imp") => c.impact.dt_imp,
                    (_, "k-e") => c.force.k_e,
                    (_, "xdot-max") => c.force.xdot_max,
                    (_, "d-min") => c.adapt.d_min,
                    (_, "force-abort-n") => cfg.safety_limits().force_abort_n,
                    _ => c.force.f_ref,
                };
                prop_assert_eq!(got, v);
            }
            Err(e) => {
                let full = format!("{table}.{key}");
                // A key the switching force depends on (or the handoff's push) may move it above
                // what the task limits' smallest impact limit allows: that cross-key check names
                // `tasks.f-imp-max`, whose range is then violated, and says why.
                let moves_the_switch = matches!(
                    table,
                    "controller.switching" | "controller.adapt" | "controller.force"
                );
                if moves_the_switch && e.key() == Some("tasks.f-imp-max") {
                    prop_assert!(
                        e.to_string().contains("switching force"),
                        "{} = {}: {}", full, v, e
                    );
                } else {
                    prop_assert!(
                        e.key() == Some(full.as_str()),
                        "{} = {}: {}", full, v, e
                    );
                    prop_assert_eq!(e.line(), Some(2));
                }
            }
        }
    }
}

#[test]
fn errors_name_the_file_the_line_the_key_and_what_was_expected() {
    let shown = |t: &str| refused(t).1;
    assert_eq!(
        shown("[rt]\n\npriority = \"high\"\n"),
        "test.toml:3:12: `rt.priority`: invalid type: string \"high\", expected u8"
    );
    assert_eq!(
        shown("[controller.joint]\nkp = [1.0, 2.0]\n"),
        "test.toml:2:6: `controller.joint.kp`: invalid length 2, expected an array of 7 numbers"
    );
    assert_eq!(
        shown("[controller.adapt]\nd-min = 3000.0\n"),
        "test.toml:2: `controller.adapt.d-min` = 3000: expected a finite number <= d-max = 2000"
    );
    assert_eq!(
        shown("[rt]\npriority = 0\n"),
        "test.toml:2: `rt.priority` = 0: expected an integer in [1, 99]"
    );
    let e = shown("[controller.switching]\nf-l2 = 9.9\n");
    assert!(
        e.starts_with("test.toml:2: `controller.switching.f-l2` = 9.9: expected"),
        "{e}"
    );
}

/// The RT core's tuning keys (`docs/rt-tuning.md`): off by default, read when given, and
/// refused with the key named when out of range.
#[test]
fn the_rt_core_keys_are_read_and_checked() {
    let d = DaemonConfig::default();
    assert!(!d.rt.isolate_non_rt && !d.rt.idle_poll);
    assert_eq!((d.rt.spin_us, d.rt.cpu_dma_latency_us), (200, None));
    assert!(!d.rt.warm_cache && d.rt.warm_compute);
    assert!(
        !parse("[rt]\nwarm-compute = false\n")
            .unwrap()
            .rt
            .warm_compute
    );
    assert_names("[rt]\nwarm-compute = 1\n", "rt.warm-compute");
    let cfg = parse(
        "[rt]\nisolate-non-rt = true\nspin-us = 50\ncpu-dma-latency-us = 0\nidle-poll = true\n",
    )
    .unwrap();
    assert!(cfg.rt.isolate_non_rt && cfg.rt.idle_poll);
    assert_eq!((cfg.rt.spin_us, cfg.rt.cpu_dma_latency_us), (50, Some(0)));
    // Not tied to the period (the loop uses at most half of it): the shortest period keeps the
    // default margin valid.
    parse("[rt]\nperiod-us = 100\n").unwrap();
    parse("[rt]\nspin-us = 0\n").unwrap();
    let e = assert_names("[rt]\nspin-us = 1001\n", "rt.spin-us");
    assert!(e.to_string().contains("[0, 1000]"), "{e}");
    assert_names(
        "[rt]\ncpu-dma-latency-us = 2000000\n",
        "rt.cpu-dma-latency-us",
    );
    assert_names("[rt]\nisolate-non-rt = 1\n", "rt.isolate-non-rt");
}

/// Found by the float-key property: a switching threshold that raises the switching force above
/// what the default impact-limit range allows is refused, naming `tasks.f-imp-max` and why.
#[test]
fn a_switching_force_above_the_impact_limit_range_names_the_range() {
    let e = parse("[controller.switching]\nf-l2 = 4.678973721578027\n").unwrap_err();
    assert_eq!(e.key(), Some("tasks.f-imp-max"), "{e}");
    assert!(e.to_string().contains("switching force 5.49 N"), "{e}");
    // Raising the range's minimum with it makes the configuration valid.
    let cfg = parse(
        "[controller.switching]\nf-l2 = 4.678973721578027\n[tasks]\nf-imp-max = [7.5, 30.0]\n",
    )
    .unwrap();
    cfg.validate().unwrap();
}
