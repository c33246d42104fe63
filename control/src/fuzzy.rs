//! A small Mamdani fuzzy engine for the switching variable α (Sec. V, eqs. 19-21), with
//! FuzzyLite semantics (reimplemented from its documented behaviour; FuzzyLite is GPL and is not
//! linked).
//!
//! * Terms: `Trapezoid a b c d`, `Triangle a b c`, `Ramp start end` (start > end is a falling
//!   ramp), each with an optional trailing height (default 1).
//! * Input variables with a range and `lock-range` (the input is clamped to the range); output
//!   variables with a range, `lock-range` (the defuzzified value is clamped), a `default` used
//!   when no rule fires, and a Centroid defuzzifier with FuzzyLite's midpoint rule:
//!   `y_i = min + (i + 0.5)(max - min)/N`, `i = 0..N-1`, `out = Σ μ(y_i) y_i / Σ μ(y_i)`.
//! * Conjunction Minimum | AlgebraicProduct, disjunction Maximum | AlgebraicSum, implication
//!   Minimum | AlgebraicProduct, activation General, aggregation Maximum.
//! * Rules `if A is x [and|or B is y ...] then out is z [and out2 is w] [with weight]`, with
//!   parentheses. Decision (FuzzyLite's docs are silent here): `and` binds tighter than `or`.
//!
//! Configured from the FuzzyLite Language subset of `osif_switching.fll` ([`Engine::from_fll`],
//! errors name the line) or from TOML ([`Engine::from_toml_str`], shape in [`EngineConfig`]).
//! [`Engine::osif_force_only`] and [`Engine::osif_two_input`] build the paper's engines
//! (interpretation P1) from the parameters of spec §7.
//!
//! Evaluation ([`Engine::evaluate`], [`Engine::trace`]) is RT-safe: the engine is built at setup
//! and only read; scratch space is fixed-size on the stack (capacities [`MAX_INPUTS`],
//! [`MAX_OUTPUTS`], [`MAX_TERMS`], [`MAX_RULE_DEPTH`], checked at setup); a non-finite input is a
//! typed error; no panic.

use crate::param::{Expected, Field, ParamError, non_negative, ordered, strictly_ordered, within};
use serde::Deserialize;
use std::fmt;

/// Capacity: input variables per engine.
pub const MAX_INPUTS: usize = 8;
/// Capacity: output variables per engine.
pub const MAX_OUTPUTS: usize = 4;
/// Capacity: terms per variable.
pub const MAX_TERMS: usize = 16;
/// Capacity: evaluation stack depth of one rule antecedent.
pub const MAX_RULE_DEPTH: usize = 16;
/// Capacity: centroid resolution (samples per output).
pub const MAX_RESOLUTION: usize = 100_000;

/// Membership-function shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum ShapeKind {
    Trapezoid,
    Triangle,
    Ramp,
}

/// A membership function (FuzzyLite semantics, exact comparisons as in pyfuzzylite 8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// 0 outside [a, d], 1 on [b, c], linear in between.
    Trapezoid { a: f64, b: f64, c: f64, d: f64 },
    /// 0 outside [a, c], 1 at b, linear in between.
    Triangle { a: f64, b: f64, c: f64 },
    /// start < end: 0 at or below start, 1 at or above end; start > end: 1 at or below end, 0 at
    /// or above start. start == end is refused at setup (FuzzyLite gives NaN).
    Ramp { start: f64, end: f64 },
}

impl Shape {
    /// Builds a shape from FuzzyLite parameters (without the height).
    pub fn new(kind: ShapeKind, p: &[f64]) -> Result<Self, String> {
        let need = match kind {
            ShapeKind::Trapezoid => 4,
            ShapeKind::Triangle => 3,
            ShapeKind::Ramp => 2,
        };
        if p.len() != need {
            return Err(format!(
                "{kind:?} takes {need} parameters (+ optional height), got {}",
                p.len()
            ));
        }
        if p.iter().any(|v| v.is_nan()) {
            return Err(format!("{kind:?} parameter is NaN"));
        }
        let shape = match kind {
            ShapeKind::Trapezoid => {
                if !(p[0] <= p[1] && p[1] <= p[2] && p[2] <= p[3]) {
                    return Err(format!("Trapezoid vertices must be ordered: {p:?}"));
                }
                Shape::Trapezoid {
                    a: p[0],
                    b: p[1],
                    c: p[2],
                    d: p[3],
                }
            }
            ShapeKind::Triangle => {
                if !(p[0] <= p[1] && p[1] <= p[2]) {
                    return Err(format!("Triangle vertices must be ordered: {p:?}"));
                }
                Shape::Triangle {
                    a: p[0],
                    b: p[1],
                    c: p[2],
                }
            }
            ShapeKind::Ramp => {
                // Decision: FuzzyLite's membership is NaN for start == end; refuse it at setup.
                if p[0] == p[1] {
                    return Err(format!("Ramp needs start != end, got {} {}", p[0], p[1]));
                }
                Shape::Ramp {
                    start: p[0],
                    end: p[1],
                }
            }
        };
        Ok(shape)
    }

    /// Membership μ(x) ∈ [0, 1] (before the term height). RT-safe.
    #[inline]
    pub fn membership(&self, x: f64) -> f64 {
        match *self {
            Shape::Trapezoid { a, b, c, d } => {
                if x < a || x > d {
                    0.0
                } else if (b <= x && x <= c)
                    || (a == f64::NEG_INFINITY && x < b)
                    || (d == f64::INFINITY && x > c)
                {
                    1.0
                } else if x < b {
                    (x - a) / (b - a)
                } else {
                    (d - x) / (d - c)
                }
            }
            Shape::Triangle { a, b, c } => {
                if x < a || x > c {
                    0.0
                } else if x == b
                    || (a == f64::NEG_INFINITY && x < b)
                    || (c == f64::INFINITY && x > b)
                {
                    1.0
                } else if x < b {
                    (x - a) / (b - a)
                } else {
                    (c - x) / (c - b)
                }
            }
            Shape::Ramp { start, end } => {
                if start < end {
                    if x <= start {
                        0.0
                    } else if x >= end {
                        1.0
                    } else {
                        (x - start) / (end - start)
                    }
                } else if x >= start {
                    0.0
                } else if x <= end {
                    1.0
                } else {
                    (start - x) / (start - end)
                }
            }
        }
    }
}

/// A named term with its height.
#[derive(Debug, Clone, PartialEq)]
pub struct Term {
    pub name: String,
    pub shape: Shape,
    pub height: f64,
}

impl Term {
    /// `height · μ(x)`. RT-safe.
    #[inline]
    pub fn membership(&self, x: f64) -> f64 {
        self.height * self.shape.membership(x)
    }
}

/// T-norms (conjunction, implication).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum TNorm {
    Minimum,
    AlgebraicProduct,
}

impl TNorm {
    #[inline]
    fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            Self::Minimum => a.min(b),
            Self::AlgebraicProduct => a * b,
        }
    }
}

/// S-norms (disjunction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum SNorm {
    Maximum,
    AlgebraicSum,
}

impl SNorm {
    #[inline]
    fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            Self::Maximum => a.max(b),
            Self::AlgebraicSum => a + b - a * b,
        }
    }
}

/// Aggregation of the activated terms of an output (only Maximum: it lets the engine aggregate
/// the activation degree per term, `max_r min(w_r, T(y)) = min(max_r w_r, T(y))`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum Aggregation {
    Maximum,
}

/// An input variable.
#[derive(Debug, Clone, PartialEq)]
pub struct InputVariable {
    pub name: String,
    pub min: f64,
    pub max: f64,
    pub lock_range: bool,
    pub terms: Vec<Term>,
}

/// An output variable with its Centroid defuzzifier.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputVariable {
    pub name: String,
    pub min: f64,
    pub max: f64,
    pub lock_range: bool,
    /// Value when no rule activates (Σμ = 0). NaN (FuzzyLite's `default: nan`) makes
    /// [`Engine::evaluate`] return [`EvalError::NoActivation`].
    pub default: f64,
    /// Centroid resolution N.
    pub resolution: usize,
    pub terms: Vec<Term>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Node {
    Prop { input: u8, term: u8 },
    And,
    Or,
}

/// A compiled rule: the antecedent in postfix order, the consequents and the weight.
#[derive(Debug, Clone, PartialEq)]
pub struct Rule {
    pub text: String,
    postfix: Vec<Node>,
    /// (output index, term index)
    consequents: Vec<(u8, u8)>,
    pub weight: f64,
}

/// A Mamdani engine built at setup and only read by [`Engine::evaluate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Engine {
    pub name: String,
    pub inputs: Vec<InputVariable>,
    pub outputs: Vec<OutputVariable>,
    pub rules: Vec<Rule>,
    pub conjunction: TNorm,
    pub disjunction: SNorm,
    pub implication: TNorm,
    pub aggregation: Aggregation,
}

/// Why an engine could not be built (setup).
#[derive(Debug, Clone, PartialEq)]
pub enum BuildError {
    /// A variable or term name is empty, repeated, or not an identifier.
    BadName(String),
    /// A range is not finite or has min >= max.
    BadRange {
        variable: String,
        min: f64,
        max: f64,
    },
    /// A term's parameters are invalid.
    BadTerm { term: String, reason: String },
    /// A rule does not parse or names an unknown variable/term.
    BadRule { rule: String, reason: String },
    /// A capacity (MAX_*) or resolution bound is exceeded.
    Capacity(String),
    /// Something the engine needs is missing (no input, no output, no rule).
    Missing(String),
}

impl fmt::Display for BuildError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadName(n) => write!(f, "BadName: `{n}`"),
            Self::BadRange { variable, min, max } => {
                write!(f, "BadRange: variable `{variable}` range {min} {max}")
            }
            Self::BadTerm { term, reason } => write!(f, "BadTerm: `{term}`: {reason}"),
            Self::BadRule { rule, reason } => write!(f, "BadRule: `{rule}`: {reason}"),
            Self::Capacity(m) => write!(f, "Capacity: {m}"),
            Self::Missing(m) => write!(f, "Missing: {m}"),
        }
    }
}

impl std::error::Error for BuildError {}

/// Why one evaluation failed (run time; the caller holds its last good output).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EvalError {
    /// `inputs.len()` differs from the number of input variables.
    WrongInputCount { expected: usize, got: usize },
    /// `outputs.len()` differs from the number of output variables.
    WrongOutputCount { expected: usize, got: usize },
    /// Input `index` is NaN or infinite.
    NonFiniteInput { index: usize },
    /// No rule activated output `index` and its default is NaN.
    NoActivation { index: usize },
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::WrongInputCount { expected, got } => {
                write!(f, "WrongInputCount: expected {expected}, got {got}")
            }
            Self::WrongOutputCount { expected, got } => {
                write!(f, "WrongOutputCount: expected {expected}, got {got}")
            }
            Self::NonFiniteInput { index } => write!(f, "NonFiniteInput: input {index}"),
            Self::NoActivation { index } => {
                write!(f, "NoActivation: no rule activated output {index}")
            }
        }
    }
}

impl std::error::Error for EvalError {}

/// Everything one evaluation computed (fixed-size, for telemetry and the golden checks).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trace {
    /// The (clamped, if lock-range) input values.
    pub inputs: [f64; MAX_INPUTS],
    /// `memberships[i][t]`: membership of input i's value in its term t.
    pub memberships: [[f64; MAX_TERMS]; MAX_INPUTS],
    /// `activation[o][t]`: aggregated activation degree of output o's term t.
    pub activation: [[f64; MAX_TERMS]; MAX_OUTPUTS],
    /// Defuzzified outputs (NaN where no rule fired and the default is NaN).
    pub outputs: [f64; MAX_OUTPUTS],
}

/// The last defuzzification of [`Engine::evaluate1_memo`]: the activations it was computed
/// from and its result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CentroidMemo {
    valid: bool,
    activation: [[f64; MAX_TERMS]; MAX_OUTPUTS],
    result: Result<(), EvalError>,
    output: f64,
}

impl Default for CentroidMemo {
    fn default() -> Self {
        Self {
            valid: false,
            activation: [[0.0; MAX_TERMS]; MAX_OUTPUTS],
            result: Ok(()),
            output: f64::NAN,
        }
    }
}

impl Default for Trace {
    fn default() -> Self {
        Self {
            inputs: [0.0; MAX_INPUTS],
            memberships: [[0.0; MAX_TERMS]; MAX_INPUTS],
            activation: [[0.0; MAX_TERMS]; MAX_OUTPUTS],
            outputs: [0.0; MAX_OUTPUTS],
        }
    }
}

// ---------------------------------------------------------------------------------------------
// TOML configuration
// ---------------------------------------------------------------------------------------------

fn one() -> f64 {
    1.0
}
fn nan() -> f64 {
    f64::NAN
}
fn default_resolution() -> usize {
    100
}
fn default_conjunction() -> TNorm {
    TNorm::Minimum
}
fn default_disjunction() -> SNorm {
    SNorm::Maximum
}
fn default_aggregation() -> Aggregation {
    Aggregation::Maximum
}

/// A term in TOML: `{ name = "low", shape = "Trapezoid", params = [0, 0, 4, 10] }`
/// (optional `height = 1.0`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TermConfig {
    pub name: String,
    pub shape: ShapeKind,
    pub params: Vec<f64>,
    #[serde(default = "one")]
    pub height: f64,
}

/// An input variable in TOML.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputConfig {
    pub name: String,
    pub range: [f64; 2],
    #[serde(default)]
    pub lock_range: bool,
    pub terms: Vec<TermConfig>,
}

/// An output variable in TOML (`default = nan` is valid TOML).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    pub name: String,
    pub range: [f64; 2],
    #[serde(default)]
    pub lock_range: bool,
    #[serde(default = "nan")]
    pub default: f64,
    /// Centroid resolution N.
    #[serde(default = "default_resolution")]
    pub resolution: usize,
    pub terms: Vec<TermConfig>,
}

/// The engine in TOML. Example (the paper's force-only engine):
///
/// ```toml
/// name = "osif_switching"
/// conjunction = "Minimum"        # Minimum | AlgebraicProduct
/// disjunction = "Maximum"        # Maximum | AlgebraicSum
/// implication = "Minimum"        # Minimum | AlgebraicProduct
/// aggregation = "Maximum"        # Maximum
/// rules = ["if force is low then alpha is motion", "if force is high then alpha is contact"]
///
/// [[inputs]]
/// name = "force"
/// range = [0.0, 50.0]
/// lock_range = true
/// terms = [
///   { name = "low", shape = "Trapezoid", params = [0.0, 0.0, 4.0, 10.0] },
///   { name = "high", shape = "Trapezoid", params = [4.0, 10.0, 50.0, 50.0] },
/// ]
///
/// [[outputs]]
/// name = "alpha"
/// range = [0.0, 1.0]
/// default = nan
/// resolution = 100
/// terms = [
///   { name = "motion", shape = "Ramp", params = [0.5, 0.2] },
///   { name = "contact", shape = "Ramp", params = [0.5, 0.8] },
/// ]
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EngineConfig {
    #[serde(default)]
    pub name: String,
    #[serde(default = "default_conjunction")]
    pub conjunction: TNorm,
    #[serde(default = "default_disjunction")]
    pub disjunction: SNorm,
    #[serde(default = "default_conjunction")]
    pub implication: TNorm,
    #[serde(default = "default_aggregation")]
    pub aggregation: Aggregation,
    pub inputs: Vec<InputConfig>,
    pub outputs: Vec<OutputConfig>,
    pub rules: Vec<String>,
}

/// Why a TOML or FLL text could not be loaded.
#[derive(Debug, Clone, PartialEq)]
pub enum LoadError {
    /// TOML syntax or shape error (message from the toml crate, with its location).
    Toml(String),
    /// FuzzyLite Language error at a 1-based line.
    Fll { line: usize, message: String },
    /// The configuration parsed but is not a valid engine.
    Build(BuildError),
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Toml(m) => write!(f, "Toml: {m}"),
            Self::Fll { line, message } => write!(f, "Fll: line {line}: {message}"),
            Self::Build(e) => write!(f, "Build: {e}"),
        }
    }
}

impl std::error::Error for LoadError {}

fn check_name(n: &str) -> Result<(), BuildError> {
    let ok = !n.is_empty()
        && n.chars()
            .all(|c| c.is_alphanumeric() || c == '_' || c == '.')
        && !matches!(n, "if" | "is" | "and" | "or" | "then" | "with" | "not");
    if ok {
        Ok(())
    } else {
        Err(BuildError::BadName(n.to_string()))
    }
}

fn build_terms(cfg: &[TermConfig]) -> Result<Vec<Term>, BuildError> {
    if cfg.len() > MAX_TERMS {
        return Err(BuildError::Capacity(format!(
            "{} terms > MAX_TERMS {MAX_TERMS}",
            cfg.len()
        )));
    }
    let mut out: Vec<Term> = Vec::with_capacity(cfg.len());
    for t in cfg {
        check_name(&t.name)?;
        if out.iter().any(|o| o.name == t.name) {
            return Err(BuildError::BadName(format!("{} (repeated)", t.name)));
        }
        let shape = Shape::new(t.shape, &t.params).map_err(|reason| BuildError::BadTerm {
            term: t.name.clone(),
            reason,
        })?;
        if !(t.height.is_finite() && t.height >= 0.0) {
            return Err(BuildError::BadTerm {
                term: t.name.clone(),
                reason: format!("height {} must be finite and >= 0", t.height),
            });
        }
        out.push(Term {
            name: t.name.clone(),
            shape,
            height: t.height,
        });
    }
    Ok(out)
}

fn check_range(variable: &str, r: [f64; 2]) -> Result<(), BuildError> {
    if r[0].is_finite() && r[1].is_finite() && r[0] < r[1] {
        Ok(())
    } else {
        Err(BuildError::BadRange {
            variable: variable.to_string(),
            min: r[0],
            max: r[1],
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Rules
// ---------------------------------------------------------------------------------------------

fn tokenize(text: &str) -> Vec<String> {
    let spaced = text.replace('(', " ( ").replace(')', " ) ");
    spaced.split_whitespace().map(str::to_string).collect()
}

fn compile_rule(
    text: &str,
    inputs: &[InputVariable],
    outputs: &[OutputVariable],
) -> Result<Rule, BuildError> {
    let err = |reason: String| BuildError::BadRule {
        rule: text.to_string(),
        reason,
    };
    let toks = tokenize(text);
    if toks.first().map(String::as_str) != Some("if") {
        return Err(err("must start with `if`".into()));
    }
    let then = toks
        .iter()
        .position(|t| t == "then")
        .ok_or_else(|| err("missing `then`".into()))?;
    // Antecedent: shunting-yard, `and` above `or`.
    let ante = &toks[1..then];
    let mut postfix: Vec<Node> = Vec::new();
    let mut ops: Vec<&str> = Vec::new();
    let mut i = 0;
    let mut expect_operand = true;
    while i < ante.len() {
        let t = ante[i].as_str();
        match t {
            "(" if expect_operand => {
                ops.push("(");
                i += 1;
            }
            ")" if !expect_operand => {
                loop {
                    match ops.pop() {
                        Some("(") => break,
                        Some("and") => postfix.push(Node::And),
                        Some("or") => postfix.push(Node::Or),
                        _ => return Err(err("unbalanced `)`".into())),
                    }
                }
                i += 1;
            }
            "and" | "or" if !expect_operand => {
                while let Some(&top) = ops.last() {
                    let pops = matches!((t, top), ("and", "and") | ("or", "and") | ("or", "or"));
                    if !pops {
                        break;
                    }
                    ops.pop();
                    postfix.push(if top == "and" { Node::And } else { Node::Or });
                }
                ops.push(t);
                expect_operand = true;
                i += 1;
            }
            _ if expect_operand => {
                // `var is term`
                if ante.get(i + 1).map(String::as_str) != Some("is") {
                    return Err(err(format!("expected `<input> is <term>` at `{t}`")));
                }
                let term_name = ante
                    .get(i + 2)
                    .ok_or_else(|| err(format!("missing term after `{t} is`")))?;
                if matches!(
                    term_name.as_str(),
                    "not" | "very" | "somewhat" | "seldom" | "extremely" | "any"
                ) {
                    return Err(err(format!("hedge `{term_name}` is not supported")));
                }
                let vi = inputs
                    .iter()
                    .position(|v| v.name == t)
                    .ok_or_else(|| err(format!("unknown input variable `{t}`")))?;
                let ti = inputs[vi]
                    .terms
                    .iter()
                    .position(|x| &x.name == term_name)
                    .ok_or_else(|| err(format!("unknown term `{term_name}` of `{t}`")))?;
                postfix.push(Node::Prop {
                    input: vi as u8,
                    term: ti as u8,
                });
                expect_operand = false;
                i += 3;
            }
            _ => return Err(err(format!("unexpected `{t}`"))),
        }
    }
    if expect_operand {
        return Err(err("incomplete antecedent".into()));
    }
    while let Some(top) = ops.pop() {
        match top {
            "and" => postfix.push(Node::And),
            "or" => postfix.push(Node::Or),
            _ => return Err(err("unbalanced `(`".into())),
        }
    }
    // Stack depth check.
    let mut depth = 0usize;
    let mut max_depth = 0usize;
    for n in &postfix {
        match n {
            Node::Prop { .. } => depth += 1,
            _ => depth = depth.saturating_sub(1),
        }
        max_depth = max_depth.max(depth);
    }
    if max_depth > MAX_RULE_DEPTH {
        return Err(err(format!("nesting deeper than {MAX_RULE_DEPTH}")));
    }
    // Consequent: `out is term [and out is term]* [with w]`.
    let mut cons = &toks[then + 1..];
    let mut weight = 1.0;
    if let Some(w) = cons.iter().position(|t| t == "with") {
        let wt = cons
            .get(w + 1)
            .ok_or_else(|| err("missing weight after `with`".into()))?;
        weight = wt
            .parse::<f64>()
            .map_err(|_| err(format!("bad weight `{wt}`")))?;
        if !(0.0..=1.0).contains(&weight) || cons.len() != w + 2 {
            return Err(err(format!("weight `{wt}` must be in [0, 1] and last")));
        }
        cons = &cons[..w];
    }
    let mut consequents = Vec::new();
    let mut j = 0;
    while j < cons.len() {
        if j > 0 {
            if cons[j] != "and" {
                return Err(err(format!(
                    "expected `and` in consequent, got `{}`",
                    cons[j]
                )));
            }
            j += 1;
        }
        let (Some(v), Some(is), Some(tn)) = (cons.get(j), cons.get(j + 1), cons.get(j + 2)) else {
            return Err(err("expected `<output> is <term>` after `then`".into()));
        };
        if is != "is" {
            return Err(err(format!("expected `is` after `{v}`")));
        }
        let oi = outputs
            .iter()
            .position(|o| &o.name == v)
            .ok_or_else(|| err(format!("unknown output variable `{v}`")))?;
        let ti = outputs[oi]
            .terms
            .iter()
            .position(|x| &x.name == tn)
            .ok_or_else(|| err(format!("unknown term `{tn}` of `{v}`")))?;
        consequents.push((oi as u8, ti as u8));
        j += 3;
    }
    if consequents.is_empty() {
        return Err(err("empty consequent".into()));
    }
    Ok(Rule {
        text: text.to_string(),
        postfix,
        consequents,
        weight,
    })
}

// ---------------------------------------------------------------------------------------------
// Engine
// ---------------------------------------------------------------------------------------------

/// Which inputs the fuzzy engine sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum FuzzyInputs {
    /// `|f̂|` only (Remark 3; the paper's experiments).
    #[default]
    ForceOnly,
    /// `|f̂|` and `|ẋ|` (eq. 19, rules #1-#4; uses the velocity breakpoints).
    ForceAndVelocity,
}

/// The switching of the task axis, the config's `[controller.switching]`: the paper's fuzzy
/// engine of α, interpretation P1 (eq. 21), and the mode switch's hysteresis and dwell (eq. 20,
/// spec §4 rule 2). Spec §7 defaults.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct SwitchingParams {
    /// Force breakpoint f_l1, N: "low" fully true below f_l2, f_l1 and f_h2 bound the range.
    pub f_l1: f64,
    /// Force breakpoint f_l2, N: "high" starts.
    pub f_l2: f64,
    /// Force breakpoint f_h1, N: "low" ends.
    pub f_h1: f64,
    /// Force breakpoint f_h2, N: "high" fully true above f_h1, up to f_h2.
    pub f_h2: f64,
    /// α_m1: the "motion" output term is fully true below it.
    pub alpha_m1: f64,
    /// α_m2: "motion" is zero above it.
    pub alpha_m2: f64,
    /// α_c1: the "contact" output term is zero below it.
    pub alpha_c1: f64,
    /// α_c2: "contact" is fully true above it.
    pub alpha_c2: f64,
    /// Velocity breakpoint v_l1 of the two-input variant, m/s (chosen by the reference; the
    /// paper gives none).
    pub v_l1: f64,
    /// Velocity breakpoint v_l2, m/s.
    pub v_l2: f64,
    /// Velocity breakpoint v_h1, m/s.
    pub v_h1: f64,
    /// Velocity breakpoint v_h2, m/s.
    pub v_h2: f64,
    /// Centroid defuzzification resolution, samples (the cost per cycle is linear in it).
    pub resolution: usize,
    /// The engine's inputs.
    pub fuzzy_inputs: FuzzyInputs,
    /// On α_min for leaving force mode (spec §4 rule 2), in [0, 1).
    pub hysteresis: f64,
    /// Least time in force mode before it may be left, s (a debounce against estimate noise
    /// near α_min; 0 = off).
    pub min_force_dwell_s: f64,
}

impl Default for SwitchingParams {
    fn default() -> Self {
        Self {
            f_l1: 0.0,
            f_l2: 4.0,
            f_h1: 10.0,
            f_h2: 50.0,
            alpha_m1: 0.2,
            alpha_m2: 0.5,
            alpha_c1: 0.5,
            alpha_c2: 0.8,
            v_l1: 0.0,
            v_l2: 0.001,
            v_h1: 0.003,
            v_h2: 0.1,
            resolution: 100,
            fuzzy_inputs: FuzzyInputs::ForceOnly,
            hysteresis: crate::adapt::ModeSwitch::DEFAULT_HYSTERESIS,
            min_force_dwell_s: 0.05,
        }
    }
}

/// The accepted defuzzification resolutions (the config's; the engine itself takes up to
/// [`MAX_RESOLUTION`]).
pub const RESOLUTION_RANGE: (usize, usize) = (2, 10_000);

impl SwitchingParams {
    /// The breakpoints ordered (`0 <= f_l1 <= f_l2 <= f_h1 <= f_h2`, `f_l1 < f_h2`, the same
    /// for v), the output terms in [0, 1] with `α_m1 < α_m2`, `α_c1 < α_c2`, the resolution in
    /// [`RESOLUTION_RANGE`], the hysteresis in [0, 1), the dwell >= 0 (setup).
    pub fn validate(&self) -> Result<(), ParamError> {
        let f = Field::new;
        non_negative(f("f_l1"), self.f_l1)?;
        ordered((f("f_l1"), self.f_l1), (f("f_l2"), self.f_l2))?;
        ordered((f("f_l2"), self.f_l2), (f("f_h1"), self.f_h1))?;
        ordered((f("f_h1"), self.f_h1), (f("f_h2"), self.f_h2))?;
        if self.f_h2 <= self.f_l1 {
            let expected = Expected::Text("> f-l1 (a force range)");
            return Err(ParamError::number(f("f_h2"), self.f_h2, expected));
        }
        for (name, v) in [
            ("alpha_m1", self.alpha_m1),
            ("alpha_m2", self.alpha_m2),
            ("alpha_c1", self.alpha_c1),
            ("alpha_c2", self.alpha_c2),
        ] {
            within(f(name), v, 0.0, 1.0)?;
        }
        strictly_ordered(
            (f("alpha_m1"), self.alpha_m1),
            (f("alpha_m2"), self.alpha_m2),
        )?;
        strictly_ordered(
            (f("alpha_c1"), self.alpha_c1),
            (f("alpha_c2"), self.alpha_c2),
        )?;
        non_negative(f("v_l1"), self.v_l1)?;
        ordered((f("v_l1"), self.v_l1), (f("v_l2"), self.v_l2))?;
        ordered((f("v_l2"), self.v_l2), (f("v_h1"), self.v_h1))?;
        ordered((f("v_h1"), self.v_h1), (f("v_h2"), self.v_h2))?;
        if self.v_h2 <= self.v_l1 {
            let expected = Expected::Text("> v-l1 (a velocity range)");
            return Err(ParamError::number(f("v_h2"), self.v_h2, expected));
        }
        let (lo, hi) = (RESOLUTION_RANGE.0, RESOLUTION_RANGE.1.min(MAX_RESOLUTION));
        if !(lo..=hi).contains(&self.resolution) {
            let expected = Expected::Integer(lo as u64, hi as u64);
            return Err(ParamError::number(
                f("resolution"),
                self.resolution as f64,
                expected,
            ));
        }
        let h = self.hysteresis;
        if !(h.is_finite() && (0.0..1.0).contains(&h)) {
            let expected = Expected::Text("a number in [0, 1)");
            return Err(ParamError::number(f("hysteresis"), h, expected));
        }
        non_negative(f("min_force_dwell_s"), self.min_force_dwell_s)
    }
}

fn trap(name: &str, p: [f64; 4]) -> TermConfig {
    TermConfig {
        name: name.into(),
        shape: ShapeKind::Trapezoid,
        params: p.to_vec(),
        height: 1.0,
    }
}

fn ramp(name: &str, p: [f64; 2]) -> TermConfig {
    TermConfig {
        name: name.into(),
        shape: ShapeKind::Ramp,
        params: p.to_vec(),
        height: 1.0,
    }
}

impl SwitchingParams {
    fn force_input(&self) -> InputConfig {
        // P1: overlapping trapezoids using all four breakpoints.
        InputConfig {
            name: "force".into(),
            range: [self.f_l1, self.f_h2],
            lock_range: true,
            terms: vec![
                trap("low", [self.f_l1, self.f_l1, self.f_l2, self.f_h1]),
                trap("high", [self.f_l2, self.f_h1, self.f_h2, self.f_h2]),
            ],
        }
    }

    fn alpha_output(&self) -> OutputConfig {
        OutputConfig {
            name: "alpha".into(),
            range: [0.0, 1.0],
            lock_range: false,
            default: f64::NAN,
            resolution: self.resolution,
            terms: vec![
                // motion: 1 below α_m1, 0 above α_m2 (a falling ramp, start > end).
                ramp("motion", [self.alpha_m2, self.alpha_m1]),
                ramp("contact", [self.alpha_c1, self.alpha_c2]),
            ],
        }
    }
}

impl Engine {
    /// Builds and validates an engine (setup).
    pub fn from_config(cfg: &EngineConfig) -> Result<Self, BuildError> {
        if cfg.inputs.is_empty() {
            return Err(BuildError::Missing("no input variable".into()));
        }
        if cfg.outputs.is_empty() {
            return Err(BuildError::Missing("no output variable".into()));
        }
        if cfg.inputs.len() > MAX_INPUTS || cfg.outputs.len() > MAX_OUTPUTS {
            return Err(BuildError::Capacity(format!(
                "{} inputs / {} outputs > {MAX_INPUTS} / {MAX_OUTPUTS}",
                cfg.inputs.len(),
                cfg.outputs.len()
            )));
        }
        let mut inputs: Vec<InputVariable> = Vec::with_capacity(cfg.inputs.len());
        for v in &cfg.inputs {
            check_name(&v.name)?;
            check_range(&v.name, v.range)?;
            if inputs.iter().any(|o| o.name == v.name) {
                return Err(BuildError::BadName(format!("{} (repeated)", v.name)));
            }
            inputs.push(InputVariable {
                name: v.name.clone(),
                min: v.range[0],
                max: v.range[1],
                lock_range: v.lock_range,
                terms: build_terms(&v.terms)?,
            });
        }
        let mut outputs: Vec<OutputVariable> = Vec::with_capacity(cfg.outputs.len());
        for v in &cfg.outputs {
            check_name(&v.name)?;
            check_range(&v.name, v.range)?;
            if outputs.iter().any(|o| o.name == v.name) || inputs.iter().any(|o| o.name == v.name) {
                return Err(BuildError::BadName(format!("{} (repeated)", v.name)));
            }
            if v.resolution == 0 || v.resolution > MAX_RESOLUTION {
                return Err(BuildError::Capacity(format!(
                    "resolution {} not in 1..={MAX_RESOLUTION}",
                    v.resolution
                )));
            }
            if v.default.is_infinite() {
                return Err(BuildError::BadRange {
                    variable: v.name.clone(),
                    min: v.default,
                    max: v.default,
                });
            }
            if v.terms.is_empty() {
                return Err(BuildError::Missing(format!(
                    "output `{}` has no term",
                    v.name
                )));
            }
            outputs.push(OutputVariable {
                name: v.name.clone(),
                min: v.range[0],
                max: v.range[1],
                lock_range: v.lock_range,
                default: v.default,
                resolution: v.resolution,
                terms: build_terms(&v.terms)?,
            });
        }
        if cfg.rules.is_empty() {
            return Err(BuildError::Missing("no rule".into()));
        }
        let rules = cfg
            .rules
            .iter()
            .map(|r| compile_rule(r, &inputs, &outputs))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            name: cfg.name.clone(),
            inputs,
            outputs,
            rules,
            conjunction: cfg.conjunction,
            disjunction: cfg.disjunction,
            implication: cfg.implication,
            aggregation: cfg.aggregation,
        })
    }

    /// Builds an engine from TOML text (shape: [`EngineConfig`]; unknown keys are refused).
    pub fn from_toml_str(text: &str) -> Result<Self, LoadError> {
        let cfg: EngineConfig = toml::from_str(text).map_err(|e| LoadError::Toml(e.to_string()))?;
        Self::from_config(&cfg).map_err(LoadError::Build)
    }

    /// Builds an engine from the FuzzyLite Language subset used by `osif_switching.fll`
    /// (`Engine`, `InputVariable`, `OutputVariable`, `RuleBlock` sections; `description`,
    /// `enabled: true`, `range`, `lock-range`, `term`, `aggregation: Maximum`,
    /// `defuzzifier: Centroid N`, `default`, `lock-previous: false`, `conjunction`,
    /// `disjunction`, `implication`, `activation: General`, `rule`). `#` starts a comment.
    /// Errors name the 1-based line.
    pub fn from_fll(text: &str) -> Result<Self, LoadError> {
        parse_fll(text)
    }

    /// The paper's default engine (spec §4: interpretation P1, force-only rules of Remark 3,
    /// eq. 21): input `force` = |f̂| on [f_l1, f_h2] with lock-range, `low =
    /// Trapezoid(f_l1, f_l1, f_l2, f_h1)`, `high = Trapezoid(f_l2, f_h1, f_h2, f_h2)`; output
    /// `alpha` on [0, 1], `motion = Ramp(α_m2, α_m1)`, `contact = Ramp(α_c1, α_c2)`, Centroid.
    pub fn osif_force_only(p: &SwitchingParams) -> Result<Self, BuildError> {
        Self::from_config(&EngineConfig {
            name: "osif_switching".into(),
            conjunction: TNorm::Minimum,
            disjunction: SNorm::Maximum,
            implication: TNorm::Minimum,
            aggregation: Aggregation::Maximum,
            inputs: vec![p.force_input()],
            outputs: vec![p.alpha_output()],
            rules: vec![
                "if force is low then alpha is motion".into(),
                "if force is high then alpha is contact".into(),
            ],
        })
    }

    /// The two-input engine of eq. (19), rules #1-#4 (inputs `force` = |f̂|, `velocity` = |ẋ|).
    pub fn osif_two_input(p: &SwitchingParams) -> Result<Self, BuildError> {
        let velocity = InputConfig {
            name: "velocity".into(),
            range: [p.v_l1, p.v_h2],
            lock_range: true,
            terms: vec![
                trap("low", [p.v_l1, p.v_l1, p.v_l2, p.v_h1]),
                trap("high", [p.v_l2, p.v_h1, p.v_h2, p.v_h2]),
            ],
        };
        Self::from_config(&EngineConfig {
            name: "osif_switching_2in".into(),
            conjunction: TNorm::Minimum,
            disjunction: SNorm::Maximum,
            implication: TNorm::Minimum,
            aggregation: Aggregation::Maximum,
            inputs: vec![p.force_input(), velocity],
            outputs: vec![p.alpha_output()],
            rules: vec![
                "if force is low and velocity is high then alpha is motion".into(),
                "if force is high and velocity is low then alpha is contact".into(),
                "if force is low and velocity is low then alpha is motion".into(),
                "if force is high and velocity is high then alpha is motion".into(),
            ],
        })
    }

    /// Index of the input variable called `name`.
    pub fn input_index(&self, name: &str) -> Option<usize> {
        self.inputs.iter().position(|v| v.name == name)
    }

    /// Evaluates the engine, keeping every intermediate value in `trace`. RT-safe: no
    /// allocation (fixed-size scratch), no panic; bounded work (rules × depth + outputs ×
    /// resolution × terms).
    pub fn trace(&self, inputs: &[f64], trace: &mut Trace) -> Result<(), EvalError> {
        self.activate(inputs, trace)?;
        self.defuzzify(trace)
    }

    /// Steps 1-2 of [`Engine::trace`]: fuzzification, rule activation and aggregation into
    /// `trace.activation` (the outputs are not written).
    fn activate(&self, inputs: &[f64], trace: &mut Trace) -> Result<(), EvalError> {
        if inputs.len() != self.inputs.len() {
            return Err(EvalError::WrongInputCount {
                expected: self.inputs.len(),
                got: inputs.len(),
            });
        }
        // 1. Fuzzify (lock-range clamps the input to the range).
        for (i, (var, &x)) in self.inputs.iter().zip(inputs).enumerate() {
            if !x.is_finite() {
                return Err(EvalError::NonFiniteInput { index: i });
            }
            let x = if var.lock_range {
                x.clamp(var.min, var.max)
            } else {
                x
            };
            if let (Some(slot), Some(row)) = (trace.inputs.get_mut(i), trace.memberships.get_mut(i))
            {
                *slot = x;
                for (t, term) in var.terms.iter().enumerate() {
                    if let Some(m) = row.get_mut(t) {
                        *m = term.membership(x);
                    }
                }
            }
        }
        // 2. Activation (General) and aggregation (Maximum) of the degree per output term.
        for row in trace.activation.iter_mut() {
            *row = [0.0; MAX_TERMS];
        }
        for rule in &self.rules {
            let mut stack = [0.0_f64; MAX_RULE_DEPTH];
            let mut sp = 0usize;
            for node in &rule.postfix {
                match *node {
                    Node::Prop { input, term } => {
                        let v = trace
                            .memberships
                            .get(input as usize)
                            .and_then(|r| r.get(term as usize))
                            .copied()
                            .unwrap_or(0.0);
                        if let Some(s) = stack.get_mut(sp) {
                            *s = v;
                        }
                        sp += 1;
                    }
                    Node::And | Node::Or => {
                        // Depth >= 2 is guaranteed by compile_rule; stay total anyway.
                        if sp < 2 {
                            continue;
                        }
                        let b = stack.get(sp - 1).copied().unwrap_or(0.0);
                        let a = stack.get(sp - 2).copied().unwrap_or(0.0);
                        let r = if *node == Node::And {
                            self.conjunction.apply(a, b)
                        } else {
                            self.disjunction.apply(a, b)
                        };
                        if let Some(s) = stack.get_mut(sp - 2) {
                            *s = r;
                        }
                        sp -= 1;
                    }
                }
            }
            let degree = rule.weight * stack.first().copied().unwrap_or(0.0);
            for &(o, t) in &rule.consequents {
                if let Some(a) = trace
                    .activation
                    .get_mut(o as usize)
                    .and_then(|r| r.get_mut(t as usize))
                {
                    *a = a.max(degree);
                }
            }
        }
        Ok(())
    }

    /// Step 3 of [`Engine::trace`]: the outputs from `trace.activation` alone.
    fn defuzzify(&self, trace: &mut Trace) -> Result<(), EvalError> {
        // 3. Implication, aggregation and Centroid (midpoint rule), per output.
        let mut no_activation = None;
        for (o, var) in self.outputs.iter().enumerate() {
            let act = trace.activation.get(o).copied().unwrap_or([0.0; MAX_TERMS]);
            let n = var.resolution;
            let dx = (var.max - var.min) / n as f64;
            let mut area = 0.0;
            let mut moment = 0.0;
            // The activated terms, compacted once (most outputs have few).
            let mut active = [(
                0.0_f64,
                Shape::Ramp {
                    start: 0.0,
                    end: 1.0,
                },
                0.0_f64,
            ); MAX_TERMS];
            let mut k = 0usize;
            for (t, term) in var.terms.iter().enumerate() {
                let w = act.get(t).copied().unwrap_or(0.0);
                if w > 0.0
                    && let Some(slot) = active.get_mut(k)
                {
                    *slot = (w, term.shape, term.height);
                    k += 1;
                }
            }
            let active = active.get(..k).unwrap_or(&[]);
            if !active.is_empty() {
                for i in 0..n {
                    let y = var.min + (i as f64 + 0.5) * dx;
                    let mut mu = 0.0_f64;
                    for &(w, shape, height) in active {
                        mu = mu.max(self.implication.apply(w, height * shape.membership(y)));
                    }
                    area += mu;
                    moment += mu * y;
                }
            }
            let mut value = if area > 0.0 {
                moment / area
            } else {
                if var.default.is_nan() && no_activation.is_none() {
                    no_activation = Some(o);
                }
                var.default
            };
            if var.lock_range && value.is_finite() {
                value = value.clamp(var.min, var.max);
            }
            if let Some(slot) = trace.outputs.get_mut(o) {
                *slot = value;
            }
        }
        match no_activation {
            Some(index) => Err(EvalError::NoActivation { index }),
            None => Ok(()),
        }
    }

    /// Evaluates all outputs into `outputs` (length = number of output variables). RT-safe.
    pub fn evaluate(&self, inputs: &[f64], outputs: &mut [f64]) -> Result<(), EvalError> {
        if outputs.len() != self.outputs.len() {
            return Err(EvalError::WrongOutputCount {
                expected: self.outputs.len(),
                got: outputs.len(),
            });
        }
        let mut trace = Trace::default();
        let r = self.trace(inputs, &mut trace);
        for (o, v) in outputs.iter_mut().zip(trace.outputs.iter()) {
            *o = *v;
        }
        r
    }

    /// Evaluates and returns the first output (α for the OSIF engines). RT-safe.
    pub fn evaluate1(&self, inputs: &[f64]) -> Result<f64, EvalError> {
        let mut trace = Trace::default();
        self.trace(inputs, &mut trace)?;
        Ok(trace.outputs.first().copied().unwrap_or(f64::NAN))
    }

    /// [`Engine::evaluate1`] with a memo of the last defuzzification. The outputs are a pure
    /// function of the rule activations, and the centroid over `resolution` samples is most of
    /// the cost; the activations sit on a plateau (all 0 or 1) in free space and in steady
    /// contact, so when they equal the memo's bit for bit the memo's result is returned, which
    /// is exactly what the full evaluation would give. `memo` must only ever be used with
    /// this engine. RT-safe.
    pub fn evaluate1_memo(
        &self,
        inputs: &[f64],
        memo: &mut CentroidMemo,
    ) -> Result<f64, EvalError> {
        let mut trace = Trace::default();
        self.activate(inputs, &mut trace)?;
        let same = memo.valid
            && memo
                .activation
                .iter()
                .flatten()
                .zip(trace.activation.iter().flatten())
                .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same {
            memo.result = self.defuzzify(&mut trace);
            memo.activation = trace.activation;
            memo.output = trace.outputs.first().copied().unwrap_or(f64::NAN);
            memo.valid = true;
        }
        memo.result.map(|()| memo.output)
    }
}

// ---------------------------------------------------------------------------------------------
// FuzzyLite Language
// ---------------------------------------------------------------------------------------------

#[derive(Clone, Copy, PartialEq)]
enum Section {
    None,
    Engine,
    Input,
    Output,
    Rules,
}

fn parse_fll(text: &str) -> Result<Engine, LoadError> {
    let fail = |line: usize, message: String| LoadError::Fll { line, message };
    let mut cfg = EngineConfig {
        name: String::new(),
        conjunction: TNorm::Minimum,
        disjunction: SNorm::Maximum,
        implication: TNorm::Minimum,
        aggregation: Aggregation::Maximum,
        inputs: Vec::new(),
        outputs: Vec::new(),
        rules: Vec::new(),
    };
    let mut rule_lines = Vec::new();
    let mut term_lines: Vec<(usize, bool, usize, usize)> = Vec::new(); // line, output?, var, term
    let mut section = Section::None;
    for (idx, raw) in text.lines().enumerate() {
        let ln = idx + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let (key, value) = match line.split_once(':') {
            Some((k, v)) => (k.trim(), v.trim()),
            None => return Err(fail(ln, format!("expected `key: value`, got `{line}`"))),
        };
        match key {
            "Engine" => {
                section = Section::Engine;
                cfg.name = value.to_string();
                continue;
            }
            "InputVariable" | "OutputVariable" => {
                check_name(value).map_err(|e| fail(ln, e.to_string()))?;
                if key == "InputVariable" {
                    section = Section::Input;
                    cfg.inputs.push(InputConfig {
                        name: value.into(),
                        range: [f64::NAN, f64::NAN],
                        lock_range: false,
                        terms: Vec::new(),
                    });
                } else {
                    section = Section::Output;
                    cfg.outputs.push(OutputConfig {
                        name: value.into(),
                        range: [f64::NAN, f64::NAN],
                        lock_range: false,
                        default: f64::NAN,
                        resolution: IntegralDefault::RESOLUTION,
                        terms: Vec::new(),
                    });
                }
                continue;
            }
            "RuleBlock" => {
                section = Section::Rules;
                continue;
            }
            _ => {}
        }
        let bool_value = || match value {
            "true" => Ok(true),
            "false" => Ok(false),
            _ => Err(fail(
                ln,
                format!("`{key}` expects true|false, got `{value}`"),
            )),
        };
        let num = |s: &str| -> Result<f64, LoadError> {
            match s {
                "nan" | "NaN" => Ok(f64::NAN),
                "inf" | "+inf" => Ok(f64::INFINITY),
                "-inf" => Ok(f64::NEG_INFINITY),
                _ => s
                    .parse::<f64>()
                    .map_err(|_| fail(ln, format!("`{s}` is not a number"))),
            }
        };
        match (section, key) {
            (_, "description") => {}
            (Section::Input | Section::Output | Section::Rules, "enabled") => {
                if !bool_value()? {
                    return Err(fail(ln, "disabled blocks are not supported".into()));
                }
            }
            (Section::Input | Section::Output, "range") => {
                let parts: Vec<&str> = value.split_whitespace().collect();
                if parts.len() != 2 {
                    return Err(fail(
                        ln,
                        format!("`range` expects 2 numbers, got `{value}`"),
                    ));
                }
                let r = [num(parts[0])?, num(parts[1])?];
                check_range("range", r).map_err(|e| fail(ln, e.to_string()))?;
                if section == Section::Input {
                    if let Some(v) = cfg.inputs.last_mut() {
                        v.range = r;
                    }
                } else if let Some(v) = cfg.outputs.last_mut() {
                    v.range = r;
                }
            }
            (Section::Input | Section::Output, "lock-range") => {
                let b = bool_value()?;
                if section == Section::Input {
                    if let Some(v) = cfg.inputs.last_mut() {
                        v.lock_range = b;
                    }
                } else if let Some(v) = cfg.outputs.last_mut() {
                    v.lock_range = b;
                }
            }
            (Section::Input | Section::Output, "term") => {
                let parts: Vec<&str> = value.split_whitespace().collect();
                if parts.len() < 2 {
                    return Err(fail(
                        ln,
                        format!("`term` expects `name Shape params`: `{value}`"),
                    ));
                }
                let shape = match parts[1] {
                    "Trapezoid" => ShapeKind::Trapezoid,
                    "Triangle" => ShapeKind::Triangle,
                    "Ramp" => ShapeKind::Ramp,
                    other => {
                        return Err(fail(ln, format!("term shape `{other}` is not supported")));
                    }
                };
                let mut params = parts[2..]
                    .iter()
                    .map(|s| num(s))
                    .collect::<Result<Vec<_>, _>>()?;
                let need = match shape {
                    ShapeKind::Trapezoid => 4,
                    ShapeKind::Triangle => 3,
                    ShapeKind::Ramp => 2,
                };
                let height = if params.len() == need + 1 {
                    params.pop().unwrap_or(1.0)
                } else {
                    1.0
                };
                Shape::new(shape, &params).map_err(|m| fail(ln, m))?;
                let term = TermConfig {
                    name: parts[0].into(),
                    shape,
                    params,
                    height,
                };
                build_terms(std::slice::from_ref(&term)).map_err(|e| fail(ln, e.to_string()))?;
                if section == Section::Input {
                    let vi = cfg.inputs.len().saturating_sub(1);
                    if let Some(v) = cfg.inputs.last_mut() {
                        term_lines.push((ln, false, vi, v.terms.len()));
                        v.terms.push(term);
                    }
                } else {
                    let vi = cfg.outputs.len().saturating_sub(1);
                    if let Some(v) = cfg.outputs.last_mut() {
                        term_lines.push((ln, true, vi, v.terms.len()));
                        v.terms.push(term);
                    }
                }
            }
            (Section::Output, "aggregation") => {
                if value != "Maximum" {
                    return Err(fail(ln, format!("aggregation `{value}` is not supported")));
                }
            }
            (Section::Output, "defuzzifier") => {
                let parts: Vec<&str> = value.split_whitespace().collect();
                if parts.first() != Some(&"Centroid") {
                    return Err(fail(ln, format!("defuzzifier `{value}` is not supported")));
                }
                let res = match parts.get(1) {
                    Some(r) => r
                        .parse::<usize>()
                        .map_err(|_| fail(ln, format!("bad resolution `{r}`")))?,
                    None => IntegralDefault::RESOLUTION,
                };
                if let Some(v) = cfg.outputs.last_mut() {
                    v.resolution = res;
                }
            }
            (Section::Output, "default") => {
                let d = num(value)?;
                if let Some(v) = cfg.outputs.last_mut() {
                    v.default = d;
                }
            }
            (Section::Output, "lock-previous") => {
                if bool_value()? {
                    return Err(fail(ln, "lock-previous: true is not supported".into()));
                }
            }
            (Section::Rules, "conjunction") => {
                cfg.conjunction = match value {
                    "Minimum" => TNorm::Minimum,
                    "AlgebraicProduct" => TNorm::AlgebraicProduct,
                    _ => return Err(fail(ln, format!("conjunction `{value}` is not supported"))),
                }
            }
            (Section::Rules, "disjunction") => {
                cfg.disjunction = match value {
                    "Maximum" => SNorm::Maximum,
                    "AlgebraicSum" => SNorm::AlgebraicSum,
                    _ => return Err(fail(ln, format!("disjunction `{value}` is not supported"))),
                }
            }
            (Section::Rules, "implication") => {
                cfg.implication = match value {
                    "Minimum" => TNorm::Minimum,
                    "AlgebraicProduct" => TNorm::AlgebraicProduct,
                    _ => return Err(fail(ln, format!("implication `{value}` is not supported"))),
                }
            }
            (Section::Rules, "activation") => {
                if value != "General" {
                    return Err(fail(ln, format!("activation `{value}` is not supported")));
                }
            }
            (Section::Rules, "rule") => {
                rule_lines.push(ln);
                cfg.rules.push(value.to_string());
            }
            _ => return Err(fail(ln, format!("unexpected key `{key}` here"))),
        }
    }
    // Rule and term errors name their own line; the rest names the last line.
    let last = text.lines().count().max(1);
    match Engine::from_config(&cfg) {
        Ok(e) => Ok(e),
        Err(BuildError::BadRule { rule, reason }) => {
            let line = cfg
                .rules
                .iter()
                .position(|r| *r == rule)
                .and_then(|i| rule_lines.get(i).copied())
                .unwrap_or(last);
            Err(fail(line, format!("rule `{rule}`: {reason}")))
        }
        Err(e) => {
            let line = match &e {
                BuildError::BadName(n) | BuildError::BadTerm { term: n, .. } => term_lines
                    .iter()
                    .find(|(_, out, v, t)| {
                        let name = if *out {
                            cfg.outputs.get(*v).and_then(|x| x.terms.get(*t))
                        } else {
                            cfg.inputs.get(*v).and_then(|x| x.terms.get(*t))
                        };
                        name.is_some_and(|x| n.starts_with(x.name.as_str()))
                    })
                    .map(|x| x.0)
                    .unwrap_or(last),
                _ => last,
            };
            Err(fail(line, e.to_string()))
        }
    }
}

/// FuzzyLite's default integral resolution when `defuzzifier: Centroid` gives none.
struct IntegralDefault;
impl IntegralDefault {
    const RESOLUTION: usize = 1000;
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn the_force_only_engine_gives_the_documented_plateaus() {
        let e = Engine::osif_force_only(&SwitchingParams::default()).unwrap();
        let lo = e.evaluate1(&[0.0]).unwrap();
        let hi = e.evaluate1(&[60.0]).unwrap();
        assert!((lo - 0.185738095238095).abs() < 1e-12, "{lo}");
        assert!((hi - 0.814261904761905).abs() < 1e-12, "{hi}");
    }

    /// The memo gives bit for bit what the full evaluation gives, on plateaus (memo hits),
    /// on ramps (misses), after jumps back to a memoised plateau, and for the two-input engine.
    #[test]
    fn the_memoised_evaluation_is_bit_identical() {
        let p = SwitchingParams::default();
        for two in [false, true] {
            let e = if two {
                Engine::osif_two_input(&p).unwrap()
            } else {
                Engine::osif_force_only(&p).unwrap()
            };
            let mut memo = CentroidMemo::default();
            let mut hits = 0;
            for k in 0..4000 {
                let f = match k % 1000 {
                    k if k < 300 => 0.0,
                    k if k < 600 => (k - 300) as f64 * 0.2,
                    k if k < 900 => 60.0,
                    k => (k % 7) as f64 * 3.1,
                };
                let x = [f, 0.01 * (k % 13) as f64];
                let x = if two { &x[..] } else { &x[..1] };
                let before = memo;
                let got = e.evaluate1_memo(x, &mut memo).unwrap();
                hits += usize::from(before.valid && before.activation == memo.activation);
                assert_eq!(got.to_bits(), e.evaluate1(x).unwrap().to_bits(), "f = {f}");
            }
            assert!(hits > 1000, "only {hits} memo hits");
        }
    }

    #[test]
    fn a_nan_input_is_a_typed_error() {
        let e = Engine::osif_force_only(&SwitchingParams::default()).unwrap();
        assert_eq!(
            e.evaluate1(&[f64::NAN]),
            Err(EvalError::NonFiniteInput { index: 0 })
        );
    }

    #[test]
    fn and_binds_tighter_than_or_and_parentheses_regroup() {
        let text = "Engine: t\nInputVariable: a\n  range: 0 1\n  term: lo Triangle 0 0 1\n  term: hi Triangle 0 1 1\nInputVariable: b\n  range: 0 1\n  term: lo Triangle 0 0 1\nOutputVariable: y\n  range: 0 1\n  default: 0\n  defuzzifier: Centroid 10\n  term: one Triangle 0 1 1\nRuleBlock: r\n  rule: if a is hi or a is lo and b is lo then y is one\n  rule: if (a is hi or a is lo) and b is lo then y is one with 0.5\n";
        let e = Engine::from_fll(text).unwrap();
        let mut t = Trace::default();
        e.trace(&[0.8, 0.0], &mut t).unwrap();
        // Rule 1: max(0.8, min(0.2, 1)) = 0.8; rule 2: 0.5 min(max(0.8, 0.2), 1) = 0.4.
        assert!((t.activation[0][0] - 0.8).abs() < 1e-15);
        e.trace(&[0.8, 1.0], &mut t).unwrap();
        assert!((t.activation[0][0] - 0.8).abs() < 1e-15);
    }

    #[test]
    fn a_falling_ramp_is_one_below_its_end() {
        let r = Shape::new(ShapeKind::Ramp, &[0.5, 0.2]).unwrap();
        assert_eq!(r.membership(0.1), 1.0);
        assert_eq!(r.membership(0.6), 0.0);
        assert!((r.membership(0.35) - 0.5).abs() < 1e-15);
    }
}
