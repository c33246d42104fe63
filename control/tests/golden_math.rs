//! The high-level controller maths (fuzzy switching, impact LQR, SDRE force control,
//! adaptation) equal the golden values of bench/data/osif_math.json (numpy/scipy and
//! pyfuzzylite) at the file's recommended tolerances, every case configured from its own
//! options; and the FuzzyLite, TOML and constructor forms of the switching engines agree.
//!
//! The judge is bench/src/math_check.rs, compiled here as a module so that these tests and the
//! `math-check` tool judge the same way (osif-bench depends on osif-control, not the reverse).

#[path = "../../bench/src/math_check.rs"]
#[allow(dead_code)]
mod math_check;

use osif_control::force::{Sdre, SdreInput, SdreParams, Unsolvable};
use osif_control::fuzzy::{Engine, LoadError, SwitchingParams};

const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../bench/data/osif_math.json");
const FLL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../bench/data/osif_switching.fll"
);

fn setup() -> math_check::Setup {
    math_check::load(GOLDEN).unwrap()
}

fn assert_all_pass(report: &math_check::Report, names: &[&str]) {
    for name in names {
        let q = report
            .get(name)
            .unwrap_or_else(|| panic!("{name} not checked"));
        assert!(q.compared > 0, "{name} compared nothing");
        assert!(
            q.passed(),
            "{name}: {} > {} at {}",
            q.max_err,
            q.tolerance,
            q.worst
        );
    }
}

#[test]
fn every_impact_design_and_case_is_within_tolerance() {
    let report = math_check::check(&setup());
    assert_all_pass(
        &report,
        &[
            "impact.v_ref",
            "impact.A_b_Q_c",
            "impact.S",
            "impact.K_G1_G2",
            "impact.A_cl",
            "impact.M_ff_c_ff",
            "impact.analytic",
            "impact.eigenvalues",
            "impact.flags",
            "impact.eta_eta_ref",
            "impact.eta_d",
            "impact.u_lqt",
            "impact.u_pi",
            "impact.u_eq54_as_printed",
        ],
    );
    assert_eq!(report.get("impact.u_pi").unwrap().compared, 24);
}

#[test]
fn every_sdre_case_including_the_unsolvable_ones_is_within_tolerance() {
    let s = setup();
    let report = math_check::check(&s);
    assert_all_pass(
        &report,
        &[
            "sdre.A_f_A_fU_b_DeltaA",
            "sdre.Q_f_F_f_Q_tot",
            "sdre.quartic_F1_F5",
            "sdre.selected_s11",
            "sdre.S_f",
            "sdre.K_G1_G2_G3",
            "sdre.A_cl",
            "sdre.eigenvalues",
            "sdre.eta_eta_ref",
            "sdre.eta_d",
            "sdre.eta_d_literal51",
            "sdre.u",
            "sdre.x_d",
            "sdre.u_literal51",
            "sdre.int_e_f",
            "sdre.flags",
        ],
    );
    let cases = s.file.sdre.cases.len();
    assert_eq!(report.get("sdre.u").unwrap().compared, cases);
    let unsolvable = s.file.sdre.cases.iter().filter(|c| !c.solvable).count();
    assert!(unsolvable >= 2);
    assert_eq!(report.sdre_fallbacks, unsolvable);
    assert_eq!(report.sdre_solved, cases - unsolvable);
}

#[test]
fn every_fuzzy_point_and_adaptation_step_is_within_tolerance() {
    let report = math_check::check(&setup());
    assert_all_pass(
        &report,
        &[
            "fuzzy.force_only.alpha",
            "fuzzy.force_only.mu_w",
            "fuzzy.two_input.alpha",
            "fuzzy.two_input.mu_w",
            "adaptation.fuzzy_K_t_D_t",
            "adaptation.fuzzy_mode",
            "adaptation.sdre_K_t_D_t",
            "adaptation.chain_K_t_D_t",
            "adaptation.chain_mode",
        ],
    );
    assert_eq!(report.get("fuzzy.force_only.alpha").unwrap().compared, 121);
    assert!(report.passed(), "{report}");
}

#[test]
fn unsolvable_states_fall_back_to_u_zero_and_x_d_equal_x() {
    let s = setup();
    for c in s.file.sdre.cases.iter().filter(|c| !c.solvable) {
        let (sdre, input) = math_check::sdre_for(&s, c);
        let sol = sdre.unwrap().solve(&input);
        assert!(!sol.solvable, "{}", c.id);
        assert!(sol.reason.is_some());
        assert_eq!(sol.u, 0.0);
        assert_eq!(sol.x_d, c.inputs.x);
    }
    // With the spec's 1 N/m floor, a tiny stiffness is not solved either.
    let sdre = Sdre::new(SdreParams::default()).unwrap();
    let sol = sdre.solve(&SdreInput {
        f_hat: 5.0,
        x: -5e-4,
        k_t: 0.5,
        d_t: 200.0,
        ..SdreInput::default()
    });
    assert_eq!(sol.reason, Some(Unsolvable::KtBelowFloor));
}

fn sweep(a: &Engine, b: &Engine) -> f64 {
    let mut worst = 0.0_f64;
    for i in 0..=1200 {
        let f = i as f64 * 0.05;
        let x = a.evaluate1(&[f]).unwrap();
        let y = b.evaluate1(&[f]).unwrap();
        worst = worst.max((x - y).abs());
    }
    worst
}

#[test]
fn the_shipped_fll_the_embedded_fll_and_the_constructor_give_the_same_alpha() {
    let s = setup();
    let shipped = Engine::from_fll(&std::fs::read_to_string(FLL).unwrap()).unwrap();
    let embedded = Engine::from_fll(s.file.fuzzy.force_only.fll.as_ref().unwrap()).unwrap();
    let built = Engine::osif_force_only(&SwitchingParams::default()).unwrap();
    assert_eq!(sweep(&shipped, &embedded), 0.0);
    assert_eq!(sweep(&shipped, &built), 0.0);
    assert_eq!(shipped.outputs[0].resolution, 100);
    // The documented crossing of α_min = 0.3 at 4.9157 N.
    let a = |f: f64| built.evaluate1(&[f]).unwrap();
    assert!(a(4.91) <= 0.3 && a(4.92) > 0.3);
}

#[test]
fn the_embedded_two_input_fll_equals_the_two_input_constructor() {
    let s = setup();
    let fll = s
        .file
        .fuzzy
        .two_input
        .as_ref()
        .unwrap()
        .fll
        .as_ref()
        .unwrap();
    let parsed = Engine::from_fll(fll).unwrap();
    let built = Engine::osif_two_input(&SwitchingParams::default()).unwrap();
    for i in 0..=60 {
        for j in 0..=40 {
            let x = [i as f64, j as f64 * 0.0025];
            assert_eq!(
                parsed.evaluate1(&x).unwrap(),
                built.evaluate1(&x).unwrap(),
                "{x:?}"
            );
        }
    }
}

const TOML_ENGINE: &str = r#"
name = "osif_switching"
conjunction = "Minimum"
disjunction = "Maximum"
implication = "Minimum"
aggregation = "Maximum"
rules = ["if force is low then alpha is motion", "if force is high then alpha is contact"]

[[inputs]]
name = "force"
range = [0.0, 50.0]
lock_range = true
terms = [
  { name = "low", shape = "Trapezoid", params = [0.0, 0.0, 4.0, 10.0] },
  { name = "high", shape = "Trapezoid", params = [4.0, 10.0, 50.0, 50.0] },
]

[[outputs]]
name = "alpha"
range = [0.0, 1.0]
default = nan
resolution = 100
terms = [
  { name = "motion", shape = "Ramp", params = [0.5, 0.2] },
  { name = "contact", shape = "Ramp", params = [0.5, 0.8] },
]
"#;

#[test]
fn the_toml_engine_equals_the_fll_engine() {
    let toml = Engine::from_toml_str(TOML_ENGINE).unwrap();
    let fll = Engine::from_fll(&std::fs::read_to_string(FLL).unwrap()).unwrap();
    assert_eq!(sweep(&toml, &fll), 0.0);
}

#[test]
fn an_unknown_toml_key_is_refused() {
    let text = TOML_ENGINE.replace("lock_range = true", "lock_rnage = true");
    let err = Engine::from_toml_str(&text).unwrap_err();
    assert!(matches!(err, LoadError::Toml(_)), "{err}");
    assert!(err.to_string().contains("lock_rnage"), "{err}");
}

#[test]
fn fll_errors_name_the_line() {
    let text = std::fs::read_to_string(FLL).unwrap();
    let bad_term = text.replace(
        "Trapezoid 4.000 10.000 50.000 50.000",
        "Trapezoid 4.000 10.000",
    );
    let line = text.lines().position(|l| l.contains("term: high")).unwrap() + 1;
    match Engine::from_fll(&bad_term).unwrap_err() {
        LoadError::Fll { line: l, .. } => assert_eq!(l, line),
        e => panic!("{e}"),
    }
    let bad_rule = text.replace("then alpha is contact", "then alpha is kontakt");
    let line = text
        .lines()
        .position(|l| l.contains("contact\n") || l.ends_with("is contact"))
        .unwrap()
        + 1;
    let err = Engine::from_fll(&bad_rule).unwrap_err();
    assert!(
        matches!(err, LoadError::Fll { line: l, .. } if l == line),
        "{err}"
    );
    assert!(err.to_string().contains("kontakt"), "{err}");
}
