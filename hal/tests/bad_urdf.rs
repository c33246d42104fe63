//! Every bad URDF or configuration gives the right typed `ModelError`, naming the element at
//! fault, and never a panic (nor a hang). The bad URDFs are the Panda file with one edit, or small
//! inline documents. A fuzz test feeds garbage and damaged Panda text to the loader.

use nalgebra::{IsometryMatrix3, Matrix3, SVector, Translation3, Vector3};
use osif_hal::model::{InertiaProblem, Model, ModelConfig, ModelError, PandaModel, RigidInertia};
use proptest::prelude::*;
use std::sync::mpsc;
use std::time::Duration;

const PANDA_URDF: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../models/panda.urdf"));

fn load(text: &str) -> Result<PandaModel, ModelError> {
    PandaModel::from_urdf_str(text, &ModelConfig::default())
}

fn load_with(text: &str, config: &ModelConfig) -> Result<PandaModel, ModelError> {
    PandaModel::from_urdf_str(text, config)
}

/// The error of loading `text`, which must fail.
fn error(text: &str) -> ModelError {
    load(text).expect_err("the URDF must be refused")
}

fn config_error(config: &ModelConfig) -> ModelError {
    load_with(PANDA_URDF, config).expect_err("the configuration must be refused")
}

/// The Panda text with `from` replaced by `to` inside the element `<{tag} name="{name}" ...>`
/// (up to its closing tag), exactly once.
fn edit(tag: &str, name: &str, from: &str, to: &str) -> String {
    let open = format!(r#"<{tag} name="{name}""#);
    let start = PANDA_URDF
        .find(&open)
        .unwrap_or_else(|| panic!("no {open}"));
    let close = format!("</{tag}>");
    let end = start
        + PANDA_URDF[start..]
            .find(&close)
            .unwrap_or_else(|| panic!("{open} not closed"))
        + close.len();
    let element = &PANDA_URDF[start..end];
    assert_eq!(
        element.matches(from).count(),
        1,
        "'{from}' must occur once in {open}"
    );
    format!(
        "{}{}{}",
        &PANDA_URDF[..start],
        element.replacen(from, to, 1),
        &PANDA_URDF[end..]
    )
}

fn edit_joint(name: &str, from: &str, to: &str) -> String {
    edit("joint", name, from, to)
}

fn edit_link(name: &str, from: &str, to: &str) -> String {
    edit("link", name, from, to)
}

/// The Panda text with `xml` added before `</robot>`.
fn with_extra(xml: &str) -> String {
    assert_eq!(PANDA_URDF.matches("</robot>").count(), 1);
    PANDA_URDF.replace("</robot>", &format!("{xml}\n</robot>"))
}

const SMALL_INERTIAL: &str = r#"<inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>"#;

fn joint_names(n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("panda_joint{i}")).collect()
}

/// Runs `f` on a thread and waits a few seconds for it. A loader that loops forever would stall
/// the suite and grow its memory without bound, so a timeout aborts the whole test process.
fn within_seconds<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(Duration::from_secs(10)) {
        Ok(v) => v,
        Err(mpsc::RecvTimeoutError::Disconnected) => panic!("the loader panicked"),
        Err(mpsc::RecvTimeoutError::Timeout) => {
            eprintln!("the loader did not return within 10 s (an endless loop): aborting");
            std::process::abort();
        }
    }
}

#[test]
fn the_unedited_panda_loads() {
    let model = load(PANDA_URDF).unwrap();
    assert_eq!(model.joint_names(), joint_names(7).as_slice());
}

// ------------------------------------------------------------------------------------------------
// Documents that are not a URDF

#[test]
fn malformed_xml_is_refused() {
    for text in [
        "",
        "not xml at all",
        r#"<robot name="x"><link name="a">"#,
        r#"<robot name="x"><link name="a"/></robo>"#,
        &PANDA_URDF[..PANDA_URDF.len() / 2],
    ] {
        assert!(
            matches!(load(text), Err(ModelError::Malformed(_))),
            "{text:?} gave {:?}",
            load(text).err()
        );
    }
}

#[test]
fn unparsable_numbers_and_missing_elements_are_malformed() {
    let cases = [
        edit_link(
            "panda_link3",
            r#"<mass value="3.228604"/>"#,
            r#"<mass value="heavy"/>"#,
        ),
        edit_link("panda_link3", r#"<mass value="3.228604"/>"#, ""),
        edit_joint("panda_joint2", r#"<parent link="panda_link1"/>"#, ""),
        edit_joint("panda_joint2", r#"type="revolute""#, r#"type="hinge""#),
        edit_joint(
            "panda_joint2",
            r#"<origin xyz="0 0 0""#,
            r#"<origin xyz="0 0""#,
        ),
    ];
    for text in &cases {
        let err = error(text);
        assert!(matches!(err, ModelError::Malformed(_)), "{err:?}");
    }
}

#[test]
fn a_missing_file_is_an_io_error() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/no_such_robot.urdf");
    let err = PandaModel::from_urdf_file(path, &ModelConfig::default()).unwrap_err();
    match err {
        ModelError::Io { path: p, reason } => {
            assert!(p.ends_with("no_such_robot.urdf"), "{p}");
            assert!(!reason.is_empty());
        }
        other => panic!("expected Io, got {other:?}"),
    }
    // The good file loads the same way.
    let good = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/panda.urdf");
    assert!(PandaModel::from_urdf_file(good, &ModelConfig::default()).is_ok());
}

// ------------------------------------------------------------------------------------------------
// Tree structure

#[test]
fn a_joint_to_an_unknown_link_is_refused() {
    let text = edit_joint(
        "panda_joint3",
        r#"<child link="panda_link3"/>"#,
        r#"<child link="panda_link33"/>"#,
    );
    assert_eq!(
        error(&text),
        ModelError::JointLinkUnknown {
            joint: "panda_joint3".into(),
            link: "panda_link33".into()
        }
    );
    let text = edit_joint(
        "panda_joint5",
        r#"<parent link="panda_link4"/>"#,
        r#"<parent link="elbow"/>"#,
    );
    assert_eq!(
        error(&text),
        ModelError::JointLinkUnknown {
            joint: "panda_joint5".into(),
            link: "elbow".into()
        }
    );
}

#[test]
fn a_link_defined_twice_is_refused() {
    let text = with_extra(r#"<link name="panda_link3"/>"#);
    assert_eq!(
        error(&text),
        ModelError::DuplicateLink("panda_link3".into())
    );
}

#[test]
fn a_link_with_two_parents_is_refused() {
    let text = with_extra(
        r#"<joint name="shortcut" type="fixed">
    <parent link="panda_link1"/>
    <child link="panda_link3"/>
  </joint>"#,
    );
    assert_eq!(
        error(&text),
        ModelError::TwoParents {
            link: "panda_link3".into(),
            first: "panda_joint3".into(),
            second: "shortcut".into()
        }
    );
}

#[test]
fn two_roots_are_refused() {
    let text = with_extra(r#"<link name="orphan"/>"#);
    assert_eq!(
        error(&text),
        ModelError::NoSingleRoot(vec!["panda_link0".into(), "orphan".into()])
    );
}

/// Links a and b joined both ways (a revolute a -> b, a fixed b -> a): a cycle, beside a proper
/// one-joint chain from the root.
const CYCLE_URDF: &str = r#"<robot name="cycle">
  <link name="root"/>
  <joint name="j" type="revolute">
    <parent link="root"/>
    <child link="arm"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/>
  </joint>
  <link name="arm">
    <inertial>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <link name="a">
    <inertial>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <link name="b"/>
  <joint name="ab" type="revolute">
    <parent link="a"/>
    <child link="b"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/>
  </joint>
  <joint name="ba" type="fixed">
    <parent link="b"/>
    <child link="a"/>
  </joint>
</robot>
"#;

#[test]
fn a_joint_cycle_is_refused_even_off_the_chain_and_from_a_base_inside_it() {
    // A base link inside the cycle must not send the loader round it forever, and a cycle off
    // the chain (unreachable from the root) must not be ignored.
    for base in [None, Some("a"), Some("b")] {
        let result = within_seconds(move || {
            let config = ModelConfig {
                base_link: base.map(String::from),
                ..ModelConfig::default()
            };
            Model::<1>::from_urdf_str(CYCLE_URDF, &config).map(|_| ())
        });
        match &result {
            Err(ModelError::Cycle(link)) => {
                assert!(link == "a" || link == "b", "{link}");
            }
            other => panic!("base {base:?}: expected a cycle error, got {other:?}"),
        }
    }
}

#[test]
fn a_chain_closed_into_a_loop_is_refused() {
    // panda_link8 -> panda_link0 closes the chain: every link has a parent.
    let text = with_extra(
        r#"<joint name="loop" type="fixed">
    <parent link="panda_link8"/>
    <child link="panda_link0"/>
  </joint>"#,
    );
    for base in [None, Some("panda_link0"), Some("panda_link4")] {
        let text = text.clone();
        let result = within_seconds(move || {
            let config = ModelConfig {
                base_link: base.map(String::from),
                ..ModelConfig::default()
            };
            PandaModel::from_urdf_str(&text, &config).map(|_| ())
        });
        assert!(
            matches!(&result, Err(ModelError::Cycle(_))),
            "base {base:?}: {result:?}"
        );
    }
}

#[test]
fn two_moving_branches_are_refused() {
    let text = with_extra(&format!(
        r#"<joint name="side_joint" type="revolute">
    <parent link="panda_link3"/>
    <child link="side_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="10"/>
  </joint>
  <link name="side_link">
    {SMALL_INERTIAL}
  </link>"#
    ));
    assert_eq!(
        error(&text),
        ModelError::NotSerialChain {
            link: "panda_link3".into(),
            branches: vec!["panda_joint4".into(), "side_joint".into()]
        }
    );
}

#[test]
fn a_moving_joint_behind_a_fixed_side_branch_is_still_a_second_branch() {
    let text = with_extra(&format!(
        r#"<joint name="bracket_joint" type="fixed">
    <parent link="panda_link3"/>
    <child link="bracket"/>
    <origin xyz="0 0.1 0" rpy="0 0 0"/>
  </joint>
  <link name="bracket"/>
  <joint name="camera_pan" type="continuous">
    <parent link="bracket"/>
    <child link="camera"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="camera">
    {SMALL_INERTIAL}
  </link>"#
    ));
    assert_eq!(
        error(&text),
        ModelError::NotSerialChain {
            link: "panda_link3".into(),
            branches: vec!["panda_joint4".into(), "bracket_joint".into()]
        }
    );
}

#[test]
fn a_fixed_side_branch_is_accepted_and_merged() {
    let plain = load(PANDA_URDF).unwrap();
    // Massless: nothing changes but a new frame.
    let massless = load(&with_extra(
        r#"<joint name="marker_joint" type="fixed">
    <parent link="panda_link3"/>
    <child link="marker"/>
    <origin xyz="0.05 0.1 -0.02" rpy="0.3 0 0"/>
  </joint>
  <link name="marker"/>"#,
    ))
    .unwrap();
    // Massive, two levels deep: a 0.5 kg box on a bracket.
    let massive = load(&with_extra(&format!(
        r#"<joint name="bracket_joint" type="fixed">
    <parent link="panda_link3"/>
    <child link="bracket"/>
    <origin xyz="0.05 0.1 -0.02" rpy="0.3 0 0"/>
  </joint>
  <link name="bracket"/>
  <joint name="box_joint" type="fixed">
    <parent link="bracket"/>
    <child link="box"/>
    <origin xyz="0 0 0.03" rpy="0 0 0"/>
  </joint>
  <link name="box">
    {SMALL_INERTIAL}
  </link>"#
    )))
    .unwrap();
    let q = SVector::<f64, 7>::from([0.3, -0.5, 0.2, -2.0, 0.4, 1.5, -0.6]);
    let dq = SVector::<f64, 7>::from_element(0.4);
    assert_eq!(massless.joint_names(), plain.joint_names());
    let dm = (massless.mass_matrix(&q) - plain.mass_matrix(&q))
        .abs()
        .max();
    let dtau = (massless.rnea(&q, &dq, &dq) - plain.rnea(&q, &dq, &dq))
        .abs()
        .max();
    assert!(
        dm < 1e-14 && dtau < 1e-13,
        "a massless link changed M by {dm:e}, RNEA by {dtau:e}"
    );
    let kin = massless.forward_kinematics(&q);
    let marker = massless.frame_pose(&kin, "marker").unwrap();
    let link3 = massless.link_pose(&kin, 2).unwrap();
    let origin = IsometryMatrix3::from_parts(
        Translation3::new(0.05, 0.1, -0.02),
        nalgebra::Rotation3::from_euler_angles(0.3, 0.0, 0.0),
    );
    let err = (marker.to_homogeneous() - (link3 * origin).to_homogeneous())
        .abs()
        .max();
    assert!(err < 1e-15, "marker frame error {err:e}");

    assert_eq!(massive.joint_names(), plain.joint_names());
    assert!((massive.total_mass() - plain.total_mass() - 0.5).abs() < 1e-12);
    assert!((massive.body_inertia(2).mass - plain.body_inertia(2).mass - 0.5).abs() < 1e-12);
    let kin = massive.forward_kinematics(&q);
    assert!(massive.frame_pose(&kin, "box").is_some());
    // The box's weight is felt by the joints below it, and not by those above.
    let dg = massive.gravity_torque(&q) - plain.gravity_torque(&q);
    assert!(dg.rows(3, 4).iter().all(|v| *v == 0.0), "{dg}");
    assert!(dg.rows(0, 3).abs().max() > 1e-3, "{dg}");
}

#[test]
fn a_base_link_inside_the_chain_gives_the_sub_chain() {
    let config = ModelConfig {
        base_link: Some("panda_link3".into()),
        ..ModelConfig::default()
    };
    let sub = Model::<4>::from_urdf_str(PANDA_URDF, &config).unwrap();
    assert_eq!(
        sub.joint_names(),
        [
            "panda_joint4",
            "panda_joint5",
            "panda_joint6",
            "panda_joint7"
        ]
    );
    assert!(!sub.frame_names().any(|f| f == "panda_link2"));
    // The full chain does not fit in four joints' worth of model.
    assert!(matches!(
        Model::<4>::from_urdf_str(PANDA_URDF, &ModelConfig::default()),
        Err(ModelError::DofMismatch {
            expected: 4,
            found: 7,
            ..
        })
    ));
}

// ------------------------------------------------------------------------------------------------
// Joints

#[test]
fn unsupported_joint_types_are_refused() {
    for kind in ["floating", "planar", "spherical"] {
        let text = edit_joint(
            "panda_joint3",
            r#"type="revolute""#,
            &format!(r#"type="{kind}""#),
        );
        assert_eq!(
            error(&text),
            ModelError::UnsupportedJoint {
                joint: "panda_joint3".into(),
                kind: kind.into()
            }
        );
    }
}

#[test]
fn a_zero_axis_is_refused() {
    for axis in ["0 0 0", "0 1e-14 0"] {
        let text = edit_joint(
            "panda_joint5",
            r#"<axis xyz="0 0 1"/>"#,
            &format!(r#"<axis xyz="{axis}"/>"#),
        );
        match error(&text) {
            ModelError::ZeroAxis { joint, axis: a } => {
                assert_eq!(joint, "panda_joint5");
                assert!(a.iter().all(|v| v.abs() < 1e-13), "{a:?}");
            }
            other => panic!("axis {axis}: expected ZeroAxis, got {other:?}"),
        }
    }
}

#[test]
fn a_non_finite_joint_origin_or_axis_is_refused() {
    let cases = [
        (
            edit_joint("panda_joint3", r#"xyz="0 -0.316 0""#, r#"xyz="0 NaN 0""#),
            "panda_joint3",
            "origin",
        ),
        (
            edit_joint(
                "panda_joint6",
                r#"rpy="1.5707963267948966 0 0""#,
                r#"rpy="inf 0 0""#,
            ),
            "panda_joint6",
            "origin",
        ),
        (
            edit_joint("panda_joint8", r#"xyz="0 0 0.107""#, r#"xyz="0 0 nan""#),
            "panda_joint8",
            "origin",
        ),
        (
            edit_joint(
                "panda_joint2",
                r#"<axis xyz="0 0 1"/>"#,
                r#"<axis xyz="0 nan 1"/>"#,
            ),
            "panda_joint2",
            "axis",
        ),
        (
            edit_joint(
                "panda_joint7",
                r#"<axis xyz="0 0 1"/>"#,
                r#"<axis xyz="0 0 -inf"/>"#,
            ),
            "panda_joint7",
            "axis",
        ),
    ];
    for (text, joint, field) in &cases {
        assert_eq!(
            error(text),
            ModelError::NonFiniteJoint {
                joint: joint.to_string(),
                field
            }
        );
    }
}

#[test]
fn inconsistent_joint_limits_are_refused() {
    for limit in [r#"lower="1" upper="-1""#, r#"lower="nan" upper="1""#] {
        let text = edit_joint("panda_joint2", r#"lower="-1.7628" upper="1.7628""#, limit);
        match error(&text) {
            ModelError::BadLimits { joint, .. } => assert_eq!(joint, "panda_joint2"),
            other => panic!("{limit}: expected BadLimits, got {other:?}"),
        }
    }
    let text = edit_joint("panda_joint2", r#"velocity="2.175""#, r#"velocity="NaN""#);
    assert!(matches!(error(&text), ModelError::BadLimits { joint, .. } if joint == "panda_joint2"));
}

#[test]
fn a_continuous_joint_has_no_position_limits() {
    let text = edit_joint("panda_joint7", r#"type="revolute""#, r#"type="continuous""#);
    let model = load(&text).unwrap();
    assert_eq!(model.limits().lower[6], f64::NEG_INFINITY);
    assert_eq!(model.limits().upper[6], f64::INFINITY);
}

// ------------------------------------------------------------------------------------------------
// Inertials

const LINK4_MASS: &str = r#"<mass value="3.587895"/>"#;
const LINK4_TENSOR: &str = concat!(
    r#"<inertia ixx="0.025853" ixy="0.007796" ixz="-0.001332" "#,
    r#"iyy="0.019552" iyz="0.008641" izz="0.028323"/>"#
);

fn inertial_error(text: &str) -> InertiaProblem {
    match error(text) {
        ModelError::Inertial { link, problem } => {
            assert_eq!(link, "panda_link4");
            problem
        }
        other => panic!("expected an Inertial error, got {other:?}"),
    }
}

#[test]
fn negative_mass_is_refused() {
    let text = edit_link("panda_link4", LINK4_MASS, r#"<mass value="-1"/>"#);
    assert_eq!(inertial_error(&text), InertiaProblem::NegativeMass(-1.0));
}

#[test]
fn non_finite_mass_tensor_or_com_is_refused() {
    for text in [
        edit_link("panda_link4", LINK4_MASS, r#"<mass value="NaN"/>"#),
        edit_link("panda_link4", LINK4_MASS, r#"<mass value="inf"/>"#),
        edit_link("panda_link4", r#"izz="0.028323""#, r#"izz="nan""#),
        edit_link(
            "panda_link4",
            r#"xyz="-0.05317 0.104419 0.027454""#,
            r#"xyz="-0.05317 nan 0.027454""#,
        ),
        edit_link(
            "panda_link4",
            r#"<origin xyz="-0.05317 0.104419 0.027454" rpy="0 0 0"/>"#,
            r#"<origin xyz="-0.05317 0.104419 0.027454" rpy="0 inf 0"/>"#,
        ),
    ] {
        assert_eq!(inertial_error(&text), InertiaProblem::NonFinite);
    }
}

#[test]
fn an_inertia_tensor_that_is_not_positive_definite_is_refused() {
    for tensor in [
        r#"<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="-0.01"/>"#,
        r#"<inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0"/>"#,
        r#"<inertia ixx="0.02" ixy="0.03" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>"#,
    ] {
        let text = edit_link("panda_link4", LINK4_TENSOR, tensor);
        assert!(
            matches!(inertial_error(&text), InertiaProblem::NotPositiveDefinite(v) if v <= 0.0),
            "{tensor}"
        );
    }
}

#[test]
fn principal_moments_violating_the_triangle_inequality_are_refused() {
    let text = edit_link(
        "panda_link4",
        LINK4_TENSOR,
        r#"<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.05"/>"#,
    );
    match inertial_error(&text) {
        InertiaProblem::TriangleInequality(p) => {
            let expected = [0.01, 0.01, 0.05];
            assert!(
                p.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-15),
                "{p:?}"
            );
        }
        other => panic!("expected TriangleInequality, got {other:?}"),
    }
    // The equality case (a thin rod) is a real body and is accepted.
    let rod = edit_link(
        "panda_link4",
        LINK4_TENSOR,
        r#"<inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.0201"/>"#,
    );
    assert!(load(&rod).is_ok());
}

#[test]
fn zero_mass_with_a_tensor_is_refused() {
    let text = edit_link("panda_link4", LINK4_MASS, r#"<mass value="0"/>"#);
    assert_eq!(inertial_error(&text), InertiaProblem::MasslessWithInertia);
}

const LINK7_INERTIAL: &str = concat!(
    r#"<mass value="0.735522"/>"#,
    "\n      ",
    r#"<inertia ixx="0.012516" ixy="-0.000428" ixz="-0.001196" "#,
    r#"iyy="0.010027" iyz="-0.000741" izz="0.004815"/>"#
);
const ZERO_INERTIAL: &str = r#"<mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>"#;

#[test]
fn a_moving_link_without_inertial_is_a_massless_body() {
    let start = PANDA_URDF.find(r#"<link name="panda_link5">"#).unwrap();
    let end = start + PANDA_URDF[start..].find("</link>").unwrap() + "</link>".len();
    let text = format!(
        r#"{}<link name="panda_link5"/>{}"#,
        &PANDA_URDF[..start],
        &PANDA_URDF[end..]
    );
    assert_eq!(
        error(&text),
        ModelError::MasslessBody {
            joint: "panda_joint5".into(),
            link: "panda_link5".into()
        }
    );
    // Zero mass and zero tensor is the same thing.
    let text = edit_link("panda_link7", LINK7_INERTIAL, ZERO_INERTIAL);
    assert_eq!(
        error(&text),
        ModelError::MasslessBody {
            joint: "panda_joint7".into(),
            link: "panda_link7".into()
        }
    );
    // But a massless moving link carrying a massive fixed child is a body with mass.
    let text = with_extra(&format!(
        r#"<joint name="weight_joint" type="fixed">
    <parent link="panda_link8"/>
    <child link="weight"/>
  </joint>
  <link name="weight">
    {SMALL_INERTIAL}
  </link>"#
    ));
    let text = text.replace(LINK7_INERTIAL, ZERO_INERTIAL);
    let model = load(&text).unwrap();
    assert!((model.body_inertia(6).mass - 0.5).abs() < 1e-15);
}

// ------------------------------------------------------------------------------------------------
// Configuration

#[test]
fn unknown_base_flange_or_tcp_links_are_refused() {
    let cases: [(ModelConfig, &str); 3] = [
        (
            ModelConfig {
                base_link: Some("world".into()),
                ..ModelConfig::default()
            },
            "base",
        ),
        (
            ModelConfig {
                flange_link: Some("panda_hand".into()),
                ..ModelConfig::default()
            },
            "flange",
        ),
        (
            ModelConfig {
                tcp_link: Some("panda_hand_tcp".into()),
                ..ModelConfig::default()
            },
            "tcp",
        ),
    ];
    for (config, role) in cases {
        let name = config
            .base_link
            .clone()
            .or(config.flange_link.clone())
            .or(config.tcp_link.clone())
            .unwrap();
        assert_eq!(
            config_error(&config),
            ModelError::UnknownLink { role, name }
        );
    }
}

#[test]
fn a_flange_or_tcp_link_off_the_last_body_is_refused() {
    for name in ["panda_link0", "panda_link3", "panda_link6"] {
        let flange = ModelConfig {
            flange_link: Some(name.into()),
            ..ModelConfig::default()
        };
        assert_eq!(
            config_error(&flange),
            ModelError::NotOnLastBody {
                role: "flange",
                name: name.into()
            }
        );
        let tcp = ModelConfig {
            tcp_link: Some(name.into()),
            ..ModelConfig::default()
        };
        assert_eq!(
            config_error(&tcp),
            ModelError::NotOnLastBody {
                role: "tcp",
                name: name.into()
            }
        );
    }
    // A link above a configured base is not in the model at all.
    let above_base = ModelConfig {
        base_link: Some("panda_link3".into()),
        flange_link: Some("panda_link1".into()),
        ..ModelConfig::default()
    };
    assert_eq!(
        Model::<4>::from_urdf_str(PANDA_URDF, &above_base).unwrap_err(),
        ModelError::NotOnLastBody {
            role: "flange",
            name: "panda_link1".into()
        }
    );
    // Both links of the last body are fine.
    for name in ["panda_link7", "panda_link8"] {
        let config = ModelConfig {
            flange_link: Some(name.into()),
            tcp_link: Some(name.into()),
            ..ModelConfig::default()
        };
        assert!(load_with(PANDA_URDF, &config).is_ok(), "{name}");
    }
}

#[test]
fn a_six_joint_urdf_is_a_dof_mismatch_for_the_panda_build() {
    let text = edit_joint("panda_joint7", r#"type="revolute""#, r#"type="fixed""#);
    assert_eq!(
        error(&text),
        ModelError::DofMismatch {
            expected: 7,
            found: 6,
            joints: joint_names(6)
        }
    );
    // It is a good 6-DoF model, link7 merged into link6.
    let six = Model::<6>::from_urdf_str(&text, &ModelConfig::default()).unwrap();
    let seven = load(PANDA_URDF).unwrap();
    assert!((six.total_mass() - seven.total_mass()).abs() < 1e-12);

    let text = with_extra(&format!(
        r#"<joint name="panda_joint9" type="revolute">
    <parent link="panda_link8"/>
    <child link="panda_link9"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="1" effort="10"/>
  </joint>
  <link name="panda_link9">
    {SMALL_INERTIAL}
  </link>"#
    ));
    let mut joints = joint_names(7);
    joints.push("panda_joint9".into());
    assert_eq!(
        error(&text),
        ModelError::DofMismatch {
            expected: 7,
            found: 8,
            joints
        }
    );
}

#[test]
fn armature_of_the_wrong_length_or_sign_is_refused() {
    for len in [1, 6, 8] {
        let config = ModelConfig {
            armature: vec![0.1; len],
            ..ModelConfig::default()
        };
        assert_eq!(
            config_error(&config),
            ModelError::ArmatureLength {
                expected: 7,
                found: len
            }
        );
    }
    let mut armature = vec![0.1; 7];
    armature[2] = -0.1;
    let config = ModelConfig {
        armature: armature.clone(),
        ..ModelConfig::default()
    };
    assert_eq!(
        config_error(&config),
        ModelError::BadArmature {
            joint: "panda_joint3".into(),
            value: -0.1
        }
    );
    for bad in [f64::NAN, f64::INFINITY] {
        armature[2] = 0.1;
        armature[5] = bad;
        let config = ModelConfig {
            armature: armature.clone(),
            ..ModelConfig::default()
        };
        match config_error(&config) {
            ModelError::BadArmature { joint, value } => {
                assert_eq!(joint, "panda_joint6");
                assert!(!value.is_finite());
            }
            other => panic!("expected BadArmature, got {other:?}"),
        }
    }
}

#[test]
fn set_armature_refuses_bad_values_and_changes_nothing() {
    let mut model = load(PANDA_URDF).unwrap();
    let good = SVector::<f64, 7>::from_element(0.2);
    model.set_armature(good).unwrap();
    let q = SVector::<f64, 7>::from_element(0.3);
    let m = model.mass_matrix(&q);
    for bad in [-1e-9, f64::NAN, f64::NEG_INFINITY] {
        let mut armature = good;
        armature[0] = bad;
        match model.set_armature(armature) {
            Err(ModelError::BadArmature { joint, .. }) => assert_eq!(joint, "panda_joint1"),
            other => panic!("expected BadArmature, got {other:?}"),
        }
        assert_eq!(model.armature(), &good);
        assert_eq!(model.mass_matrix(&q), m);
    }
}

#[test]
fn non_finite_tcp_offset_or_gravity_is_refused() {
    let nan_offset = ModelConfig {
        tcp_offset: IsometryMatrix3::from_parts(
            Translation3::new(0.0, f64::NAN, 0.1),
            nalgebra::Rotation3::identity(),
        ),
        ..ModelConfig::default()
    };
    assert_eq!(
        config_error(&nan_offset),
        ModelError::NonFiniteConfig {
            field: "tcp_offset"
        }
    );
    let mut rot = Matrix3::identity();
    rot[(0, 1)] = f64::INFINITY;
    let inf_rotation = ModelConfig {
        tcp_offset: IsometryMatrix3::from_parts(
            Translation3::identity(),
            nalgebra::Rotation3::from_matrix_unchecked(rot),
        ),
        ..ModelConfig::default()
    };
    assert_eq!(
        config_error(&inf_rotation),
        ModelError::NonFiniteConfig {
            field: "tcp_offset"
        }
    );
    for g in [
        Vector3::new(0.0, 0.0, f64::NAN),
        Vector3::new(f64::INFINITY, 0.0, -9.81),
    ] {
        let config = ModelConfig {
            gravity: g,
            ..ModelConfig::default()
        };
        assert_eq!(
            config_error(&config),
            ModelError::NonFiniteConfig { field: "gravity" }
        );
    }
}

#[test]
fn a_bad_configured_payload_is_refused() {
    let config = ModelConfig {
        payload: RigidInertia::new(-2.0, Vector3::zeros(), Matrix3::identity() * 1e-3),
        ..ModelConfig::default()
    };
    assert_eq!(
        config_error(&config),
        ModelError::Payload(InertiaProblem::NegativeMass(-2.0))
    );
    let config = ModelConfig {
        payload: RigidInertia::new(1.0, Vector3::new(f64::NAN, 0.0, 0.0), Matrix3::zeros()),
        ..ModelConfig::default()
    };
    assert_eq!(
        config_error(&config),
        ModelError::Payload(InertiaProblem::NonFinite)
    );
}

#[test]
fn every_error_message_names_the_element_at_fault() {
    let cases = [
        (
            error(&edit_joint(
                "panda_joint3",
                r#"type="revolute""#,
                r#"type="planar""#,
            )),
            "panda_joint3",
        ),
        (
            error(&edit_link(
                "panda_link4",
                LINK4_MASS,
                r#"<mass value="-1"/>"#,
            )),
            "panda_link4",
        ),
        (error(&with_extra(r#"<link name="orphan"/>"#)), "orphan"),
        (
            config_error(&ModelConfig {
                flange_link: Some("panda_link2".into()),
                ..ModelConfig::default()
            }),
            "panda_link2",
        ),
    ];
    for (err, name) in &cases {
        let msg = err.to_string();
        assert!(msg.contains(name), "'{msg}' does not name {name}");
    }
}

// ------------------------------------------------------------------------------------------------
// Fuzz: whatever the text, the loader returns.

/// URDF-like markup: the element and attribute names the loader looks for, random values.
const MARKUP: &str = concat!(
    r#"<robot( name="[a-z]{0,3}")?>"#,
    r#"(<(link|joint|inertial|mass|origin|axis|parent|child)( [a-z]{1,5}="[-0-9a-z .]{0,8}")*/?>"#,
    r#"|</(link|joint|inertial)>){0,12}</robot>"#
);

/// Numbers the fuzzer writes into the Panda text.
fn nasty_number() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("-0".to_string()),
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("1e-320".to_string()),
        Just("".to_string()),
        Just("1 2".to_string()),
        any::<f64>().prop_map(|v| v.to_string()),
        (-10.0f64..10.0).prop_map(|v| v.to_string()),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_text_never_panics(text in any::<String>()) {
        let _ = load(&text);
    }

    #[test]
    fn random_markup_never_panics(text in MARKUP) {
        let _ = load(&text);
        let _ = Model::<1>::from_urdf_str(&text, &ModelConfig::default());
    }

    #[test]
    fn truncated_panda_text_never_panics(cut in 0..PANDA_URDF.len()) {
        match load(&PANDA_URDF[..cut]) {
            Ok(_) => {}
            Err(ModelError::Malformed(_)) => {}
            Err(other) => prop_assert!(false, "a truncated document gave {other:?}"),
        }
    }

    #[test]
    fn panda_text_with_a_random_splice_never_panics(
        start in 0..PANDA_URDF.len(),
        len in 0usize..40,
        insert in r#"[-<>/="a-z0-9 .]{0,12}"#,
    ) {
        let end = (start + len).min(PANDA_URDF.len());
        let text = format!("{}{}{}", &PANDA_URDF[..start], insert, &PANDA_URDF[end..]);
        let _ = load(&text);
    }

    #[test]
    fn panda_numbers_replaced_by_nasty_values_never_panic(
        picks in prop::collection::vec((any::<prop::sample::Index>(), nasty_number()), 1..4)
    ) {
        // Every attribute value that is a number or a list of numbers.
        let values: Vec<(usize, usize)> = PANDA_URDF
            .match_indices("=\"")
            .filter_map(|(i, _)| {
                let start = i + 2;
                let len = PANDA_URDF[start..].find('"')?;
                let v = &PANDA_URDF[start..start + len];
                let numeric = v.split_whitespace().all(|t| t.parse::<f64>().is_ok());
                numeric.then_some((start, start + len))
            })
            .collect();
        let mut chosen: Vec<((usize, usize), String)> = picks
            .into_iter()
            .map(|(index, number)| (values[index.index(values.len())], number))
            .collect();
        chosen.sort_by_key(|((start, _), _)| std::cmp::Reverse(*start));
        chosen.dedup_by_key(|((start, _), _)| *start);
        let mut text = PANDA_URDF.to_string();
        for ((start, end), number) in chosen {
            text.replace_range(start..end, &number);
        }
        if let Ok(model) = load(&text) {
            // Whatever loaded is usable: the algorithms return without panicking.
            let q = SVector::<f64, 7>::from_element(0.1);
            let kin = model.forward_kinematics(&q);
            let _ = model.tcp_jacobian(&kin);
            let tau = model.rnea(&q, &q, &q);
            let _ = model.forward_dynamics(&q, &q, &tau);
            let _ = model.aba(&q, &q, &tau);
        }
    }
}

#[test]
fn a_revolute_joint_without_limits_or_with_negative_limits_is_refused() {
    let limit3 = r#"<limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87.0"/>"#;
    for (to, what) in [
        ("", "missing <limit>"),
        (
            r#"<limit lower="1.0" upper="-1.0" velocity="2.175" effort="87.0"/>"#,
            "inverted range",
        ),
        (
            r#"<limit lower="-2.8973" upper="2.8973" velocity="-2.175" effort="87.0"/>"#,
            "negative velocity",
        ),
        (
            r#"<limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="-87.0"/>"#,
            "negative effort",
        ),
    ] {
        let text = edit_joint("panda_joint3", limit3, to);
        match error(&text) {
            ModelError::BadLimits { joint, .. } => assert_eq!(joint, "panda_joint3", "{what}"),
            other => panic!("{what}: expected BadLimits, got {other:?}"),
        }
    }
}

#[test]
fn a_non_finite_tcp_set_at_run_time_is_refused_and_nothing_changes() {
    let mut model = load(PANDA_URDF).unwrap();
    let before = model.tcp_in_flange();
    let bad = nalgebra::IsometryMatrix3::translation(f64::NAN, 0.0, 0.0);
    assert!(model.set_tcp_in_flange(bad).is_err());
    assert_eq!(model.tcp_in_flange(), before);
}
