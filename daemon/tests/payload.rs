//! An undeclared payload, as processes: osifd on the simulated Panda carrying an undeclared
//! 1.2 kg part (the shipped `probe-10n` world with `[robot] payload_mass`), a probe over the wire.
//! Undeclared, the task ends `payload-detected` (not `tare-in-contact`); declared with
//! `[controller] payload-mass-kg` / `payload-com-m`, or with `tare-payload = "apply"`, the
//! probe completes at its reference force.

mod common;

use common::*;
use osif_msgs::*;
use osif_testkit::paths::repo;
use osif_testkit::{Watchdog, unique_prefix};
use std::time::Duration;

/// `probe-10n` with an undeclared 1.2 kg part at (0.03, 0, 0.04) m in the flange frame.
fn scenario_with_part(name: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo().join("config/scenarios/probe-10n.toml")).unwrap();
    let text = text
        .replace("payload_mass = 0.0", "payload_mass = 1.2")
        .replace(
            "payload_com = [0.0, 0.0, 0.0]",
            "payload_com = [0.03, 0.0, 0.04]",
        );
    assert!(text.contains("payload_mass = 1.2") && text.contains("[0.03, 0.0, 0.04]"));
    let path = std::env::temp_dir().join(format!(
        "osif-test-{}-{name}-scenario.toml",
        std::process::id()
    ));
    std::fs::write(&path, text).unwrap();
    path
}

/// A probe on osifd with `config`: its outcome and the mean true force over its hold.
fn probe(name: &str, config: &str) -> (u32, f64) {
    let prefix = unique_prefix(name);
    let mut d = Daemon::start_on_scenario_file(&prefix, &scenario_with_part(name), 0.0, config);
    let mut c = RawClient::connect(&prefix, 0x9A);
    assert!(c.wait_for_state(Duration::from_secs(30)).is_some());
    assert!(c.simple(CommandKind::AcquireLease).unwrap().accepted);
    assert!(
        c.command(CommandKind::StartProbe, probe_params(10.0, 30.0))
            .unwrap()
            .accepted
    );
    let w = run_until_done(&mut c, Duration::from_secs(120));
    d.terminate();
    (w.outcome, w.hold_true_mean)
}

#[test]
fn an_undeclared_payload_is_refused_as_a_payload_and_a_declared_or_applied_one_probes() {
    let _w = Watchdog::arm(
        "an_undeclared_payload_is_refused_as_a_payload_and_a_declared_or_applied_one_probes",
        Duration::from_secs(400),
    );
    let (outcome, _) = probe("payload-undeclared", "");
    assert_eq!(
        TaskOutcomeCode::from_u32(outcome),
        Some(TaskOutcomeCode::PayloadDetected),
        "outcome {outcome}"
    );
    for (name, config) in [
        (
            "payload-declared",
            "[controller]\npayload-mass-kg = 1.2\npayload-com-m = [0.03, 0.0, 0.04]\n",
        ),
        (
            "payload-applied",
            "[controller]\ntare-payload = \"apply\"\n",
        ),
    ] {
        let (outcome, hold) = probe(name, config);
        println!("{name}: outcome {outcome}, true hold force {hold:.2} N");
        assert_eq!(
            TaskOutcomeCode::from_u32(outcome),
            Some(TaskOutcomeCode::Completed),
            "{name}: outcome {outcome}"
        );
        assert!((hold - 30.0).abs() <= 1.5, "{name}: hold {hold} N");
    }
}

/// `osif set-payload` as a user runs it: the undeclared part makes the probe end
/// `payload-detected` (exit 4); declaring it with `osif set-payload` lets the next probe complete;
/// an out-of-range mass is refused with its field (exit 3) and changes nothing.
#[test]
fn osif_set_payload_declares_the_part_at_run_time() {
    let _w = Watchdog::arm(
        "osif_set_payload_declares_the_part_at_run_time",
        Duration::from_secs(400),
    );
    let prefix = unique_prefix("payload-cli");
    let mut d =
        Daemon::start_on_scenario_file(&prefix, &scenario_with_part("payload-cli"), 0.0, "");
    let mut c = RawClient::connect(&prefix, 0x9B);
    assert!(c.wait_for_state(Duration::from_secs(30)).is_some());
    let osif = |args: &[&str]| {
        std::process::Command::new(osif_bin())
            .current_dir(std::env::temp_dir())
            .args(["--service-prefix", &prefix])
            .args(args)
            .output()
            .unwrap()
    };
    let o = osif(&["probe", "--hold", "0.5"]);
    assert_eq!(o.status.code(), Some(4), "{o:?}");
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("payload-detected"),
        "{o:?}"
    );
    let s = c.wait_for_state(Duration::from_secs(5)).unwrap();
    let diagnosed = s.tare_payload().expect("the diagnosed mass is published");
    assert!((diagnosed - 1.2).abs() < 0.3, "diagnosed {diagnosed} kg");

    let o = osif(&["set-payload", "--mass", "5", "--com", "0.03,0,0.04"]);
    assert_eq!(o.status.code(), Some(3), "{o:?}");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("payload-mass"),
        "{o:?}"
    );
    let o = osif(&["set-payload", "--mass", "1.2", "--com", "0.03,0,0.04"]);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let s = c.wait_for_state(Duration::from_secs(5)).unwrap();
    assert_eq!(s.payload_mass_kg, 1.2);
    assert_eq!(s.payload_com_m, [0.03, 0.0, 0.04]);

    let o = osif(&["probe", "--hold", "0.5"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(d.terminate(), Some(0));
}
