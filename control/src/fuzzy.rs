//! A small Mamdani fuzzy engine for the switching variable α (Sec. V, eqs. 19-21), with
//! FuzzyLite semantics (reimplemented from its documented behaviour; FuzzyLite is GPL and is not
//! linked).
//!
//! * Terms: `Trapezoid a b c d`, `Triangle a b c`, `Ramp start end` (start > end is a falling
//!   ramp), each with a height (FuzzyLite's default 1).
//! * Input variables with a range and `lock_range` (the input is clamped to the range); output
//!   variables with a range, `lock_range` (the defuzzified value is clamped), a `default` used
//!   when no rule fires, and a Centroid defuzzifier with FuzzyLite's midpoint rule:
//!   `y_i = min + (i + 0.5)(max - min)/N`, `i = 0..N-1`, `out = Σ μ(y_i) y_i / Σ μ(y_i)`.
//! * Conjunction Minimum | AlgebraicProduct, disjunction Maximum | AlgebraicSum, implication
//!   Minimum | AlgebraicProduct, activation General, aggregation Maximum.
//! * Rules: an antecedent of propositions `input is term` joined by `and` / `or`, given in
//!   postfix order ([`Node`]), one or more consequents `output is term`, and a weight.
//!
//! The engine holds no names and no heap memory: variables, terms and rules live in fixed
//! tables (capacities [`MAX_INPUTS`], [`MAX_OUTPUTS`], [`MAX_TERMS`], [`MAX_RULES`],
//! [`MAX_RULE_NODES`], [`MAX_CONSEQUENTS`]) and refer to each other by index. It is built with
//! [`EngineBuilder`], which validates every part; [`Engine::osif_force_only`] and
//! [`Engine::osif_two_input`] build the paper's engines (interpretation P1) from the parameters
//! of spec §7. Text forms (the FuzzyLite Language of `osif_switching.fll`, TOML) are read by the
//! check tools (osif-bench `fll`), which resolve names to indices and build through the same
//! [`EngineBuilder`].
//!
//! Evaluation ([`Engine::evaluate`], [`Engine::trace`]) is RT-safe: the engine is built at setup
//! and only read; scratch space is fixed-size on the stack (evaluation stack
//! [`MAX_RULE_DEPTH`], checked at setup); a non-finite input is a typed error; no panic.

// Runs on the RT thread: no heap types, allocating conversions or formatting (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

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
/// Capacity: rules per engine (the paper's engines have 2 and 4; a full 5 × 5 table has 25).
pub const MAX_RULES: usize = 32;
/// Capacity: nodes (propositions and operators) of one rule antecedent, in postfix order.
pub const MAX_RULE_NODES: usize = 32;
/// Capacity: consequents of one rule.
pub const MAX_CONSEQUENTS: usize = 8;

/// Membership-function shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub enum ShapeKind {
    Trapezoid,
    Triangle,
    Ramp,
}

impl ShapeKind {
    /// Number of parameters (without the height).
    pub fn parameters(self) -> usize {
        match self {
            Self::Trapezoid => 4,
            Self::Triangle => 3,
            Self::Ramp => 2,
        }
    }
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
    /// Builds a shape from FuzzyLite parameters (without the height). Setup.
    pub fn new(kind: ShapeKind, p: &[f64]) -> Result<Self, TermError> {
        let need = kind.parameters();
        if p.len() != need {
            return Err(TermError::ParameterCount {
                kind,
                need,
                got: p.len(),
            });
        }
        if p.iter().any(|v| v.is_nan()) {
            return Err(TermError::NanParameter);
        }
        let at = |i: usize| p.get(i).copied().unwrap_or(f64::NAN);
        let shape = match kind {
            ShapeKind::Trapezoid => Shape::Trapezoid {
                a: at(0),
                b: at(1),
                c: at(2),
                d: at(3),
            },
            ShapeKind::Triangle => Shape::Triangle {
                a: at(0),
                b: at(1),
                c: at(2),
            },
            ShapeKind::Ramp => Shape::Ramp {
                start: at(0),
                end: at(1),
            },
        };
        shape.check()?;
        Ok(shape)
    }

    /// A trapezoid `a <= b <= c <= d`. Setup.
    pub fn trapezoid(a: f64, b: f64, c: f64, d: f64) -> Result<Self, TermError> {
        Self::new(ShapeKind::Trapezoid, &[a, b, c, d])
    }

    /// A ramp from `start` to `end` (falling when start > end). Setup.
    pub fn ramp(start: f64, end: f64) -> Result<Self, TermError> {
        Self::new(ShapeKind::Ramp, &[start, end])
    }

    fn check(&self) -> Result<(), TermError> {
        let ok = match *self {
            Shape::Trapezoid { a, b, c, d } => a <= b && b <= c && c <= d,
            Shape::Triangle { a, b, c } => a <= b && b <= c,
            // Decision: FuzzyLite's membership is NaN for start == end; refuse it at setup.
            Shape::Ramp { start, end } => {
                if start == end {
                    return Err(TermError::FlatRamp);
                }
                !(start.is_nan() || end.is_nan())
            }
        };
        if ok {
            Ok(())
        } else {
            Err(TermError::Unordered)
        }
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

/// A validated shape with its height (the term's name, if any, is the loader's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Term {
    shape: Shape,
    height: f64,
}

impl Term {
    /// A term of `shape` (checked again here: its fields are public) scaled by `height`
    /// (finite, >= 0). Setup.
    pub fn new(shape: Shape, height: f64) -> Result<Self, TermError> {
        shape.check()?;
        if !(height.is_finite() && height >= 0.0) {
            return Err(TermError::BadHeight(height));
        }
        Ok(Self { shape, height })
    }

    pub fn shape(&self) -> Shape {
        self.shape
    }

    pub fn height(&self) -> f64 {
        self.height
    }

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

/// The operators an engine evaluates with. `Default` is FuzzyLite's and the paper's:
/// Minimum, Maximum, Minimum, Maximum.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Operators {
    pub conjunction: TNorm,
    pub disjunction: SNorm,
    pub implication: TNorm,
    pub aggregation: Aggregation,
}

impl Default for Operators {
    fn default() -> Self {
        Self {
            conjunction: TNorm::Minimum,
            disjunction: SNorm::Maximum,
            implication: TNorm::Minimum,
            aggregation: Aggregation::Maximum,
        }
    }
}

/// Up to `N` values stored in place: the engine's variable, term and rule tables. Slots past
/// `len` hold the blank value the table was made with and are never read.
#[derive(Clone, Copy)]
struct Table<T: Copy, const N: usize> {
    items: [T; N],
    len: usize,
}

impl<T: Copy, const N: usize> Table<T, N> {
    const fn new(blank: T) -> Self {
        Self {
            items: [blank; N],
            len: 0,
        }
    }

    /// Appends `v` and returns its index, or `None` when full.
    fn push(&mut self, v: T) -> Option<usize> {
        let slot = self.items.get_mut(self.len)?;
        *slot = v;
        self.len += 1;
        Some(self.len - 1)
    }

    fn as_slice(&self) -> &[T] {
        self.items.get(..self.len).unwrap_or(&[])
    }
}

impl<T: Copy + fmt::Debug, const N: usize> fmt::Debug for Table<T, N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(self.as_slice()).finish()
    }
}

impl<T: Copy + PartialEq, const N: usize> PartialEq for Table<T, N> {
    fn eq(&self, other: &Self) -> bool {
        self.as_slice() == other.as_slice()
    }
}

const BLANK_TERM: Term = Term {
    shape: Shape::Ramp {
        start: 0.0,
        end: 1.0,
    },
    height: 0.0,
};

/// An input variable: its range and terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputVariable {
    pub min: f64,
    pub max: f64,
    /// The input is clamped to [min, max] before fuzzification.
    pub lock_range: bool,
    terms: Table<Term, MAX_TERMS>,
}

impl InputVariable {
    /// A variable on [min, max] with no term yet (the range is checked when it is added to an
    /// engine). Setup.
    pub const fn new(min: f64, max: f64, lock_range: bool) -> Self {
        Self {
            min,
            max,
            lock_range,
            terms: Table::new(BLANK_TERM),
        }
    }

    /// Appends a term and returns its index. Setup.
    pub fn add_term(&mut self, term: Term) -> Result<usize, BuildError> {
        self.terms
            .push(term)
            .ok_or(BuildError::Capacity(Capacity::Terms))
    }

    pub fn terms(&self) -> &[Term] {
        self.terms.as_slice()
    }
}

/// An output variable with its Centroid defuzzifier.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputVariable {
    pub min: f64,
    pub max: f64,
    /// The defuzzified value is clamped to [min, max].
    pub lock_range: bool,
    /// Value when no rule activates (Σμ = 0). NaN (FuzzyLite's `default: nan`) makes
    /// [`Engine::evaluate`] return [`EvalError::NoActivation`].
    pub default: f64,
    /// Centroid resolution N (1..=[`MAX_RESOLUTION`]).
    pub resolution: usize,
    terms: Table<Term, MAX_TERMS>,
}

impl OutputVariable {
    /// A variable on [min, max] with no term yet (checked when it is added to an engine).
    /// Setup.
    pub const fn new(
        min: f64,
        max: f64,
        lock_range: bool,
        default: f64,
        resolution: usize,
    ) -> Self {
        Self {
            min,
            max,
            lock_range,
            default,
            resolution,
            terms: Table::new(BLANK_TERM),
        }
    }

    /// Appends a term and returns its index. Setup.
    pub fn add_term(&mut self, term: Term) -> Result<usize, BuildError> {
        self.terms
            .push(term)
            .ok_or(BuildError::Capacity(Capacity::Terms))
    }

    pub fn terms(&self) -> &[Term] {
        self.terms.as_slice()
    }
}

/// One node of a rule antecedent in postfix order: `a is x and (b is y or b is z)` is
/// `[Is(a, x), Is(b, y), Is(b, z), Or, And]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Node {
    /// Input `input` is its term `term` (indices into the engine).
    Is { input: usize, term: usize },
    /// The conjunction of the two values below.
    And,
    /// The disjunction of the two values below.
    Or,
}

/// [`Node`] as the engine stores it (every index is below 256: the capacities are).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Op {
    Prop { input: u8, term: u8 },
    And,
    Or,
}

/// A rule: the antecedent in postfix order, the consequents (output index, term index) and the
/// weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rule {
    postfix: Table<Op, MAX_RULE_NODES>,
    consequents: Table<(u8, u8), MAX_CONSEQUENTS>,
    weight: f64,
}

impl Rule {
    /// Checks the antecedent's shape (every operator has two operands, one value is left, the
    /// stack stays within [`MAX_RULE_DEPTH`]), the consequents and the weight (in [0, 1]); the
    /// indices are checked against the engine by [`EngineBuilder::add_rule`]. Setup.
    pub fn new(
        antecedent: &[Node],
        consequents: &[(usize, usize)],
        weight: f64,
    ) -> Result<Self, BuildError> {
        if !(0.0..=1.0).contains(&weight) {
            return Err(BuildError::BadWeight(weight));
        }
        let mut rule = Self {
            postfix: Table::new(Op::And),
            consequents: Table::new((0, 0)),
            weight,
        };
        let mut depth = 0usize;
        for node in antecedent {
            let op = match *node {
                Node::Is { input, term } => {
                    depth += 1;
                    let bad = BuildError::UnknownInputTerm { input, term };
                    Op::Prop {
                        input: u8::try_from(input).map_err(|_| bad)?,
                        term: u8::try_from(term).map_err(|_| bad)?,
                    }
                }
                Node::And | Node::Or if depth < 2 => return Err(BuildError::BadAntecedent),
                Node::And | Node::Or => {
                    depth -= 1;
                    if *node == Node::And { Op::And } else { Op::Or }
                }
            };
            if depth > MAX_RULE_DEPTH {
                return Err(BuildError::Capacity(Capacity::RuleDepth));
            }
            rule.postfix
                .push(op)
                .ok_or(BuildError::Capacity(Capacity::RuleNodes))?;
        }
        if depth != 1 {
            return Err(BuildError::BadAntecedent);
        }
        if consequents.is_empty() {
            return Err(BuildError::Missing(Missing::Consequent));
        }
        for &(output, term) in consequents {
            let bad = BuildError::UnknownOutputTerm { output, term };
            let c = (
                u8::try_from(output).map_err(|_| bad)?,
                u8::try_from(term).map_err(|_| bad)?,
            );
            rule.consequents
                .push(c)
                .ok_or(BuildError::Capacity(Capacity::Consequents))?;
        }
        Ok(rule)
    }

    pub fn weight(&self) -> f64 {
        self.weight
    }
}

/// A Mamdani engine built at setup by [`EngineBuilder`] and only read by [`Engine::evaluate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Engine {
    operators: Operators,
    inputs: Table<InputVariable, MAX_INPUTS>,
    outputs: Table<OutputVariable, MAX_OUTPUTS>,
    rules: Table<Rule, MAX_RULES>,
}

/// Builds an [`Engine`] part by part, validating each (setup; no allocation): variables first,
/// then the rules that refer to them by the indices the `add_*` calls returned.
#[derive(Debug, Clone)]
pub struct EngineBuilder {
    engine: Engine,
}

impl EngineBuilder {
    pub fn new(operators: Operators) -> Self {
        let blank_rule = Rule {
            postfix: Table::new(Op::And),
            consequents: Table::new((0, 0)),
            weight: 0.0,
        };
        Self {
            engine: Engine {
                operators,
                inputs: Table::new(InputVariable::new(0.0, 1.0, false)),
                outputs: Table::new(OutputVariable::new(0.0, 1.0, false, 0.0, 1)),
                rules: Table::new(blank_rule),
            },
        }
    }

    /// Adds an input variable (range finite with min < max) and returns its index.
    pub fn add_input(&mut self, v: InputVariable) -> Result<usize, BuildError> {
        check_range(v.min, v.max)?;
        self.engine
            .inputs
            .push(v)
            .ok_or(BuildError::Capacity(Capacity::Inputs))
    }

    /// Adds an output variable (range finite with min < max, default finite or NaN, resolution
    /// in 1..=[`MAX_RESOLUTION`], at least one term) and returns its index.
    pub fn add_output(&mut self, v: OutputVariable) -> Result<usize, BuildError> {
        check_range(v.min, v.max)?;
        if v.resolution == 0 || v.resolution > MAX_RESOLUTION {
            return Err(BuildError::BadResolution(v.resolution));
        }
        if v.default.is_infinite() {
            return Err(BuildError::BadDefault(v.default));
        }
        if v.terms().is_empty() {
            return Err(BuildError::Missing(Missing::OutputTerm));
        }
        self.engine
            .outputs
            .push(v)
            .ok_or(BuildError::Capacity(Capacity::Outputs))
    }

    /// Adds a rule whose indices name variables and terms already added; returns its index.
    pub fn add_rule(&mut self, rule: Rule) -> Result<usize, BuildError> {
        let e = &self.engine;
        for op in rule.postfix.as_slice() {
            if let Op::Prop { input, term } = *op {
                let (input, term) = (usize::from(input), usize::from(term));
                let known = e
                    .inputs()
                    .get(input)
                    .is_some_and(|v| term < v.terms().len());
                if !known {
                    return Err(BuildError::UnknownInputTerm { input, term });
                }
            }
        }
        for &(output, term) in rule.consequents.as_slice() {
            let (output, term) = (usize::from(output), usize::from(term));
            let known = e
                .outputs()
                .get(output)
                .is_some_and(|v| term < v.terms().len());
            if !known {
                return Err(BuildError::UnknownOutputTerm { output, term });
            }
        }
        self.engine
            .rules
            .push(rule)
            .ok_or(BuildError::Capacity(Capacity::Rules))
    }

    /// The engine, if it has an input, an output and a rule.
    pub fn build(self) -> Result<Engine, BuildError> {
        let e = self.engine;
        if e.inputs().is_empty() {
            return Err(BuildError::Missing(Missing::Input));
        }
        if e.outputs().is_empty() {
            return Err(BuildError::Missing(Missing::Output));
        }
        if e.rules().is_empty() {
            return Err(BuildError::Missing(Missing::Rule));
        }
        Ok(e)
    }
}

fn check_range(min: f64, max: f64) -> Result<(), BuildError> {
    if min.is_finite() && max.is_finite() && min < max {
        Ok(())
    } else {
        Err(BuildError::BadRange { min, max })
    }
}

/// Why a term could not be built (setup).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TermError {
    /// The shape takes `need` parameters, `got` were given.
    ParameterCount {
        kind: ShapeKind,
        need: usize,
        got: usize,
    },
    /// A parameter is NaN.
    NanParameter,
    /// The vertices are not in ascending order.
    Unordered,
    /// A ramp with start == end (FuzzyLite's membership is NaN everywhere).
    FlatRamp,
    /// The height is not finite or negative.
    BadHeight(f64),
}

impl fmt::Display for TermError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::ParameterCount { kind, need, got } => write!(
                f,
                "ParameterCount: {kind:?} takes {need} parameters (+ optional height), got {got}"
            ),
            Self::NanParameter => write!(f, "NanParameter: a parameter is NaN"),
            Self::Unordered => write!(f, "Unordered: the vertices must be in ascending order"),
            Self::FlatRamp => write!(f, "FlatRamp: a ramp needs start != end"),
            Self::BadHeight(h) => write!(f, "BadHeight: height {h} must be finite and >= 0"),
        }
    }
}

impl std::error::Error for TermError {}

/// Which capacity a build exceeded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Capacity {
    Inputs,
    Outputs,
    Terms,
    Rules,
    RuleNodes,
    RuleDepth,
    Consequents,
}

impl Capacity {
    /// The constant and its value.
    fn limit(self) -> (&'static str, usize) {
        match self {
            Self::Inputs => ("MAX_INPUTS", MAX_INPUTS),
            Self::Outputs => ("MAX_OUTPUTS", MAX_OUTPUTS),
            Self::Terms => ("MAX_TERMS", MAX_TERMS),
            Self::Rules => ("MAX_RULES", MAX_RULES),
            Self::RuleNodes => ("MAX_RULE_NODES", MAX_RULE_NODES),
            Self::RuleDepth => ("MAX_RULE_DEPTH", MAX_RULE_DEPTH),
            Self::Consequents => ("MAX_CONSEQUENTS", MAX_CONSEQUENTS),
        }
    }
}

/// What an engine or rule lacks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Missing {
    Input,
    Output,
    Rule,
    /// An output variable without terms.
    OutputTerm,
    /// A rule without consequents.
    Consequent,
}

/// Why an engine could not be built (setup).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BuildError {
    /// A variable's range is not finite or has min >= max.
    BadRange { min: f64, max: f64 },
    /// A term's shape or height is invalid.
    BadTerm(TermError),
    /// An output's default is infinite (finite values and NaN, "no default", are valid).
    BadDefault(f64),
    /// An output's centroid resolution is 0 or above [`MAX_RESOLUTION`].
    BadResolution(usize),
    /// A rule antecedent is not a postfix expression with one value (an operator lacks
    /// operands, or operands are left over, or it is empty).
    BadAntecedent,
    /// A rule weight is not in [0, 1].
    BadWeight(f64),
    /// A rule names an input variable or term the engine does not have.
    UnknownInputTerm { input: usize, term: usize },
    /// A rule names an output variable or term the engine does not have.
    UnknownOutputTerm { output: usize, term: usize },
    /// A capacity (MAX_*) is exceeded.
    Capacity(Capacity),
    /// Something the engine or a rule needs is missing.
    Missing(Missing),
}

impl From<TermError> for BuildError {
    fn from(e: TermError) -> Self {
        Self::BadTerm(e)
    }
}

impl fmt::Display for BuildError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadRange { min, max } => write!(
                f,
                "BadRange: range {min} {max} (must be finite with min < max)"
            ),
            Self::BadTerm(e) => write!(f, "BadTerm: {e}"),
            Self::BadDefault(d) => write!(f, "BadDefault: default {d} (must be finite or NaN)"),
            Self::BadResolution(n) => {
                write!(
                    f,
                    "BadResolution: resolution {n} not in 1..={MAX_RESOLUTION}"
                )
            }
            Self::BadAntecedent => write!(
                f,
                "BadAntecedent: not a postfix expression of propositions, `and` and `or`"
            ),
            Self::BadWeight(w) => write!(f, "BadWeight: weight {w} not in [0, 1]"),
            Self::UnknownInputTerm { input, term } => {
                write!(f, "UnknownInputTerm: no input {input} with term {term}")
            }
            Self::UnknownOutputTerm { output, term } => {
                write!(f, "UnknownOutputTerm: no output {output} with term {term}")
            }
            Self::Capacity(c) => {
                let (name, n) = c.limit();
                write!(f, "Capacity: more than {name} = {n}")
            }
            Self::Missing(m) => write!(f, "Missing: {m:?}"),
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
    /// How long the conditions to leave force mode must hold before it is left, s (a
    /// debounce against the rebound of a fast impact; 0 = off).
    pub min_contact_loss_s: f64,
    /// Impact control alone: α is computed but force mode is never entered (not a key: the
    /// paper's Fig. 5 experiment, `osif experiment paper`; a task never completes with it).
    #[serde(skip)]
    pub impact_only: bool,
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
            min_contact_loss_s: 0.04,
            impact_only: false,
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
        non_negative(f("min_force_dwell_s"), self.min_force_dwell_s)?;
        within(f("min_contact_loss_s"), self.min_contact_loss_s, 0.0, 1.0)
    }
}

/// Term indices of the paper's engines (the order of `osif_switching.fll`).
const LOW: usize = 0;
const HIGH: usize = 1;
const MOTION: usize = 0;
const CONTACT: usize = 1;

/// A variable's `low` and `high` terms, P1: overlapping trapezoids using all four breakpoints,
/// `low = Trapezoid(l1, l1, l2, h1)`, `high = Trapezoid(l2, h1, h2, h2)`, on [l1, h2] with
/// lock-range.
fn low_high(l1: f64, l2: f64, h1: f64, h2: f64) -> Result<InputVariable, BuildError> {
    let mut v = InputVariable::new(l1, h2, true);
    v.add_term(Term::new(Shape::trapezoid(l1, l1, l2, h1)?, 1.0)?)?;
    v.add_term(Term::new(Shape::trapezoid(l2, h1, h2, h2)?, 1.0)?)?;
    Ok(v)
}

impl SwitchingParams {
    /// Input `force` = |f̂| (terms `low`, `high`).
    fn force_input(&self) -> Result<InputVariable, BuildError> {
        low_high(self.f_l1, self.f_l2, self.f_h1, self.f_h2)
    }

    /// Input `velocity` = |ẋ| (terms `low`, `high`).
    fn velocity_input(&self) -> Result<InputVariable, BuildError> {
        low_high(self.v_l1, self.v_l2, self.v_h1, self.v_h2)
    }

    /// Output `alpha` on [0, 1], no default, Centroid of `resolution`.
    fn alpha_output(&self) -> Result<OutputVariable, BuildError> {
        let mut v = OutputVariable::new(0.0, 1.0, false, f64::NAN, self.resolution);
        // motion: 1 below α_m1, 0 above α_m2 (a falling ramp, start > end).
        v.add_term(Term::new(Shape::ramp(self.alpha_m2, self.alpha_m1)?, 1.0)?)?;
        v.add_term(Term::new(Shape::ramp(self.alpha_c1, self.alpha_c2)?, 1.0)?)?;
        Ok(v)
    }
}

impl Engine {
    /// The paper's default engine (spec §4: interpretation P1, force-only rules of Remark 3,
    /// eq. 21): input 0 `force` = |f̂| on [f_l1, f_h2] with lock-range, terms 0 `low =
    /// Trapezoid(f_l1, f_l1, f_l2, f_h1)` and 1 `high = Trapezoid(f_l2, f_h1, f_h2, f_h2)`;
    /// output 0 `alpha` on [0, 1], terms 0 `motion = Ramp(α_m2, α_m1)` and 1 `contact =
    /// Ramp(α_c1, α_c2)`, Centroid; rules `if force is low then alpha is motion`, `if force is
    /// high then alpha is contact`. Setup, no allocation.
    pub fn osif_force_only(p: &SwitchingParams) -> Result<Self, BuildError> {
        let mut b = EngineBuilder::new(Operators::default());
        let force = b.add_input(p.force_input()?)?;
        let alpha = b.add_output(p.alpha_output()?)?;
        for (f, a) in [(LOW, MOTION), (HIGH, CONTACT)] {
            let is = Node::Is {
                input: force,
                term: f,
            };
            b.add_rule(Rule::new(&[is], &[(alpha, a)], 1.0)?)?;
        }
        b.build()
    }

    /// The two-input engine of eq. (19), rules #1-#4: inputs 0 `force` = |f̂| and 1 `velocity`
    /// = |ẋ| on [v_l1, v_h2] (terms `low`, `high` as for the force), output as in
    /// [`Engine::osif_force_only`]; `force low and velocity high → motion`, `high and low →
    /// contact`, `low and low → motion`, `high and high → motion`. Setup, no allocation.
    pub fn osif_two_input(p: &SwitchingParams) -> Result<Self, BuildError> {
        let mut b = EngineBuilder::new(Operators::default());
        let force = b.add_input(p.force_input()?)?;
        let velocity = b.add_input(p.velocity_input()?)?;
        let alpha = b.add_output(p.alpha_output()?)?;
        for (f, v, a) in [
            (LOW, HIGH, MOTION),
            (HIGH, LOW, CONTACT),
            (LOW, LOW, MOTION),
            (HIGH, HIGH, MOTION),
        ] {
            let antecedent = [
                Node::Is {
                    input: force,
                    term: f,
                },
                Node::Is {
                    input: velocity,
                    term: v,
                },
                Node::And,
            ];
            b.add_rule(Rule::new(&antecedent, &[(alpha, a)], 1.0)?)?;
        }
        b.build()
    }

    pub fn operators(&self) -> Operators {
        self.operators
    }

    pub fn inputs(&self) -> &[InputVariable] {
        self.inputs.as_slice()
    }

    pub fn outputs(&self) -> &[OutputVariable] {
        self.outputs.as_slice()
    }

    pub fn rules(&self) -> &[Rule] {
        self.rules.as_slice()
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
        if inputs.len() != self.inputs().len() {
            return Err(EvalError::WrongInputCount {
                expected: self.inputs().len(),
                got: inputs.len(),
            });
        }
        // 1. Fuzzify (lock-range clamps the input to the range).
        for (i, (var, &x)) in self.inputs().iter().zip(inputs).enumerate() {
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
                for (t, term) in var.terms().iter().enumerate() {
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
        for rule in self.rules() {
            let degree = rule.weight * self.antecedent(rule, &trace.memberships);
            for &(o, t) in rule.consequents.as_slice() {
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

    /// The activation degree of `rule`'s antecedent, evaluated on a fixed-size stack.
    fn antecedent(&self, rule: &Rule, memberships: &[[f64; MAX_TERMS]; MAX_INPUTS]) -> f64 {
        let mut stack = [0.0_f64; MAX_RULE_DEPTH];
        let mut sp = 0usize;
        for op in rule.postfix.as_slice() {
            match *op {
                Op::Prop { input, term } => {
                    let v = memberships
                        .get(input as usize)
                        .and_then(|r| r.get(term as usize))
                        .copied()
                        .unwrap_or(0.0);
                    if let Some(s) = stack.get_mut(sp) {
                        *s = v;
                    }
                    sp += 1;
                }
                Op::And | Op::Or => {
                    // Depth >= 2 is guaranteed by Rule::new; stay total anyway.
                    if sp < 2 {
                        continue;
                    }
                    let b = stack.get(sp - 1).copied().unwrap_or(0.0);
                    let a = stack.get(sp - 2).copied().unwrap_or(0.0);
                    let r = if *op == Op::And {
                        self.operators.conjunction.apply(a, b)
                    } else {
                        self.operators.disjunction.apply(a, b)
                    };
                    if let Some(s) = stack.get_mut(sp - 2) {
                        *s = r;
                    }
                    sp -= 1;
                }
            }
        }
        stack.first().copied().unwrap_or(0.0)
    }

    /// Step 3 of [`Engine::trace`]: the outputs from `trace.activation` alone.
    fn defuzzify(&self, trace: &mut Trace) -> Result<(), EvalError> {
        // 3. Implication, aggregation and Centroid (midpoint rule), per output.
        let mut no_activation = None;
        for (o, var) in self.outputs().iter().enumerate() {
            let act = trace.activation.get(o).copied().unwrap_or([0.0; MAX_TERMS]);
            let mut value = match self.centroid(var, &act) {
                Some(v) => v,
                None => {
                    if var.default.is_nan() && no_activation.is_none() {
                        no_activation = Some(o);
                    }
                    var.default
                }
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

    /// The centroid of `var`'s aggregated, implied terms at activations `act` (midpoint rule,
    /// `var.resolution` samples), or `None` when the area is zero.
    fn centroid(&self, var: &OutputVariable, act: &[f64; MAX_TERMS]) -> Option<f64> {
        let n = var.resolution;
        let dx = (var.max - var.min) / n as f64;
        let mut area = 0.0;
        let mut moment = 0.0;
        // The activated terms, compacted once (most outputs have few).
        let mut active = [(0.0_f64, BLANK_TERM); MAX_TERMS];
        let mut k = 0usize;
        for (t, term) in var.terms().iter().enumerate() {
            let w = act.get(t).copied().unwrap_or(0.0);
            if w > 0.0
                && let Some(slot) = active.get_mut(k)
            {
                *slot = (w, *term);
                k += 1;
            }
        }
        let active = active.get(..k).unwrap_or(&[]);
        if !active.is_empty() {
            for i in 0..n {
                let y = var.min + (i as f64 + 0.5) * dx;
                let mut mu = 0.0_f64;
                for &(w, term) in active {
                    mu = mu.max(self.operators.implication.apply(w, term.membership(y)));
                }
                area += mu;
                moment += mu * y;
            }
        }
        (area > 0.0).then(|| moment / area)
    }

    /// Evaluates all outputs into `outputs` (length = number of output variables). RT-safe.
    pub fn evaluate(&self, inputs: &[f64], outputs: &mut [f64]) -> Result<(), EvalError> {
        if outputs.len() != self.outputs().len() {
            return Err(EvalError::WrongOutputCount {
                expected: self.outputs().len(),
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

#[cfg(test)]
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
    fn a_falling_ramp_is_one_below_its_end() {
        let r = Shape::new(ShapeKind::Ramp, &[0.5, 0.2]).unwrap();
        assert_eq!(r.membership(0.1), 1.0);
        assert_eq!(r.membership(0.6), 0.0);
        assert!((r.membership(0.35) - 0.5).abs() < 1e-15);
    }

    /// `a or b and c` is `a or (b and c)`: the degree of `[a, b, c, And, Or]` is
    /// `max(a, min(b, c))`, and the weight scales it.
    #[test]
    fn a_postfix_antecedent_applies_its_operators_in_order() {
        let mut b = EngineBuilder::new(Operators::default());
        let mut x = InputVariable::new(0.0, 1.0, false);
        let lo = x.add_term(Term::new(Shape::ramp(1.0, 0.0).unwrap(), 1.0).unwrap());
        let hi = x.add_term(Term::new(Shape::ramp(0.0, 1.0).unwrap(), 1.0).unwrap());
        let (lo, hi) = (lo.unwrap(), hi.unwrap());
        let x = b.add_input(x).unwrap();
        let mut y = OutputVariable::new(0.0, 1.0, false, 0.0, 10);
        let one = y.add_term(Term::new(Shape::ramp(0.0, 1.0).unwrap(), 1.0).unwrap());
        let y = b.add_output(y).unwrap();
        let is = |term| Node::Is { input: x, term };
        let antecedent = [is(hi), is(lo), is(hi), Node::And, Node::Or];
        let rule = Rule::new(&antecedent, &[(y, one.unwrap())], 0.5).unwrap();
        b.add_rule(rule).unwrap();
        let e = b.build().unwrap();
        let mut t = Trace::default();
        e.trace(&[0.3], &mut t).unwrap();
        // 0.5 max(0.3, min(0.7, 0.3)) = 0.15
        assert!(
            (t.activation[0][0] - 0.15).abs() < 1e-15,
            "{:?}",
            t.activation[0]
        );
    }

    #[test]
    fn malformed_rules_and_variables_are_refused_at_setup() {
        let is = Node::Is { input: 0, term: 0 };
        assert_eq!(
            Rule::new(&[is, Node::And], &[(0, 0)], 1.0),
            Err(BuildError::BadAntecedent)
        );
        assert_eq!(
            Rule::new(&[is, is], &[(0, 0)], 1.0),
            Err(BuildError::BadAntecedent)
        );
        assert_eq!(
            Rule::new(&[is], &[(0, 0)], 1.5),
            Err(BuildError::BadWeight(1.5))
        );
        assert_eq!(
            Rule::new(&[is], &[], 1.0),
            Err(BuildError::Missing(Missing::Consequent))
        );
        let mut b = EngineBuilder::new(Operators::default());
        assert_eq!(
            b.add_input(InputVariable::new(1.0, 1.0, true)),
            Err(BuildError::BadRange { min: 1.0, max: 1.0 })
        );
        assert_eq!(
            b.add_rule(Rule::new(&[is], &[(0, 0)], 1.0).unwrap()),
            Err(BuildError::UnknownInputTerm { input: 0, term: 0 })
        );
        assert_eq!(b.build().unwrap_err(), BuildError::Missing(Missing::Input));
        assert_eq!(Shape::ramp(0.5, 0.5).unwrap_err(), TermError::FlatRamp);
        assert_eq!(
            Term::new(
                Shape::Triangle {
                    a: 1.0,
                    b: 0.0,
                    c: 2.0
                },
                1.0
            )
            .unwrap_err(),
            TermError::Unordered
        );
    }
}
