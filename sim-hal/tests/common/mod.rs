//! Helpers shared by the physics tests.
#![allow(dead_code)]

use osif_hal::{Hal, JointState, JointVector, TorqueCommand};
use osif_sim::{Scenario, SimHal, SimPacing};

/// A scenario from TOML text (its URDF path resolves against the repository root).
pub fn scenario(toml: &str) -> Scenario {
    osif_testkit::paths::scenario_from_toml(toml)
}

/// A lockstep simulator from TOML text.
pub fn sim(toml: &str) -> SimHal {
    SimHal::from_scenario(&scenario(toml), SimPacing::Lockstep).unwrap()
}

/// No noise, no model error, no quantisation.
pub const IDEAL: &str = r#"
[sensors]
q_noise_std = 0.0
q_resolution = 0.0
dq_noise_std = 0.0
tau_noise_std = 0.0
"#;

/// One read + write of `tau`.
pub fn cycle(sim: &mut SimHal, tau: JointVector) -> JointState {
    let s = sim.read().unwrap();
    sim.write(&TorqueCommand { seq: s.seq, tau }).unwrap();
    s
}

/// TCP position and linear Jacobian of the nominal model at `q`.
pub fn tcp(
    sim: &SimHal,
    q: &JointVector,
) -> (nalgebra::Vector3<f64>, nalgebra::SMatrix<f64, 3, 7>) {
    let m = sim.nominal_model();
    let kin = m.forward_kinematics(q);
    let j = m.tcp_jacobian(&kin);
    (
        kin.tcp.translation.vector,
        j.fixed_rows::<3>(0).into_owned(),
    )
}

/// Joint velocities that move the TCP at `v` without rotating it (minimum norm).
pub fn joint_velocity_for(sim: &SimHal, q: &JointVector, v: nalgebra::Vector3<f64>) -> JointVector {
    let m = sim.nominal_model();
    let j = m.tcp_jacobian(&m.forward_kinematics(q));
    let jjt = j * j.transpose();
    let twist = nalgebra::Vector6::new(v.x, v.y, v.z, 0.0, 0.0, 0.0);
    j.transpose() * jjt.try_inverse().unwrap() * twist
}

/// The TCP height at the scenario's start.
pub fn start_tcp_z(toml: &str) -> f64 {
    let s = sim(toml);
    tcp(&s, &s.plant().q().clone()).0.z
}
