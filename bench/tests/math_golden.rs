//! `math-check` judges bench/data/osif_math.json as within tolerance, catches and names a
//! perturbed value, names the key path of a malformed file, and exits 0/1/2 accordingly.

use osif_bench::math_check::{self, LoadError};
use std::path::PathBuf;
use std::process::Command;

fn golden_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/osif_math.json")
}

fn golden_text() -> String {
    std::fs::read_to_string(golden_path()).unwrap()
}

fn check_text(text: &str) -> Result<math_check::Report, LoadError> {
    Ok(math_check::check(&math_check::parse(text)?))
}

#[test]
fn the_golden_file_is_within_tolerance_in_every_section() {
    let report = check_text(&golden_text()).unwrap();
    println!("{report}");
    for s in math_check::SECTIONS {
        assert!(report.section_passed(s), "{s}");
        assert!(report.worst_of(s).is_some(), "{s} checked nothing");
    }
}

#[test]
fn a_perturbed_sdre_gain_is_caught_and_named() {
    let mut json: serde_json::Value = serde_json::from_str(&golden_text()).unwrap();
    let g = &mut json["sdre"]["cases"][7]["G2"];
    *g = serde_json::json!(g.as_f64().unwrap() * (1.0 + 1e-6));
    let report = check_text(&json.to_string()).unwrap();
    let q = report.get("sdre.K_G1_G2_G3").unwrap();
    assert!(!q.passed());
    assert_eq!(q.worst, json["sdre"]["cases"][7]["id"].as_str().unwrap());
    assert!(report.section_passed("impact") && !report.section_passed("sdre"));
}

#[test]
fn a_flipped_mode_is_caught() {
    let mut json: serde_json::Value = serde_json::from_str(&golden_text()).unwrap();
    json["adaptation_chain"][2]["mode"] = serde_json::json!("force");
    let report = check_text(&json.to_string()).unwrap();
    assert!(!report.get("adaptation.chain_mode").unwrap().passed());
}

#[test]
fn a_missing_key_is_named_in_the_error() {
    let mut json: serde_json::Value = serde_json::from_str(&golden_text()).unwrap();
    json["sdre"]["cases"][4]
        .as_object_mut()
        .unwrap()
        .remove("S_f");
    let err = check_text(&json.to_string()).unwrap_err().to_string();
    assert!(err.contains("sdre.cases[4].S_f"), "{err}");
    let mut json: serde_json::Value = serde_json::from_str(&golden_text()).unwrap();
    json["impact"]["designs"][1]["A"][0]
        .as_array_mut()
        .unwrap()
        .pop();
    let err = check_text(&json.to_string()).unwrap_err().to_string();
    assert!(err.contains("impact.designs[1].A[0]"), "{err}");
}

#[test]
fn an_unknown_option_value_is_named_in_the_error() {
    let mut json: serde_json::Value = serde_json::from_str(&golden_text()).unwrap();
    json["sdre"]["cases"][3]["options"]["q_layout"] = serde_json::json!("sideways");
    let err = check_text(&json.to_string()).unwrap_err().to_string();
    assert!(err.contains("sdre.cases[3].options.q_layout"), "{err}");
}

#[test]
fn a_broken_embedded_fll_is_named_with_its_line() {
    let mut json: serde_json::Value = serde_json::from_str(&golden_text()).unwrap();
    let fll = json["fuzzy"]["two_input"]["fll"]
        .as_str()
        .unwrap()
        .to_string();
    json["fuzzy"]["two_input"]["fll"] =
        serde_json::json!(fll.replace("velocity is high then", "velocity is fast then"));
    let err = check_text(&json.to_string()).unwrap_err().to_string();
    assert!(
        err.contains("fuzzy.two_input.fll") && err.contains("line"),
        "{err}"
    );
}

#[test]
fn another_schema_is_refused() {
    let text = golden_text().replace("\"osif_math/1\"", "\"osif_math/2\"");
    assert!(matches!(check_text(&text), Err(LoadError::WrongSchema(_))));
}

fn math_check(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_math-check"))
        .args(args)
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (out.status.code().unwrap_or(-1), text)
}

#[test]
fn math_check_exits_0_1_2_for_good_perturbed_and_malformed_files() {
    let dir = std::env::temp_dir().join(format!("osif-math-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();

    let (code, out) = math_check(&[golden_path().to_str().unwrap()]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("all within tolerance"), "{out}");
    for s in math_check::SECTIONS {
        assert!(out.contains(s), "{out}");
    }

    let mut json: serde_json::Value = serde_json::from_str(&golden_text()).unwrap();
    let a = &mut json["fuzzy"]["force_only"]["sweep"][10]["alpha"];
    *a = serde_json::json!(a.as_f64().unwrap() + 1e-9);
    let bad = dir.join("perturbed.json");
    std::fs::write(&bad, json.to_string()).unwrap();
    let (code, out) = math_check(&[bad.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("fuzzy.force_only.alpha") && out.contains("FAIL"),
        "{out}"
    );

    let broken = dir.join("broken.json");
    std::fs::write(&broken, "{\"schema\": \"osif_math/1\", \"params\": {").unwrap();
    let (code, out) = math_check(&[broken.to_str().unwrap()]);
    assert_eq!(code, 2, "{out}");
    assert!(out.contains("malformed"), "{out}");

    let (code, out) = math_check(&[dir.join("absent.json").to_str().unwrap()]);
    assert_eq!(code, 2, "{out}");
    std::fs::remove_dir_all(&dir).ok();
}
