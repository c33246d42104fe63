//! The model against closed forms: small hand-written URDFs (a pendulum, a planar two-link arm,
//! a lift, a polar arm, ...) whose kinematics and dynamics are known on paper, and equivalences
//! between URDFs that describe the same mechanism in different words (joint axes, fixed links,
//! rotated inertial frames). The Panda file is used only for its frames and ready pose.

use nalgebra::{
    IsometryMatrix3, Matrix2, Matrix3, Rotation3, SMatrix, SVector, Translation3, Vector2, Vector3,
};
use osif_hal::model::{InertiaProblem, JointKind, Model, ModelConfig, PandaModel, RigidInertia};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

const G: f64 = 9.81;

const PANDA_URDF: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../models/panda.urdf"));

// ------------------------------------------------------------------------------------------------
// Helpers

fn load<const N: usize>(urdf: &str) -> Model<N> {
    Model::<N>::from_urdf_str(urdf, &ModelConfig::default()).expect("test URDF must load")
}

fn load_with<const N: usize>(urdf: &str, config: &ModelConfig) -> Model<N> {
    Model::<N>::from_urdf_str(urdf, config).expect("test URDF must load")
}

fn max_abs<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> f64 {
    m.iter().fold(0.0, |acc, v| acc.max(v.abs()))
}

/// Asserts `|a - b|∞ <= tol`, printing both on failure.
fn assert_close<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    tol: f64,
    what: &str,
) {
    let err = max_abs(&(a - b));
    assert!(
        err <= tol,
        "{what}: error {err:e} > {tol:e}\n got {a}\n expected {b}"
    );
}

fn assert_iso_close(a: &IsometryMatrix3<f64>, b: &IsometryMatrix3<f64>, tol: f64, what: &str) {
    assert_close(&a.translation.vector, &b.translation.vector, tol, what);
    assert_close(a.rotation.matrix(), b.rotation.matrix(), tol, what);
}

/// URDF `rpy`, built from elementary rotations (fixed axes x, then y, then z), independently of
/// the loader's Euler-angle call.
fn rpy(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), roll);
    let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), pitch);
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
    *(rz * ry * rx).matrix()
}

fn iso(rot: Matrix3<f64>, pos: Vector3<f64>) -> IsometryMatrix3<f64> {
    IsometryMatrix3::from_parts(
        Translation3::from(pos),
        Rotation3::from_matrix_unchecked(rot),
    )
}

/// `<inertia .../>` attributes of a symmetric tensor.
fn inertia_attrs(i: &Matrix3<f64>) -> String {
    format!(
        r#"ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}""#,
        i[(0, 0)],
        i[(0, 1)],
        i[(0, 2)],
        i[(1, 1)],
        i[(1, 2)],
        i[(2, 2)]
    )
}

fn vec3_attr(v: &Vector3<f64>) -> String {
    format!("{} {} {}", v.x, v.y, v.z)
}

/// A few joint values spread over a range, endpoints and zero included.
fn samples(lo: f64, hi: f64, n: usize) -> impl Iterator<Item = f64> + Clone {
    (0..n).map(move |k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
}

// ------------------------------------------------------------------------------------------------
// 1-DoF pendulum: revolute about y at height 1 m, bob of mass m at distance l below the hinge
// with a small inertia I_c about its COM, and a massless "tip" frame at the bob's COM.

const PENDULUM_URDF: &str = r#"<?xml version="1.0"?>
<robot name="pendulum">
  <link name="base"/>
  <joint name="hinge" type="revolute">
    <parent link="base"/>
    <child link="bob"/>
    <origin xyz="0 0 1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" velocity="10" effort="100"/>
  </joint>
  <link name="bob">
    <inertial>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.012" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.025"/>
    </inertial>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="bob"/>
    <child link="tip"/>
    <origin xyz="0 0 -0.5" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
"#;

const PEND_M: f64 = 2.0;
const PEND_L: f64 = 0.5;
const PEND_IYY: f64 = 0.02;

#[test]
fn pendulum_inertia_is_the_bob_inertia_plus_m_l_squared() {
    let model: Model<1> = load(PENDULUM_URDF);
    assert_eq!(model.joint_kinds(), &[JointKind::Revolute]);
    let expected = PEND_IYY + PEND_M * PEND_L * PEND_L;
    for q in samples(-PI, PI, 13) {
        let m = model.mass_matrix(&SVector::from([q]));
        assert!((m[(0, 0)] - expected).abs() < 1e-14, "q = {q}: M = {m}");
    }
    assert!((model.total_mass() - PEND_M).abs() < 1e-15);
}

#[test]
fn pendulum_gravity_torque_is_m_g_l_sin_q() {
    let model: Model<1> = load(PENDULUM_URDF);
    for q in samples(-PI, PI, 13) {
        let q = SVector::from([q]);
        let g = model.gravity_torque(&q)[0];
        let expected = PEND_M * G * PEND_L * q[0].sin();
        assert!(
            (g - expected).abs() < 1e-13,
            "q = {}: g = {g}, expected {expected}",
            q[0]
        );
        // Potential energy: the bob's height times m g.
        let v = model.potential_energy(&q);
        let height = 1.0 - PEND_L * q[0].cos();
        assert!((v - PEND_M * G * height).abs() < 1e-13);
    }
}

#[test]
fn pendulum_forward_dynamics_is_tau_minus_gravity_over_inertia() {
    let model: Model<1> = load(PENDULUM_URDF);
    let inertia = PEND_IYY + PEND_M * PEND_L * PEND_L;
    for q in samples(-3.0, 3.0, 7) {
        for dq in [-4.0, 0.0, 2.5] {
            for tau in [-20.0, 0.0, 3.0] {
                let (q, dq, tau) = (
                    SVector::from([q]),
                    SVector::from([dq]),
                    SVector::from([tau]),
                );
                let expected = (tau[0] - PEND_M * G * PEND_L * q[0].sin()) / inertia;
                let fd = model.forward_dynamics(&q, &dq, &tau).unwrap()[0];
                let aba = model.aba(&q, &dq, &tau).unwrap()[0];
                assert!((fd - expected).abs() < 1e-12, "fd {fd} vs {expected}");
                assert!((aba - expected).abs() < 1e-12, "aba {aba} vs {expected}");
                // One DoF with a constant inertia: no velocity-dependent torque.
                assert!(model.coriolis_torque(&q, &dq)[0].abs() < 1e-13);
            }
        }
    }
}

#[test]
fn pendulum_tip_follows_the_circle() {
    let model: Model<1> = load(PENDULUM_URDF);
    assert_eq!(model.link_names(), ["bob"]);
    for q in samples(-PI, PI, 9) {
        let kin = model.forward_kinematics(&SVector::from([q]));
        // Default flange: the fixed "tip" below the bob.
        let expected = Vector3::new(-PEND_L * q.sin(), 0.0, 1.0 - PEND_L * q.cos());
        assert_close(
            &kin.flange.translation.vector,
            &expected,
            1e-15,
            "tip position",
        );
        let tip = model.frame_pose(&kin, "tip").unwrap();
        assert_iso_close(&tip, &kin.flange, 1e-15, "tip frame");
        // d(tip)/dq = y x (tip - hinge).
        let jac = model.flange_jacobian(&kin);
        let expected_v = Vector3::new(-PEND_L * q.cos(), 0.0, PEND_L * q.sin());
        assert_close(
            &jac.fixed_view::<3, 1>(0, 0).into_owned(),
            &expected_v,
            1e-15,
            "J_v",
        );
        assert_close(
            &jac.fixed_view::<3, 1>(3, 0).into_owned(),
            &Vector3::y(),
            1e-15,
            "J_w",
        );
    }
}

// ------------------------------------------------------------------------------------------------
// Planar two-link arm (Spong, Hutchinson & Vidyasagar, Robot Modeling and Control, §7.4.1):
// link lengths l1, COM distances lc1/lc2, masses m1/m2, inertias I1/I2 about the COM and the
// joint axis. Links along x.

const M1: f64 = 1.5;
const L1: f64 = 0.6;
const LC1: f64 = 0.3;
const I1: f64 = 0.05;
const M2: f64 = 0.8;
const LC2: f64 = 0.2;
const I2: f64 = 0.02;

/// The arm with both axes `axis`; the inertias about y and z are both I1 (I2) so the same links
/// serve a plane normal to y or to z.
fn planar_urdf(axis: &str) -> String {
    format!(
        r#"<robot name="planar2">
  <link name="base"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="upper"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="{axis}"/>
    <limit lower="-3.1416" upper="3.1416" velocity="10" effort="100"/>
  </joint>
  <link name="upper">
    <inertial>
      <origin xyz="{LC1} 0 0"/>
      <mass value="{M1}"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="{I1}" iyz="0" izz="{I1}"/>
    </inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper"/>
    <child link="fore"/>
    <origin xyz="{L1} 0 0" rpy="0 0 0"/>
    <axis xyz="{axis}"/>
    <limit lower="-3.1416" upper="3.1416" velocity="10" effort="100"/>
  </joint>
  <link name="fore">
    <inertial>
      <origin xyz="{LC2} 0 0"/>
      <mass value="{M2}"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="{I2}" iyz="0" izz="{I2}"/>
    </inertial>
  </link>
</robot>
"#
    )
}

/// The textbook M(θ), C(θ,dθ)dθ and g(θ) with gravity g along -Y of the plane.
fn textbook_planar(
    th: Vector2<f64>,
    dth: Vector2<f64>,
) -> (Matrix2<f64>, Vector2<f64>, Vector2<f64>) {
    let (c2, s2) = (th[1].cos(), th[1].sin());
    let d11 = M1 * LC1 * LC1 + M2 * (L1 * L1 + LC2 * LC2 + 2.0 * L1 * LC2 * c2) + I1 + I2;
    let d12 = M2 * (LC2 * LC2 + L1 * LC2 * c2) + I2;
    let d22 = M2 * LC2 * LC2 + I2;
    let h = -M2 * L1 * LC2 * s2;
    let c = Vector2::new(
        h * dth[1] * dth[1] + 2.0 * h * dth[0] * dth[1],
        -h * dth[0] * dth[0],
    );
    let g = Vector2::new(
        (M1 * LC1 + M2 * L1) * G * th[0].cos() + M2 * LC2 * G * (th[0] + th[1]).cos(),
        M2 * LC2 * G * (th[0] + th[1]).cos(),
    );
    (Matrix2::new(d11, d12, d12, d22), c, g)
}

/// Checks a planar model against the textbook, where the model's q is `sign * θ` (sign -1 for
/// a plane whose positive angle is clockwise in the model's coordinates): then
/// `M_q(q) = M(θ)`, `c_q = sign c(θ, dθ)`, `g_q = sign g(θ)`.
fn check_planar_against_textbook(model: &Model<2>, sign: f64) {
    for q1 in samples(-3.0, 3.0, 7) {
        for q2 in samples(-3.0, 3.0, 7) {
            let q = Vector2::new(q1, q2);
            let dq = Vector2::new(1.3 - 0.4 * q1, -0.7 + 0.5 * q2);
            let (m, c, g) = textbook_planar(q * sign, dq * sign);
            let what = format!("q = {q:?}, sign {sign}");
            assert_close(&model.mass_matrix(&q), &m, 1e-13, &format!("M, {what}"));
            assert_close(
                &model.coriolis_torque(&q, &dq),
                &(c * sign),
                1e-13,
                &format!("C dq, {what}"),
            );
            assert_close(
                &model.gravity_torque(&q),
                &(g * sign),
                1e-12,
                &format!("g, {what}"),
            );
            let ddq = Vector2::new(0.9, -2.1);
            let tau = m * ddq + (c + g) * sign;
            assert_close(
                &model.rnea(&q, &dq, &ddq),
                &tau,
                1e-12,
                &format!("RNEA, {what}"),
            );
            let fd = model.forward_dynamics(&q, &dq, &tau).unwrap();
            assert_close(&fd, &ddq, 1e-10, &format!("FD, {what}"));
            let aba = model.aba(&q, &dq, &tau).unwrap();
            assert_close(&aba, &ddq, 1e-10, &format!("ABA, {what}"));
        }
    }
}

#[test]
fn planar_arm_about_z_matches_the_textbook() {
    // Plane x-y, gravity along -y.
    let config = ModelConfig {
        gravity: Vector3::new(0.0, -G, 0.0),
        ..ModelConfig::default()
    };
    let model: Model<2> = load_with(&planar_urdf("0 0 1"), &config);
    check_planar_against_textbook(&model, 1.0);
}

#[test]
fn planar_arm_about_y_matches_the_textbook_with_the_angle_reversed() {
    // Plane x-z with the default gravity along -z. A positive rotation about y turns x towards
    // -z, so θ = -q.
    let model: Model<2> = load(&planar_urdf("0 1 0"));
    check_planar_against_textbook(&model, -1.0);
}

#[test]
fn planar_arm_about_minus_z_matches_the_textbook_with_the_angle_reversed() {
    // The -z axis takes the loader's special case (no shortest rotation from +z).
    let config = ModelConfig {
        gravity: Vector3::new(0.0, -G, 0.0),
        ..ModelConfig::default()
    };
    let model: Model<2> = load_with(&planar_urdf("0 0 -1"), &config);
    check_planar_against_textbook(&model, -1.0);
}

// ------------------------------------------------------------------------------------------------
// Prismatic joints.

const LIFT_URDF: &str = r#"<robot name="lift">
  <link name="base"/>
  <joint name="lift" type="prismatic">
    <parent link="base"/>
    <child link="carriage"/>
    <origin xyz="0.1 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="1" velocity="1" effort="1000"/>
  </joint>
  <link name="carriage">
    <inertial>
      <origin xyz="0.1 0.05 0" rpy="0 0 0"/>
      <mass value="3"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.015"/>
    </inertial>
  </link>
</robot>
"#;

#[test]
fn vertical_lift_has_its_mass_as_inertia_and_its_weight_as_gravity_force() {
    let model: Model<1> = load(LIFT_URDF);
    assert_eq!(model.joint_kinds(), &[JointKind::Prismatic]);
    assert_eq!(model.limits().lower[0], 0.0);
    assert_eq!(model.limits().upper[0], 1.0);
    for q in samples(-0.5, 1.5, 5) {
        let q = SVector::from([q]);
        assert!((model.mass_matrix(&q)[0] - 3.0).abs() < 1e-15);
        assert!((model.gravity_torque(&q)[0] - 3.0 * G).abs() < 1e-13);
        let dq = SVector::from([0.7]);
        assert!(model.coriolis_torque(&q, &dq)[0].abs() < 1e-15);
        let tau = SVector::from([50.0]);
        let expected = 50.0 / 3.0 - G;
        assert!((model.forward_dynamics(&q, &dq, &tau).unwrap()[0] - expected).abs() < 1e-13);
        assert!((model.aba(&q, &dq, &tau).unwrap()[0] - expected).abs() < 1e-13);
        let kin = model.forward_kinematics(&q);
        assert_close(
            &kin.flange.translation.vector,
            &Vector3::new(0.1, 0.0, 0.2 + q[0]),
            1e-15,
            "carriage",
        );
        let jac = model.flange_jacobian(&kin);
        let expected_jac = SMatrix::<f64, 6, 1>::from_column_slice(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        assert_close(&jac, &expected_jac, 1e-15, "lift Jacobian");
    }
}

// Polar (RP) arm: a turret turning about z, and a slider moving radially along the turret's x.
// With r = 0.3 + q2: M = diag(I_t + I_s + m_s r², m_s), C dq = (2 m_s r dr dθ, -m_s r dθ²).
const POLAR_URDF: &str = r#"<robot name="polar">
  <link name="base"/>
  <joint name="turn" type="revolute">
    <parent link="base"/>
    <child link="turret"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" velocity="3" effort="50"/>
  </joint>
  <link name="turret">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.04"/>
    </inertial>
  </link>
  <joint name="reach" type="prismatic">
    <parent link="turret"/>
    <child link="slider"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.2" upper="0.5" velocity="1" effort="200"/>
  </joint>
  <link name="slider">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
</robot>
"#;

#[test]
fn polar_arm_has_the_textbook_centrifugal_and_coriolis_forces() {
    let (m_s, i_z) = (1.2, 0.04 + 0.01);
    for gravity in [Vector3::new(0.0, 0.0, -G), Vector3::new(-G, 0.0, 0.0)] {
        let config = ModelConfig {
            gravity,
            ..ModelConfig::default()
        };
        let model: Model<2> = load_with(POLAR_URDF, &config);
        assert_eq!(
            model.joint_kinds(),
            &[JointKind::Revolute, JointKind::Prismatic]
        );
        for th in samples(-3.0, 3.0, 7) {
            for s in samples(-0.2, 0.5, 4) {
                let q = Vector2::new(th, s);
                let dq = Vector2::new(1.7, -0.6);
                let r = 0.3 + s;
                let m = Matrix2::new(i_z + m_s * r * r, 0.0, 0.0, m_s);
                let c = Vector2::new(2.0 * m_s * r * dq[1] * dq[0], -m_s * r * dq[0] * dq[0]);
                // Gravity along -x pulls the slider (x = r cos θ); along -z it does no work.
                let g = if gravity.x != 0.0 {
                    Vector2::new(-m_s * G * r * th.sin(), m_s * G * th.cos())
                } else {
                    Vector2::zeros()
                };
                assert_close(&model.mass_matrix(&q), &m, 1e-14, "polar M");
                assert_close(&model.coriolis_torque(&q, &dq), &c, 1e-13, "polar C dq");
                assert_close(&model.gravity_torque(&q), &g, 1e-13, "polar g");
                let ddq = Vector2::new(-0.8, 2.2);
                let tau = m * ddq + c + g;
                assert_close(&model.rnea(&q, &dq, &ddq), &tau, 1e-12, "polar RNEA");
                assert_close(
                    &model.forward_dynamics(&q, &dq, &tau).unwrap(),
                    &ddq,
                    1e-11,
                    "polar FD",
                );
                assert_close(&model.aba(&q, &dq, &tau).unwrap(), &ddq, 1e-11, "polar ABA");
                let kin = model.forward_kinematics(&q);
                let tip = Vector3::new(r * th.cos(), r * th.sin(), 0.5);
                assert_close(
                    &kin.flange.translation.vector,
                    &tip,
                    1e-15,
                    "slider position",
                );
            }
        }
    }
}

// ------------------------------------------------------------------------------------------------
// Equivalent URDFs.

/// A 3-DoF arm whose middle joint turns about the unnormalised axis (0, 1, 1).
const SKEW_AXIS_URDF: &str = r#"<robot name="skew">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="l1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="2" effort="50"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0.02 0.01 0.1" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.03" ixy="0.002" ixz="-0.001" iyy="0.025" iyz="0.003" izz="0.02"/>
    </inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="l1"/>
    <child link="l2"/>
    <origin xyz="0.1 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 1"/>
    <limit lower="-3" upper="3" velocity="2" effort="50"/>
  </joint>
  <link name="l2">
    <inertial>
      <origin xyz="0.05 0.1 -0.02" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.02" ixy="-0.003" ixz="0.001" iyy="0.015" iyz="0.002" izz="0.018"/>
    </inertial>
  </link>
  <joint name="j3" type="revolute">
    <parent link="l2"/>
    <child link="l3"/>
    <origin xyz="0 0.25 0.1" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" velocity="2" effort="50"/>
  </joint>
  <link name="l3">
    <inertial>
      <origin xyz="0.01 0.08 0.02" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.006" ixy="0.0005" ixz="0" iyy="0.004" iyz="-0.0004" izz="0.005"/>
    </inertial>
  </link>
</robot>
"#;

/// The same arm written with a z axis for j2: the joint origin is turned by R = Rx(-π/4) (which
/// takes z to (0,1,1)/√2), so l2's frame is turned by R and everything given in l2 (its inertial,
/// j3's origin) is re-expressed with Rᵀ = Rx(π/4). The tensor itself is unchanged because the
/// inertial frame is rotated back by rpy (π/4, 0, 0).
fn skew_axis_as_z_urdf() -> String {
    let rt = rpy(FRAC_PI_4, 0.0, 0.0);
    let c2 = rt * Vector3::new(0.05, 0.1, -0.02);
    let p3 = rt * Vector3::new(0.0, 0.25, 0.1);
    SKEW_AXIS_URDF
        .replace(
            r#"<origin xyz="0.1 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 1"/>"#,
            &format!(
                r#"<origin xyz="0.1 0 0.2" rpy="{} 0 0"/>
    <axis xyz="0 0 1"/>"#,
                -FRAC_PI_4
            ),
        )
        .replace(
            r#"<origin xyz="0.05 0.1 -0.02" rpy="0 0 0"/>"#,
            &format!(
                r#"<origin xyz="{}" rpy="{FRAC_PI_4} 0 0"/>"#,
                vec3_attr(&c2)
            ),
        )
        .replace(
            r#"<origin xyz="0 0.25 0.1" rpy="0 0 0"/>"#,
            &format!(
                r#"<origin xyz="{}" rpy="{FRAC_PI_4} 0 0"/>"#,
                vec3_attr(&p3)
            ),
        )
}

/// A few fixed, irregular test states for 3-DoF models.
fn states3() -> Vec<(SVector<f64, 3>, SVector<f64, 3>, SVector<f64, 3>)> {
    (0..6)
        .map(|k| {
            let k = k as f64;
            (
                SVector::from([0.4 * k - 1.1, 1.3 - 0.5 * k, 0.7 * (k * 1.7).sin()]),
                SVector::from([0.3 * k - 0.8, (k * 0.9).cos(), 1.1 - 0.2 * k]),
                SVector::from([2.0 - k, 0.5 * k, -1.5 + 0.3 * k]),
            )
        })
        .collect()
}

#[test]
fn unnormalised_axes_give_the_dynamics_of_z_axes_with_a_rotated_origin() {
    let skew_text = skew_axis_as_z_urdf();
    assert_ne!(
        skew_text, SKEW_AXIS_URDF,
        "the replacements must have applied"
    );
    assert!(!skew_text.contains(r#"<axis xyz="0 1 1"/>"#));
    let skew: Model<3> = load(SKEW_AXIS_URDF);
    let as_z: Model<3> = load(&skew_text);
    let r = rpy(-FRAC_PI_4, 0.0, 0.0);
    for (q, dq, ddq) in states3() {
        assert_close(&skew.mass_matrix(&q), &as_z.mass_matrix(&q), 1e-14, "M");
        assert_close(
            &skew.gravity_torque(&q),
            &as_z.gravity_torque(&q),
            1e-13,
            "g",
        );
        assert_close(
            &skew.coriolis_torque(&q, &dq),
            &as_z.coriolis_torque(&q, &dq),
            1e-13,
            "C dq",
        );
        assert_close(
            &skew.rnea(&q, &dq, &ddq),
            &as_z.rnea(&q, &dq, &ddq),
            1e-13,
            "RNEA",
        );
        let (ka, kb) = (skew.forward_kinematics(&q), as_z.forward_kinematics(&q));
        assert_iso_close(&ka.flange, &kb.flange, 1e-14, "flange (l3)");
        assert_close(
            &skew.flange_jacobian(&ka),
            &as_z.flange_jacobian(&kb),
            1e-14,
            "J",
        );
        // l2 itself is turned by R in the z-axis version.
        let l2a = skew.link_pose(&ka, 1).unwrap();
        let l2b = as_z.link_pose(&kb, 1).unwrap();
        assert_iso_close(&(l2a * iso(r, Vector3::zeros())), &l2b, 1e-14, "l2 frame");
        // The joint axis in the base is the normalised URDF axis in l1's frame.
        let l1 = skew.link_pose(&ka, 0).unwrap();
        let axis = l1.rotation * Vector3::new(0.0, 1.0, 1.0).normalize();
        assert_close(&ka.joint_axis(1).unwrap(), &axis, 1e-15, "axis of j2");
    }
}

/// Two links, each with a massive fixed child (a tool block): the fixed links must be merged into
/// the moving body they hang from.
const WITH_FIXED_URDF: &str = r#"<robot name="with_fixed">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="upper"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="2" effort="50"/>
  </joint>
  <link name="upper">
    <inertial>
      <origin xyz="0.2 0.01 0" rpy="0 0 0"/>
      <mass value="1.7"/>
      <inertia ixx="0.004" ixy="0.0002" ixz="0" iyy="0.03" iyz="0" izz="0.031"/>
    </inertial>
  </link>
  <joint name="upper_block_joint" type="fixed">
    <parent link="upper"/>
    <child link="upper_block"/>
    <origin xyz="0.1 0.05 -0.02" rpy="0.4 0.1 -0.3"/>
  </joint>
  <link name="upper_block">
    <inertial>
      <origin xyz="0.01 0.02 0.03" rpy="0.2 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.0015" iyz="0" izz="0.002"/>
    </inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="upper"/>
    <child link="fore"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="2" effort="50"/>
  </joint>
  <link name="fore">
    <inertial>
      <origin xyz="0.15 0 0.01" rpy="0 0 0"/>
      <mass value="0.9"/>
      <inertia ixx="0.002" ixy="0" ixz="0.0001" iyy="0.012" iyz="0" izz="0.0125"/>
    </inertial>
  </link>
  <joint name="fore_block_joint" type="fixed">
    <parent link="fore"/>
    <child link="fore_block"/>
    <origin xyz="0.3 0 0" rpy="0 0.5 0"/>
  </joint>
  <link name="fore_block">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0.7"/>
      <mass value="0.4"/>
      <inertia ixx="0.0008" ixy="0" ixz="0" iyy="0.0006" iyz="0" izz="0.0005"/>
    </inertial>
  </link>
</robot>
"#;

/// A body: mass, COM and tensor about the COM, all in one frame.
struct Body {
    mass: f64,
    com: Vector3<f64>,
    inertia: Matrix3<f64>,
}

/// The body given in a frame F, expressed in G (`rot`, `pos`: pose of F in G).
fn moved(b: &Body, rot: &Matrix3<f64>, pos: &Vector3<f64>) -> Body {
    Body {
        mass: b.mass,
        com: rot * b.com + pos,
        inertia: rot * b.inertia * rot.transpose(),
    }
}

/// Two bodies joined (parallel-axis theorem about the joint COM).
fn joined(a: &Body, b: &Body) -> Body {
    let mass = a.mass + b.mass;
    let com = (a.com * a.mass + b.com * b.mass) / mass;
    let shift = |x: &Body| {
        let d = x.com - com;
        x.inertia + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * x.mass
    };
    Body {
        mass,
        com,
        inertia: shift(a) + shift(b),
    }
}

/// `<inertial>` with rpy 0 for a body.
fn inertial_xml(b: &Body) -> String {
    format!(
        r#"<inertial>
      <origin xyz="{}" rpy="0 0 0"/>
      <mass value="{}"/>
      <inertia {}/>
    </inertial>"#,
        vec3_attr(&b.com),
        b.mass,
        inertia_attrs(&b.inertia)
    )
}

/// `WITH_FIXED_URDF` with each block's inertial merged by hand into its moving parent and the
/// blocks removed.
fn merged_by_hand_urdf() -> String {
    let diag = |x: f64, y: f64, z: f64| Matrix3::from_diagonal(&Vector3::new(x, y, z));
    let upper = Body {
        mass: 1.7,
        com: Vector3::new(0.2, 0.01, 0.0),
        inertia: Matrix3::new(0.004, 0.0002, 0.0, 0.0002, 0.03, 0.0, 0.0, 0.0, 0.031),
    };
    // The block's inertial frame: block origin (in upper) * inertial origin (in block).
    let block_in_own = moved(
        &Body {
            mass: 0.6,
            com: Vector3::zeros(),
            inertia: diag(0.001, 0.0015, 0.002),
        },
        &rpy(0.2, 0.0, 0.0),
        &Vector3::new(0.01, 0.02, 0.03),
    );
    let block = moved(
        &block_in_own,
        &rpy(0.4, 0.1, -0.3),
        &Vector3::new(0.1, 0.05, -0.02),
    );
    let upper_total = joined(&upper, &block);

    let fore = Body {
        mass: 0.9,
        com: Vector3::new(0.15, 0.0, 0.01),
        inertia: Matrix3::new(0.002, 0.0, 0.0001, 0.0, 0.012, 0.0, 0.0001, 0.0, 0.0125),
    };
    let fblock_in_own = moved(
        &Body {
            mass: 0.4,
            com: Vector3::zeros(),
            inertia: diag(0.0008, 0.0006, 0.0005),
        },
        &rpy(0.0, 0.0, 0.7),
        &Vector3::new(0.0, 0.0, 0.04),
    );
    let fblock = moved(
        &fblock_in_own,
        &rpy(0.0, 0.5, 0.0),
        &Vector3::new(0.3, 0.0, 0.0),
    );
    let fore_total = joined(&fore, &fblock);

    let section = |text: &str, start: &str, end: &str| -> (usize, usize) {
        let a = text.find(start).unwrap();
        let b = a + text[a..].find(end).unwrap() + end.len();
        (a, b)
    };
    let mut text = WITH_FIXED_URDF.to_string();
    // Drop the block links and their joints.
    for (start, end) in [
        (r#"<joint name="upper_block_joint""#, "</joint>"),
        (r#"<link name="upper_block">"#, "</link>"),
        (r#"<joint name="fore_block_joint""#, "</joint>"),
        (r#"<link name="fore_block">"#, "</link>"),
    ] {
        let (a, b) = section(&text, start, end);
        text.replace_range(a..b, "");
    }
    // Replace the moving links' inertials.
    for (link, body) in [("upper", &upper_total), ("fore", &fore_total)] {
        let (a, _) = section(&text, &format!(r#"<link name="{link}">"#), "</link>");
        let (ia, ib) = section(&text[a..], "<inertial>", "</inertial>");
        text.replace_range(a + ia..a + ib, &inertial_xml(body));
    }
    assert!(!text.contains("block"));
    text
}

#[test]
fn fixed_links_are_merged_into_their_moving_parent() {
    let with_fixed: Model<2> = load(WITH_FIXED_URDF);
    let merged: Model<2> = load(&merged_by_hand_urdf());
    assert!((with_fixed.total_mass() - (1.7 + 0.6 + 0.9 + 0.4)).abs() < 1e-14);
    assert!((with_fixed.total_mass() - merged.total_mass()).abs() < 1e-14);
    for i in 0..2 {
        let (a, b) = (with_fixed.body_inertia(i), merged.body_inertia(i));
        assert!((a.mass - b.mass).abs() < 1e-14);
        assert_close(&a.com, &b.com, 1e-14, "merged COM");
        assert_close(&a.inertia, &b.inertia, 1e-14, "merged tensor");
    }
    let states = [
        (
            Vector2::new(0.3, -1.2),
            Vector2::new(1.0, 0.5),
            Vector2::new(-2.0, 1.0),
        ),
        (
            Vector2::new(-2.1, 0.8),
            Vector2::new(-0.4, 2.0),
            Vector2::new(0.5, 0.3),
        ),
        (
            Vector2::new(1.4, 2.9),
            Vector2::new(0.0, -1.5),
            Vector2::new(3.0, -1.0),
        ),
    ];
    for (q, dq, ddq) in states {
        assert_close(
            &with_fixed.mass_matrix(&q),
            &merged.mass_matrix(&q),
            1e-14,
            "M",
        );
        assert_close(
            &with_fixed.gravity_torque(&q),
            &merged.gravity_torque(&q),
            1e-13,
            "g",
        );
        assert_close(
            &with_fixed.rnea(&q, &dq, &ddq),
            &merged.rnea(&q, &dq, &ddq),
            1e-13,
            "RNEA",
        );
    }
    // The fixed links stay available as frames.
    let names: Vec<&str> = with_fixed.frame_names().collect();
    for name in ["base", "upper", "upper_block", "fore", "fore_block"] {
        assert!(names.contains(&name), "frame {name} missing from {names:?}");
    }
    let q = Vector2::new(0.7, -0.4);
    let kin = with_fixed.forward_kinematics(&q);
    let upper = with_fixed.link_pose(&kin, 0).unwrap();
    let block = with_fixed.frame_pose(&kin, "upper_block").unwrap();
    let expected = upper * iso(rpy(0.4, 0.1, -0.3), Vector3::new(0.1, 0.05, -0.02));
    assert_iso_close(&block, &expected, 1e-15, "upper_block frame");
    // Default flange: the single fixed child of the last link.
    assert_iso_close(
        &kin.flange,
        &with_fixed.frame_pose(&kin, "fore_block").unwrap(),
        0.0,
        "flange",
    );
}

/// Two links whose inertial frames are rotated (rpy != 0) with diagonal tensors.
const ROTATED_INERTIAL_URDF: &str = r#"<robot name="rotated_inertial">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="a"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="2" effort="50"/>
  </joint>
  <link name="a">
    <inertial>
      <origin xyz="0.1 0.02 0.05" rpy="0.3 -0.2 0.5"/>
      <mass value="1.3"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.04"/>
    </inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="a"/>
    <child link="b"/>
    <origin xyz="0.3 0 0.05" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" velocity="2" effort="50"/>
  </joint>
  <link name="b">
    <inertial>
      <origin xyz="0.02 0.15 -0.03" rpy="-1.1 0.7 2.0"/>
      <mass value="0.7"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.009" iyz="0" izz="0.011"/>
    </inertial>
  </link>
</robot>
"#;

#[test]
fn a_rotated_inertial_frame_equals_the_pre_rotated_tensor() {
    let diag = |x: f64, y: f64, z: f64| Matrix3::from_diagonal(&Vector3::new(x, y, z));
    let ra = rpy(0.3, -0.2, 0.5);
    let rb = rpy(-1.1, 0.7, 2.0);
    let ia = ra * diag(0.02, 0.03, 0.04) * ra.transpose();
    let ib = rb * diag(0.004, 0.009, 0.011) * rb.transpose();
    let pre_rotated = ROTATED_INERTIAL_URDF
        .replace(
            r#"rpy="0.3 -0.2 0.5"/>
      <mass value="1.3"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.04"/>"#,
            &format!(
                r#"rpy="0 0 0"/>
      <mass value="1.3"/>
      <inertia {}/>"#,
                inertia_attrs(&ia)
            ),
        )
        .replace(
            r#"rpy="-1.1 0.7 2.0"/>
      <mass value="0.7"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.009" iyz="0" izz="0.011"/>"#,
            &format!(
                r#"rpy="0 0 0"/>
      <mass value="0.7"/>
      <inertia {}/>"#,
                inertia_attrs(&ib)
            ),
        );
    assert_eq!(
        pre_rotated.matches(r#"rpy="0 0 0"/>"#).count(),
        4,
        "replacements applied"
    );
    let rotated: Model<2> = load(ROTATED_INERTIAL_URDF);
    let plain: Model<2> = load(&pre_rotated);
    assert_close(&rotated.body_inertia(0).inertia, &ia, 1e-15, "tensor a");
    assert_close(&rotated.body_inertia(1).inertia, &ib, 1e-15, "tensor b");
    for k in 0..8 {
        let k = k as f64;
        let q = Vector2::new(0.8 * k - 3.0, 2.5 - 0.7 * k);
        let dq = Vector2::new(1.0 - 0.3 * k, 0.2 * k);
        let ddq = Vector2::new(0.5, -1.0 + 0.4 * k);
        assert_close(&rotated.mass_matrix(&q), &plain.mass_matrix(&q), 1e-14, "M");
        assert_close(
            &rotated.gravity_torque(&q),
            &plain.gravity_torque(&q),
            1e-13,
            "g",
        );
        assert_close(
            &rotated.rnea(&q, &dq, &ddq),
            &plain.rnea(&q, &dq, &ddq),
            1e-13,
            "RNEA",
        );
    }
}

// ------------------------------------------------------------------------------------------------
// Armature, payload, TCP.

#[test]
fn armature_adds_exactly_to_the_mass_matrix_diagonal() {
    let armature = [0.1, 0.25, 0.05];
    let plain: Model<3> = load(SKEW_AXIS_URDF);
    let config = ModelConfig {
        armature: armature.to_vec(),
        ..ModelConfig::default()
    };
    let geared: Model<3> = load_with(SKEW_AXIS_URDF, &config);
    let a = SVector::from(armature);
    assert_eq!(geared.armature(), &a);
    let mut set_later = plain.clone();
    set_later.set_armature(a).unwrap();
    for (q, dq, ddq) in states3() {
        let m = plain.mass_matrix(&q);
        let m_geared = geared.mass_matrix(&q);
        assert_close(
            &m_geared,
            &(m + SMatrix::from_diagonal(&a)),
            1e-15,
            "M + diag(a)",
        );
        assert_close(
            &set_later.mass_matrix(&q),
            &m_geared,
            0.0,
            "set_armature = config",
        );
        // Armature torque a ddq; no effect on C dq + g.
        let tau = geared.rnea(&q, &dq, &ddq);
        assert_close(
            &tau,
            &(plain.rnea(&q, &dq, &ddq) + a.component_mul(&ddq)),
            1e-13,
            "RNEA",
        );
        assert_close(
            &geared.nonlinear_effects(&q, &dq),
            &plain.nonlinear_effects(&q, &dq),
            1e-14,
            "C dq + g",
        );
        // Forward dynamics invert (M + diag(a)).
        let expected = m_geared
            .lu()
            .solve(&(tau - plain.nonlinear_effects(&q, &dq)))
            .unwrap();
        assert_close(&expected, &ddq, 1e-11, "LU solve");
        assert_close(
            &geared.forward_dynamics(&q, &dq, &tau).unwrap(),
            &ddq,
            1e-11,
            "FD",
        );
        assert_close(&geared.aba(&q, &dq, &tau).unwrap(), &ddq, 1e-11, "ABA");
        // Kinetic energy counts the rotors.
        let ke = geared.kinetic_energy(&q, &dq);
        let expected_ke = plain.kinetic_energy(&q, &dq) + 0.5 * dq.dot(&a.component_mul(&dq));
        assert!((ke - expected_ke).abs() < 1e-14);
    }
}

#[test]
fn armature_on_a_prismatic_joint_adds_to_its_mass() {
    let config = ModelConfig {
        armature: vec![0.3, 0.7],
        ..ModelConfig::default()
    };
    let model: Model<2> = load_with(POLAR_URDF, &config);
    let q = Vector2::new(0.4, 0.1);
    let m = model.mass_matrix(&q);
    let r: f64 = 0.4;
    assert!((m[(0, 0)] - (0.05 + 1.2 * r * r + 0.3)).abs() < 1e-14);
    assert!((m[(1, 1)] - (1.2 + 0.7)).abs() < 1e-14);
    let dq = Vector2::new(1.0, -0.5);
    let tau = Vector2::new(2.0, 3.0);
    let fd = model.forward_dynamics(&q, &dq, &tau).unwrap();
    assert_close(&model.aba(&q, &dq, &tau).unwrap(), &fd, 1e-12, "ABA = FD");
    assert_close(&model.rnea(&q, &dq, &fd), &tau, 1e-12, "RNEA(FD) = tau");
}

#[test]
fn a_payload_adds_its_weight_torque_and_its_mass() {
    let mut model: Model<1> = load(PENDULUM_URDF);
    let before = model.clone();
    // 0.7 kg, COM 3 cm along x and 10 cm along -z (away from the hinge) of the tip frame.
    let (mp, px, pz) = (0.7, 0.03, -0.1);
    let payload = RigidInertia::new(
        mp,
        Vector3::new(px, 0.0, pz),
        Matrix3::from_diagonal(&Vector3::new(0.001, 0.002, 0.0015)),
    );
    model.set_payload(payload).unwrap();
    assert_eq!(model.payload(), &payload);
    assert!((model.total_mass() - (PEND_M + mp)).abs() < 1e-15);
    // The payload COM sits at (px, 0, -(l + |pz|)) in the bob frame.
    let d = PEND_L - pz;
    for q in samples(-PI, PI, 13) {
        let qv = SVector::from([q]);
        let dg = model.gravity_torque(&qv)[0] - before.gravity_torque(&qv)[0];
        // V = m g z with z = (Ry(q) p).z = -px sin q - d cos q (plus a constant).
        let expected = mp * G * (d * q.sin() - px * q.cos());
        assert!(
            (dg - expected).abs() < 1e-13,
            "q = {q}: Δg = {dg}, expected {expected}"
        );
        let dm = model.mass_matrix(&qv)[0] - before.mass_matrix(&qv)[0];
        assert!((dm - (0.002 + mp * (px * px + d * d))).abs() < 1e-14);
    }
    // Removing it restores the model.
    model.set_payload(RigidInertia::ZERO).unwrap();
    let q = SVector::from([0.9]);
    assert_eq!(model.mass_matrix(&q), before.mass_matrix(&q));
    assert_eq!(model.gravity_torque(&q), before.gravity_torque(&q));
}

#[test]
fn a_payload_on_the_panda_adds_the_transposed_jacobian_of_its_weight() {
    let mut model = PandaModel::from_urdf_str(PANDA_URDF, &ModelConfig::default()).unwrap();
    let before = model.clone();
    let com = Vector3::new(0.01, -0.02, 0.05);
    let mass = 1.0;
    model
        .set_payload(RigidInertia::new(mass, com, Matrix3::identity() * 1e-3))
        .unwrap();
    assert!((model.total_mass() - before.total_mass() - mass).abs() < 1e-13);
    // Jacobian of the payload COM: a TCP at the COM.
    let mut probe = before.clone();
    probe
        .set_tcp_in_flange(iso(Matrix3::identity(), com))
        .unwrap();
    for k in 0..5 {
        let k = k as f64;
        let q = SVector::<f64, 7>::from_fn(|i, _| ((i as f64 + 1.0) * (k + 0.5)).sin());
        let kin = probe.forward_kinematics(&q);
        let jv = probe.tcp_jacobian(&kin).fixed_rows::<3>(0).into_owned();
        let expected = -(jv.transpose() * (probe.gravity() * mass));
        let dg = model.gravity_torque(&q) - before.gravity_torque(&q);
        assert_close(&dg, &expected, 1e-12, "Δg = -J_vᵀ m g");
    }
}

#[test]
fn a_bad_payload_is_refused_and_changes_nothing() {
    let mut model: Model<1> = load(PENDULUM_URDF);
    let good = RigidInertia::point_mass(0.5, Vector3::new(0.0, 0.0, 0.02));
    model.set_payload(good).unwrap();
    let before = model.clone();
    let inertia = Matrix3::identity() * 1e-3;
    let cases = [
        (
            RigidInertia::new(-1.0, Vector3::zeros(), inertia),
            InertiaProblem::NegativeMass(-1.0),
        ),
        (
            RigidInertia::new(f64::NAN, Vector3::zeros(), inertia),
            InertiaProblem::NonFinite,
        ),
        (
            RigidInertia::new(1.0, Vector3::new(0.0, f64::NAN, 0.0), inertia),
            InertiaProblem::NonFinite,
        ),
        (
            RigidInertia::new(1.0, Vector3::zeros(), Matrix3::identity() * f64::INFINITY),
            InertiaProblem::NonFinite,
        ),
        (
            RigidInertia::new(0.0, Vector3::zeros(), inertia),
            InertiaProblem::MasslessWithInertia,
        ),
    ];
    for (bad, problem) in cases {
        assert_eq!(model.set_payload(bad), Err(problem), "payload {bad:?}");
        assert_eq!(model.payload(), &good);
        assert_eq!(model.total_mass(), before.total_mass());
        for q in samples(-2.0, 2.0, 5) {
            let q = SVector::from([q]);
            assert_eq!(model.gravity_torque(&q), before.gravity_torque(&q));
            assert_eq!(model.mass_matrix(&q), before.mass_matrix(&q));
        }
    }
    let mut bad = RigidInertia::new(1.0, Vector3::zeros(), Matrix3::identity() * 1e-3);
    bad.inertia[(2, 2)] = -1e-3;
    assert!(matches!(
        model.set_payload(bad),
        Err(InertiaProblem::NotPositiveDefinite(_))
    ));
    assert_eq!(model.payload(), &good);
}

/// The Franka Hand TCP in the flange frame: Rz(-π/4), then 0.1034 m along z.
fn franka_hand_tcp() -> IsometryMatrix3<f64> {
    iso(rpy(0.0, 0.0, -FRAC_PI_4), Vector3::new(0.0, 0.0, 0.1034))
}

fn panda_states() -> Vec<SVector<f64, 7>> {
    (0..6)
        .map(|k| {
            SVector::<f64, 7>::from_fn(|i, _| 1.2 * ((i as f64 + 2.0) * (k as f64 + 0.3)).cos())
        })
        .collect()
}

#[test]
fn tcp_pose_is_the_flange_pose_times_the_offset() {
    let config = ModelConfig {
        tcp_offset: franka_hand_tcp(),
        ..ModelConfig::default()
    };
    let model = PandaModel::from_urdf_str(PANDA_URDF, &config).unwrap();
    assert_iso_close(
        &model.tcp_in_flange(),
        &franka_hand_tcp(),
        1e-15,
        "tcp_in_flange",
    );
    for q in panda_states() {
        let kin = model.forward_kinematics(&q);
        assert_iso_close(&kin.tcp, &(kin.flange * franka_hand_tcp()), 1e-15, "tcp");
        // Linear rows: v_tcp = v_flange + w x r; angular rows equal.
        let jf = model.flange_jacobian(&kin);
        let jt = model.tcp_jacobian(&kin);
        let r = kin.tcp.translation.vector - kin.flange.translation.vector;
        for i in 0..7 {
            let w: Vector3<f64> = jf.fixed_view::<3, 1>(3, i).into_owned();
            let vf: Vector3<f64> = jf.fixed_view::<3, 1>(0, i).into_owned();
            let vt: Vector3<f64> = jt.fixed_view::<3, 1>(0, i).into_owned();
            assert_close(&vt, &(vf + w.cross(&r)), 1e-15, "TCP linear column");
            assert_close(
                &jt.fixed_view::<3, 1>(3, i).into_owned(),
                &w,
                0.0,
                "TCP angular",
            );
        }
    }
}

#[test]
fn set_tcp_in_flange_equals_the_configured_offset() {
    let config = ModelConfig {
        tcp_offset: franka_hand_tcp(),
        ..ModelConfig::default()
    };
    let configured = PandaModel::from_urdf_str(PANDA_URDF, &config).unwrap();
    let mut later = PandaModel::from_urdf_str(PANDA_URDF, &ModelConfig::default()).unwrap();
    let q0 = panda_states()[0];
    let kin = later.forward_kinematics(&q0);
    assert_iso_close(&kin.tcp, &kin.flange, 0.0, "default TCP = flange");
    later.set_tcp_in_flange(franka_hand_tcp()).unwrap();
    for q in panda_states() {
        let (a, b) = (
            configured.forward_kinematics(&q),
            later.forward_kinematics(&q),
        );
        assert_iso_close(&a.tcp, &b.tcp, 1e-15, "tcp");
        assert_close(
            &configured.tcp_jacobian(&a),
            &later.tcp_jacobian(&b),
            1e-15,
            "J",
        );
    }
}

#[test]
fn a_tcp_offset_on_a_named_link_is_taken_in_that_link() {
    // The hand TCP written on panda_link7 instead of the flange: 0.107 m lower.
    let config = ModelConfig {
        tcp_link: Some("panda_link7".into()),
        tcp_offset: iso(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.107)) * franka_hand_tcp(),
        ..ModelConfig::default()
    };
    let on_link7 = PandaModel::from_urdf_str(PANDA_URDF, &config).unwrap();
    assert_iso_close(
        &on_link7.tcp_in_flange(),
        &franka_hand_tcp(),
        1e-15,
        "tcp in flange",
    );
    for q in panda_states() {
        let kin = on_link7.forward_kinematics(&q);
        assert_iso_close(&kin.tcp, &(kin.flange * franka_hand_tcp()), 1e-15, "tcp");
    }
}

// ------------------------------------------------------------------------------------------------
// The Panda's frames.

#[test]
fn panda_link_poses_are_the_named_urdf_frames() {
    let model = PandaModel::from_urdf_str(PANDA_URDF, &ModelConfig::default()).unwrap();
    let joints: Vec<String> = (1..=7).map(|i| format!("panda_joint{i}")).collect();
    let links: Vec<String> = (1..=7).map(|i| format!("panda_link{i}")).collect();
    assert_eq!(model.joint_names(), joints.as_slice());
    assert_eq!(model.link_names(), links.as_slice());
    let names: Vec<&str> = model.frame_names().collect();
    assert_eq!(names.len(), 9, "frames {names:?}");
    for q in panda_states() {
        let kin = model.forward_kinematics(&q);
        for (i, link) in links.iter().enumerate() {
            let a = model.link_pose(&kin, i).unwrap();
            let b = model.frame_pose(&kin, link).unwrap();
            assert_iso_close(&a, &b, 1e-15, link);
        }
        assert!(model.link_pose(&kin, 7).is_none());
        assert!(model.frame_pose(&kin, "no_such_link").is_none());
        let link8 = model.frame_pose(&kin, "panda_link8").unwrap();
        assert_iso_close(&kin.flange, &link8, 1e-15, "flange = panda_link8");
        let link0 = model.frame_pose(&kin, "panda_link0").unwrap();
        assert_iso_close(&link0, &IsometryMatrix3::identity(), 0.0, "base");
        // panda_link8 is 0.107 m along z of panda_link7, same orientation.
        let link7 = model.link_pose(&kin, 6).unwrap();
        let expected = link7 * iso(Matrix3::identity(), Vector3::new(0.0, 0.0, 0.107));
        assert_iso_close(&link8, &expected, 1e-15, "panda_link8 from panda_link7");
        // Each joint axis is the z axis of its link.
        for i in 0..7 {
            let z: Vector3<f64> = model
                .link_pose(&kin, i)
                .unwrap()
                .rotation
                .matrix()
                .column(2)
                .into();
            assert_close(&kin.joint_axis(i).unwrap(), &z, 1e-15, "joint axis");
        }
    }
}

#[test]
fn panda_ready_pose_puts_the_flange_above_the_table_pointing_down() {
    let model = PandaModel::from_urdf_str(PANDA_URDF, &ModelConfig::default()).unwrap();
    let q = SVector::<f64, 7>::from([
        0.0,
        -FRAC_PI_4,
        0.0,
        -3.0 * FRAC_PI_4,
        0.0,
        FRAC_PI_2,
        FRAC_PI_4,
    ]);
    let kin = model.forward_kinematics(&q);
    let p = kin.flange.translation.vector;
    assert_close(
        &p,
        &Vector3::new(0.3069, 0.0, 0.5903),
        1e-4,
        "ready flange position",
    );
    let z: Vector3<f64> = kin.flange.rotation.matrix().column(2).into();
    assert_close(&z, &Vector3::new(0.0, 0.0, -1.0), 1e-12, "flange z");
    // At q = 0 the arm is straight up: flange at (0.088, 0, 0.333 + 0.316 + 0.384 - 0.107).
    let kin0 = model.forward_kinematics(&SVector::zeros());
    let p0 = kin0.flange.translation.vector;
    assert_close(
        &p0,
        &Vector3::new(0.088, 0.0, 0.926),
        1e-12,
        "zero-pose flange",
    );
}
