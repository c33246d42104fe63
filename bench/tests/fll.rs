//! The FuzzyLite, TOML and constructor forms of the switching engines agree (the shipped and
//! the golden file's embedded FLL against osif-control's constructors), and the loaders'
//! errors name what is wrong and where.

use osif_bench::fll::{self, LoadError, NamedEngine};
use osif_control::fuzzy::{Engine, SwitchingParams, Trace};

const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/osif_math.json");
const FLL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/osif_switching.fll");

/// The golden file's embedded FLL text of `engine` ("force_only" or "two_input").
fn embedded_fll(engine: &str) -> String {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(GOLDEN).unwrap()).unwrap();
    json["fuzzy"][engine]["fll"].as_str().unwrap().to_string()
}

fn shipped() -> NamedEngine {
    fll::from_fll(&std::fs::read_to_string(FLL).unwrap()).unwrap()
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
    let shipped = shipped();
    let embedded = fll::from_fll(&embedded_fll("force_only")).unwrap();
    let built = Engine::osif_force_only(&SwitchingParams::default()).unwrap();
    assert_eq!(sweep(&shipped.engine, &embedded.engine), 0.0);
    assert_eq!(sweep(&shipped.engine, &built), 0.0);
    assert_eq!(shipped.engine.outputs()[0].resolution, 100);
    // The constructor's engine is the shipped one, part for part, and named alike (compared
    // by their Debug forms: the output's NaN default is unequal to itself).
    let named = NamedEngine::osif_force_only(&SwitchingParams::default()).unwrap();
    assert_eq!(
        format!("{:?}", named.engine),
        format!("{:?}", shipped.engine)
    );
    assert_eq!(format!("{named:?}"), format!("{shipped:?}"));
    // The documented crossing of α_min = 0.3 at 4.9157 N.
    let a = |f: f64| built.evaluate1(&[f]).unwrap();
    assert!(a(4.91) <= 0.3 && a(4.92) > 0.3);
}

#[test]
fn the_embedded_two_input_fll_equals_the_two_input_constructor() {
    let parsed = fll::from_fll(&embedded_fll("two_input")).unwrap();
    let built = Engine::osif_two_input(&SwitchingParams::default()).unwrap();
    for i in 0..=60 {
        for j in 0..=40 {
            let x = [i as f64, j as f64 * 0.0025];
            assert_eq!(
                parsed.engine.evaluate1(&x).unwrap(),
                built.evaluate1(&x).unwrap(),
                "{x:?}"
            );
        }
    }
    let named = NamedEngine::osif_two_input(&SwitchingParams::default()).unwrap();
    assert_eq!(named.inputs, parsed.inputs);
    assert_eq!(named.outputs, parsed.outputs);
    assert_eq!(parsed.input_index("velocity"), Some(1));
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
    let toml = fll::from_toml_str(TOML_ENGINE).unwrap();
    assert_eq!(sweep(&toml.engine, &shipped().engine), 0.0);
    assert_eq!(format!("{toml:?}"), format!("{:?}", shipped()));
}

#[test]
fn an_unknown_toml_key_is_refused() {
    let text = TOML_ENGINE.replace("lock_range = true", "lock_rnage = true");
    let err = fll::from_toml_str(&text).unwrap_err();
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
    match fll::from_fll(&bad_term).unwrap_err() {
        LoadError::Fll { line: l, .. } => assert_eq!(l, line),
        e => panic!("{e}"),
    }
    let bad_rule = text.replace("then alpha is contact", "then alpha is kontakt");
    let line = text
        .lines()
        .position(|l| l.contains("contact\n") || l.ends_with("is contact"))
        .unwrap()
        + 1;
    let err = fll::from_fll(&bad_rule).unwrap_err();
    assert!(
        matches!(err, LoadError::Fll { line: l, .. } if l == line),
        "{err}"
    );
    assert!(err.to_string().contains("kontakt"), "{err}");
    // A term name given twice is found when the engine is built, and named at its own line.
    let twice = text.replace("term: high", "term: low");
    match fll::from_fll(&twice).unwrap_err() {
        LoadError::Fll { line: l, message } => {
            assert_eq!(l, line_of(&text, "term: high"));
            assert!(message.contains("`low` (repeated)"), "{message}");
        }
        e => panic!("{e}"),
    }
}

fn line_of(text: &str, needle: &str) -> usize {
    text.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn and_binds_tighter_than_or_and_parentheses_regroup() {
    let text = "Engine: t\nInputVariable: a\n  range: 0 1\n  term: lo Triangle 0 0 1\n  term: hi Triangle 0 1 1\nInputVariable: b\n  range: 0 1\n  term: lo Triangle 0 0 1\nOutputVariable: y\n  range: 0 1\n  default: 0\n  defuzzifier: Centroid 10\n  term: one Triangle 0 1 1\nRuleBlock: r\n  rule: if a is hi or a is lo and b is lo then y is one\n  rule: if (a is hi or a is lo) and b is lo then y is one with 0.5\n";
    let e = fll::from_fll(text).unwrap().engine;
    let mut t = Trace::default();
    e.trace(&[0.8, 0.0], &mut t).unwrap();
    // Rule 1: max(0.8, min(0.2, 1)) = 0.8; rule 2: 0.5 min(max(0.8, 0.2), 1) = 0.4.
    assert!((t.activation[0][0] - 0.8).abs() < 1e-15);
    e.trace(&[0.8, 1.0], &mut t).unwrap();
    // Rule 1: max(0.8, min(0.2, 0)) = 0.8; rule 2: 0.5 min(0.8, 0) = 0.
    assert!((t.activation[0][0] - 0.8).abs() < 1e-15);
    // Regrouped, rule 2 alone: at b = 0.5 it is 0.5 min(max(0.8, 0.2), 0.5) = 0.25, while the
    // ungrouped `a is hi or (a is lo and b is lo)` would give 0.5 max(0.8, 0.2) = 0.4.
    let grouped = text.replace(
        "  rule: if a is hi or a is lo and b is lo then y is one\n",
        "",
    );
    let e = fll::from_fll(&grouped).unwrap().engine;
    e.trace(&[0.8, 0.5], &mut t).unwrap();
    assert!(
        (t.activation[0][0] - 0.25).abs() < 1e-15,
        "{}",
        t.activation[0][0]
    );
}

#[test]
fn malformed_rules_are_refused_with_their_reason() {
    let text = std::fs::read_to_string(FLL).unwrap();
    let rule = "rule: if force is low then alpha is motion";
    for (bad, reason) in [
        (
            "rule: force is low then alpha is motion",
            "must start with `if`",
        ),
        ("rule: if force is low alpha is motion", "missing `then`"),
        (
            "rule: if (force is low then alpha is motion",
            "unbalanced `(`",
        ),
        (
            "rule: if force is low) then alpha is motion",
            "unbalanced `)`",
        ),
        (
            "rule: if force is very low then alpha is motion",
            "hedge `very`",
        ),
        (
            "rule: if force is low and then alpha is motion",
            "incomplete antecedent",
        ),
        (
            "rule: if speed is low then alpha is motion",
            "unknown input variable `speed`",
        ),
        (
            "rule: if force is low then alpha is motion with 2",
            "weight `2`",
        ),
        (
            "rule: if force is low then beta is motion",
            "unknown output variable `beta`",
        ),
    ] {
        assert!(text.contains(rule));
        let err = fll::from_fll(&text.replace(rule, bad)).unwrap_err();
        match &err {
            LoadError::Fll { line, message } => {
                assert_eq!(*line, line_of(&text, rule), "{bad}");
                assert!(message.contains(reason), "{bad}: {message}");
            }
            e => panic!("{e}"),
        }
    }
}
