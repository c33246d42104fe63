//! Checks the robot model against golden kinematics/dynamics values (schema
//! `panda-dynamics-reference/1`, computed by Pinocchio and re-checked with MuJoCo).
//!
//! Used by the `model-check` binary and by the golden tests, so both judge the same way.

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};
use osif_hal::DOF;
use osif_hal::model::{ModelConfig, ModelError, PandaModel};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;

/// The schema this module reads.
pub const SCHEMA: &str = "panda-dynamics-reference/1";

/// Tolerances of the reference README (absolute unless noted).
pub mod tolerance {
    pub const POSITION_M: f64 = 1e-10;
    pub const ROTATION: f64 = 1e-10;
    pub const JACOBIAN: f64 = 1e-10;
    pub const MASS_MATRIX: f64 = 1e-10;
    pub const TORQUE_NM: f64 = 1e-9;
    /// Relative: `|err| / max(1, ‖fd_ddq‖∞)`.
    pub const FD_RELATIVE: f64 = 1e-8;
}

#[derive(Debug, Clone, Deserialize)]
pub struct RefModel {
    pub joint_names: Vec<String>,
    pub base_frame: String,
    pub ee_frame: String,
    pub gravity: [f64; 3],
    #[serde(default)]
    pub urdf_sha256: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct RefFrame {
    pub position: [f64; 3],
    pub rotation: [[f64; 3]; 3],
}

#[derive(Debug, Clone, Deserialize)]
pub struct RefFlange {
    pub position: [f64; 3],
    pub rotation: [[f64; 3]; 3],
    pub quat_wxyz: [f64; 4],
}

#[derive(Debug, Clone, Deserialize)]
pub struct RefConfig {
    pub id: String,
    pub q: [f64; DOF],
    pub dq: [f64; DOF],
    pub ddq: [f64; DOF],
    pub flange: RefFlange,
    #[serde(default)]
    pub link_frames: BTreeMap<String, RefFrame>,
    pub jacobian: [[f64; DOF]; 6],
    pub mass_matrix: [[f64; DOF]; DOF],
    pub gravity: [f64; DOF],
    pub coriolis: [f64; DOF],
    pub nonlinear_effects: [f64; DOF],
    pub tau_rnea: [f64; DOF],
    pub fd_tau: [f64; DOF],
    pub fd_ddq: [f64; DOF],
}

/// A parsed reference file.
#[derive(Debug, Clone, Deserialize)]
pub struct Reference {
    pub schema: String,
    pub model: RefModel,
    pub configs: Vec<RefConfig>,
}

/// Why a reference file could not be used (the `model-check` exit code 2).
#[derive(Debug)]
pub enum LoadError {
    Io(String, std::io::Error),
    /// Not valid JSON or not of the schema's shape; names the key path.
    Malformed(String),
    WrongSchema(String),
    Model(ModelError),
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(p, e) => write!(f, "cannot read {p}: {e}"),
            Self::Malformed(m) => write!(f, "malformed reference file: {m}"),
            Self::WrongSchema(s) => write!(f, "schema is '{s}', expected '{SCHEMA}'"),
            Self::Model(e) => write!(f, "cannot build the model for this file: {e}"),
        }
    }
}

impl std::error::Error for LoadError {}

/// Parses a reference document; errors name the offending key path
/// (e.g. `configs[3].mass_matrix[6]: invalid length 6, expected an array of length 7`).
pub fn parse_reference(text: &str) -> Result<Reference, LoadError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    let reference: Reference = serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        LoadError::Malformed(if path == "." {
            inner.to_string()
        } else {
            format!("at `{path}`: {inner}")
        })
    })?;
    if reference.schema != SCHEMA {
        return Err(LoadError::WrongSchema(reference.schema));
    }
    if reference.configs.is_empty() {
        return Err(LoadError::Malformed("`configs` is empty".into()));
    }
    if reference.model.joint_names.len() != DOF {
        return Err(LoadError::Malformed(format!(
            "at `model.joint_names`: {} names, expected {DOF}",
            reference.model.joint_names.len()
        )));
    }
    Ok(reference)
}

/// Reads and parses a reference file.
pub fn load_reference(path: &str) -> Result<Reference, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|e| LoadError::Io(path.to_string(), e))?;
    parse_reference(&text)
}

/// Builds the model the way the reference file describes it: base and flange frames, gravity,
/// no armature, no payload, TCP at the flange. Checks the joint names match.
pub fn model_for(reference: &Reference, urdf_text: &str) -> Result<PandaModel, LoadError> {
    let config = ModelConfig {
        base_link: Some(reference.model.base_frame.clone()),
        flange_link: Some(reference.model.ee_frame.clone()),
        gravity: Vector3::from(reference.model.gravity),
        ..ModelConfig::default()
    };
    let model = PandaModel::from_urdf_str(urdf_text, &config).map_err(LoadError::Model)?;
    if model.joint_names() != reference.model.joint_names.as_slice() {
        return Err(LoadError::Malformed(format!(
            "at `model.joint_names`: {:?} do not match the URDF's moving joints {:?}",
            reference.model.joint_names,
            model.joint_names()
        )));
    }
    Ok(model)
}

/// The worst error found for one quantity over all configurations.
#[derive(Debug, Clone, PartialEq)]
pub struct QuantityReport {
    pub name: &'static str,
    /// Tolerance on `max_abs` (or on `max_rel` when `relative`).
    pub tolerance: f64,
    pub relative: bool,
    pub max_abs: f64,
    pub max_rel: f64,
    /// Configuration id with the largest judged error.
    pub worst: String,
    pub compared: usize,
}

impl QuantityReport {
    fn new(name: &'static str, tolerance: f64, relative: bool) -> Self {
        Self {
            name,
            tolerance,
            relative,
            max_abs: 0.0,
            max_rel: 0.0,
            worst: String::from("-"),
            compared: 0,
        }
    }

    /// Records one comparison: `abs` error and the reference magnitude it is relative to.
    fn record(&mut self, id: &str, abs: f64, scale: f64) {
        let rel = abs / scale.max(f64::MIN_POSITIVE);
        let judged = if self.relative { rel } else { abs };
        let worst_so_far = if self.relative {
            self.max_rel
        } else {
            self.max_abs
        };
        // A NaN (a failed evaluation) is the worst error there is and must fail the check.
        let worse = judged > worst_so_far || (judged.is_nan() && !worst_so_far.is_nan());
        if self.compared == 0 || worse {
            self.worst = id.to_string();
        }
        self.max_abs = if abs.is_nan() {
            f64::NAN
        } else {
            self.max_abs.max(abs)
        };
        self.max_rel = if rel.is_nan() {
            f64::NAN
        } else {
            self.max_rel.max(rel)
        };
        self.compared += 1;
    }

    pub fn passed(&self) -> bool {
        let judged = if self.relative {
            self.max_rel
        } else {
            self.max_abs
        };
        self.compared > 0 && judged <= self.tolerance
    }
}

/// Results for every quantity.
#[derive(Debug, Clone)]
pub struct Report {
    pub configs: usize,
    pub quantities: Vec<QuantityReport>,
}

impl Report {
    pub fn passed(&self) -> bool {
        self.quantities.iter().all(QuantityReport::passed)
    }

    pub fn get(&self, name: &str) -> Option<&QuantityReport> {
        self.quantities.iter().find(|q| q.name == name)
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<22} {:>11} {:>11} {:>11}  {:<10} {:>5}  result",
            "quantity", "max abs", "max rel", "tolerance", "worst", "n"
        )?;
        for q in &self.quantities {
            writeln!(
                f,
                "{:<22} {:>11.3e} {:>11.3e} {:>8.0e}{} {:<10} {:>5}  {}",
                q.name,
                q.max_abs,
                q.max_rel,
                q.tolerance,
                if q.relative { "rel" } else { "abs" },
                q.worst,
                q.compared,
                if q.passed() { "ok" } else { "FAIL" }
            )?;
        }
        write!(
            f,
            "{} configurations: {}",
            self.configs,
            if self.passed() {
                "all within tolerance"
            } else {
                "OUT OF TOLERANCE"
            }
        )
    }
}

fn max_abs_diff<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
) -> f64 {
    // A NaN anywhere must show, so fold with a NaN-propagating max.
    (a - b).iter().fold(0.0_f64, |m, v| {
        if v.is_nan() || m.is_nan() {
            f64::NAN
        } else {
            m.max(v.abs())
        }
    })
}

fn inf_norm<const R: usize, const C: usize>(a: &SMatrix<f64, R, C>) -> f64 {
    a.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
}

fn rows<const R: usize, const C: usize>(rows: &[[f64; C]; R]) -> SMatrix<f64, R, C> {
    SMatrix::from_fn(|r, c| rows[r][c])
}

fn vector(v: &[f64; DOF]) -> SVector<f64, DOF> {
    SVector::from_column_slice(v)
}

/// Compares the model with every configuration of the reference.
pub fn check(model: &PandaModel, reference: &Reference) -> Report {
    use tolerance::*;
    let mut flange_pos = QuantityReport::new("flange_position", POSITION_M, false);
    let mut flange_rot = QuantityReport::new("flange_rotation", ROTATION, false);
    let mut flange_quat = QuantityReport::new("flange_quaternion", ROTATION, false);
    let mut link_pos = QuantityReport::new("link_positions", POSITION_M, false);
    let mut link_rot = QuantityReport::new("link_rotations", ROTATION, false);
    let mut jac = QuantityReport::new("jacobian", JACOBIAN, false);
    let mut mass = QuantityReport::new("mass_matrix", MASS_MATRIX, false);
    let mut grav = QuantityReport::new("gravity", TORQUE_NM, false);
    let mut cor = QuantityReport::new("coriolis", TORQUE_NM, false);
    let mut nle = QuantityReport::new("nonlinear_effects", TORQUE_NM, false);
    let mut rnea = QuantityReport::new("tau_rnea", TORQUE_NM, false);
    let mut fd = QuantityReport::new("fd_ddq", FD_RELATIVE, true);
    let mut fd_aba = QuantityReport::new("fd_ddq_aba", FD_RELATIVE, true);
    let mut roundtrip = QuantityReport::new("fd_roundtrip_ddq", FD_RELATIVE, true);

    for c in &reference.configs {
        let id = c.id.as_str();
        let q = vector(&c.q);
        let dq = vector(&c.dq);
        let ddq = vector(&c.ddq);
        let kin = model.forward_kinematics(&q);

        let p_ref = Vector3::from(c.flange.position);
        flange_pos.record(
            id,
            max_abs_diff(&kin.flange.translation.vector, &p_ref),
            1.0,
        );
        let r_ref: Matrix3<f64> = rows(&c.flange.rotation);
        flange_rot.record(id, max_abs_diff(kin.flange.rotation.matrix(), &r_ref), 1.0);
        let uq = UnitQuaternion::from_rotation_matrix(&kin.flange.rotation);
        let [w, x, y, z] = c.flange.quat_wxyz;
        let ours = uq.coords; // (x, y, z, w)
        let theirs = nalgebra::Vector4::new(x, y, z, w);
        let quat_err = max_abs_diff(&ours, &theirs).min(max_abs_diff(&(-ours), &theirs));
        flange_quat.record(id, quat_err, 1.0);

        for (name, frame) in &c.link_frames {
            match model.frame_pose(&kin, name) {
                Some(pose) => {
                    let dp = max_abs_diff(&pose.translation.vector, &Vector3::from(frame.position));
                    let dr = max_abs_diff(pose.rotation.matrix(), &rows(&frame.rotation));
                    link_pos.record(id, dp, 1.0);
                    link_rot.record(id, dr, 1.0);
                }
                // A frame the model does not have is a failure, not a skip.
                None => {
                    link_pos.record(id, f64::NAN, 1.0);
                    link_rot.record(id, f64::NAN, 1.0);
                }
            }
        }

        let j_ref = rows(&c.jacobian);
        jac.record(
            id,
            max_abs_diff(&model.flange_jacobian(&kin), &j_ref),
            inf_norm(&j_ref),
        );
        let m_ref = rows(&c.mass_matrix);
        mass.record(id, max_abs_diff(&model.crba(&q), &m_ref), inf_norm(&m_ref));

        let torque = |report: &mut QuantityReport, ours: SVector<f64, DOF>, theirs: &[f64; DOF]| {
            let theirs = vector(theirs);
            report.record(id, max_abs_diff(&ours, &theirs), inf_norm(&theirs));
        };
        torque(&mut grav, model.gravity_torque(&q), &c.gravity);
        torque(&mut cor, model.coriolis_torque(&q, &dq), &c.coriolis);
        torque(
            &mut nle,
            model.nonlinear_effects(&q, &dq),
            &c.nonlinear_effects,
        );
        torque(&mut rnea, model.rnea(&q, &dq, &ddq), &c.tau_rnea);

        let fd_ref = vector(&c.fd_ddq);
        let fd_scale = inf_norm(&fd_ref).max(1.0);
        let tau = vector(&c.fd_tau);
        let fd_err = |r: Result<SVector<f64, DOF>, _>| match r {
            Ok(v) => max_abs_diff(&v, &fd_ref),
            Err(_) => f64::NAN,
        };
        let e = fd_err(model.forward_dynamics(&q, &dq, &tau));
        fd.record(id, e, fd_scale);
        let e = fd_err(model.aba(&q, &dq, &tau));
        fd_aba.record(id, e, fd_scale);
        let back = model.aba(&q, &dq, &vector(&c.tau_rnea));
        let e = match back {
            Ok(v) => max_abs_diff(&v, &ddq),
            Err(_) => f64::NAN,
        };
        roundtrip.record(id, e, inf_norm(&ddq).max(1.0));
    }

    let mut quantities = vec![
        flange_pos,
        flange_rot,
        flange_quat,
        jac,
        mass,
        grav,
        cor,
        nle,
        rnea,
        fd,
        fd_aba,
        roundtrip,
    ];
    // Link frames are optional in the schema; report them only when the file has them.
    if link_pos.compared > 0 {
        quantities.insert(3, link_rot);
        quantities.insert(3, link_pos);
    }
    Report {
        configs: reference.configs.len(),
        quantities,
    }
}

/// SHA-256 of a byte string, lowercase hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}
