//! The robot model equals Pinocchio's golden values (bench/data/panda_dynamics.json, copied
//! from the reference set) at the reference README's tolerances, and `model-check` judges and
//! exits as documented.

use osif_bench::model_check::{self, LoadError};
use std::path::PathBuf;
use std::process::Command;

fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data")
        .join(name)
}

fn urdf_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/panda.urdf")
}

fn golden_text() -> String {
    std::fs::read_to_string(data("panda_dynamics.json")).unwrap()
}

fn check_text(text: &str) -> Result<model_check::Report, LoadError> {
    let reference = model_check::parse_reference(text)?;
    let urdf = std::fs::read_to_string(urdf_path()).unwrap();
    let model = model_check::model_for(&reference, &urdf)?;
    Ok(model_check::check(&model, &reference))
}

#[test]
fn shipped_urdf_is_the_one_the_golden_values_were_computed_from() {
    let reference = model_check::parse_reference(&golden_text()).unwrap();
    let sha = model_check::sha256_hex(&std::fs::read(urdf_path()).unwrap());
    assert_eq!(Some(sha), reference.model.urdf_sha256);
}

#[test]
fn every_golden_quantity_is_within_its_tolerance() {
    let report = check_text(&golden_text()).unwrap();
    println!("{report}");
    for name in [
        "flange_position",
        "flange_rotation",
        "flange_quaternion",
        "link_positions",
        "link_rotations",
        "jacobian",
        "mass_matrix",
        "gravity",
        "coriolis",
        "nonlinear_effects",
        "tau_rnea",
        "fd_ddq",
        "fd_ddq_aba",
        "fd_roundtrip_ddq",
    ] {
        let q = report
            .get(name)
            .unwrap_or_else(|| panic!("{name} not checked"));
        assert!(
            q.compared >= report.configs,
            "{name} compared {}",
            q.compared
        );
        assert!(
            q.passed(),
            "{name}: max abs {} rel {} > {}",
            q.max_abs,
            q.max_rel,
            q.tolerance
        );
    }
    assert!(report.passed());
}

#[test]
fn a_perturbed_reference_value_is_caught_and_named() {
    let mut json: serde_json::Value = serde_json::from_str(&golden_text()).unwrap();
    // 2e-9 N m on one gravity entry of config 5: twice the torque tolerance.
    let g = &mut json["configs"][5]["gravity"][3];
    *g = serde_json::json!(g.as_f64().unwrap() + 2e-9);
    let report = check_text(&json.to_string()).unwrap();
    let gravity = report.get("gravity").unwrap();
    assert!(!gravity.passed());
    assert_eq!(gravity.worst, json["configs"][5]["id"].as_str().unwrap());
    assert!(report.get("mass_matrix").unwrap().passed());
    assert!(!report.passed());
}

#[test]
fn a_missing_key_is_named_in_the_error() {
    let mut json: serde_json::Value = serde_json::from_str(&golden_text()).unwrap();
    json["configs"][2]
        .as_object_mut()
        .unwrap()
        .remove("mass_matrix");
    let err = check_text(&json.to_string()).unwrap_err().to_string();
    assert!(
        err.contains("configs[2]") && err.contains("mass_matrix"),
        "{err}"
    );
}

#[test]
fn a_wrong_shape_is_named_in_the_error() {
    let mut json: serde_json::Value = serde_json::from_str(&golden_text()).unwrap();
    json["configs"][0]["jacobian"][4]
        .as_array_mut()
        .unwrap()
        .pop();
    let err = check_text(&json.to_string()).unwrap_err().to_string();
    assert!(err.contains("configs[0].jacobian[4]"), "{err}");
    assert!(err.contains("length"), "{err}");
}

#[test]
fn another_schema_is_refused() {
    let text = golden_text().replace("panda-dynamics-reference/1", "something-else/2");
    assert!(matches!(check_text(&text), Err(LoadError::WrongSchema(_))));
}

fn model_check(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_model-check"))
        .args(args)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (out.status.code().unwrap_or(-1), text)
}

#[test]
fn model_check_exits_0_1_2_for_good_perturbed_and_malformed_files() {
    let dir = std::env::temp_dir().join(format!("osif-model-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let urdf = urdf_path().display().to_string();

    let good = data("panda_dynamics.json").display().to_string();
    let (code, out) = model_check(&[&good, "--urdf", &urdf]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("all within tolerance"), "{out}");

    let mut json: serde_json::Value = serde_json::from_str(&golden_text()).unwrap();
    let m = &mut json["configs"][7]["mass_matrix"][1][1];
    *m = serde_json::json!(m.as_f64().unwrap() + 1e-6);
    let bad = dir.join("perturbed.json");
    std::fs::write(&bad, json.to_string()).unwrap();
    let (code, out) = model_check(&[bad.to_str().unwrap(), "--urdf", &urdf]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("mass_matrix") && out.contains("FAIL"), "{out}");

    let broken = dir.join("broken.json");
    std::fs::write(
        &broken,
        "{\"schema\": \"panda-dynamics-reference/1\", \"configs\": [",
    )
    .unwrap();
    let (code, out) = model_check(&[broken.to_str().unwrap(), "--urdf", &urdf]);
    assert_eq!(code, 2, "{out}");
    assert!(out.contains("malformed"), "{out}");

    let (code, out) = model_check(&[dir.join("absent.json").to_str().unwrap()]);
    assert_eq!(code, 2, "{out}");
    std::fs::remove_dir_all(&dir).ok();
}
