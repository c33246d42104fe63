//! Text forms of osif-control's fuzzy engines, for the check tools and their tests: the
//! FuzzyLite Language subset of `osif_switching.fll` ([`from_fll`], errors name the line) and
//! TOML ([`from_toml_str`], shape in [`EngineConfig`]).
//!
//! Both read into an [`EngineConfig`] (variables, terms and rules by name), which
//! [`EngineConfig::build`] checks (names, rule syntax) and turns into an
//! [`osif_control::fuzzy::Engine`] through its [`EngineBuilder`], by index. The names stay
//! here, in [`NamedEngine`], for the golden checks that look memberships up by name.
//!
//! Rules: `if A is x [and|or B is y ...] then out is z [and out2 is w] [with weight]`, with
//! parentheses. Decision (FuzzyLite's docs are silent here): `and` binds tighter than `or`.
//! Hedges (`not`, `very`, ...) are refused.

use osif_control::fuzzy::{
    Aggregation, BuildError, Engine, EngineBuilder, InputVariable, Node, Operators, OutputVariable,
    Rule, SNorm, Shape, ShapeKind, SwitchingParams, TNorm, Term,
};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;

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

/// FuzzyLite's default integral resolution when `defuzzifier: Centroid` gives none.
const FLL_DEFAULT_RESOLUTION: usize = 1000;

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

/// A variable's name and its terms' names, in the engine's index order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VariableNames {
    pub name: String,
    pub terms: Vec<String>,
}

/// An engine with the names its text gave (the engine itself refers to everything by index).
#[derive(Debug, Clone, PartialEq)]
pub struct NamedEngine {
    pub name: String,
    pub engine: Engine,
    pub inputs: Vec<VariableNames>,
    pub outputs: Vec<VariableNames>,
}

impl NamedEngine {
    /// Index of the input variable called `name`.
    pub fn input_index(&self, name: &str) -> Option<usize> {
        self.inputs.iter().position(|v| v.name == name)
    }

    /// [`Engine::osif_force_only`], with the names of `osif_switching.fll`.
    pub fn osif_force_only(p: &SwitchingParams) -> Result<Self, BuildError> {
        Ok(Self::paper(
            "osif_switching",
            Engine::osif_force_only(p)?,
            &["force"],
        ))
    }

    /// [`Engine::osif_two_input`], with the names of the golden file's two-input FLL.
    pub fn osif_two_input(p: &SwitchingParams) -> Result<Self, BuildError> {
        Ok(Self::paper(
            "osif_switching_2in",
            Engine::osif_two_input(p)?,
            &["force", "velocity"],
        ))
    }

    /// Names the paper's engines by the term order their constructors document.
    fn paper(name: &str, engine: Engine, inputs: &[&str]) -> Self {
        let names = |name: &str, terms: &[&str]| VariableNames {
            name: name.into(),
            terms: terms.iter().map(|t| t.to_string()).collect(),
        };
        Self {
            name: name.into(),
            engine,
            inputs: inputs.iter().map(|i| names(i, &["low", "high"])).collect(),
            outputs: vec![names("alpha", &["motion", "contact"])],
        }
    }
}

/// Where in an [`EngineConfig`] a build error is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Place {
    Engine,
    Input(usize),
    Output(usize),
    InputTerm(usize, usize),
    OutputTerm(usize, usize),
    Rule(usize),
}

/// Why an [`EngineConfig`] is not a valid engine.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfigError {
    pub place: Place,
    /// Names what is wrong (the variable, term or rule text) and why.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ConfigError {}

/// Why a TOML or FLL text could not be loaded.
#[derive(Debug, Clone, PartialEq)]
pub enum LoadError {
    /// TOML syntax or shape error (message from the toml crate, with its location).
    Toml(String),
    /// FuzzyLite Language error at a 1-based line.
    Fll { line: usize, message: String },
    /// The configuration parsed but is not a valid engine.
    Build(ConfigError),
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

/// Builds an engine from TOML text (shape: [`EngineConfig`]; unknown keys are refused).
pub fn from_toml_str(text: &str) -> Result<NamedEngine, LoadError> {
    let cfg: EngineConfig = toml::from_str(text).map_err(|e| LoadError::Toml(e.to_string()))?;
    cfg.build().map_err(LoadError::Build)
}

// ---------------------------------------------------------------------------------------------
// Names to indices
// ---------------------------------------------------------------------------------------------

/// A variable or term name: an identifier that is not a rule keyword.
fn check_name(n: &str) -> Result<(), String> {
    let ok = !n.is_empty()
        && n.chars()
            .all(|c| c.is_alphanumeric() || c == '_' || c == '.')
        && !matches!(n, "if" | "is" | "and" | "or" | "then" | "with" | "not");
    if ok {
        Ok(())
    } else {
        Err(format!("BadName: `{n}`"))
    }
}

/// A term as the engine takes it, after checking its name.
fn term(t: &TermConfig) -> Result<Term, String> {
    check_name(&t.name)?;
    let shape = Shape::new(t.shape, &t.params).map_err(|e| format!("term `{}`: {e}", t.name))?;
    Term::new(shape, t.height).map_err(|e| format!("term `{}`: {e}", t.name))
}

/// Checks `terms` (names unique, shapes valid), adds them with `add` and returns their names.
fn add_terms(
    terms: &[TermConfig],
    place: impl Fn(usize) -> Place,
    mut add: impl FnMut(Term) -> Result<usize, BuildError>,
) -> Result<Vec<String>, ConfigError> {
    let mut names: Vec<String> = Vec::with_capacity(terms.len());
    for (i, t) in terms.iter().enumerate() {
        let fail = |message: String| ConfigError {
            place: place(i),
            message,
        };
        if names.contains(&t.name) {
            return Err(fail(format!("BadName: `{}` (repeated)", t.name)));
        }
        let term = term(t).map_err(fail)?;
        add(term).map_err(|e| fail(format!("term `{}`: {e}", t.name)))?;
        names.push(t.name.clone());
    }
    Ok(names)
}

impl EngineConfig {
    /// Checks the names and rules and builds the engine (setup).
    pub fn build(&self) -> Result<NamedEngine, ConfigError> {
        let mut b = EngineBuilder::new(Operators {
            conjunction: self.conjunction,
            disjunction: self.disjunction,
            implication: self.implication,
            aggregation: self.aggregation,
        });
        let mut taken: Vec<&str> = Vec::new();
        let mut inputs = Vec::with_capacity(self.inputs.len());
        for (i, v) in self.inputs.iter().enumerate() {
            inputs.push(self.build_input(&mut b, &mut taken, i, v)?);
        }
        let mut outputs = Vec::with_capacity(self.outputs.len());
        for (i, v) in self.outputs.iter().enumerate() {
            outputs.push(self.build_output(&mut b, &mut taken, i, v)?);
        }
        for (i, text) in self.rules.iter().enumerate() {
            let fail = |reason: String| ConfigError {
                place: Place::Rule(i),
                message: format!("rule `{text}`: {reason}"),
            };
            let rule = compile_rule(text, &inputs, &outputs).map_err(fail)?;
            b.add_rule(rule).map_err(|e| fail(e.to_string()))?;
        }
        let engine = b.build().map_err(|e| ConfigError {
            place: Place::Engine,
            message: e.to_string(),
        })?;
        Ok(NamedEngine {
            name: self.name.clone(),
            engine,
            inputs,
            outputs,
        })
    }

    fn build_input<'a>(
        &self,
        b: &mut EngineBuilder,
        taken: &mut Vec<&'a str>,
        i: usize,
        v: &'a InputConfig,
    ) -> Result<VariableNames, ConfigError> {
        let fail = |message: String| ConfigError {
            place: Place::Input(i),
            message,
        };
        variable_name(taken, &v.name).map_err(fail)?;
        let mut var = InputVariable::new(v.range[0], v.range[1], v.lock_range);
        let terms = add_terms(&v.terms, |t| Place::InputTerm(i, t), |t| var.add_term(t))?;
        b.add_input(var)
            .map_err(|e| fail(format!("input `{}`: {e}", v.name)))?;
        Ok(VariableNames {
            name: v.name.clone(),
            terms,
        })
    }

    fn build_output<'a>(
        &self,
        b: &mut EngineBuilder,
        taken: &mut Vec<&'a str>,
        i: usize,
        v: &'a OutputConfig,
    ) -> Result<VariableNames, ConfigError> {
        let fail = |message: String| ConfigError {
            place: Place::Output(i),
            message,
        };
        variable_name(taken, &v.name).map_err(fail)?;
        let (min, max) = (v.range[0], v.range[1]);
        let mut var = OutputVariable::new(min, max, v.lock_range, v.default, v.resolution);
        let terms = add_terms(&v.terms, |t| Place::OutputTerm(i, t), |t| var.add_term(t))?;
        b.add_output(var)
            .map_err(|e| fail(format!("output `{}`: {e}", v.name)))?;
        Ok(VariableNames {
            name: v.name.clone(),
            terms,
        })
    }
}

/// Checks a variable name and that no other variable (input or output) has it.
fn variable_name<'a>(taken: &mut Vec<&'a str>, name: &'a str) -> Result<(), String> {
    check_name(name)?;
    if taken.contains(&name) {
        return Err(format!("BadName: `{name}` (repeated)"));
    }
    taken.push(name);
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Rules
// ---------------------------------------------------------------------------------------------

fn tokenize(text: &str) -> Vec<String> {
    let spaced = text.replace('(', " ( ").replace(')', " ) ");
    spaced.split_whitespace().map(str::to_string).collect()
}

/// `if <antecedent> then <consequents> [with <weight>]`, names resolved against the variables.
fn compile_rule(
    text: &str,
    inputs: &[VariableNames],
    outputs: &[VariableNames],
) -> Result<Rule, String> {
    let toks = tokenize(text);
    if toks.first().map(String::as_str) != Some("if") {
        return Err("must start with `if`".into());
    }
    let then = toks
        .iter()
        .position(|t| t == "then")
        .ok_or("missing `then`")?;
    let antecedent = antecedent(toks.get(1..then).unwrap_or(&[]), inputs)?;
    let (consequents, weight) = split_weight(toks.get(then + 1..).unwrap_or(&[]))?;
    let consequents = consequents_of(consequents, outputs)?;
    Rule::new(&antecedent, &consequents, weight).map_err(|e| e.to_string())
}

/// The antecedent in postfix order, by shunting-yard with `and` above `or`.
fn antecedent(toks: &[String], inputs: &[VariableNames]) -> Result<Vec<Node>, String> {
    let op = |t: &str| if t == "and" { Node::And } else { Node::Or };
    let mut postfix: Vec<Node> = Vec::new();
    let mut ops: Vec<&str> = Vec::new();
    let mut i = 0;
    let mut expect_operand = true;
    while let Some(t) = toks.get(i).map(String::as_str) {
        match t {
            "(" if expect_operand => ops.push("("),
            ")" if !expect_operand => loop {
                match ops.pop() {
                    Some("(") => break,
                    Some(o @ ("and" | "or")) => postfix.push(op(o)),
                    _ => return Err("unbalanced `)`".into()),
                }
            },
            "and" | "or" if !expect_operand => {
                // Left-associative; `and` binds tighter, so only `or` yields to a pending `and`.
                while let Some(&top) = ops.last() {
                    if !(top == "and" || (t == "or" && top == "or")) {
                        break;
                    }
                    ops.pop();
                    postfix.push(op(top));
                }
                ops.push(t);
                expect_operand = true;
            }
            _ if expect_operand => {
                postfix.push(proposition(toks.get(i..).unwrap_or(&[]), inputs)?);
                expect_operand = false;
                i += 2;
            }
            _ => return Err(format!("unexpected `{t}`")),
        }
        i += 1;
    }
    if expect_operand {
        return Err("incomplete antecedent".into());
    }
    while let Some(top) = ops.pop() {
        match top {
            "and" | "or" => postfix.push(op(top)),
            _ => return Err("unbalanced `(`".into()),
        }
    }
    Ok(postfix)
}

/// `<input> is <term>` at the start of `toks`.
fn proposition(toks: &[String], inputs: &[VariableNames]) -> Result<Node, String> {
    let (Some(var), Some(is), Some(term)) = (toks.first(), toks.get(1), toks.get(2)) else {
        return Err(match toks.first() {
            Some(v) if toks.get(1).is_some_and(|t| t == "is") => {
                format!("missing term after `{v} is`")
            }
            Some(v) => format!("expected `<input> is <term>` at `{v}`"),
            None => "incomplete antecedent".into(),
        });
    };
    if is != "is" {
        return Err(format!("expected `<input> is <term>` at `{var}`"));
    }
    if matches!(
        term.as_str(),
        "not" | "very" | "somewhat" | "seldom" | "extremely" | "any"
    ) {
        return Err(format!("hedge `{term}` is not supported"));
    }
    let (input, term) = lookup(inputs, var, term, "input")?;
    Ok(Node::Is { input, term })
}

/// (variable index, term index) of `var is term`.
fn lookup(
    vars: &[VariableNames],
    var: &str,
    term: &str,
    kind: &str,
) -> Result<(usize, usize), String> {
    let vi = vars
        .iter()
        .position(|v| v.name == var)
        .ok_or_else(|| format!("unknown {kind} variable `{var}`"))?;
    let ti = vars
        .get(vi)
        .and_then(|v| v.terms.iter().position(|t| t == term))
        .ok_or_else(|| format!("unknown term `{term}` of `{var}`"))?;
    Ok((vi, ti))
}

/// Splits a trailing `with <weight>` off the consequent (weight 1 without it).
fn split_weight(cons: &[String]) -> Result<(&[String], f64), String> {
    let Some(w) = cons.iter().position(|t| t == "with") else {
        return Ok((cons, 1.0));
    };
    let wt = cons.get(w + 1).ok_or("missing weight after `with`")?;
    let weight = wt
        .parse::<f64>()
        .map_err(|_| format!("bad weight `{wt}`"))?;
    if !(0.0..=1.0).contains(&weight) || cons.len() != w + 2 {
        return Err(format!("weight `{wt}` must be in [0, 1] and last"));
    }
    Ok((cons.get(..w).unwrap_or(&[]), weight))
}

/// `out is term [and out is term]*`.
fn consequents_of(
    cons: &[String],
    outputs: &[VariableNames],
) -> Result<Vec<(usize, usize)>, String> {
    let mut consequents = Vec::new();
    let mut j = 0;
    while j < cons.len() {
        if j > 0 {
            if cons[j] != "and" {
                return Err(format!("expected `and` in consequent, got `{}`", cons[j]));
            }
            j += 1;
        }
        let (Some(v), Some(is), Some(tn)) = (cons.get(j), cons.get(j + 1), cons.get(j + 2)) else {
            return Err("expected `<output> is <term>` after `then`".into());
        };
        if is != "is" {
            return Err(format!("expected `is` after `{v}`"));
        }
        consequents.push(lookup(outputs, v, tn, "output")?);
        j += 3;
    }
    if consequents.is_empty() {
        return Err("empty consequent".into());
    }
    Ok(consequents)
}

// ---------------------------------------------------------------------------------------------
// FuzzyLite Language
// ---------------------------------------------------------------------------------------------

/// Builds an engine from the FuzzyLite Language subset used by `osif_switching.fll`
/// (`Engine`, `InputVariable`, `OutputVariable`, `RuleBlock` sections; `description`,
/// `enabled: true`, `range`, `lock-range`, `term`, `aggregation: Maximum`,
/// `defuzzifier: Centroid N`, `default`, `lock-previous: false`, `conjunction`,
/// `disjunction`, `implication`, `activation: General`, `rule`). `#` starts a comment.
/// Errors name the 1-based line: of the term, variable or rule at fault, else the last line.
pub fn from_fll(text: &str) -> Result<NamedEngine, LoadError> {
    let mut reader = FllReader::default();
    for (idx, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if !line.is_empty() {
            reader.line_number = idx + 1;
            reader.line(line).map_err(|message| LoadError::Fll {
                line: idx + 1,
                message,
            })?;
        }
    }
    let last = text.lines().count().max(1);
    reader.cfg.build().map_err(|e| LoadError::Fll {
        line: reader.lines.get(&e.place).copied().unwrap_or(last),
        message: e.message,
    })
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
enum Section {
    #[default]
    None,
    Engine,
    Input,
    Output,
    Rules,
}

/// The state of reading an FLL text line by line.
#[derive(Debug)]
struct FllReader {
    cfg: EngineConfig,
    section: Section,
    /// The line being read (1-based), recorded in `lines`.
    line_number: usize,
    /// Where each variable, term and rule was defined, to name the line of a build error.
    lines: BTreeMap<Place, usize>,
}

impl Default for FllReader {
    fn default() -> Self {
        Self {
            cfg: EngineConfig {
                name: String::new(),
                conjunction: TNorm::Minimum,
                disjunction: SNorm::Maximum,
                implication: TNorm::Minimum,
                aggregation: Aggregation::Maximum,
                inputs: Vec::new(),
                outputs: Vec::new(),
                rules: Vec::new(),
            },
            section: Section::None,
            line_number: 1,
            lines: BTreeMap::new(),
        }
    }
}

impl FllReader {
    /// One non-empty line, comment stripped.
    fn line(&mut self, line: &str) -> Result<(), String> {
        let (key, value) = line
            .split_once(':')
            .map(|(k, v)| (k.trim(), v.trim()))
            .ok_or_else(|| format!("expected `key: value`, got `{line}`"))?;
        match (self.section, key) {
            (_, "Engine" | "InputVariable" | "OutputVariable" | "RuleBlock") => {
                self.section_header(key, value)
            }
            (_, "description") => Ok(()),
            (Section::Input | Section::Output | Section::Rules, "enabled") => {
                if parse_bool(key, value)? {
                    Ok(())
                } else {
                    Err("disabled blocks are not supported".into())
                }
            }
            (Section::Input | Section::Output, _) => self.variable_property(key, value),
            (Section::Rules, _) => self.rule_block_property(key, value),
            _ => Err(format!("unexpected key `{key}` here")),
        }
    }

    fn section_header(&mut self, key: &str, value: &str) -> Result<(), String> {
        let ln = self.line_number;
        let cfg = &mut self.cfg;
        match key {
            "Engine" => {
                self.section = Section::Engine;
                cfg.name = value.to_string();
            }
            "InputVariable" => {
                check_name(value)?;
                self.section = Section::Input;
                self.lines.insert(Place::Input(cfg.inputs.len()), ln);
                cfg.inputs.push(InputConfig {
                    name: value.into(),
                    range: [f64::NAN, f64::NAN],
                    lock_range: false,
                    terms: Vec::new(),
                });
            }
            "OutputVariable" => {
                check_name(value)?;
                self.section = Section::Output;
                self.lines.insert(Place::Output(cfg.outputs.len()), ln);
                cfg.outputs.push(OutputConfig {
                    name: value.into(),
                    range: [f64::NAN, f64::NAN],
                    lock_range: false,
                    default: f64::NAN,
                    resolution: FLL_DEFAULT_RESOLUTION,
                    terms: Vec::new(),
                });
            }
            _ => self.section = Section::Rules,
        }
        Ok(())
    }

    /// `range`, `lock-range` and `term` of either kind of variable; the output's own keys.
    fn variable_property(&mut self, key: &str, value: &str) -> Result<(), String> {
        let ln = self.line_number;
        let input = self.section == Section::Input;
        let (range, lock_range, terms, place) = if input {
            let i = self.cfg.inputs.len().saturating_sub(1);
            let v = self.cfg.inputs.last_mut().ok_or("no input variable")?;
            let place = Place::InputTerm(i, v.terms.len());
            (&mut v.range, &mut v.lock_range, &mut v.terms, place)
        } else {
            let i = self.cfg.outputs.len().saturating_sub(1);
            let v = self.cfg.outputs.last_mut().ok_or("no output variable")?;
            let place = Place::OutputTerm(i, v.terms.len());
            (&mut v.range, &mut v.lock_range, &mut v.terms, place)
        };
        match key {
            "range" => *range = parse_range(value)?,
            "lock-range" => *lock_range = parse_bool(key, value)?,
            "term" => {
                terms.push(parse_term(value)?);
                self.lines.insert(place, ln);
            }
            _ if !input => return self.output_property(key, value),
            _ => return Err(format!("unexpected key `{key}` here")),
        }
        Ok(())
    }

    fn output_property(&mut self, key: &str, value: &str) -> Result<(), String> {
        let v = self.cfg.outputs.last_mut().ok_or("no output variable")?;
        match key {
            "aggregation" if value == "Maximum" => {}
            "aggregation" => return Err(format!("aggregation `{value}` is not supported")),
            "defuzzifier" => v.resolution = parse_centroid(value)?,
            "default" => v.default = parse_number(value)?,
            "lock-previous" if parse_bool(key, value)? => {
                return Err("lock-previous: true is not supported".into());
            }
            "lock-previous" => {}
            _ => return Err(format!("unexpected key `{key}` here")),
        }
        Ok(())
    }

    fn rule_block_property(&mut self, key: &str, value: &str) -> Result<(), String> {
        let cfg = &mut self.cfg;
        match key {
            "conjunction" => cfg.conjunction = parse_tnorm(key, value)?,
            "implication" => cfg.implication = parse_tnorm(key, value)?,
            "disjunction" => {
                cfg.disjunction = match value {
                    "Maximum" => SNorm::Maximum,
                    "AlgebraicSum" => SNorm::AlgebraicSum,
                    _ => return Err(format!("disjunction `{value}` is not supported")),
                }
            }
            "activation" if value == "General" => {}
            "activation" => return Err(format!("activation `{value}` is not supported")),
            "rule" => {
                self.lines
                    .insert(Place::Rule(cfg.rules.len()), self.line_number);
                cfg.rules.push(value.to_string());
            }
            _ => return Err(format!("unexpected key `{key}` here")),
        }
        Ok(())
    }
}

fn parse_bool(key: &str, value: &str) -> Result<bool, String> {
    match value {
        "true" => Ok(true),
        "false" => Ok(false),
        _ => Err(format!("`{key}` expects true|false, got `{value}`")),
    }
}

/// A number, with FuzzyLite's spellings of NaN and the infinities.
fn parse_number(s: &str) -> Result<f64, String> {
    match s {
        "nan" | "NaN" => Ok(f64::NAN),
        "inf" | "+inf" => Ok(f64::INFINITY),
        "-inf" => Ok(f64::NEG_INFINITY),
        _ => s
            .parse::<f64>()
            .map_err(|_| format!("`{s}` is not a number")),
    }
}

/// `range: min max` (finite, min < max).
fn parse_range(value: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = value.split_whitespace().collect();
    let [min, max] = parts.as_slice() else {
        return Err(format!("`range` expects 2 numbers, got `{value}`"));
    };
    let r = [parse_number(min)?, parse_number(max)?];
    if r[0].is_finite() && r[1].is_finite() && r[0] < r[1] {
        Ok(r)
    } else {
        Err(format!("BadRange: range {} {}", r[0], r[1]))
    }
}

/// `term: name Shape p1 p2 ... [height]`, checked at once so that the error names this line.
fn parse_term(value: &str) -> Result<TermConfig, String> {
    let parts: Vec<&str> = value.split_whitespace().collect();
    let [name, shape, params @ ..] = parts.as_slice() else {
        return Err(format!("`term` expects `name Shape params`: `{value}`"));
    };
    let shape = match *shape {
        "Trapezoid" => ShapeKind::Trapezoid,
        "Triangle" => ShapeKind::Triangle,
        "Ramp" => ShapeKind::Ramp,
        other => return Err(format!("term shape `{other}` is not supported")),
    };
    let mut params = params
        .iter()
        .map(|s| parse_number(s))
        .collect::<Result<Vec<_>, _>>()?;
    let height = if params.len() == shape.parameters() + 1 {
        params.pop().unwrap_or(1.0)
    } else {
        1.0
    };
    let t = TermConfig {
        name: name.to_string(),
        shape,
        params,
        height,
    };
    term(&t)?;
    Ok(t)
}

/// `defuzzifier: Centroid [resolution]`.
fn parse_centroid(value: &str) -> Result<usize, String> {
    let parts: Vec<&str> = value.split_whitespace().collect();
    if parts.first() != Some(&"Centroid") {
        return Err(format!("defuzzifier `{value}` is not supported"));
    }
    match parts.get(1) {
        Some(r) => r
            .parse::<usize>()
            .map_err(|_| format!("bad resolution `{r}`")),
        None => Ok(FLL_DEFAULT_RESOLUTION),
    }
}

fn parse_tnorm(key: &str, value: &str) -> Result<TNorm, String> {
    match value {
        "Minimum" => Ok(TNorm::Minimum),
        "AlgebraicProduct" => Ok(TNorm::AlgebraicProduct),
        _ => Err(format!("{key} `{value}` is not supported")),
    }
}
