//! Scenario files (`config/scenarios/*.toml`): what the simulated world is.
//!
//! Sections and keys (every key optional, defaults in brackets):
//! * `[robot]` `urdf` [the built-in Panda, `models/panda.urdf`; a relative path is relative
//!   to the scenario file's directory, then to the directories above it], `q0` [ready pose],
//!   `tcp_offset` (TCP in the flange frame, m) [(0, 0, 0.1034) with the hand, else 0], `hand`
//!   [true], `armature` (kg m², one number for all joints or seven) [0.1], `payload_mass` (kg,
//!   undeclared carried part) [0], `payload_com` (flange frame, m) [0], `mass_error_frac` [0],
//!   `com_error_m` [0].
//! * `[sim]` `physics_dt` (s, must divide 1 ms) [1e-4], `seed` [0], `friction` (true friction
//!   as a multiple of the Gaz model the firmware compensates) [1].
//! * `[sensors]` `q_noise_std` [2e-5], `q_resolution` [2π/2^20], `dq_noise_std` [2e-3],
//!   `dq_filter_hz` [0: off], `tau_noise_std` [0.05].
//! * `[environment]` `kind = "none" | "surface" | "shaft"` ["none"];
//!   `[environment.surface]` `height` [3 cm below the TCP at q0], `normal` [(0, 0, 1)],
//!   `stiffness` [1e4], `restitution` [0.5], `friction` [0.3];
//!   `[environment.shaft]` `x`, `y` [under the TCP at q0], `top` [3 cm below the TCP], `clearance`
//!   [1e-4], `chamfer` [1e-3], `depth` [0.02], `misalignment_x`, `misalignment_y` [0], and the
//!   material keys of the surface section, `stiffness`, `restitution`, `friction`.
//!
//! Unknown keys are refused; every number is checked finite and within a physical range, and
//! an error names the key and the range.
//!
//! Model error (the true plant vs the firmware's nominal model): every moving link's mass and
//! inertia are scaled by `1 + mass_error_frac`, and its COM is moved by `com_error_m` in a
//! direction drawn from `seed` (a fixed per-link direction, its own random stream: the same seed
//! gives the same robot). The payload is carried by the true arm only (not declared to the
//! firmware). The hand is declared: both models carry it.

use crate::contact::{ContactMaterial, EnvironmentKind, Shaft, Surface};
use crate::sensors::SensorConfig;
use nalgebra::{IsometryMatrix3, Rotation3, Translation3, Vector2, Vector3};
use osif_hal::model::{ModelConfig, ModelError, PandaModel, RigidInertia};
use osif_hal::{DOF, JointVector};
use rand::RngExt;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Deserialize;
use std::path::{Path, PathBuf};

pub use osif_hal::panda::{HAND_COM, HAND_INERTIA, HAND_MASS, HAND_TCP_Z, READY_Q as READY_POSE};

/// Why a scenario could not be loaded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario file {path}: {reason}")]
    Io { path: String, reason: String },
    /// TOML syntax, an unknown key, or a value of the wrong type (the message names it).
    #[error("scenario: {0}")]
    Parse(String),
    #[error("scenario key {key} = {value} is not finite")]
    NonFinite { key: String, value: f64 },
    #[error("scenario key {key} = {value} is out of range [{min}, {max}]{unit}")]
    OutOfRange {
        key: String,
        value: f64,
        min: f64,
        max: f64,
        unit: &'static str,
    },
    #[error("scenario key {key}: {reason}")]
    Invalid { key: String, reason: String },
    /// Neither a file nor a built-in name ([`crate::builtin::ScenarioSource::locate`]).
    #[error(
        "scenario '{given}': no such file (relative to {cwd}) and no built-in scenario of that \
         name; built-in: {builtins} (`osif builtin list` prints them)"
    )]
    NotFound {
        given: String,
        cwd: String,
        builtins: String,
    },
    #[error(
        "scenario key robot.urdf: '{path}' not found (tried {tried:?}); give a path relative to \
         the scenario file, or remove the key for the built-in Panda"
    )]
    UrdfNotFound { path: String, tried: Vec<String> },
    #[error("scenario key robot.urdf: the URDF '{path}' does not fit this simulator: {source}")]
    Model { path: String, source: ModelError },
}

fn parse_err(e: impl std::fmt::Display) -> ScenarioError {
    ScenarioError::Parse(e.to_string())
}

// ---- the file as written -------------------------------------------------------------------

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileScenario {
    #[serde(default)]
    robot: FileRobot,
    #[serde(default)]
    sim: FileSim,
    #[serde(default)]
    sensors: FileSensors,
    #[serde(default)]
    environment: FileEnvironment,
}

#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Armature {
    All(f64),
    PerJoint([f64; DOF]),
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRobot {
    urdf: Option<String>,
    q0: Option<[f64; DOF]>,
    tcp_offset: Option<[f64; 3]>,
    hand: Option<bool>,
    armature: Option<Armature>,
    payload_mass: Option<f64>,
    payload_com: Option<[f64; 3]>,
    mass_error_frac: Option<f64>,
    com_error_m: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSim {
    physics_dt: Option<f64>,
    seed: Option<u64>,
    friction: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSensors {
    q_noise_std: Option<f64>,
    q_resolution: Option<f64>,
    dq_noise_std: Option<f64>,
    dq_filter_hz: Option<f64>,
    tau_noise_std: Option<f64>,
}

#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
enum Kind {
    #[default]
    None,
    Surface,
    Shaft,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileEnvironment {
    #[serde(default)]
    kind: Kind,
    surface: Option<FileSurface>,
    shaft: Option<FileShaft>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileSurface {
    height: Option<f64>,
    normal: Option<[f64; 3]>,
    stiffness: Option<f64>,
    restitution: Option<f64>,
    friction: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileShaft {
    x: Option<f64>,
    y: Option<f64>,
    top: Option<f64>,
    clearance: Option<f64>,
    chamfer: Option<f64>,
    depth: Option<f64>,
    misalignment_x: Option<f64>,
    misalignment_y: Option<f64>,
    stiffness: Option<f64>,
    restitution: Option<f64>,
    friction: Option<f64>,
}

// ---- the validated scenario ----------------------------------------------------------------

/// The environment as configured (heights may still depend on the TCP at q0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EnvironmentConfig {
    None,
    Surface {
        /// None: 3 cm below the TCP at q0.
        height: Option<f64>,
        normal: Vector3<f64>,
        material: ContactMaterial,
    },
    Shaft {
        /// None: under the TCP at q0.
        xy: Option<Vector2<f64>>,
        /// None: 3 cm below the TCP at q0.
        top: Option<f64>,
        clearance: f64,
        chamfer: f64,
        depth: f64,
        misalignment: Vector2<f64>,
        material: ContactMaterial,
    },
}

/// Which URDF a scenario's arm is built from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum UrdfSource {
    /// The shipped Panda built into the binary ([`osif_hal::panda::URDF`]; no `robot.urdf`).
    BuiltinPanda,
    /// A URDF file (`robot.urdf`, resolved).
    File(PathBuf),
}

impl std::fmt::Display for UrdfSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::BuiltinPanda => f.write_str("the built-in Panda (models/panda.urdf)"),
            Self::File(p) => write!(f, "{}", p.display()),
        }
    }
}

impl UrdfSource {
    /// The URDF document.
    fn text(&self) -> Result<std::borrow::Cow<'static, str>, ModelError> {
        match self {
            Self::BuiltinPanda => Ok(osif_hal::panda::URDF.into()),
            Self::File(p) => {
                std::fs::read_to_string(p)
                    .map(Into::into)
                    .map_err(|e| ModelError::Io {
                        path: p.display().to_string(),
                        reason: e.to_string(),
                    })
            }
        }
    }
}

/// A validated scenario. Build the simulator with [`crate::SimHal::from_scenario`].
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The arm's URDF.
    pub urdf: UrdfSource,
    pub q0: JointVector,
    /// TCP position in the flange frame, m.
    pub tcp_offset: Vector3<f64>,
    pub hand: bool,
    pub armature: JointVector,
    pub payload_mass: f64,
    pub payload_com: Vector3<f64>,
    pub mass_error_frac: f64,
    pub com_error_m: f64,
    pub physics_dt: f64,
    pub seed: u64,
    pub friction: f64,
    pub sensors: SensorConfig,
    pub environment: EnvironmentConfig,
}

struct Checker;

impl Checker {
    fn num(
        key: &str,
        v: Option<f64>,
        default: f64,
        min: f64,
        max: f64,
        unit: &'static str,
    ) -> Result<f64, ScenarioError> {
        let value = v.unwrap_or(default);
        if !value.is_finite() {
            return Err(ScenarioError::NonFinite {
                key: key.into(),
                value,
            });
        }
        if !(min..=max).contains(&value) {
            return Err(ScenarioError::OutOfRange {
                key: key.into(),
                value,
                min,
                max,
                unit,
            });
        }
        Ok(value)
    }

    fn arr<const K: usize>(
        key: &str,
        v: [f64; K],
        min: f64,
        max: f64,
        unit: &'static str,
    ) -> Result<[f64; K], ScenarioError> {
        for (i, x) in v.iter().enumerate() {
            Self::num(&format!("{key}[{i}]"), Some(*x), 0.0, min, max, unit)?;
        }
        Ok(v)
    }
}

fn material(
    section: &str,
    stiffness: Option<f64>,
    restitution: Option<f64>,
    friction: Option<f64>,
) -> Result<ContactMaterial, ScenarioError> {
    let k = Checker::num(
        &format!("environment.{section}.stiffness"),
        stiffness,
        1e4,
        100.0,
        1e6,
        " N/m",
    )?;
    let e = Checker::num(
        &format!("environment.{section}.restitution"),
        restitution,
        0.5,
        0.01,
        1.0,
        "",
    )?;
    let mu = Checker::num(
        &format!("environment.{section}.friction"),
        friction,
        0.3,
        0.0,
        2.0,
        "",
    )?;
    Ok(ContactMaterial::new(k, e, mu))
}

// ---- checking the file's sections -----------------------------------------------------------

/// `[robot]` checked (all but the URDF path, which is resolved on its own).
struct CheckedRobot {
    q0: JointVector,
    tcp_offset: Vector3<f64>,
    hand: bool,
    armature: JointVector,
    payload_mass: f64,
    payload_com: Vector3<f64>,
    mass_error_frac: f64,
    com_error_m: f64,
}

impl FileRobot {
    fn check(&self) -> Result<CheckedRobot, ScenarioError> {
        let q0 = JointVector::from(Checker::arr(
            "robot.q0",
            self.q0.unwrap_or(READY_POSE),
            -10.0,
            10.0,
            " rad",
        )?);
        let hand = self.hand.unwrap_or(true);
        let tcp_default = if hand {
            [0.0, 0.0, HAND_TCP_Z]
        } else {
            [0.0; 3]
        };
        let tcp_offset = Vector3::from(Checker::arr(
            "robot.tcp_offset",
            self.tcp_offset.unwrap_or(tcp_default),
            -0.5,
            0.5,
            " m",
        )?);
        let armature = self.armature()?;
        let payload_mass = Checker::num(
            "robot.payload_mass",
            self.payload_mass,
            0.0,
            0.0,
            3.0,
            " kg (the Panda's rated payload)",
        )?;
        let payload_com = Vector3::from(Checker::arr(
            "robot.payload_com",
            self.payload_com.unwrap_or([0.0; 3]),
            -0.3,
            0.3,
            " m",
        )?);
        let mass_error_frac = Checker::num(
            "robot.mass_error_frac",
            self.mass_error_frac,
            0.0,
            -0.5,
            0.5,
            "",
        )?;
        let com_error_m =
            Checker::num("robot.com_error_m", self.com_error_m, 0.0, 0.0, 0.05, " m")?;
        Ok(CheckedRobot {
            q0,
            tcp_offset,
            hand,
            armature,
            payload_mass,
            payload_com,
            mass_error_frac,
            com_error_m,
        })
    }

    /// One number for all joints or seven; 0.1 kg m² each by default.
    fn armature(&self) -> Result<JointVector, ScenarioError> {
        Ok(match &self.armature {
            None => JointVector::repeat(0.1),
            Some(Armature::All(a)) => JointVector::repeat(Checker::num(
                "robot.armature",
                Some(*a),
                0.0,
                0.0,
                10.0,
                " kg m^2",
            )?),
            Some(Armature::PerJoint(a)) => {
                JointVector::from(Checker::arr("robot.armature", *a, 0.0, 10.0, " kg m^2")?)
            }
        })
    }
}

impl FileSim {
    /// (physics_dt, seed, friction); the physics step must divide the 1 ms control cycle.
    fn check(&self) -> Result<(f64, u64, f64), ScenarioError> {
        let physics_dt = Checker::num("sim.physics_dt", self.physics_dt, 1e-4, 1e-6, 1e-3, " s")?;
        let n = 1e-3 / physics_dt;
        if (n - n.round()).abs() > 1e-6 {
            return Err(ScenarioError::Invalid {
                key: "sim.physics_dt".into(),
                reason: format!("{physics_dt} s does not divide the 1 ms control cycle"),
            });
        }
        let seed = self.seed.unwrap_or(0);
        let friction = Checker::num("sim.friction", self.friction, 1.0, 0.0, 10.0, "")?;
        Ok((physics_dt, seed, friction))
    }
}

impl FileSensors {
    fn check(&self) -> Result<SensorConfig, ScenarioError> {
        Ok(SensorConfig {
            q_noise_std: Checker::num(
                "sensors.q_noise_std",
                self.q_noise_std,
                2e-5,
                0.0,
                1e-2,
                " rad",
            )?,
            q_resolution: Checker::num(
                "sensors.q_resolution",
                self.q_resolution,
                2.0 * std::f64::consts::PI / f64::from(1u32 << 20),
                0.0,
                1e-2,
                " rad",
            )?,
            dq_noise_std: Checker::num(
                "sensors.dq_noise_std",
                self.dq_noise_std,
                2e-3,
                0.0,
                1.0,
                " rad/s",
            )?,
            dq_filter_hz: Checker::num(
                "sensors.dq_filter_hz",
                self.dq_filter_hz,
                0.0,
                0.0,
                500.0,
                " Hz (0: off; 500 is the Nyquist rate of the 1 kHz loop)",
            )?,
            tau_noise_std: Checker::num(
                "sensors.tau_noise_std",
                self.tau_noise_std,
                0.05,
                0.0,
                10.0,
                " N m",
            )?,
        })
    }
}

/// A section given for another environment kind is an error.
fn stray(given: bool, name: &str) -> Result<(), ScenarioError> {
    if given {
        Err(ScenarioError::Invalid {
            key: format!("environment.{name}"),
            reason: format!("given but environment.kind is not \"{name}\""),
        })
    } else {
        Ok(())
    }
}

impl FileEnvironment {
    fn check(&self) -> Result<EnvironmentConfig, ScenarioError> {
        match self.kind {
            Kind::None => {
                stray(self.surface.is_some(), "surface")?;
                stray(self.shaft.is_some(), "shaft")?;
                Ok(EnvironmentConfig::None)
            }
            Kind::Surface => {
                stray(self.shaft.is_some(), "shaft")?;
                self.surface
                    .as_ref()
                    .unwrap_or(&FileSurface::default())
                    .check()
            }
            Kind::Shaft => {
                stray(self.surface.is_some(), "surface")?;
                self.shaft.as_ref().unwrap_or(&FileShaft::default()).check()
            }
        }
    }
}

impl FileSurface {
    fn check(&self) -> Result<EnvironmentConfig, ScenarioError> {
        let height = match self.height {
            None => None,
            Some(h) => Some(Checker::num(
                "environment.surface.height",
                Some(h),
                0.0,
                -1.5,
                2.0,
                " m",
            )?),
        };
        let n = Vector3::from(Checker::arr(
            "environment.surface.normal",
            self.normal.unwrap_or([0.0, 0.0, 1.0]),
            -1e3,
            1e3,
            "",
        )?);
        if n.norm() < 1e-6 {
            return Err(ScenarioError::Invalid {
                key: "environment.surface.normal".into(),
                reason: "has zero length".into(),
            });
        }
        Ok(EnvironmentConfig::Surface {
            height,
            normal: n.normalize(),
            material: material("surface", self.stiffness, self.restitution, self.friction)?,
        })
    }
}

impl FileShaft {
    fn check(&self) -> Result<EnvironmentConfig, ScenarioError> {
        let opt = |key: &str, v: Option<f64>, min: f64, max: f64| match v {
            None => Ok(None),
            Some(v) => Checker::num(key, Some(v), 0.0, min, max, " m").map(Some),
        };
        let x = opt("environment.shaft.x", self.x, -1.5, 1.5)?;
        let y = opt("environment.shaft.y", self.y, -1.5, 1.5)?;
        let xy = match (x, y) {
            (None, None) => None,
            (Some(x), Some(y)) => Some(Vector2::new(x, y)),
            _ => {
                return Err(ScenarioError::Invalid {
                    key: "environment.shaft.x".into(),
                    reason: "give both x and y, or neither (under the TCP)".into(),
                });
            }
        };
        let m = |key: &str, v: Option<f64>| Checker::num(key, v, 0.0, -0.05, 0.05, " m");
        Ok(EnvironmentConfig::Shaft {
            xy,
            top: opt("environment.shaft.top", self.top, -1.5, 2.0)?,
            clearance: Checker::num(
                "environment.shaft.clearance",
                self.clearance,
                1e-4,
                0.0,
                0.01,
                " m",
            )?,
            chamfer: Checker::num(
                "environment.shaft.chamfer",
                self.chamfer,
                1e-3,
                0.0,
                0.02,
                " m",
            )?,
            depth: Checker::num("environment.shaft.depth", self.depth, 0.02, 1e-4, 0.2, " m")?,
            misalignment: Vector2::new(
                m("environment.shaft.misalignment_x", self.misalignment_x)?,
                m("environment.shaft.misalignment_y", self.misalignment_y)?,
            ),
            material: material("shaft", self.stiffness, self.restitution, self.friction)?,
        })
    }
}

impl Scenario {
    /// Loads and validates a scenario file; `robot.urdf` is resolved against its directory
    /// and the directories above it.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_toml_str(&text, dir)
    }

    /// Parses and validates scenario text; `robot.urdf` is resolved against `base_dir` and the
    /// directories above it.
    pub fn from_toml_str(text: &str, base_dir: &Path) -> Result<Self, ScenarioError> {
        let f: FileScenario = toml::from_str(text).map_err(parse_err)?;
        let urdf = match &f.robot.urdf {
            None => UrdfSource::BuiltinPanda,
            Some(rel) => UrdfSource::File(resolve_urdf(rel, base_dir)?),
        };
        let robot = f.robot.check()?;
        let (physics_dt, seed, friction) = f.sim.check()?;
        let sensors = f.sensors.check()?;
        let environment = f.environment.check()?;
        let scenario = Scenario {
            urdf,
            q0: robot.q0,
            tcp_offset: robot.tcp_offset,
            hand: robot.hand,
            armature: robot.armature,
            payload_mass: robot.payload_mass,
            payload_com: robot.payload_com,
            mass_error_frac: robot.mass_error_frac,
            com_error_m: robot.com_error_m,
            physics_dt,
            seed,
            friction,
            sensors,
            environment,
        };
        scenario.check_q0_within_limits()?;
        Ok(scenario)
    }

    /// q0 against the URDF's limits (needs the model).
    fn check_q0_within_limits(&self) -> Result<(), ScenarioError> {
        let nominal = self.nominal_model()?;
        let lim = nominal.limits();
        for i in 0..DOF {
            if self.q0[i] < lim.lower[i] || self.q0[i] > lim.upper[i] {
                return Err(ScenarioError::OutOfRange {
                    key: format!("robot.q0[{i}]"),
                    value: self.q0[i],
                    min: lim.lower[i],
                    max: lim.upper[i],
                    unit: " rad (the URDF's joint limits)",
                });
            }
        }
        Ok(())
    }

    fn model_err(&self, source: ModelError) -> ScenarioError {
        ScenarioError::Model {
            path: self.urdf.to_string(),
            source,
        }
    }

    fn model_config(&self, payload: RigidInertia) -> ModelConfig {
        let rot = if self.hand {
            Rotation3::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_4)
        } else {
            Rotation3::identity()
        };
        ModelConfig {
            tcp_offset: IsometryMatrix3::from_parts(Translation3::from(self.tcp_offset), rot),
            armature: self.armature.iter().copied().collect(),
            payload,
            ..ModelConfig::default()
        }
    }

    /// The Franka Hand in the flange frame (zero without a hand).
    pub fn hand_inertia(&self) -> RigidInertia {
        if !self.hand {
            return RigidInertia::ZERO;
        }
        osif_hal::panda::hand_inertia()
    }

    /// The firmware's (nominal) model: the URDF, the hand, the armature; no payload, no error.
    pub fn nominal_model(&self) -> Result<PandaModel, ScenarioError> {
        let text = self.urdf.text().map_err(|e| self.model_err(e))?;
        PandaModel::from_urdf_str(&text, &self.model_config(self.hand_inertia()))
            .map_err(|e| self.model_err(e))
    }

    /// The true model: the nominal one with the link mass and COM errors and the payload.
    pub fn true_model(&self) -> Result<PandaModel, ScenarioError> {
        let payload = self.hand_inertia().combined(&RigidInertia::point_mass(
            self.payload_mass,
            self.payload_com,
        ));
        let config = self.model_config(payload);
        let text = self.urdf.text().map_err(|e| self.model_err(e))?;
        if self.mass_error_frac == 0.0 && self.com_error_m == 0.0 {
            return PandaModel::from_urdf_str(&text, &config).map_err(|e| self.model_err(e));
        }
        let mut robot = urdf_rs::read_from_string(&text)
            .map_err(|e| self.model_err(ModelError::Malformed(e.to_string())))?;
        // The moving links: take them from a nominal build so fixed base links stay as they are.
        let nominal = PandaModel::from_urdf_str(&text, &config).map_err(|e| self.model_err(e))?;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        // Own stream: the model error must not shift the sensor noise sequence or vice versa.
        rng.set_stream(1);
        let s = 1.0 + self.mass_error_frac;
        for name in nominal.link_names() {
            let dir = Vector3::new(
                rng.sample::<f64, _>(StandardNormal),
                rng.sample::<f64, _>(StandardNormal),
                rng.sample::<f64, _>(StandardNormal),
            );
            let dir = dir.try_normalize(1e-12).unwrap_or_else(Vector3::x);
            if let Some(link) = robot.links.iter_mut().find(|l| &l.name == name) {
                let inl = &mut link.inertial;
                inl.mass.value *= s;
                let t = &mut inl.inertia;
                for v in [
                    &mut t.ixx, &mut t.ixy, &mut t.ixz, &mut t.iyy, &mut t.iyz, &mut t.izz,
                ] {
                    *v *= s;
                }
                // The COM moves in the link frame; the inertial origin is the COM.
                let xyz = &mut inl.origin.xyz.0;
                for k in 0..3 {
                    xyz[k] += self.com_error_m * dir[k];
                }
            }
        }
        let modified = urdf_rs::write_to_string(&robot)
            .map_err(|e| self.model_err(ModelError::Malformed(e.to_string())))?;
        PandaModel::from_urdf_str(&modified, &config).map_err(|e| self.model_err(e))
    }
}

fn resolve_urdf(rel: &str, base_dir: &Path) -> Result<PathBuf, ScenarioError> {
    let p = Path::new(rel);
    if p.is_absolute() {
        return if p.is_file() {
            Ok(p.to_path_buf())
        } else {
            Err(ScenarioError::UrdfNotFound {
                path: rel.into(),
                tried: vec![rel.into()],
            })
        };
    }
    let mut tried = Vec::new();
    for dir in base_dir.ancestors() {
        let candidate = dir.join(p);
        if candidate.is_file() {
            return Ok(candidate);
        }
        tried.push(candidate.display().to_string());
    }
    Err(ScenarioError::UrdfNotFound {
        path: rel.into(),
        tried,
    })
}

/// Builds the environment for a scenario; defaults that depend on the TCP use `tcp` (the TCP
/// position at q0).
pub(crate) fn build_environment(cfg: &EnvironmentConfig, tcp: &Vector3<f64>) -> EnvironmentKind {
    match *cfg {
        EnvironmentConfig::None => EnvironmentKind::None,
        EnvironmentConfig::Surface {
            height,
            normal,
            material,
        } => EnvironmentKind::Surface(Surface {
            normal,
            height: height.unwrap_or(normal.dot(tcp) - 0.03),
            material,
        }),
        EnvironmentConfig::Shaft {
            xy,
            top,
            clearance,
            chamfer,
            depth,
            misalignment,
            material,
        } => EnvironmentKind::Shaft(Shaft {
            axis: xy.unwrap_or(Vector2::new(tcp.x, tcp.y)),
            top: top.unwrap_or(tcp.z - 0.03),
            clearance,
            chamfer,
            depth,
            misalignment,
            material,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repo() -> &'static Path {
        Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
    }

    fn parse(text: &str) -> Result<Scenario, ScenarioError> {
        Scenario::from_toml_str(text, repo())
    }

    fn invalid_key(text: &str) -> Option<String> {
        match parse(text) {
            Err(ScenarioError::Invalid { key, .. } | ScenarioError::OutOfRange { key, .. }) => {
                Some(key)
            }
            _ => None,
        }
    }

    #[test]
    fn every_key_reaches_its_field() {
        let s = parse(
            "[robot]\nq0 = [0.0, -0.7, 0.0, -2.3, 0.0, 1.6, 0.8]\ntcp_offset = [0.0, 0.0, 0.2]\n\
             hand = false\narmature = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]\npayload_mass = 0.5\n\
             payload_com = [0.0, 0.0, 0.05]\nmass_error_frac = 0.1\ncom_error_m = 0.01\n\
             [sim]\nphysics_dt = 5e-4\nseed = 7\nfriction = 2.0\n\
             [sensors]\nq_noise_std = 1e-4\nq_resolution = 1e-5\ndq_noise_std = 1e-3\n\
             dq_filter_hz = 100.0\ntau_noise_std = 0.1\n\
             [environment]\nkind = \"shaft\"\n[environment.shaft]\nx = 0.5\ny = 0.1\n\
             top = 0.2\nclearance = 2e-4\nchamfer = 2e-3\ndepth = 0.03\n\
             misalignment_x = 0.001\nmisalignment_y = -0.002\nstiffness = 2e4\n\
             restitution = 0.4\nfriction = 0.2\n",
        )
        .unwrap();
        assert_eq!(s.q0[3], -2.3);
        assert_eq!(s.tcp_offset.z, 0.2);
        assert!(!s.hand);
        assert_eq!(s.armature[6], 0.7);
        assert_eq!((s.payload_mass, s.payload_com.z), (0.5, 0.05));
        assert_eq!((s.mass_error_frac, s.com_error_m), (0.1, 0.01));
        assert_eq!((s.physics_dt, s.seed, s.friction), (5e-4, 7, 2.0));
        let c = &s.sensors;
        assert_eq!(
            (
                c.q_noise_std,
                c.q_resolution,
                c.dq_noise_std,
                c.dq_filter_hz,
                c.tau_noise_std
            ),
            (1e-4, 1e-5, 1e-3, 100.0, 0.1)
        );
        assert_eq!(
            s.environment,
            EnvironmentConfig::Shaft {
                xy: Some(Vector2::new(0.5, 0.1)),
                top: Some(0.2),
                clearance: 2e-4,
                chamfer: 2e-3,
                depth: 0.03,
                misalignment: Vector2::new(0.001, -0.002),
                material: ContactMaterial::new(2e4, 0.4, 0.2),
            }
        );
        let surface = parse(
            "[environment]\nkind = \"surface\"\n[environment.surface]\nheight = 0.4\n\
             normal = [0.0, 0.0, 2.0]\n",
        )
        .unwrap();
        assert_eq!(
            surface.environment,
            EnvironmentConfig::Surface {
                height: Some(0.4),
                normal: Vector3::z(),
                material: ContactMaterial::new(1e4, 0.5, 0.3),
            }
        );
        let defaults = parse("").unwrap();
        assert!(defaults.hand);
        assert_eq!(defaults.armature, JointVector::repeat(0.1));
        assert_eq!(defaults.environment, EnvironmentConfig::None);
    }

    #[test]
    fn each_section_refuses_what_it_cannot_use() {
        let cases = [
            ("[sim]\nphysics_dt = 3e-4\n", "sim.physics_dt"),
            ("[robot]\narmature = 11.0\n", "robot.armature"),
            ("[robot]\ncom_error_m = 0.1\n", "robot.com_error_m"),
            ("[sensors]\ndq_filter_hz = 501.0\n", "sensors.dq_filter_hz"),
            (
                "[environment]\nkind = \"shaft\"\n[environment.shaft]\nx = 0.5\n",
                "environment.shaft.x",
            ),
            (
                "[environment]\nkind = \"shaft\"\n[environment.surface]\nheight = 0.1\n",
                "environment.surface",
            ),
            (
                "[environment]\nkind = \"shaft\"\n[environment.shaft]\nmisalignment_y = 0.1\n",
                "environment.shaft.misalignment_y",
            ),
            (
                "[robot]\nq0 = [0.0, -0.7, 0.0, 0.0, 0.0, 1.6, 0.8]\n",
                "robot.q0[3]",
            ),
        ];
        for (text, key) in cases {
            assert_eq!(invalid_key(text).as_deref(), Some(key), "{text}");
        }
    }
}
