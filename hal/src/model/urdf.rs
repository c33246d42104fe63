//! Building a [`Model`] from a URDF document (setup only: allocates, never runs in the loop).
//!
//! Parsing is urdf-rs's; this module turns its tree into a validated serial chain: it finds the
//! base, checks that the moving joints form a single path, merges fixed links into the moving
//! body they hang from, aligns every joint axis with its body's z axis, and validates every
//! inertial it uses.

use super::{
    BodyInertia, JointKind, JointLimits, JointModel, Model, ModelConfig, ModelError, NamedFrame,
    RigidInertia,
};
use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, SVector, Translation3, Unit, Vector3};
use std::collections::HashMap;

fn pose_to_iso(pose: &urdf_rs::Pose) -> IsometryMatrix3<f64> {
    let [x, y, z] = pose.xyz.0;
    let [roll, pitch, yaw] = pose.rpy.0;
    // URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll), which is nalgebra's from_euler_angles.
    IsometryMatrix3::from_parts(
        Translation3::new(x, y, z),
        Rotation3::from_euler_angles(roll, pitch, yaw),
    )
}

fn pose_is_finite(pose: &urdf_rs::Pose) -> bool {
    pose.xyz
        .0
        .iter()
        .chain(pose.rpy.0.iter())
        .all(|v| v.is_finite())
}

/// A rotation `A` with `A e_z = axis` (axis unit length). Identity for +z, a half turn about x
/// for -z, otherwise the shortest rotation.
fn align_z_to(axis: &Vector3<f64>) -> Matrix3<f64> {
    let z = Vector3::z();
    match Rotation3::rotation_between(&z, axis) {
        Some(r) => *r.matrix(),
        // rotation_between is undefined only for opposite vectors.
        None => *Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI).matrix(),
    }
}

fn link_inertial(link: &urdf_rs::Link) -> Result<RigidInertia, ModelError> {
    let inertial = &link.inertial;
    let i = &inertial.inertia;
    let tensor = Matrix3::new(
        i.ixx, i.ixy, i.ixz, //
        i.ixy, i.iyy, i.iyz, //
        i.ixz, i.iyz, i.izz,
    );
    if !pose_is_finite(&inertial.origin) {
        return Err(ModelError::Inertial {
            link: link.name.clone(),
            problem: super::InertiaProblem::NonFinite,
        });
    }
    // The inertial origin gives the COM and the orientation of the tensor's axes.
    let in_inertial_frame = RigidInertia::new(inertial.mass.value, Vector3::zeros(), tensor);
    in_inertial_frame
        .validate()
        .map_err(|problem| ModelError::Inertial {
            link: link.name.clone(),
            problem,
        })?;
    Ok(in_inertial_frame.transformed(&pose_to_iso(&inertial.origin)))
}

struct Tree<'a> {
    links: Vec<&'a urdf_rs::Link>,
    index: HashMap<&'a str, usize>,
    /// Child joints of each link, in document order.
    children: Vec<Vec<&'a urdf_rs::Joint>>,
    parent: Vec<Option<&'a urdf_rs::Joint>>,
}

impl<'a> Tree<'a> {
    fn new(robot: &'a urdf_rs::Robot) -> Result<Self, ModelError> {
        let mut index = HashMap::new();
        for (i, link) in robot.links.iter().enumerate() {
            if index.insert(link.name.as_str(), i).is_some() {
                return Err(ModelError::DuplicateLink(link.name.clone()));
            }
        }
        let n = robot.links.len();
        let mut children = vec![Vec::new(); n];
        let mut parent: Vec<Option<&urdf_rs::Joint>> = vec![None; n];
        let mut parent_link: Vec<Option<usize>> = vec![None; n];
        for joint in &robot.joints {
            let find = |name: &str| {
                index
                    .get(name)
                    .copied()
                    .ok_or_else(|| ModelError::JointLinkUnknown {
                        joint: joint.name.clone(),
                        link: name.to_string(),
                    })
            };
            let p = find(&joint.parent.link)?;
            let c = find(&joint.child.link)?;
            if let Some(first) = parent[c] {
                return Err(ModelError::TwoParents {
                    link: joint.child.link.clone(),
                    first: first.name.clone(),
                    second: joint.name.clone(),
                });
            }
            parent[c] = Some(joint);
            parent_link[c] = Some(p);
            children[p].push(joint);
        }
        // With one parent per link, the walk up from a link either ends at a root or enters a
        // cycle. A cycle has no root, so unchecked it would be silently ignored (off the chain)
        // or walked forever by `build` (from a `base_link` inside it). Linear time: a walk stops
        // at the first link an earlier walk already cleared.
        let mut state = vec![0u8; n]; // 0 unseen, 1 on the current walk, 2 reaches a root
        for start in 0..n {
            let mut link = start;
            while state[link] == 0 {
                state[link] = 1;
                match parent_link[link] {
                    Some(p) => link = p,
                    None => break,
                }
            }
            if state[link] == 1 && parent_link[link].is_some() {
                return Err(ModelError::Cycle(robot.links[link].name.clone()));
            }
            let mut l = start;
            while state[l] == 1 {
                state[l] = 2;
                match parent_link[l] {
                    Some(p) => l = p,
                    None => break,
                }
            }
        }
        Ok(Self {
            links: robot.links.iter().collect(),
            index,
            children,
            parent,
        })
    }

    fn find(&self, role: &'static str, name: &str) -> Result<usize, ModelError> {
        self.index
            .get(name)
            .copied()
            .ok_or_else(|| ModelError::UnknownLink {
                role,
                name: name.to_string(),
            })
    }

    fn child_index(&self, joint: &urdf_rs::Joint) -> usize {
        // Every joint's child was resolved in `new`.
        self.index
            .get(joint.child.link.as_str())
            .copied()
            .unwrap_or(0)
    }

    /// Whether the subtree below `link` (a DAG walk is safe: every link has one parent, and
    /// the walk from a root cannot revisit a link) contains a moving joint. Iterative, so a
    /// deep URDF cannot overflow the stack; a cycle (no root reaches it) is never entered.
    fn moving_below(&self, root: usize) -> Vec<bool> {
        let n = self.links.len();
        let mut order = Vec::with_capacity(n);
        let mut stack = vec![root];
        let mut seen = vec![false; n];
        while let Some(l) = stack.pop() {
            if std::mem::replace(&mut seen[l], true) {
                continue;
            }
            order.push(l);
            for j in &self.children[l] {
                stack.push(self.child_index(j));
            }
        }
        let mut moving = vec![false; n];
        for &l in order.iter().rev() {
            moving[l] = self.children[l]
                .iter()
                .any(|j| j.joint_type != urdf_rs::JointType::Fixed || moving[self.child_index(j)]);
        }
        moving
    }
}

fn joint_kind(joint: &urdf_rs::Joint) -> Result<Option<JointKind>, ModelError> {
    use urdf_rs::JointType as T;
    match joint.joint_type {
        T::Fixed => Ok(None),
        T::Revolute | T::Continuous => Ok(Some(JointKind::Revolute)),
        T::Prismatic => Ok(Some(JointKind::Prismatic)),
        T::Floating | T::Planar | T::Spherical => Err(ModelError::UnsupportedJoint {
            joint: joint.name.clone(),
            kind: format!("{:?}", joint.joint_type).to_lowercase(),
        }),
    }
}

pub(super) fn build<const N: usize>(
    text: &str,
    config: &ModelConfig,
) -> Result<Model<N>, ModelError> {
    const { assert!(N > 0, "a model needs at least one moving joint") };
    let robot =
        urdf_rs::read_from_string(text).map_err(|e| ModelError::Malformed(e.to_string()))?;
    let tree = Tree::new(&robot)?;
    let base = find_base(&tree, config)?;
    check_config(config)?;
    let moving = tree.moving_below(base);
    let chain = Chain::walk(&tree, base, &moving)?;
    chain.check_dof_and_mass(N)?;
    let (flange, tcp) = flange_and_tcp(&tree, config, &chain, N - 1)?;
    let armature = armature::<N>(config)?;
    let mut model = chain.into_model::<N>(config, flange, tcp);
    model.set_armature(armature)?;
    model
        .set_payload(config.payload)
        .map_err(ModelError::Payload)?;
    Ok(model)
}

/// The configured base link, or else the tree's only root.
fn find_base(tree: &Tree<'_>, config: &ModelConfig) -> Result<usize, ModelError> {
    if let Some(name) = &config.base_link {
        return tree.find("base", name);
    }
    let roots: Vec<usize> = (0..tree.links.len())
        .filter(|&l| tree.parent[l].is_none())
        .collect();
    match roots.as_slice() {
        [r] => Ok(*r),
        _ => Err(ModelError::NoSingleRoot(
            roots.iter().map(|&r| tree.links[r].name.clone()).collect(),
        )),
    }
}

/// The configured gravity and TCP offset are finite.
fn check_config(config: &ModelConfig) -> Result<(), ModelError> {
    if !config.gravity.iter().all(|g| g.is_finite()) {
        return Err(ModelError::NonFiniteConfig { field: "gravity" });
    }
    if !super::is_finite_pose(&config.tcp_offset) {
        return Err(ModelError::NonFiniteConfig {
            field: "tcp_offset",
        });
    }
    Ok(())
}

/// One step of the walk from the base: a link, the body it is fixed to (`None`: the base),
/// and the pose of the link frame in that body frame.
type Visit = (usize, Option<usize>, IsometryMatrix3<f64>);

/// The serial chain found by walking the tree from the base: one entry per moving joint (in
/// chain order) in each `Vec` but `frames`, which holds every link reached.
struct Chain {
    joints: Vec<JointModel>,
    /// Each moving body's inertia, the fixed links hanging from it merged in (URDF frame).
    bodies: Vec<RigidInertia>,
    /// (lower, upper, velocity, effort).
    limits: Vec<(f64, f64, f64, f64)>,
    joint_names: Vec<String>,
    /// The child link of each moving joint.
    link_names: Vec<String>,
    frames: Vec<NamedFrame>,
}

impl Chain {
    /// Walks the tree from `base` (`moving`: [`Tree::moving_below`]), merging fixed links into
    /// the moving body they hang from and starting a new body at each moving joint.
    fn walk(tree: &Tree<'_>, base: usize, moving: &[bool]) -> Result<Self, ModelError> {
        let mut chain = Self {
            joints: Vec::new(),
            bodies: Vec::new(),
            limits: Vec::new(),
            joint_names: Vec::new(),
            link_names: Vec::new(),
            frames: Vec::new(),
        };
        let mut stack: Vec<Visit> = vec![(base, None, IsometryMatrix3::identity())];
        while let Some((link, body, body_t_link)) = stack.pop() {
            chain.add_link(tree, link, body, &body_t_link)?;
            check_one_moving_branch(tree, link, moving)?;
            // Push in reverse so the document order is kept for frames; the chain order does
            // not depend on it (there is at most one moving branch per link).
            for joint in tree.children[link].iter().rev() {
                let placement = body_t_link * joint_origin(joint)?;
                let child = tree.child_index(joint);
                match joint_kind(joint)? {
                    None => stack.push((child, body, placement)),
                    Some(kind) => {
                        let link_in_body = chain.add_joint(joint, kind, &placement)?;
                        stack.push((child, Some(chain.joints.len() - 1), link_in_body));
                    }
                }
            }
        }
        Ok(chain)
    }

    /// Records `link`'s frame and merges its inertial into the body it is fixed to.
    fn add_link(
        &mut self,
        tree: &Tree<'_>,
        link: usize,
        body: Option<usize>,
        body_t_link: &IsometryMatrix3<f64>,
    ) -> Result<(), ModelError> {
        self.frames.push(NamedFrame {
            name: tree.links[link].name.clone(),
            body,
            placement: *body_t_link,
        });
        if let Some(b) = body {
            let inertial = link_inertial(tree.links[link])?;
            self.bodies[b] = self.bodies[b].combined(&inertial.transformed(body_t_link));
        }
        Ok(())
    }

    /// Adds the moving `joint` at `placement` (its origin in the parent body frame) and a new,
    /// empty body after it. The body frame is the joint frame turned so its axis is z: parent
    /// body * placement * align. Returns the pose of the child link frame in the new body
    /// frame (align^T).
    fn add_joint(
        &mut self,
        joint: &urdf_rs::Joint,
        kind: JointKind,
        placement: &IsometryMatrix3<f64>,
    ) -> Result<IsometryMatrix3<f64>, ModelError> {
        let axis = joint_axis(joint)?;
        let align = align_z_to(&axis);
        self.joints.push(JointModel {
            kind,
            rot: placement.rotation.matrix() * align,
            pos: placement.translation.vector,
            align,
        });
        self.limits.push(joint_limits(joint)?);
        self.joint_names.push(joint.name.clone());
        self.link_names.push(joint.child.link.clone());
        self.bodies.push(RigidInertia::ZERO);
        Ok(IsometryMatrix3::from_parts(
            Translation3::identity(),
            Rotation3::from_matrix_unchecked(align.transpose()),
        ))
    }

    /// The chain has `dof` moving joints, and every moving body has mass.
    fn check_dof_and_mass(&self, dof: usize) -> Result<(), ModelError> {
        if self.joints.len() != dof {
            return Err(ModelError::DofMismatch {
                expected: dof,
                found: self.joints.len(),
                joints: self.joint_names.clone(),
            });
        }
        for (i, b) in self.bodies.iter().enumerate() {
            if b.mass <= 0.0 {
                return Err(ModelError::MasslessBody {
                    joint: self.joint_names[i].clone(),
                    link: self.link_names[i].clone(),
                });
            }
        }
        Ok(())
    }

    /// The model (armature zero, no payload: set after); `N` joints (checked by
    /// [`Chain::check_dof_and_mass`]).
    fn into_model<const N: usize>(
        self,
        config: &ModelConfig,
        flange: IsometryMatrix3<f64>,
        tcp: IsometryMatrix3<f64>,
    ) -> Model<N> {
        let (joints, bodies, limits) = (&self.joints, &self.bodies, &self.limits);
        Model {
            joints: std::array::from_fn(|i| joints[i]),
            bodies_urdf: std::array::from_fn(|i| bodies[i]),
            bodies: std::array::from_fn(|i| BodyInertia::from_rigid(&bodies[i])),
            armature: SVector::zeros(),
            gravity: config.gravity,
            payload: RigidInertia::ZERO,
            flange,
            tcp,
            limits: JointLimits {
                lower: SVector::from_fn(|i, _| limits[i].0),
                upper: SVector::from_fn(|i, _| limits[i].1),
                velocity: SVector::from_fn(|i, _| limits[i].2),
                effort: SVector::from_fn(|i, _| limits[i].3),
            },
            kinds: std::array::from_fn(|i| joints[i].kind),
            frames: self.frames,
            joint_names: self.joint_names,
            link_names: self.link_names,
        }
    }
}

/// At most one child joint of `link` leads to a moving joint (`moving`: per link, whether its
/// subtree moves): the moving joints form a single path.
fn check_one_moving_branch(
    tree: &Tree<'_>,
    link: usize,
    moving: &[bool],
) -> Result<(), ModelError> {
    let moving_children: Vec<&urdf_rs::Joint> = tree.children[link]
        .iter()
        .copied()
        .filter(|j| j.joint_type != urdf_rs::JointType::Fixed || moving[tree.child_index(j)])
        .collect();
    if moving_children.len() > 1 {
        return Err(ModelError::NotSerialChain {
            link: tree.links[link].name.clone(),
            branches: moving_children.iter().map(|j| j.name.clone()).collect(),
        });
    }
    Ok(())
}

/// The joint's origin (finite) as a pose in its parent link's frame.
fn joint_origin(joint: &urdf_rs::Joint) -> Result<IsometryMatrix3<f64>, ModelError> {
    if !pose_is_finite(&joint.origin) {
        return Err(ModelError::NonFiniteJoint {
            joint: joint.name.clone(),
            field: "origin",
        });
    }
    Ok(pose_to_iso(&joint.origin))
}

/// The joint's axis, finite and non-zero, as a unit vector.
fn joint_axis(joint: &urdf_rs::Joint) -> Result<Unit<Vector3<f64>>, ModelError> {
    let axis = Vector3::from(joint.axis.xyz.0);
    if !axis.iter().all(|v| v.is_finite()) {
        return Err(ModelError::NonFiniteJoint {
            joint: joint.name.clone(),
            field: "axis",
        });
    }
    Unit::try_new(axis, 1e-12).ok_or_else(|| ModelError::ZeroAxis {
        joint: joint.name.clone(),
        axis: joint.axis.xyz.0,
    })
}

/// The flange and the TCP as poses in the last body's frame (`last`: its index): the
/// configured links (the flange by default the end of the fixed links after the last moving
/// one; the TCP by default the flange), the TCP times the configured offset.
fn flange_and_tcp(
    tree: &Tree<'_>,
    config: &ModelConfig,
    chain: &Chain,
    last: usize,
) -> Result<(IsometryMatrix3<f64>, IsometryMatrix3<f64>), ModelError> {
    let frame_on_last =
        |role: &'static str, name: &str| -> Result<IsometryMatrix3<f64>, ModelError> {
            tree.find(role, name)?;
            let not_on_last = || ModelError::NotOnLastBody {
                role,
                name: name.to_string(),
            };
            let f = chain
                .frames
                .iter()
                .find(|f| f.name == name)
                .ok_or_else(not_on_last)?;
            if f.body != Some(last) {
                return Err(not_on_last());
            }
            Ok(f.placement)
        };
    let flange_name = match &config.flange_link {
        Some(name) => name.clone(),
        None => default_flange(tree, &chain.link_names[last]),
    };
    let flange = frame_on_last("flange", &flange_name)?;
    let tcp = match &config.tcp_link {
        Some(name) => frame_on_last("tcp", name)?,
        None => flange,
    } * config.tcp_offset;
    Ok((flange, tcp))
}

/// The configured armature: none (zero) or one value per joint.
fn armature<const N: usize>(config: &ModelConfig) -> Result<SVector<f64, N>, ModelError> {
    let mut armature = SVector::<f64, N>::zeros();
    match config.armature.len() {
        0 => {}
        n if n == N => armature.copy_from_slice(&config.armature),
        found => return Err(ModelError::ArmatureLength { expected: N, found }),
    }
    Ok(armature)
}

/// From the last moving body's link, follow fixed joints while there is exactly one.
fn default_flange(tree: &Tree<'_>, last_link: &str) -> String {
    let mut link = tree.index.get(last_link).copied().unwrap_or(0);
    loop {
        match tree.children[link].as_slice() {
            [only] if only.joint_type == urdf_rs::JointType::Fixed => {
                link = tree.child_index(only);
            }
            _ => return tree.links[link].name.clone(),
        }
    }
}

fn joint_limits(joint: &urdf_rs::Joint) -> Result<(f64, f64, f64, f64), ModelError> {
    let l = &joint.limit;
    let bad = |reason: String| ModelError::BadLimits {
        joint: joint.name.clone(),
        reason,
    };
    let (lower, upper) = if joint.joint_type == urdf_rs::JointType::Continuous {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        (l.lower, l.upper)
    };
    if lower.is_nan() || upper.is_nan() || lower >= upper {
        return Err(bad(format!(
            "position range [{lower}, {upper}] is empty (a missing <limit> element?)"
        )));
    }
    if l.velocity.is_nan() || l.effort.is_nan() || l.velocity < 0.0 || l.effort < 0.0 {
        return Err(bad(format!(
            "velocity {} and effort {} must be >= 0",
            l.velocity, l.effort
        )));
    }
    // A zero velocity/effort limit means "not given" in URDF practice: treat as unlimited.
    let positive_or_inf = |v: f64| if v > 0.0 { v } else { f64::INFINITY };
    Ok((
        lower,
        upper,
        positive_or_inf(l.velocity),
        positive_or_inf(l.effort),
    ))
}
