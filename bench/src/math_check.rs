//! Checks osif's high-level controller maths (fuzzy switching, impact LQR, SDRE force control,
//! impedance adaptation) against golden values of schema `osif_math/1` (numpy/scipy and
//! pyfuzzylite 8.0.6).
//!
//! Used by the `math-check` binary and by the golden tests (bench/tests/math_golden.rs,
//! bench/tests/control_golden.rs), so all judge the same way. Every case is configured from the
//! file itself: `params`, the case's own `options`, `beta_f`, `K_e`, `U_Ke` (and any parameter a
//! case or design repeats), the embedded `fll` engines, and the tolerances of
//! `recommended_tolerances` (the first number of each entry).
//!
//! How errors are judged (decisions where the file's one-line rules are silent):
//! * "relative (max-abs error / max-abs value of the quantity)": a matrix or vector is one
//!   quantity; a scalar stored per case (`u`, `x_d`, `u_lqt`, ...) is one entry of the
//!   quantity formed by that scalar over the case list (a design's cases, the sdre cases), so
//!   that a value that is zero up to rounding (`u_lqt` at η = 0 is 1e-18) is judged against the
//!   quantity's size. Gains (G1, G2, G3, K entries) are judged each against itself. A symmetric
//!   S is judged per entry against `sqrt(|S_ii S_jj|)` (its natural scale) and diagonal weights
//!   per entry. A quantity whose reference is all zero is judged absolutely.
//! * Quartic coefficients: per coefficient, relative to the sum of the magnitudes of its terms
//!   (equal to |F_k| unless the terms cancel).
//! * Eigenvalues: `|Δλ| / max(1, |λ|)` with the best pairing of the two lists (the file sorts by
//!   real part, which rounding can reorder within a conjugate pair).
//! * Flags (mode, solvable, stabilizable, PSD, detectable, controllable) must be equal.
//! * The fuzzy sweep's mode, K_t, D_t are computed from the file's α (a 1e-16 difference at
//!   α_min must not flip the mode; α itself is checked separately).
//! * An sdre case the file marks unsolvable with 0 < K_t < 1 N/m is solved with spec §4 rule 4's
//!   floor of 1 N/m; every other case with no floor (only K_t = 0 is unsolvable).

use crate::fll::{self, NamedEngine};
use nalgebra::{Matrix2, Matrix3, SMatrix, Vector2};
use osif_control::adapt::{AdaptParams, Mode};
use osif_control::force::{AclA, BInverse, FfWeight, QLayout, Sdre, SdreInput};
use osif_control::force::{SdreParams, SdreSolution};
use osif_control::fuzzy::{SwitchingParams, Trace};
use osif_control::impact::{ImpactLqr, ImpactParams};
use serde::de::{DeserializeOwned, IntoDeserializer};
use serde::{Deserialize, Deserializer};
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt;

/// The schema this module reads.
pub const SCHEMA: &str = "osif_math/1";

type M2 = [[f64; 2]; 2];
type M3 = [[f64; 3]; 3];
type Eigs = Vec<[f64; 2]>;

/// `params` (the paper's IX-B values plus the reference's choices).
#[allow(non_snake_case)]
#[derive(Debug, Clone, Deserialize)]
pub struct Params {
    pub M_t: f64,
    pub dt_imp: f64,
    pub lambda: f64,
    pub q_v_imp: f64,
    pub q_intf_imp: f64,
    pub q_x: f64,
    pub q_xdot: f64,
    pub q_intf: f64,
    pub g_x: f64,
    pub xdot_max: f64,
    pub g_intf: f64,
    pub f_ref: f64,
    pub alpha_min: f64,
    pub alpha_max: f64,
    pub K_min: f64,
    pub K_max: f64,
    pub D_min: f64,
    pub D_max: f64,
    pub K_e: f64,
    pub U_Ke_frac: f64,
    pub beta_f: f64,
    /// The LQR's input weight (1: App. A's closed form assumes it).
    pub R: f64,
    /// The switching engine's breakpoints and resolution: every other key (`f_l1` ..
    /// `alpha_c2`, the optional `v_l1` .. `v_h2`, `fuzzy_resolution`), read into the
    /// controller's own type.
    #[serde(flatten, deserialize_with = "switching_params")]
    pub switching: SwitchingParams,
}

/// The file spells the switching keys in snake case and the resolution `fuzzy_resolution`;
/// the controller's type has its config's spelling (`f-l1`, `resolution`). An unknown key is
/// refused, as in the config.
fn switching_params<'de, D: Deserializer<'de>>(d: D) -> Result<SwitchingParams, D::Error> {
    let file = serde_json::Map::<String, Value>::deserialize(d)?;
    let config: serde_json::Map<String, Value> = file
        .into_iter()
        .map(|(k, v)| match k.as_str() {
            "fuzzy_resolution" => ("resolution".to_owned(), v),
            _ => (k.replace('_', "-"), v),
        })
        .collect();
    SwitchingParams::deserialize(Value::Object(config)).map_err(serde::de::Error::custom)
}

/// An option's value in the file's spelling (`as_printed`, `Q_tot`, `A_U`: Python names)
/// read into the controller's enum, which has its config's (`as-printed`, `q-tot`, `a-u`).
fn option_value<'de, D: Deserializer<'de>, T: DeserializeOwned>(
    d: D,
) -> Result<Option<T>, D::Error> {
    let Some(s) = Option::<String>::deserialize(d)? else {
        return Ok(None);
    };
    let config = s.to_lowercase().replace('_', "-");
    T::deserialize(config.as_str().into_deserializer()).map(Some)
}

#[derive(Debug, Clone, Deserialize)]
pub struct VRef {
    pub f_ref_imp: f64,
    pub v_ref: f64,
}

#[derive(Debug, Clone, Deserialize)]
pub struct ImpactAnalyticRef {
    #[serde(rename = "Delta_12_corrected")]
    pub delta_12_corrected: f64,
    #[serde(rename = "Delta_12_as_printed")]
    pub delta_12_as_printed: f64,
    #[serde(rename = "Delta_11")]
    pub delta_11: f64,
    #[serde(rename = "S12_eq56_minus_root")]
    pub s12_eq56_minus_root: f64,
    #[serde(rename = "S11_eq58_plus_root")]
    pub s11_eq58_plus_root: f64,
}

#[derive(Debug, Clone, Deserialize)]
pub struct ImpactCase {
    pub f_ref_imp: f64,
    pub v_ref: f64,
    pub t: f64,
    pub xdot: f64,
    pub int_f_hat: f64,
    pub int_f_ref: f64,
    pub eta: [f64; 2],
    pub eta_ref: [f64; 2],
    pub eta_d: [f64; 2],
    pub u_lqt: f64,
    pub u_pi: f64,
    pub u_eq54_as_printed: f64,
}

#[allow(non_snake_case)]
#[derive(Debug, Clone, Deserialize)]
pub struct ImpactDesign {
    pub D_t: f64,
    pub A: M2,
    pub b: [f64; 2],
    pub Q: M2,
    pub controllable: bool,
    pub det_ctrb: f64,
    pub detectable: bool,
    pub S: M2,
    pub S_eig: Eigs,
    pub K: [f64; 2],
    pub G1: f64,
    pub G2: f64,
    pub A_cl: M2,
    pub eig_A: Eigs,
    pub eig_A_cl: Eigs,
    pub analytic: ImpactAnalyticRef,
    pub M_ff: M2,
    pub c_ff: [f64; 2],
    pub cases: Vec<ImpactCase>,
    // Optional per-design overrides of `params`.
    #[serde(default)]
    pub M_t: Option<f64>,
    #[serde(default)]
    pub lambda: Option<f64>,
    #[serde(default)]
    pub dt_imp: Option<f64>,
    #[serde(default)]
    pub q_v_imp: Option<f64>,
    #[serde(default)]
    pub q_intf_imp: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct ImpactSection {
    #[serde(default)]
    pub c: Option<f64>,
    pub v_ref: Vec<VRef>,
    pub designs: Vec<ImpactDesign>,
}

/// `options` of an sdre case (each may be omitted: `default_options` then applies).
#[derive(Debug, Clone, Copy, Default, Deserialize)]
pub struct OptionsRef {
    #[serde(default, deserialize_with = "option_value")]
    pub q_layout: Option<QLayout>,
    #[serde(default)]
    pub q_clamp: Option<bool>,
    #[serde(default, deserialize_with = "option_value")]
    pub ff_weight: Option<FfWeight>,
    #[serde(default, deserialize_with = "option_value")]
    pub b_inverse: Option<BInverse>,
    #[serde(default, rename = "acl_A", deserialize_with = "option_value")]
    pub acl_a: Option<AclA>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct SdreInputs {
    pub f_hat: f64,
    pub xdot: f64,
    pub x: f64,
    pub int_f_hat: f64,
    pub int_f_ref: f64,
    pub alpha: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[allow(non_snake_case)]
pub struct SdreAnalyticRef {
    pub quartic_F1_F5: [f64; 5],
    #[serde(default)]
    pub selected_s11: Option<f64>,
}

#[allow(non_snake_case)]
#[derive(Debug, Clone, Deserialize)]
pub struct SdreCase {
    pub id: String,
    pub inputs: SdreInputs,
    #[serde(default)]
    pub options: OptionsRef,
    #[serde(default)]
    pub beta_f: Option<f64>,
    #[serde(default)]
    pub K_e: Option<f64>,
    #[serde(default)]
    pub U_Ke: Option<f64>,
    pub alpha: f64,
    pub mode: String,
    pub K_t: f64,
    pub D_t: f64,
    pub A_f: M3,
    pub A_fU: M3,
    pub b_f: [f64; 3],
    pub Delta_A: M3,
    pub Q_f: M3,
    pub stabilizable: bool,
    pub eta: [f64; 3],
    pub eta_ref: [f64; 3],
    pub solvable: bool,
    pub u: f64,
    pub x_d: f64,
    // Present when solvable.
    #[serde(default)]
    pub F_f: Option<M3>,
    #[serde(default)]
    pub Q_tot: Option<M3>,
    #[serde(default)]
    pub Q_tot_psd: Option<bool>,
    #[serde(default)]
    pub detectable: Option<bool>,
    #[serde(default)]
    pub hamiltonian_min_abs_real: Option<f64>,
    #[serde(default)]
    pub S_f: Option<M3>,
    #[serde(default)]
    pub S_f_eig: Option<Eigs>,
    #[serde(default)]
    pub S_f_psd: Option<bool>,
    #[serde(default)]
    pub K: Option<[f64; 3]>,
    #[serde(default)]
    pub G1: Option<f64>,
    #[serde(default)]
    pub G2: Option<f64>,
    #[serde(default)]
    pub G3: Option<f64>,
    #[serde(default)]
    pub A_cl: Option<M3>,
    #[serde(default)]
    pub eig_A_cl: Option<Eigs>,
    #[serde(default)]
    pub eta_d: Option<[f64; 3]>,
    #[serde(default)]
    pub int_e_f: Option<f64>,
    #[serde(default)]
    pub eta_d_literal51: Option<[f64; 3]>,
    #[serde(default)]
    pub u_literal51: Option<f64>,
    #[serde(default)]
    pub analytic: Option<SdreAnalyticRef>,
    // Optional per-case overrides of `params`.
    #[serde(default)]
    pub M_t: Option<f64>,
    #[serde(default)]
    pub f_ref: Option<f64>,
    #[serde(default)]
    pub q_x: Option<f64>,
    #[serde(default)]
    pub q_xdot: Option<f64>,
    #[serde(default)]
    pub q_intf: Option<f64>,
    #[serde(default)]
    pub g_x: Option<f64>,
    #[serde(default)]
    pub g_intf: Option<f64>,
    #[serde(default)]
    pub xdot_max: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct SdreSection {
    pub default_options: OptionsRef,
    pub cases: Vec<SdreCase>,
}

/// One point of a fuzzy sweep or grid; memberships (`<input>_<term>`) and activations
/// (`w_<term>`) are read by name from the remaining keys.
#[allow(non_snake_case)]
#[derive(Debug, Clone, Deserialize)]
pub struct FuzzyPoint {
    pub f_hat: f64,
    #[serde(default)]
    pub xdot: Option<f64>,
    pub alpha: f64,
    pub mode: String,
    pub K_t: f64,
    pub D_t: f64,
    #[serde(flatten)]
    pub rest: BTreeMap<String, Value>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct FuzzySettings {
    #[serde(default)]
    pub resolution: Option<usize>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct VelocityParams {
    pub v_l1: f64,
    pub v_l2: f64,
    pub v_h1: f64,
    pub v_h2: f64,
}

#[derive(Debug, Clone, Deserialize)]
pub struct ForceOnly {
    #[serde(default)]
    pub fll: Option<String>,
    #[serde(default)]
    pub settings: Option<FuzzySettings>,
    pub sweep: Vec<FuzzyPoint>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct TwoInput {
    #[serde(default)]
    pub fll: Option<String>,
    #[serde(default)]
    pub settings: Option<FuzzySettings>,
    #[serde(default)]
    pub velocity_params: Option<VelocityParams>,
    pub grid: Vec<FuzzyPoint>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct FuzzySection {
    pub force_only: ForceOnly,
    #[serde(default)]
    pub two_input: Option<TwoInput>,
}

#[allow(non_snake_case)]
#[derive(Debug, Clone, Deserialize)]
pub struct ChainPoint {
    pub alpha: f64,
    pub mode: String,
    pub K_t: f64,
    pub D_t: f64,
}

/// A parsed `osif_math/1` file.
#[derive(Debug, Clone, Deserialize)]
pub struct MathFile {
    pub schema: String,
    pub params: Params,
    #[serde(default)]
    pub recommended_tolerances: BTreeMap<String, String>,
    pub impact: ImpactSection,
    pub sdre: SdreSection,
    pub fuzzy: FuzzySection,
    pub adaptation_chain: Vec<ChainPoint>,
}

/// Why a file could not be used (the `math-check` exit code 2).
#[derive(Debug)]
pub enum LoadError {
    Io(String, std::io::Error),
    /// Not valid JSON, not of the schema's shape, or inconsistent; names the key path.
    Malformed(String),
    WrongSchema(String),
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(p, e) => write!(f, "cannot read {p}: {e}"),
            Self::Malformed(m) => write!(f, "malformed osif_math file: {m}"),
            Self::WrongSchema(s) => write!(f, "schema is '{s}', expected '{SCHEMA}'"),
        }
    }
}

impl std::error::Error for LoadError {}

fn malformed(path: &str, what: impl fmt::Display) -> LoadError {
    LoadError::Malformed(format!("at `{path}`: {what}"))
}

/// The engines and tolerances a file defines (built once, before the comparison).
#[derive(Debug, Clone)]
pub struct Setup {
    pub file: MathFile,
    pub force_only: NamedEngine,
    pub two_input: Option<NamedEngine>,
    pub tol: Tolerances,
}

/// Tolerances, read from `recommended_tolerances` (README values where an entry is absent).
#[derive(Debug, Clone, Copy)]
pub struct Tolerances {
    pub impact: f64,
    pub sdre: f64,
    pub eigen: f64,
    pub quartic: f64,
    pub alpha: f64,
    pub alpha_exact: f64,
    pub k_d: f64,
}

fn first_number(s: &str) -> Option<f64> {
    s.split(|c: char| c.is_whitespace() || c == ';' || c == '(' || c == ',')
        .find_map(|tok| {
            tok.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite() && *v > 0.0)
        })
}

fn tolerances(map: &BTreeMap<String, String>) -> Result<Tolerances, LoadError> {
    let get = |key: &str, default: f64| -> Result<f64, LoadError> {
        match map.get(key) {
            None => Ok(default),
            Some(s) => first_number(s).ok_or_else(|| {
                malformed(
                    &format!("recommended_tolerances.{key}"),
                    format!("no tolerance number in `{s}`"),
                )
            }),
        }
    };
    Ok(Tolerances {
        impact: get("impact_S_K_eta_d_u", 1e-9)?,
        sdre: get("sdre_S_f_K_G_u_x_d", 1e-8)?,
        eigen: get("eigenvalues", 1e-6)?,
        quartic: get("quartic_F1_F5", 1e-12)?,
        alpha: get("alpha_resolution_100", 1e-12)?,
        alpha_exact: get("alpha_exact", 1e-12)?,
        k_d: get("K_t_D_t", 1e-9)?,
    })
}

impl Params {
    fn switching(&self, resolution: usize) -> SwitchingParams {
        SwitchingParams {
            resolution,
            ..self.switching
        }
    }

    /// The adaptation law of the file (eqs. 20, 52-53).
    pub fn adapt(&self) -> AdaptParams {
        AdaptParams {
            alpha_min: self.alpha_min,
            alpha_max: self.alpha_max,
            k_min: self.K_min,
            k_max: self.K_max,
            d_min: self.D_min,
            d_max: self.D_max,
        }
    }
}

/// Parses a document; errors name the offending key path (e.g.
/// `sdre.cases[3].S_f[2]: invalid length 2, expected an array of length 3`) or the FLL line.
pub fn parse(text: &str) -> Result<Setup, LoadError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    let file: MathFile = serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        LoadError::Malformed(if path == "." {
            inner.to_string()
        } else {
            format!("at `{path}`: {inner}")
        })
    })?;
    if file.schema != SCHEMA {
        return Err(LoadError::WrongSchema(file.schema));
    }
    let tol = tolerances(&file.recommended_tolerances)?;
    // Solvable sdre cases must carry their results.
    for (i, c) in file.sdre.cases.iter().enumerate() {
        if c.solvable {
            let missing = [
                ("F_f", c.F_f.is_none()),
                ("Q_tot", c.Q_tot.is_none()),
                ("S_f", c.S_f.is_none()),
                ("K", c.K.is_none()),
                ("G1", c.G1.is_none()),
                ("G2", c.G2.is_none()),
                ("G3", c.G3.is_none()),
                ("A_cl", c.A_cl.is_none()),
                ("eta_d", c.eta_d.is_none()),
            ];
            if let Some((k, _)) = missing.iter().find(|(_, m)| *m) {
                return Err(malformed(
                    &format!("sdre.cases[{i}].{k}"),
                    "missing field (required when `solvable` is true)",
                ));
            }
        }
    }
    let p = &file.params;
    let res = file
        .fuzzy
        .force_only
        .settings
        .as_ref()
        .and_then(|s| s.resolution)
        .unwrap_or(p.switching.resolution);
    let force_only = match &file.fuzzy.force_only.fll {
        Some(text) => fll::from_fll(text).map_err(|e| malformed("fuzzy.force_only.fll", e))?,
        None => NamedEngine::osif_force_only(&p.switching(res))
            .map_err(|e| malformed("params (fuzzy breakpoints)", e))?,
    };
    let two_input = match &file.fuzzy.two_input {
        None => None,
        Some(t) => Some(match &t.fll {
            Some(text) => fll::from_fll(text).map_err(|e| malformed("fuzzy.two_input.fll", e))?,
            None => {
                let mut sp = p.switching(
                    t.settings
                        .as_ref()
                        .and_then(|s| s.resolution)
                        .unwrap_or(res),
                );
                if let Some(v) = &t.velocity_params {
                    (sp.v_l1, sp.v_l2, sp.v_h1, sp.v_h2) = (v.v_l1, v.v_l2, v.v_h1, v.v_h2);
                }
                NamedEngine::osif_two_input(&sp)
                    .map_err(|e| malformed("fuzzy.two_input.velocity_params", e))?
            }
        }),
    };
    if let Err(e) = p.adapt().validate() {
        return Err(malformed("params (adaptation)", e));
    }
    Ok(Setup {
        file,
        force_only,
        two_input,
        tol,
    })
}

/// Reads and parses a file.
pub fn load(path: &str) -> Result<Setup, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|e| LoadError::Io(path.to_string(), e))?;
    parse(&text)
}

// ---------------------------------------------------------------------------------------------
// Report
// ---------------------------------------------------------------------------------------------

/// The worst error found for one quantity.
#[derive(Debug, Clone, PartialEq)]
pub struct QuantityReport {
    pub section: &'static str,
    pub name: &'static str,
    pub tolerance: f64,
    /// The judged error (relative, absolute or a mismatch count as the quantity defines).
    pub max_err: f64,
    /// Case id with the largest judged error.
    pub worst: String,
    pub compared: usize,
    pub kind: &'static str,
}

impl QuantityReport {
    fn new(section: &'static str, name: &'static str, tolerance: f64, kind: &'static str) -> Self {
        Self {
            section,
            name,
            tolerance,
            max_err: 0.0,
            worst: "-".into(),
            compared: 0,
            kind,
        }
    }

    fn record(&mut self, id: &str, err: f64) {
        let worse = err > self.max_err || (err.is_nan() && !self.max_err.is_nan());
        if self.compared == 0 || worse {
            self.worst = id.to_string();
        }
        if err.is_nan() || self.max_err.is_nan() {
            self.max_err = f64::NAN;
        } else {
            self.max_err = self.max_err.max(err);
        }
        self.compared += 1;
    }

    pub fn passed(&self) -> bool {
        self.max_err <= self.tolerance
    }

    /// Error over tolerance (0 tolerance: 0 or infinity).
    pub fn ratio(&self) -> f64 {
        if self.max_err.is_nan() {
            f64::INFINITY
        } else if self.tolerance > 0.0 {
            self.max_err / self.tolerance
        } else if self.max_err > 0.0 {
            f64::INFINITY
        } else {
            0.0
        }
    }
}

/// Results for every quantity of every section.
#[derive(Debug, Clone, Default)]
pub struct Report {
    pub quantities: Vec<QuantityReport>,
    /// sdre cases solved / fallen back.
    pub sdre_solved: usize,
    pub sdre_fallbacks: usize,
}

/// The report's sections, in print order.
pub const SECTIONS: [&str; 4] = ["impact", "sdre", "fuzzy", "adaptation"];

impl Report {
    pub fn passed(&self) -> bool {
        self.quantities.iter().all(QuantityReport::passed)
    }

    pub fn get(&self, name: &str) -> Option<&QuantityReport> {
        self.quantities.iter().find(|q| q.name == name)
    }

    /// The quantity of `section` closest to (or furthest past) its tolerance.
    pub fn worst_of(&self, section: &str) -> Option<&QuantityReport> {
        self.quantities
            .iter()
            .filter(|q| q.section == section)
            .max_by(|a, b| a.ratio().total_cmp(&b.ratio()))
    }

    pub fn section_passed(&self, section: &str) -> bool {
        self.quantities
            .iter()
            .filter(|q| q.section == section)
            .all(QuantityReport::passed)
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<11} {:<24} {:>11} {:>9} {:<5} {:<22} {:>5}  result",
            "section", "quantity", "max err", "tol", "kind", "worst", "n"
        )?;
        for q in &self.quantities {
            writeln!(
                f,
                "{:<11} {:<24} {:>11.3e} {:>9.0e} {:<5} {:<22} {:>5}  {}",
                q.section,
                q.name,
                q.max_err,
                q.tolerance,
                q.kind,
                q.worst,
                q.compared,
                if q.passed() { "ok" } else { "FAIL" }
            )?;
        }
        writeln!(f)?;
        writeln!(
            f,
            "{:<11} {:>11} {:>9} {:<24} {:<22}  result",
            "section", "max err", "err/tol", "quantity (worst vs tol)", "worst case"
        )?;
        for s in SECTIONS {
            if let Some(q) = self.worst_of(s) {
                writeln!(
                    f,
                    "{:<11} {:>11.3e} {:>9.1e} {:<24} {:<22}  {}",
                    s,
                    q.max_err,
                    q.ratio(),
                    q.name,
                    q.worst,
                    if self.section_passed(s) { "ok" } else { "FAIL" }
                )?;
            }
        }
        writeln!(
            f,
            "sdre: {} solved, {} fallbacks (u = 0, x_d = x)",
            self.sdre_solved, self.sdre_fallbacks
        )?;
        write!(
            f,
            "{}",
            if self.passed() {
                "all within tolerance"
            } else {
                "OUT OF TOLERANCE"
            }
        )
    }
}

// ---------------------------------------------------------------------------------------------
// Comparison helpers
// ---------------------------------------------------------------------------------------------

fn nan_max(it: impl IntoIterator<Item = f64>) -> f64 {
    it.into_iter().fold(0.0_f64, |m, v| {
        if v.is_nan() || m.is_nan() {
            f64::NAN
        } else {
            m.max(v)
        }
    })
}

/// max |a-b| / max |b| (absolute when b is all zero).
fn rel_slice(ours: &[f64], theirs: &[f64]) -> f64 {
    if ours.len() != theirs.len() {
        return f64::NAN;
    }
    let err = nan_max(ours.iter().zip(theirs).map(|(a, b)| (a - b).abs()));
    let scale = nan_max(theirs.iter().map(|b| b.abs()));
    if scale > 0.0 { err / scale } else { err }
}

/// Per entry |a-b| / |b| (absolute where b = 0).
fn rel_each(ours: &[f64], theirs: &[f64]) -> f64 {
    if ours.len() != theirs.len() {
        return f64::NAN;
    }
    nan_max(ours.iter().zip(theirs).map(|(a, b)| {
        let e = (a - b).abs();
        if *b != 0.0 { e / b.abs() } else { e }
    }))
}

fn flat<const R: usize, const C: usize>(m: &[[f64; C]; R]) -> Vec<f64> {
    m.iter().flat_map(|r| r.iter().copied()).collect()
}

fn ours_flat<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<f64> {
    (0..R)
        .flat_map(|r| (0..C).map(move |c| (r, c)))
        .map(|(r, c)| m[(r, c)])
        .collect()
}

fn rel_mat<const R: usize, const C: usize>(
    ours: &SMatrix<f64, R, C>,
    theirs: &[[f64; C]; R],
) -> f64 {
    rel_slice(&ours_flat(ours), &flat(theirs))
}

/// Symmetric matrix, per entry against `sqrt(|S_ii S_jj|)` (or the max-abs entry when a
/// diagonal entry is 0).
fn rel_sym<const N: usize>(ours: &SMatrix<f64, N, N>, theirs: &[[f64; N]; N]) -> f64 {
    let maxabs = nan_max(flat(theirs).iter().map(|v| v.abs()));
    let mut worst = 0.0_f64;
    for i in 0..N {
        for j in 0..N {
            let scale = (theirs[i][i] * theirs[j][j]).abs().sqrt();
            let scale = if scale > 0.0 { scale } else { maxabs };
            let e = (ours[(i, j)] - theirs[i][j]).abs();
            let r = if scale > 0.0 { e / scale } else { e };
            worst = nan_max([worst, r]);
        }
    }
    worst
}

fn diag3(m: &[[f64; 3]; 3]) -> [f64; 3] {
    [m[0][0], m[1][1], m[2][2]]
}

fn rel_diag(ours: &Matrix3<f64>, theirs: &M3) -> f64 {
    // Diagonal entries each against themselves, off-diagonal entries absolutely.
    let off = nan_max(
        (0..3)
            .flat_map(|i| (0..3).filter(move |j| *j != i).map(move |j| (i, j)))
            .map(|(i, j)| (ours[(i, j)] - theirs[i][j]).abs()),
    );
    nan_max([
        rel_each(&[ours[(0, 0)], ours[(1, 1)], ours[(2, 2)]], &diag3(theirs)),
        off,
    ])
}

/// Eigenvalue lists, `|Δλ| / max(1, |λ|)`, best pairing.
fn eig_err(ours: &[(f64, f64)], theirs: &[[f64; 2]]) -> f64 {
    if ours.len() != theirs.len() || ours.is_empty() || ours.len() > 4 {
        return f64::NAN;
    }
    let n = ours.len();
    let mut idx: Vec<usize> = (0..n).collect();
    let mut best = f64::INFINITY;
    permute(&mut idx, 0, &mut |perm| {
        let e = nan_max(perm.iter().enumerate().map(|(i, &j)| {
            let (re, im) = ours[j];
            let [tr, ti] = theirs[i];
            let d = ((re - tr).powi(2) + (im - ti).powi(2)).sqrt();
            d / (tr * tr + ti * ti).sqrt().max(1.0)
        }));
        if e < best || e.is_nan() && best.is_infinite() {
            best = e;
        }
    });
    best
}

fn permute(v: &mut Vec<usize>, k: usize, f: &mut impl FnMut(&[usize])) {
    if k == v.len() {
        f(v);
        return;
    }
    for i in k..v.len() {
        v.swap(k, i);
        permute(v, k + 1, f);
        v.swap(k, i);
    }
}

fn eig2(m: &Matrix2<f64>) -> Vec<(f64, f64)> {
    m.complex_eigenvalues()
        .iter()
        .map(|c| (c.re, c.im))
        .collect()
}

fn eig3(m: &Matrix3<f64>) -> Vec<(f64, f64)> {
    m.complex_eigenvalues()
        .iter()
        .map(|c| (c.re, c.im))
        .collect()
}

fn sym_eig2(m: &Matrix2<f64>) -> Vec<(f64, f64)> {
    m.symmetric_eigenvalues()
        .iter()
        .map(|v| (*v, 0.0))
        .collect()
}

fn sym_eig3(m: &Matrix3<f64>) -> Vec<(f64, f64)> {
    m.symmetric_eigenvalues()
        .iter()
        .map(|v| (*v, 0.0))
        .collect()
}

fn flag(q: &mut QuantityReport, id: &str, equal: bool) {
    q.record(id, if equal { 0.0 } else { 1.0 });
}

fn mode_of(s: &str) -> Option<Mode> {
    match s {
        "impact" => Some(Mode::Impact),
        "force" => Some(Mode::Force),
        _ => None,
    }
}

/// Column-relative scalar check: records per case `|a-b| / max_k |b_k|` of the column.
struct Column<'a> {
    q: &'a mut QuantityReport,
    rows: Vec<(String, f64, f64)>,
}

impl<'a> Column<'a> {
    fn new(q: &'a mut QuantityReport) -> Self {
        Self {
            q,
            rows: Vec::new(),
        }
    }
    fn push(&mut self, id: &str, ours: f64, theirs: f64) {
        self.rows.push((id.to_string(), ours, theirs));
    }
    fn finish(self) {
        let scale = nan_max(self.rows.iter().map(|r| r.2.abs()));
        for (id, a, b) in &self.rows {
            let e = (a - b).abs();
            self.q.record(id, if scale > 0.0 { e / scale } else { e });
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The check
// ---------------------------------------------------------------------------------------------

/// Compares osif's maths with every case of the file.
pub fn check(setup: &Setup) -> Report {
    let mut report = Report::default();
    check_impact(setup, &mut report);
    check_sdre(setup, &mut report);
    check_fuzzy(setup, &mut report);
    check_adaptation(setup, &mut report);
    report
}

fn check_impact(setup: &Setup, report: &mut Report) {
    let f = &setup.file;
    let p = &f.params;
    let t = setup.tol;
    let sec = "impact";
    let mut v_ref = QuantityReport::new(sec, "impact.v_ref", t.impact, "rel");
    let mut model = QuantityReport::new(sec, "impact.A_b_Q_c", t.impact, "rel");
    let mut s_q = QuantityReport::new(sec, "impact.S", t.impact, "rel");
    let mut k_q = QuantityReport::new(sec, "impact.K_G1_G2", t.impact, "rel");
    let mut acl = QuantityReport::new(sec, "impact.A_cl", t.impact, "rel");
    let mut mff = QuantityReport::new(sec, "impact.M_ff_c_ff", t.impact, "rel");
    let mut ana = QuantityReport::new(sec, "impact.analytic", t.impact, "rel");
    let mut eig = QuantityReport::new(sec, "impact.eigenvalues", t.eigen, "eig");
    let mut flags = QuantityReport::new(sec, "impact.flags", 0.0, "flag");
    let mut eta = QuantityReport::new(sec, "impact.eta_eta_ref", t.impact, "rel");
    let mut eta_d = QuantityReport::new(sec, "impact.eta_d", t.impact, "rel");
    let mut u_lqt = QuantityReport::new(sec, "impact.u_lqt", t.impact, "rel");
    let mut u_pi = QuantityReport::new(sec, "impact.u_pi", t.impact, "rel");
    let mut u_54 = QuantityReport::new(sec, "impact.u_eq54_as_printed", t.impact, "rel");

    let mut col = Column::new(&mut v_ref);
    for v in &f.impact.v_ref {
        let ours = osif_control::impact::v_ref(p.dt_imp, p.lambda, p.M_t, v.f_ref_imp);
        col.push(&format!("f_ref_imp={}", v.f_ref_imp), ours, v.v_ref);
    }
    col.finish();

    for d in &f.impact.designs {
        let id = format!("D_t={}", d.D_t);
        let params = ImpactParams {
            m: d.M_t.unwrap_or(p.M_t),
            d: d.D_t,
            lambda: d.lambda.unwrap_or(p.lambda),
            dt_imp: d.dt_imp.unwrap_or(p.dt_imp),
            q_v: d.q_v_imp.unwrap_or(p.q_v_imp),
            q_intf: d.q_intf_imp.unwrap_or(p.q_intf_imp),
            ..ImpactParams::default()
        };
        let lqr = match ImpactLqr::new(&params) {
            Ok(l) => l,
            Err(_) => {
                for q in [
                    &mut model, &mut s_q, &mut k_q, &mut acl, &mut mff, &mut eta_d,
                ] {
                    q.record(&id, f64::NAN);
                }
                continue;
            }
        };
        let mut m_err = nan_max([
            rel_mat(&lqr.a, &d.A),
            rel_slice(lqr.b.as_slice(), &d.b),
            rel_diag2(&lqr.q, &d.Q),
        ]);
        if let Some(c) = f.impact.c {
            m_err = nan_max([m_err, rel_each(&[lqr.c], &[c])]);
        }
        model.record(&id, m_err);
        s_q.record(&id, rel_sym(&lqr.s, &d.S));
        k_q.record(
            &id,
            nan_max([
                rel_each(&[lqr.k[0], lqr.k[1]], &d.K),
                rel_each(&[lqr.g1(), lqr.g2()], &[d.G1, d.G2]),
            ]),
        );
        acl.record(&id, rel_mat(&lqr.a_cl, &d.A_cl));
        mff.record(
            &id,
            nan_max([
                rel_mat(&lqr.m_ff, &d.M_ff),
                rel_slice(&[lqr.c_ff[0], lqr.c_ff[1]], &d.c_ff),
            ]),
        );
        let a = lqr.analytic();
        let r = &d.analytic;
        ana.record(
            &id,
            rel_each(
                &[
                    a.delta_12_corrected,
                    a.delta_12_as_printed,
                    a.delta_11,
                    a.s12_eq56_minus_root,
                    a.s11_eq58_plus_root,
                ],
                &[
                    r.delta_12_corrected,
                    r.delta_12_as_printed,
                    r.delta_11,
                    r.s12_eq56_minus_root,
                    r.s11_eq58_plus_root,
                ],
            ),
        );
        eig.record(
            &id,
            nan_max([
                eig_err(&sym_eig2(&lqr.s), &d.S_eig),
                eig_err(&eig2(&lqr.a), &d.eig_A),
                eig_err(&eig2(&lqr.a_cl), &d.eig_A_cl),
            ]),
        );
        // Controllability: det[b, Ab]; detectability: Q > 0 on the diagonal makes (A, Q^½)
        // observable, and q_∫f = 0 leaves the integrator mode (eigenvalue of A) to A's
        // stability, which holds for D, c > 0.
        let ctrb = Matrix2::from_columns(&[lqr.b, lqr.a * lqr.b]).determinant();
        flag(&mut flags, &id, (ctrb != 0.0) == d.controllable);
        model.record(&id, rel_each(&[ctrb], &[d.det_ctrb]));
        let detectable =
            lqr.q[(0, 0)] > 0.0 || lqr.a.complex_eigenvalues().iter().all(|c| c.re < 0.0);
        flag(&mut flags, &id, detectable == d.detectable);

        let mut c_lqt = Column::new(&mut u_lqt);
        let mut c_pi = Column::new(&mut u_pi);
        let mut c_54 = Column::new(&mut u_54);
        for (i, c) in d.cases.iter().enumerate() {
            let cid = format!("D_t={}/case{i}", d.D_t);
            let e = Vector2::from(c.eta);
            let er = Vector2::from(c.eta_ref);
            // The state and reference the case describes (impact conventions of the file).
            let v = lqr.v_ref(c.f_ref_imp);
            eta.record(
                &cid,
                nan_max([
                    rel_slice(&[c.xdot, c.int_f_hat], &c.eta),
                    rel_slice(&[v, c.f_ref_imp * c.t], &c.eta_ref),
                    rel_each(&[v], &[c.v_ref]),
                    rel_slice(&[c.f_ref_imp * c.t], &[c.int_f_ref]),
                ]),
            );
            let ed = lqr.eta_d(&er);
            eta_d.record(&cid, rel_slice(ed.as_slice(), &c.eta_d));
            c_lqt.push(&cid, lqr.u_lqt(&e, &er), c.u_lqt);
            c_pi.push(&cid, lqr.u_pi(&e, &er), c.u_pi);
            c_54.push(&cid, lqr.u_eq54_as_printed(&e, &er), c.u_eq54_as_printed);
        }
        c_lqt.finish();
        c_pi.finish();
        c_54.finish();
    }
    report.quantities.extend([
        v_ref, model, s_q, k_q, acl, mff, ana, eig, flags, eta, eta_d, u_lqt, u_pi, u_54,
    ]);
}

fn rel_diag2(ours: &Matrix2<f64>, theirs: &M2) -> f64 {
    nan_max([
        rel_each(&[ours[(0, 0)], ours[(1, 1)]], &[theirs[0][0], theirs[1][1]]),
        (ours[(0, 1)] - theirs[0][1]).abs(),
        (ours[(1, 0)] - theirs[1][0]).abs(),
    ])
}

/// The SDRE solver and input a case describes (the file's options over `default_options`,
/// the case's K_t, D_t, β, K_e, U and any repeated parameter over `params`).
pub fn sdre_for(setup: &Setup, c: &SdreCase) -> (Option<Sdre>, SdreInput) {
    let p = &setup.file.params;
    let d = &setup.file.sdre.default_options;
    let o = &c.options;
    let k_e = c.K_e.unwrap_or(p.K_e);
    // Spec §4 rule 4 (1 N/m floor) only where the file itself falls back in (0, 1) N/m.
    let kt_floor = if !c.solvable && c.K_t > 0.0 && c.K_t < 1.0 {
        1.0
    } else {
        0.0
    };
    let params = SdreParams {
        q_layout: o.q_layout.or(d.q_layout).unwrap_or(QLayout::AsPrinted),
        q_clamp: o.q_clamp.or(d.q_clamp).unwrap_or(true),
        ff_weight: o.ff_weight.or(d.ff_weight).unwrap_or(FfWeight::QTot),
        b_inverse: o.b_inverse.or(d.b_inverse).unwrap_or(BInverse::Pinv),
        acl_a: o.acl_a.or(d.acl_a).unwrap_or(AclA::AU),
        kt_floor,
        m: c.M_t.unwrap_or(p.M_t),
        k_e,
        u: c.U_Ke.unwrap_or(p.U_Ke_frac * k_e),
        beta: c.beta_f.unwrap_or(p.beta_f),
        q_x: c.q_x.unwrap_or(p.q_x),
        q_xdot: c.q_xdot.unwrap_or(p.q_xdot),
        q_intf: c.q_intf.unwrap_or(p.q_intf),
        g_x: c.g_x.unwrap_or(p.g_x),
        g_intf: c.g_intf.unwrap_or(p.g_intf),
        xdot_max: c.xdot_max.unwrap_or(p.xdot_max),
        f_ref: c.f_ref.unwrap_or(p.f_ref),
        ..SdreParams::default()
    };
    let i = &c.inputs;
    let input = SdreInput {
        f_hat: i.f_hat,
        xdot: i.xdot,
        x: i.x,
        int_f_hat: i.int_f_hat,
        int_f_ref: i.int_f_ref,
        k_t: c.K_t,
        d_t: c.D_t,
    };
    (Sdre::new(params).ok(), input)
}

/// Sum of the magnitudes of the terms of each App. B coefficient (the scale it is judged on).
fn quartic_term_scale(s: &SdreSolution) -> [f64; 5] {
    let b1 = s.b_f[0];
    let (a11, a12, a32) = (s.a_fu[(0, 0)], s.a_fu[(0, 1)], s.a_fu[(2, 1)]);
    let (q1, q2, q3) = (s.q_tot[(0, 0)], s.q_tot[(1, 1)], s.q_tot[(2, 2)]);
    let r3 = q3.abs().sqrt();
    let b2 = b1 * b1;
    let b4 = b2 * b2;
    [
        (b4 * b2 / 4.0).abs(),
        (a11 * b4).abs(),
        (a11 * a11 * b2).abs() + (b4 * q1 / 2.0).abs() + (a12 * b2).abs(),
        (a11 * b2 * q1).abs() + (2.0 * a11 * a12).abs() + (2.0 * a32 * b1 * r3).abs(),
        (b2 * q1 * q1 / 4.0).abs()
            + (a12 * q1).abs()
            + (2.0 * a11 * a32 * r3 / b1).abs()
            + q2.abs(),
    ]
}

/// The SDRE section's quantities, one report each.
struct SdreReports {
    model: QuantityReport,
    weights: QuantityReport,
    quartic: QuantityReport,
    s11: QuantityReport,
    s_f: QuantityReport,
    gains: QuantityReport,
    acl: QuantityReport,
    eig: QuantityReport,
    eta: QuantityReport,
    eta_d: QuantityReport,
    eta_d51: QuantityReport,
    flags: QuantityReport,
    /// Per-case values compared as columns at the end: (id, ours, reference).
    rows_u: Vec<(String, f64, f64)>,
    rows_xd: Vec<(String, f64, f64)>,
    rows_u51: Vec<(String, f64, f64)>,
    rows_inte: Vec<(String, f64, f64)>,
}

impl SdreReports {
    fn new(t: &Tolerances) -> Self {
        let sec = "sdre";
        Self {
            model: QuantityReport::new(sec, "sdre.A_f_A_fU_b_DeltaA", t.sdre, "rel"),
            weights: QuantityReport::new(sec, "sdre.Q_f_F_f_Q_tot", t.sdre, "rel"),
            quartic: QuantityReport::new(sec, "sdre.quartic_F1_F5", t.quartic, "rel"),
            s11: QuantityReport::new(sec, "sdre.selected_s11", t.sdre, "rel"),
            s_f: QuantityReport::new(sec, "sdre.S_f", t.sdre, "rel"),
            gains: QuantityReport::new(sec, "sdre.K_G1_G2_G3", t.sdre, "rel"),
            acl: QuantityReport::new(sec, "sdre.A_cl", t.sdre, "rel"),
            eig: QuantityReport::new(sec, "sdre.eigenvalues", t.eigen, "eig"),
            eta: QuantityReport::new(sec, "sdre.eta_eta_ref", t.sdre, "rel"),
            eta_d: QuantityReport::new(sec, "sdre.eta_d", t.sdre, "rel"),
            eta_d51: QuantityReport::new(sec, "sdre.eta_d_literal51", t.sdre, "rel"),
            flags: QuantityReport::new(sec, "sdre.flags", 0.0, "flag"),
            rows_u: Vec::new(),
            rows_xd: Vec::new(),
            rows_u51: Vec::new(),
            rows_inte: Vec::new(),
        }
    }

    /// The model, weights and η of eqs. (40)-(49), the classification flags, and the values
    /// compared as columns: everything a case has, solvable or not.
    fn record_linearisation(&mut self, id: &str, s: &SdreSolution, c: &SdreCase) {
        self.model.record(
            id,
            nan_max([
                rel_mat(&s.a_f, &c.A_f),
                rel_mat(&s.a_fu, &c.A_fU),
                rel_slice(s.b_f.as_slice(), &c.b_f),
                rel_mat(&s.delta_a, &c.Delta_A),
            ]),
        );
        let mut w = rel_diag(&s.q_f, &c.Q_f);
        if let Some(ff) = &c.F_f {
            w = nan_max([w, rel_diag(&s.f_f, ff)]);
        }
        if let Some(qt) = &c.Q_tot {
            w = nan_max([w, rel_diag(&s.q_tot, qt)]);
        }
        self.weights.record(id, w);
        self.eta.record(
            id,
            nan_max([
                rel_slice(s.eta.as_slice(), &c.eta),
                rel_slice(s.eta_ref.as_slice(), &c.eta_ref),
            ]),
        );
        // Stabilizable: b_f != 0 and K_e + U != 0 (det of the controllability matrix is
        // b1³ a32); otherwise the ∫f integrator (eigenvalue 0) is uncontrollable.
        let stabilizable = s.b_f[0] != 0.0 && s.a_fu[(2, 1)] != 0.0;
        flag(&mut self.flags, id, stabilizable == c.stabilizable);
        flag(&mut self.flags, id, s.solvable == c.solvable);
        if let Some(psd) = c.Q_tot_psd {
            let ours = (0..3).all(|i| s.q_tot[(i, i)] >= 0.0);
            flag(&mut self.flags, id, ours == psd);
        }
        if let (Some(det), true) = (c.detectable, s.solvable) {
            // With Q_tot diagonal PSD: the unobservable directions are the e_i with q_i = 0;
            // A_fU's marginal mode is the integrator (e3), seen iff q3 > 0, and its other
            // modes are stable for D, K_e + U > 0.
            let ours = s.q_tot[(2, 2)] > 0.0
                && (s.a_fu[(0, 0)] < 0.0 && s.a_fu[(0, 1)] < 0.0
                    || s.q_tot[(0, 0)] > 0.0 && s.q_tot[(1, 1)] > 0.0);
            flag(&mut self.flags, id, ours == det);
        }
        self.rows_u.push((id.to_string(), s.u, c.u));
        self.rows_xd.push((id.to_string(), s.x_d, c.x_d));
        if let Some(v) = c.int_e_f {
            self.rows_inte.push((id.to_string(), s.int_e_f, v));
        }
    }

    /// The solved case: the quartic and s11 of App. B, S_f (eq. 47), the gains (eq. 39), the
    /// closed loop and its eigenvalues, the set-point terms of eqs. (50)-(51).
    fn record_solution(&mut self, id: &str, s: &SdreSolution, c: &SdreCase) {
        if let Some(a) = &c.analytic {
            let scale = quartic_term_scale(s);
            let e = nan_max(
                s.quartic
                    .iter()
                    .zip(&a.quartic_F1_F5)
                    .zip(scale)
                    .map(|((o, r), sc)| (o - r).abs() / sc.max(r.abs()).max(f64::MIN_POSITIVE)),
            );
            self.quartic.record(id, e);
            if let Some(sel) = a.selected_s11 {
                self.s11.record(id, rel_each(&[s.s11], &[sel]));
            }
        }
        if let Some(sf) = &c.S_f {
            self.s_f.record(id, rel_sym(&s.s, sf));
            if let Some(psd) = c.S_f_psd {
                let ev = s.s.symmetric_eigenvalues();
                let tol = 1e-12 * ev.amax();
                flag(&mut self.flags, id, ev.iter().all(|v| *v >= -tol) == psd);
            }
        }
        let mut g = 0.0_f64;
        if let Some(k) = &c.K {
            g = nan_max([g, rel_each(&[s.k[0], s.k[1], s.k[2]], k)]);
        }
        for (ours, theirs) in [(s.g1, c.G1), (s.g2, c.G2), (s.g3, c.G3)] {
            if let Some(v) = theirs {
                g = nan_max([g, rel_each(&[ours], &[v])]);
            }
        }
        self.gains.record(id, g);
        if let Some(a) = &c.A_cl {
            self.acl.record(id, rel_mat(&s.a_cl, a));
        }
        self.eig.record(id, eigen_error(s, c));
        if let Some(r) = &c.eta_d {
            self.eta_d.record(id, rel_slice(s.eta_d.as_slice(), r));
        }
        if let Some(r) = &c.eta_d_literal51 {
            self.eta_d51
                .record(id, rel_slice(s.eta_d_literal51.as_slice(), r));
        }
        if let Some(v) = c.u_literal51 {
            self.rows_u51.push((id.to_string(), s.u_literal51, v));
        }
    }

    /// Into the report, the per-case columns compared.
    fn finish(self, t: &Tolerances, report: &mut Report) {
        let sec = "sdre";
        let mut u_q = QuantityReport::new(sec, "sdre.u", t.sdre, "rel");
        let mut xd_q = QuantityReport::new(sec, "sdre.x_d", t.sdre, "rel");
        let mut u51 = QuantityReport::new(sec, "sdre.u_literal51", t.sdre, "rel");
        let mut inte = QuantityReport::new(sec, "sdre.int_e_f", t.sdre, "rel");
        for (rows, q) in [
            (self.rows_u, &mut u_q),
            (self.rows_xd, &mut xd_q),
            (self.rows_u51, &mut u51),
            (self.rows_inte, &mut inte),
        ] {
            let mut col = Column::new(q);
            for (id, a, b) in rows {
                col.push(&id, a, b);
            }
            col.finish();
        }
        report.quantities.extend([
            self.model,
            self.weights,
            self.quartic,
            self.s11,
            self.s_f,
            self.gains,
            self.acl,
            self.eig,
            self.eta,
            self.eta_d,
            self.eta_d51,
            u_q,
            xd_q,
            u51,
            inte,
            self.flags,
        ]);
    }
}

/// The closed loop's eigenvalues, S_f's, and the Hamiltonian's smallest |Re| against the
/// reference (the largest error).
fn eigen_error(s: &SdreSolution, c: &SdreCase) -> f64 {
    let ev = eig3(&s.a_cl);
    let mut e = 0.0_f64;
    if let Some(r) = &c.eig_A_cl {
        e = nan_max([e, eig_err(&ev, r)]);
    }
    if let Some(r) = &c.S_f_eig {
        e = nan_max([e, eig_err(&sym_eig3(&s.s), r)]);
    }
    if let Some(h) = c.hamiltonian_min_abs_real {
        // The Hamiltonian's eigenvalues are ±eig(A_cl).
        let ours = ev.iter().map(|v| v.0.abs()).fold(f64::INFINITY, f64::min);
        e = nan_max([e, (ours - h).abs() / h.abs().max(1.0)]);
    }
    e
}

fn check_sdre(setup: &Setup, report: &mut Report) {
    let f = &setup.file;
    let t = setup.tol;
    let adapt = f.params.adapt();
    let mut q = SdreReports::new(&t);
    let mut kd = QuantityReport::new("adaptation", "adaptation.sdre_K_t_D_t", t.k_d, "abs");
    for c in &f.sdre.cases {
        let id = c.id.as_str();
        let imp = adapt.impedance(c.alpha);
        kd.record(
            id,
            nan_max([(imp.k_t - c.K_t).abs(), (imp.d_t - c.D_t).abs()]),
        );
        flag(&mut q.flags, id, mode_of(&c.mode) == Some(imp.mode));
        let (sdre, input) = sdre_for(setup, c);
        let Some(sdre) = sdre else {
            for r in [&mut q.model, &mut q.s_f, &mut q.gains] {
                r.record(id, f64::NAN);
            }
            continue;
        };
        let s = sdre.solve(&input);
        if s.solvable {
            report.sdre_solved += 1;
        } else {
            report.sdre_fallbacks += 1;
        }
        q.record_linearisation(id, &s, c);
        if c.solvable && s.solvable {
            q.record_solution(id, &s, c);
        } else if c.solvable != s.solvable {
            // Results of a mismatched case cannot be compared: fail them.
            q.s_f.record(id, f64::NAN);
        }
    }
    q.finish(&t, report);
    report.quantities.push(kd);
}

fn membership_errors(
    engine: &NamedEngine,
    trace: &Trace,
    point: &FuzzyPoint,
) -> Result<f64, String> {
    let mut err = 0.0_f64;
    for (i, var) in engine.inputs.iter().enumerate() {
        for (t, term) in var.terms.iter().enumerate() {
            let key = format!("{}_{}", var.name, term);
            if let Some(v) = point.rest.get(&key) {
                let r = v
                    .as_f64()
                    .ok_or_else(|| format!("`{key}` is not a number"))?;
                err = nan_max([err, (trace.memberships[i][t] - r).abs()]);
            }
        }
    }
    for (o, var) in engine.outputs.iter().enumerate() {
        for (t, term) in var.terms.iter().enumerate() {
            let key = format!("w_{term}");
            if let Some(v) = point.rest.get(&key) {
                let r = v
                    .as_f64()
                    .ok_or_else(|| format!("`{key}` is not a number"))?;
                err = nan_max([err, (trace.activation[o][t] - r).abs()]);
            }
        }
    }
    Ok(err)
}

fn check_fuzzy(setup: &Setup, report: &mut Report) {
    let t = setup.tol;
    let sec = "fuzzy";
    let adapt = setup.file.params.adapt();
    let mut kd = QuantityReport::new("adaptation", "adaptation.fuzzy_K_t_D_t", t.k_d, "abs");
    let mut modes = QuantityReport::new("adaptation", "adaptation.fuzzy_mode", 0.0, "flag");
    let mut groups: Vec<(&'static str, &'static str, &NamedEngine, &[FuzzyPoint])> = vec![(
        "fuzzy.force_only.alpha",
        "fuzzy.force_only.mu_w",
        &setup.force_only,
        &setup.file.fuzzy.force_only.sweep,
    )];
    if let (Some(e), Some(ti)) = (&setup.two_input, &setup.file.fuzzy.two_input) {
        groups.push(("fuzzy.two_input.alpha", "fuzzy.two_input.mu_w", e, &ti.grid));
    }
    for (alpha_name, mu_name, engine, points) in groups {
        let mut alpha = QuantityReport::new(sec, alpha_name, t.alpha, "abs");
        let mut mu = QuantityReport::new(sec, mu_name, t.alpha, "abs");
        let fi = engine.input_index("force").unwrap_or(0);
        let vi = engine
            .input_index("velocity")
            .unwrap_or(if fi == 0 { 1 } else { 0 });
        for pt in points {
            let id = match pt.xdot {
                Some(v) => format!("f={},v={}", pt.f_hat, v),
                None => format!("f_hat={}", pt.f_hat),
            };
            let mut inputs = [0.0; osif_control::fuzzy::MAX_INPUTS];
            let n = engine.inputs.len();
            if let Some(s) = inputs.get_mut(fi) {
                *s = pt.f_hat.abs();
            }
            if n > 1
                && let Some(s) = inputs.get_mut(vi)
            {
                *s = pt.xdot.unwrap_or(0.0).abs();
            }
            let mut trace = Trace::default();
            let ours = match engine.engine.trace(&inputs[..n], &mut trace) {
                Ok(()) => trace.outputs[0],
                Err(_) => f64::NAN,
            };
            alpha.record(&id, (ours - pt.alpha).abs());
            match membership_errors(engine, &trace, pt) {
                Ok(e) => mu.record(&id, e),
                Err(_) => mu.record(&id, f64::NAN),
            }
            let imp = adapt.impedance(pt.alpha);
            kd.record(
                &id,
                nan_max([(imp.k_t - pt.K_t).abs(), (imp.d_t - pt.D_t).abs()]),
            );
            flag(&mut modes, &id, mode_of(&pt.mode) == Some(imp.mode));
        }
        report.quantities.extend([alpha, mu]);
    }
    report.quantities.extend([kd, modes]);
}

fn check_adaptation(setup: &Setup, report: &mut Report) {
    let t = setup.tol;
    let adapt = setup.file.params.adapt();
    let mut kd = QuantityReport::new("adaptation", "adaptation.chain_K_t_D_t", t.k_d, "abs");
    let mut modes = QuantityReport::new("adaptation", "adaptation.chain_mode", 0.0, "flag");
    for c in &setup.file.adaptation_chain {
        let id = format!("alpha={}", c.alpha);
        let imp = adapt.impedance(c.alpha);
        kd.record(
            &id,
            nan_max([(imp.k_t - c.K_t).abs(), (imp.d_t - c.D_t).abs()]),
        );
        flag(&mut modes, &id, mode_of(&c.mode) == Some(imp.mode));
    }
    report.quantities.extend([kd, modes]);
}
