//! `osif scan` and `osif probe --at` as processes against osifd (issue 17 item 3): a 3 × 3 scan
//! of a plane tilted 5° about y (simulated Panda, ground truth known from the scenario) fits
//! its height within 0.5 mm and its normal within 0.5°, and writes the CSV and the height map;
//! `probe --at` touches the plane within 0.5 mm of it. A grid with no step is a usage error.

mod common;

use common::*;
use osif_testkit::{Watchdog, unique_prefix};
use std::time::Duration;

/// The TCP at the ready pose (flange (0.3069, 0, 0.5903) pointing down, hand 0.1034 m).
const TCP0: [f64; 3] = [0.3069, 0.0, 0.4869];
const TILT_DEG: f64 = 5.0;

/// The plane's unit normal and offset (`n · p = h`), 3 cm below the TCP at the ready pose.
fn plane() -> ([f64; 3], f64) {
    let t = TILT_DEG.to_radians();
    let n = [t.sin(), 0.0, t.cos()];
    let h = n[0] * TCP0[0] + n[2] * TCP0[2] - 0.03;
    (n, h)
}

fn tilted_scenario() -> std::path::PathBuf {
    let (n, h) = plane();
    plane_scenario("tilted", n, h)
}

fn osif(prefix: &str, args: &[&str]) -> std::process::Output {
    osif_cli(prefix, args)
}

/// The plane's z at (x, y).
fn plane_z(x: f64, y: f64) -> f64 {
    let (n, h) = plane();
    (h - n[0] * x - n[1] * y) / n[2]
}

/// The number after `key` in `text` (e.g. "height " → 0.45).
fn number_after(text: &str, key: &str) -> f64 {
    numbers_after(text, key, 1)[0]
}

#[test]
fn a_tilted_plane_is_scanned_and_fitted_and_probed_at_a_point() {
    let _w = Watchdog::arm("cli_scan", Duration::from_secs(600));
    let prefix = unique_prefix("scan");
    let scn = tilted_scenario();
    let mut d = Daemon::start(&prefix, scn.to_str().unwrap(), 0.0);
    let mut observer = RawClient::connect(&prefix, 97);
    assert!(observer.wait_for_state(Duration::from_secs(30)).is_some());

    let o = osif(
        &prefix,
        &[
            "scan",
            "--origin",
            "0.29,-0.02,0.4869",
            "--size",
            "0.04,0.04",
            "--step",
            "0",
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{o:?}");

    let out = std::env::temp_dir().join(format!("osif-scan-{}", std::process::id()));
    let o = osif(
        &prefix,
        &[
            "scan",
            "--origin",
            "0.29,-0.02,0.4869",
            "--size",
            "0.04,0.04",
            "--step",
            "0.02",
            "--clear",
            "0.015",
            "--hold",
            "0.3",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    println!("{stdout}");
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(stdout.matches("point ").count(), 9, "a line per point");
    let csv = std::fs::read_to_string(out.join("scan.csv")).unwrap();
    assert_eq!(csv.lines().count(), 10, "{csv}");
    // Every contact is on the plane.
    for line in csv.lines().skip(1) {
        let c: Vec<&str> = line.split(',').collect();
        let (x, y, z): (f64, f64, f64) = (
            c[4].parse().unwrap(),
            c[5].parse().unwrap(),
            c[6].parse().unwrap(),
        );
        assert!(
            (z - plane_z(x, y)).abs() < 0.5e-3,
            "{line}: plane z {}",
            plane_z(x, y)
        );
    }
    assert!(std::fs::metadata(out.join("heightmap.svg")).unwrap().len() > 1000);
    // The fit: height at the grid centre and the normal's tilt from vertical.
    let fit = &stdout[stdout.find("fitted plane").expect("a fitted plane")..];
    let height = number_after(fit, "height ");
    let tilt = number_after(fit, "tilt ");
    let expected = plane_z(0.31, 0.0);
    println!(
        "fitted height {height:.5} m (true {expected:.5}), tilt {tilt:.3}° (true {TILT_DEG}°)"
    );
    assert!(
        (height - expected).abs() < 0.5e-3,
        "height {height} vs {expected}"
    );
    assert!((tilt - TILT_DEG).abs() < 0.5, "tilt {tilt}");

    // One point, from wherever the scan left the arm.
    let (x, y) = (0.30, 0.01);
    let at = format!("{x},{y},{}", plane_z(x, y));
    let o = osif(&prefix, &["probe", "--at", &at, "--hold", "0.3"]);
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    println!("{stdout}");
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let along = number_after(&stdout[stdout.find("contact at").unwrap()..], "m: ");
    assert!(along.abs() < 0.5, "{along} mm off the plane");
    assert_eq!(d.terminate(), Some(0));
    let _ = std::fs::remove_dir_all(out);
    let _ = std::fs::remove_file(scn);
}
