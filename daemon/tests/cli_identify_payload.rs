//! `osif identify-payload` as a user runs it against osifd (issue 17 item 4): the poses
//! measured once with the gripper empty (`--record-reference`), then with an undeclared part
//! (the simulator carries it, the model does not) identified against that reference and applied
//! (`--apply`); the probe afterwards completes. Goal: mass within 5 %, COM within 5 mm.

mod common;

use common::*;
use osif_testkit::paths::repo;
use osif_testkit::{Watchdog, unique_prefix};
use std::time::Duration;

fn scenario(name: &str, mass: f64, com: [f64; 3]) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo().join("config/scenarios/probe-10n.toml")).unwrap();
    let text = text
        .replace("payload_mass = 0.0", &format!("payload_mass = {mass}"))
        .replace(
            "payload_com = [0.0, 0.0, 0.0]",
            &format!("payload_com = [{}, {}, {}]", com[0], com[1], com[2]),
        );
    let path = std::env::temp_dir().join(format!("osif-id-{}-{name}.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

fn osif(prefix: &str, args: &[&str]) -> std::process::Output {
    let o = osif_cli(prefix, args);
    println!("{}", String::from_utf8_lossy(&o.stdout));
    o
}

#[test]
fn a_part_is_identified_against_an_empty_gripper_reference_and_applied() {
    let _w = Watchdog::arm("cli_identify_payload", Duration::from_secs(900));
    let reference = std::env::temp_dir().join(format!("osif-id-ref-{}.json", std::process::id()));
    {
        let prefix = unique_prefix("id-empty");
        let scn = scenario("empty", 0.0, [0.0; 3]);
        let mut d = Daemon::start(&prefix, scn.to_str().unwrap(), 0.0);
        let mut c = RawClient::connect(&prefix, 96);
        assert!(c.wait_for_state(Duration::from_secs(30)).is_some());
        let o = osif(
            &prefix,
            &[
                "identify-payload",
                "--record-reference",
                reference.to_str().unwrap(),
            ],
        );
        assert_eq!(o.status.code(), Some(0), "{o:?}");
        assert_eq!(d.terminate(), Some(0));
    }
    for (name, mass, com) in [
        ("part-1200g", 1.2, [0.03, 0.0, 0.04]),
        ("part-300g", 0.3, [0.0, 0.04, 0.02]),
    ] {
        let prefix = unique_prefix(name);
        let scn = scenario(name, mass, com);
        let mut d = Daemon::start(&prefix, scn.to_str().unwrap(), 0.0);
        let mut c = RawClient::connect(&prefix, 95);
        assert!(c.wait_for_state(Duration::from_secs(30)).is_some());
        let o = osif(
            &prefix,
            &[
                "identify-payload",
                "--reference",
                reference.to_str().unwrap(),
                "--apply",
            ],
        );
        assert_eq!(o.status.code(), Some(0), "{name}: {o:?}");
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        let m = numbers_after(&out, "payload: ", 1)[0];
        let c_est = numbers_after(&out, "centre of mass (", 3);
        let com_err = ((c_est[0] - com[0]).powi(2)
            + (c_est[1] - com[1]).powi(2)
            + (c_est[2] - com[2]).powi(2))
        .sqrt();
        println!(
            "{name}: mass {m:.3} kg ({:+.1} %), COM error {:.1} mm",
            100.0 * (m - mass) / mass,
            com_err * 1e3
        );
        assert!((m - mass).abs() <= 0.05 * mass, "{name}: mass {m}");
        assert!(com_err <= 5e-3, "{name}: COM {c_est:?} vs {com:?}");
        let s = c.wait_for_state(Duration::from_secs(5)).unwrap();
        assert!(
            (s.payload_mass_kg - m).abs() < 1e-3,
            "{name}: applied {}",
            s.payload_mass_kg
        );
        // With the part in the model the probe's tare is free space again.
        let o = osif(&prefix, &["probe", "--hold", "0.5"]);
        assert_eq!(o.status.code(), Some(0), "{name}: {o:?}");
        assert_eq!(d.terminate(), Some(0));
        let _ = std::fs::remove_file(scn);
    }
    let _ = std::fs::remove_file(reference);
}
