//! `osif identify-payload`: moves the wrist through the identification poses
//! (`osif_control::payload::identification_poses`, from where the arm is), holds each, averages
//! the estimator's raw wrench (`f_ext_hat_o + f_tare_o`: what the tare would take away), moves
//! back, and fits the mass and the centre of mass (`osif_control::payload::identify_payload`).
//!
//! The sensorless wrench carries a pose-dependent model-error bias of a few newtons, which no
//! fit can separate from a mass (`docs/payload.md`). So the accurate workflow has two runs at
//! the same start pose: once with the gripper empty (`--record-reference FILE`: the bias at
//! every pose), then with the part (`--reference FILE`), subtracted pose by pose. Without a
//! reference the result is printed with that caveat (the mass keeps the bias, ~0.1 kg per 2 %
//! of arm mass error).
//!
//! The TCP's pose in the flange, needed to give the COM in the flange frame, is the daemon's:
//! the flange from the built-in Panda's kinematics at the measured joints, the TCP from the
//! state (so a configured tool offset is honoured; a robot with another URDF would need that
//! URDF's kinematics).

use std::path::Path;
use std::time::Duration;

use nalgebra::{
    IsometryMatrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6,
};
use osif_client::{Client, Error, TaskRequest, exit, run_task};
use osif_control::payload::{PayloadSample, identification_poses, identify_payload};
use osif_hal::model::{ModelConfig, PandaModel};
use osif_hal::{DOF, JointVector};
use osif_msgs::{MoveInterpolation, MoveParamsV1, MoveTarget, StateV3};
use serde::{Deserialize, Serialize};

/// One pose's measurement, as the reference file stores it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWrench {
    /// The measured joints, rad.
    pub q: [f64; DOF],
    /// The TCP orientation, `[x, y, z, w]`.
    pub o_q_tcp: [f64; 4],
    /// The TCP position, base frame, m.
    pub o_p_tcp: [f64; 3],
    /// The raw wrench averaged, base frame, N and N m.
    pub wrench: [f64; 6],
    /// Samples averaged.
    pub samples: u32,
}

/// The reference file (`--record-reference`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    pub schema: String,
    pub poses: Vec<PoseWrench>,
}

const SCHEMA: &str = "osif.payload-reference.v1";

/// How far (rad, any joint) a pose may be from the reference's and still count as the same.
const REFERENCE_POSE_TOL: f64 = 0.05;

/// Settling and averaging at each pose (daemon time).
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    pub settle_s: f64,
    pub average_s: f64,
}

fn move_joints(client: &mut Client, q: &JointVector, speed: f64) -> Result<(), Error> {
    let mut m = MoveParamsV1::zeroed();
    m.target = MoveTarget::Joints.as_u32();
    m.q = (*q).into();
    m.velocity_scale = speed;
    m.interpolation = MoveInterpolation::Joint.as_u32();
    run_task(client, &TaskRequest::moving(m, 60.0), |_, _| Ok(())).map(|_| ())
}

/// Holds still for `settle_s`, then averages the raw wrench over `average_s` (daemon time).
fn measure(client: &mut Client, t: Timing) -> Result<PoseWrench, Error> {
    let mut stream = client.state_stream()?;
    let first = stream.wait_for_sample(client, Duration::from_secs(1))?;
    let (t_avg, t_end) = (
        first.time_s + t.settle_s,
        first.time_s + t.settle_s + t.average_s,
    );
    let mut sum = Vector6::zeros();
    let mut n = 0u32;
    let last: StateV3 = loop {
        let s = stream.wait_for_sample(client, Duration::from_secs(1))?;
        if s.time_s >= t_avg {
            let raw: Vector6<f64> = Vector6::from(s.f_ext_hat_o) + Vector6::from(s.f_tare_o);
            sum += raw;
            n += 1;
        }
        if s.time_s >= t_end {
            break s;
        }
    };
    let w = sum / f64::from(n.max(1));
    Ok(PoseWrench {
        q: last.q,
        o_q_tcp: last.o_q_tcp,
        o_p_tcp: last.o_p_tcp,
        wrench: w.into(),
        samples: n,
    })
}

/// A state's `[x, y, z, w]` quaternion as a rotation (base <- TCP).
pub(crate) fn rotation(q: &[f64; 4]) -> Rotation3<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2])).to_rotation_matrix()
}

/// Visits every identification pose from the current joints and comes back.
fn visit_poses(client: &mut Client, speed: f64, t: Timing) -> Result<Vec<PoseWrench>, Error> {
    let (_, state) = client.snapshot()?;
    let start = JointVector::from(state.q);
    let poses = identification_poses(&start);
    let mut out = Vec::with_capacity(poses.len());
    for (i, q) in poses.iter().enumerate() {
        move_joints(client, q, speed)?;
        let m = measure(client, t)?;
        println!(
            "pose {}/{}: force ({:+.2}, {:+.2}, {:+.2}) N, moment ({:+.3}, {:+.3}, {:+.3}) N m ({} samples)",
            i + 1,
            poses.len(),
            m.wrench[0],
            m.wrench[1],
            m.wrench[2],
            m.wrench[3],
            m.wrench[4],
            m.wrench[5],
            m.samples
        );
        out.push(m);
    }
    move_joints(client, &start, speed)?;
    Ok(out)
}

/// `osif identify-payload`.
pub fn identify(
    client: &mut Client,
    record_reference: Option<&Path>,
    reference: Option<&Path>,
    apply: bool,
    speed: f64,
    t: Timing,
) -> Result<i32, Error> {
    let reference = match reference {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(Error::io(format!("read {}", path.display())))?;
            let r: Reference = match serde_json::from_str(&text) {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("{}: not a payload reference: {e}", path.display());
                    return Ok(exit::USAGE);
                }
            };
            if r.schema != SCHEMA {
                eprintln!(
                    "{}: schema {:?}, expected {SCHEMA:?}",
                    path.display(),
                    r.schema
                );
                return Ok(exit::USAGE);
            }
            Some(r)
        }
        None => None,
    };
    let poses = visit_poses(client, speed, t)?;
    if let Some(path) = record_reference {
        let r = Reference {
            schema: SCHEMA.to_string(),
            poses,
        };
        let text = serde_json::to_string_pretty(&r).map_err(|e| Error::Io {
            what: "encode the reference".into(),
            source: std::io::Error::other(e.to_string()),
        })?;
        std::fs::write(path, text).map_err(Error::io(format!("write {}", path.display())))?;
        println!(
            "reference of {} poses written to {} (run identify-payload --reference {} with the part, from the same start pose)",
            r.poses.len(),
            path.display(),
            path.display()
        );
        return Ok(exit::OK);
    }
    if let Some(r) = &reference {
        // The part's weight makes the joints sag a little where the model does not carry it
        // (0.01-0.02 rad for 1 kg); the estimator's bias changes smoothly with the pose, so
        // poses within REFERENCE_POSE_TOL are the same poses.
        let worst = r
            .poses
            .iter()
            .zip(&poses)
            .flat_map(|(a, b)| a.q.iter().zip(&b.q).map(|(x, y)| (x - y).abs()))
            .fold(0.0, f64::max);
        if r.poses.len() != poses.len() || worst > REFERENCE_POSE_TOL {
            eprintln!(
                "the reference was measured at other poses ({worst:.3} rad apart): start identify-payload from the pose the reference was recorded at"
            );
            return Ok(exit::USAGE);
        }
    }
    let samples: Vec<PayloadSample> = poses
        .iter()
        .enumerate()
        .map(|(i, p)| PayloadSample {
            tcp_rotation: rotation(&p.o_q_tcp),
            wrench: Vector6::from(p.wrench),
            reference: reference.as_ref().map(|r| Vector6::from(r.poses[i].wrench)),
        })
        .collect();
    // The TCP in the flange: the flange from the Panda's kinematics at the measured joints,
    // the TCP from the state (module docs).
    let model =
        PandaModel::from_urdf_str(osif_hal::panda::URDF, &ModelConfig::default()).map_err(|e| {
            Error::Io {
                what: "load the built-in Panda model".into(),
                source: std::io::Error::other(format!("{e:?}")),
            }
        })?;
    let p0 = &poses[0];
    let kin = model.forward_kinematics(&JointVector::from(p0.q));
    let tcp = IsometryMatrix3::from_parts(
        Translation3::from(Vector3::from(p0.o_p_tcp)),
        rotation(&p0.o_q_tcp),
    );
    let flange_t_tcp = kin.flange.inverse() * tcp;
    let gravity = model.gravity();
    let est = match identify_payload(&samples, &flange_t_tcp, &gravity) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("identification failed: {e}");
            return Ok(exit::ABORTED);
        }
    };
    let c = est.com_flange_m;
    println!(
        "payload: {:.3} kg, centre of mass ({:+.4}, {:+.4}, {:+.4}) m in the flange frame",
        est.mass_kg, c.x, c.y, c.z
    );
    println!(
        "fit: force residual RMS {:.3} N, moment residual RMS {:.4} N m, COM condition {:.2}, {} poses{}",
        est.force_rms_n,
        est.moment_rms_nm,
        est.com_condition,
        est.samples,
        if est.referenced {
            ", against the empty-gripper reference"
        } else {
            " (no reference: the mass keeps the estimator's bias, ~0.1 kg per 2 % arm mass error; see --record-reference)"
        }
    );
    if apply {
        let com = [c.x, c.y, c.z];
        client.acquire_lease()?;
        let result = client.set_payload(est.mass_kg, com);
        let released = client.release_lease();
        result?;
        released?;
        println!(
            "applied to the daemon's model (not permanent: [controller] payload-mass-kg = {:.3}, payload-com-m = [{:.4}, {:.4}, {:.4}]; on a Franka also [hal.franka] load-*)",
            est.mass_kg, c.x, c.y, c.z
        );
    }
    Ok(exit::OK)
}
