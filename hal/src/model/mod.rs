//! The rigid-body model of a serial arm, loaded from URDF.
//!
//! [`Model<N>`] holds a serial chain of `N` revolute or prismatic joints. Fixed joints are merged:
//! the inertia of every link fixed to a moving body is added to that body, and the fixed link
//! frames are kept as named frames (the flange, a tool, the TCP). A payload can be attached to the
//! flange and changed at run time.
//!
//! ## Conventions (the golden data's, Pinocchio's)
//! * Everything in the base frame (the chain's root link, `panda_link0`), gravity (0, 0, -9.81).
//! * `tau = M(q) ddq + C(q,dq) dq + g(q)`; `g(q)` is the torque that holds the arm still.
//! * The Jacobian is the geometric one of the TCP origin in base axes, linear rows first
//!   (Pinocchio's `LOCAL_WORLD_ALIGNED`): `[v; w] = J(q) dq`.
//! * Armature (reflected rotor inertia) adds to M's diagonal and to the joint's own inertia in
//!   RNEA and ABA.
//!
//! ## Internal frames
//! Each moving joint gets a *body frame* whose z axis is the joint axis (a constant rotation
//! `align` from the URDF link frame), so every joint motion is `Rz(q)` or `Tz(q)`: cheap, and
//! arbitrary URDF axes cost nothing per cycle. URDF link frames are recovered as
//! `body * align^T`.
//!
//! ## Real-time
//! After construction nothing allocates. Every method that takes `q` is RT-safe.

mod dynamics;
mod inertia;
mod kinematics;
mod mat3;
mod urdf;

pub use dynamics::DynamicsError;
pub use inertia::{InertiaProblem, RigidInertia};
pub use kinematics::Kinematics;

use nalgebra::{IsometryMatrix3, Matrix3, SMatrix, SVector, Vector3};
use std::path::Path;

/// The Panda build's model.
pub type PandaModel = Model<{ crate::DOF }>;

/// Kind of a moving joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the joint axis (URDF `revolute` and `continuous`); q in rad.
    Revolute,
    /// Translation along the joint axis; q in m.
    Prismatic,
}

/// Options for building a model from a URDF. `Default` gives the plain URDF model: base at the
/// root link, TCP at the flange, no armature, no payload, gravity (0, 0, -9.81).
#[derive(Debug, Clone, PartialEq)]
pub struct ModelConfig {
    /// Link the model is expressed in. Default: the URDF's root link.
    pub base_link: Option<String>,
    /// Link called the flange; the payload is given in its frame. It must be fixed to the last
    /// moving body. Default: from the last moving joint's child, follow fixed joints while
    /// there is exactly one (the Panda: `panda_link8`).
    pub flange_link: Option<String>,
    /// Link the TCP offset is given in (fixed to the last moving body). Default: the flange.
    pub tcp_link: Option<String>,
    /// Pose of the TCP in `tcp_link`.
    pub tcp_offset: IsometryMatrix3<f64>,
    /// Reflected rotor inertia per joint, kg m² (or kg for prismatic), added to M's diagonal.
    /// Empty means zero for every joint; otherwise one entry per moving joint.
    pub armature: Vec<f64>,
    /// Payload carried at the flange, in the flange frame.
    pub payload: RigidInertia,
    /// Gravity in the base frame, m/s².
    pub gravity: Vector3<f64>,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            base_link: None,
            flange_link: None,
            tcp_link: None,
            tcp_offset: IsometryMatrix3::identity(),
            armature: Vec::new(),
            payload: RigidInertia::ZERO,
            gravity: Vector3::new(0.0, 0.0, -9.81),
        }
    }
}

/// Why a model could not be built. Every variant names the URDF element at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    #[error("cannot read URDF file {path}: {reason}")]
    Io { path: String, reason: String },
    #[error("malformed URDF: {0}")]
    Malformed(String),
    #[error("link '{0}' is defined twice")]
    DuplicateLink(String),
    #[error("joint '{joint}' refers to unknown link '{link}'")]
    JointLinkUnknown { joint: String, link: String },
    #[error("link '{link}' has two parent joints ('{first}' and '{second}'): not a tree")]
    TwoParents {
        link: String,
        first: String,
        second: String,
    },
    #[error("the joints form a cycle through link '{0}': a URDF must be a tree")]
    Cycle(String),
    #[error("the URDF has no single root link (roots: {0:?})")]
    NoSingleRoot(Vec<String>),
    #[error("the {role} link '{name}' is not in the URDF")]
    UnknownLink { role: &'static str, name: String },
    #[error(
        "not a serial chain: at link '{link}' the moving joints branch into {branches:?}; \
         osif supports one chain of revolute/prismatic joints (fixed side branches are merged)"
    )]
    NotSerialChain { link: String, branches: Vec<String> },
    #[error(
        "joint '{joint}' has unsupported type '{kind}' (only revolute, continuous, prismatic and fixed)"
    )]
    UnsupportedJoint { joint: String, kind: String },
    #[error("joint '{joint}': {field} is not finite")]
    NonFiniteJoint { joint: String, field: &'static str },
    #[error("joint '{joint}': axis {axis:?} has zero length")]
    ZeroAxis { joint: String, axis: [f64; 3] },
    #[error("joint '{joint}': limits are inconsistent ({reason})")]
    BadLimits { joint: String, reason: String },
    #[error("link '{link}': non-physical inertial: {problem}")]
    Inertial {
        link: String,
        problem: InertiaProblem,
    },
    #[error(
        "link '{link}' (moved by joint '{joint}') has no mass: a missing <inertial> on a moving \
         body makes M(q) singular"
    )]
    MasslessBody { joint: String, link: String },
    #[error("the model has {found} moving joints {joints:?}, this build needs {expected}")]
    DofMismatch {
        expected: usize,
        found: usize,
        joints: Vec<String>,
    },
    #[error("the {role} link '{name}' is not fixed to the last moving body")]
    NotOnLastBody { role: &'static str, name: String },
    #[error("armature has {found} entries, the model has {expected} joints")]
    ArmatureLength { expected: usize, found: usize },
    #[error("armature of joint '{joint}' is {value}: must be finite and >= 0")]
    BadArmature { joint: String, value: f64 },
    #[error("payload: {0}")]
    Payload(InertiaProblem),
    #[error("{field} is not finite")]
    NonFiniteConfig { field: &'static str },
}

pub(crate) fn is_finite_pose(pose: &IsometryMatrix3<f64>) -> bool {
    pose.translation.vector.iter().all(|v| v.is_finite())
        && pose.rotation.matrix().iter().all(|v| v.is_finite())
}

/// Joint limits from the URDF (continuous joints have infinite position limits).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits<const N: usize> {
    pub lower: SVector<f64, N>,
    pub upper: SVector<f64, N>,
    /// Velocity limit, rad/s or m/s.
    pub velocity: SVector<f64, N>,
    /// Effort limit, N m or N.
    pub effort: SVector<f64, N>,
}

/// One moving joint: its placement in the parent body frame at q = 0, already aligned so that
/// the joint moves about (or along) its own z axis.
#[derive(Debug, Clone, Copy)]
pub(crate) struct JointModel {
    pub kind: JointKind,
    /// Rotation parent-body <- this body at q = 0.
    pub rot: Matrix3<f64>,
    /// Position of this body's origin in the parent body frame at q = 0.
    pub pos: Vector3<f64>,
    /// URDF link frame = body frame * align^T.
    pub align: Matrix3<f64>,
}

/// A body's inertia in the body frame, with the derived quantities the algorithms use.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct BodyInertia {
    pub mass: f64,
    pub com: Vector3<f64>,
    /// About the COM.
    pub inertia_com: Matrix3<f64>,
    /// First moment `m c`.
    pub h: Vector3<f64>,
    /// About the body origin.
    pub inertia_origin: Matrix3<f64>,
}

impl BodyInertia {
    fn from_rigid(b: &RigidInertia) -> Self {
        Self {
            mass: b.mass,
            com: b.com,
            inertia_com: b.inertia,
            h: b.com * b.mass,
            inertia_origin: b.inertia_about_origin(),
        }
    }
}

/// A named frame rigidly attached to a body (`None`: the base).
#[derive(Debug, Clone)]
pub(crate) struct NamedFrame {
    pub name: String,
    pub body: Option<usize>,
    /// Pose of the frame in its body frame.
    pub placement: IsometryMatrix3<f64>,
}

/// The rigid-body model of a serial arm with `N` moving joints. See the module docs.
#[derive(Debug, Clone)]
pub struct Model<const N: usize> {
    pub(crate) joints: [JointModel; N],
    /// Link inertias as in the URDF (fixed children merged), without payload.
    pub(crate) bodies_urdf: [RigidInertia; N],
    /// What the algorithms use: `bodies_urdf` plus the payload on the last body.
    pub(crate) bodies: [BodyInertia; N],
    pub(crate) armature: SVector<f64, N>,
    pub(crate) gravity: Vector3<f64>,
    pub(crate) payload: RigidInertia,
    /// Flange and TCP in the last body frame.
    pub(crate) flange: IsometryMatrix3<f64>,
    pub(crate) tcp: IsometryMatrix3<f64>,
    pub(crate) frames: Vec<NamedFrame>,
    pub(crate) joint_names: Vec<String>,
    pub(crate) link_names: Vec<String>,
    pub(crate) limits: JointLimits<N>,
    pub(crate) kinds: [JointKind; N],
}

impl<const N: usize> Model<N> {
    /// Loads and validates a URDF file.
    pub fn from_urdf_file(
        path: impl AsRef<Path>,
        config: &ModelConfig,
    ) -> Result<Self, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| ModelError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_urdf_str(&text, config)
    }

    /// Loads and validates a URDF document.
    pub fn from_urdf_str(text: &str, config: &ModelConfig) -> Result<Self, ModelError> {
        urdf::build(text, config)
    }

    /// Names of the moving joints, in chain order.
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }

    /// Names of the URDF links moved by each joint, in chain order.
    pub fn link_names(&self) -> &[String] {
        &self.link_names
    }

    /// Kind of each moving joint.
    pub fn joint_kinds(&self) -> &[JointKind; N] {
        &self.kinds
    }

    /// Joint limits from the URDF.
    pub fn limits(&self) -> &JointLimits<N> {
        &self.limits
    }

    /// Gravity in the base frame, m/s².
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }

    /// Armature per joint.
    pub fn armature(&self) -> &SVector<f64, N> {
        &self.armature
    }

    /// Sets the armature (reflected rotor inertia) per joint. Refuses negative or non-finite
    /// values and changes nothing then. RT-safe.
    pub fn set_armature(&mut self, armature: SVector<f64, N>) -> Result<(), ModelError> {
        if let Some(i) = armature.iter().position(|a| !a.is_finite() || *a < 0.0) {
            return Err(ModelError::BadArmature {
                joint: self.joint_names[i].clone(),
                value: armature[i],
            });
        }
        self.armature = armature;
        Ok(())
    }

    /// The payload at the flange (flange frame).
    pub fn payload(&self) -> &RigidInertia {
        &self.payload
    }

    /// Changes the payload carried at the flange (mass, COM and inertia in the flange frame),
    /// e.g. when the gripper picks up a part. A non-physical payload is refused and nothing
    /// changes. RT-safe (no allocation; `validate` runs a 3x3 eigen decomposition).
    pub fn set_payload(&mut self, payload: RigidInertia) -> Result<(), InertiaProblem> {
        payload.validate()?;
        self.payload = payload;
        let last = N - 1;
        let attached = payload.transformed(&self.flange);
        self.bodies[last] = BodyInertia::from_rigid(&self.bodies_urdf[last].combined(&attached));
        Ok(())
    }

    /// Inertia of moving body `i` (URDF links merged, payload included), in its body frame
    /// rotated to the URDF link frame of the joint's child link.
    pub fn body_inertia(&self, i: usize) -> RigidInertia {
        let b = &self.bodies[i];
        let a = self.joints[i].align;
        RigidInertia::new(b.mass, a * b.com, a * b.inertia_com * a.transpose())
    }

    /// Total mass of the moving bodies including the payload, kg.
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass).sum()
    }

    /// The TCP pose in the flange frame.
    pub fn tcp_in_flange(&self) -> IsometryMatrix3<f64> {
        self.flange.inverse() * self.tcp
    }

    /// Sets the TCP pose in the flange frame. A non-finite pose is refused and nothing
    /// changes. RT-safe.
    pub fn set_tcp_in_flange(
        &mut self,
        flange_t_tcp: IsometryMatrix3<f64>,
    ) -> Result<(), ModelError> {
        if !is_finite_pose(&flange_t_tcp) {
            return Err(ModelError::NonFiniteConfig {
                field: "tcp_offset",
            });
        }
        self.tcp = self.flange * flange_t_tcp;
        Ok(())
    }

    /// Names of all frames the model knows (every URDF link from the base on).
    pub fn frame_names(&self) -> impl Iterator<Item = &str> {
        self.frames.iter().map(|f| f.name.as_str())
    }

    /// Joint-space mass matrix M(q) including armature (CRBA). RT-safe.
    pub fn mass_matrix(&self, q: &SVector<f64, N>) -> SMatrix<f64, N, N> {
        self.crba(q)
    }
}
