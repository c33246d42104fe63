//! Payload identification from static wrenches (non-RT, pure maths): the mass and the centre of
//! mass of what the gripper carries, from the external wrench the estimator measures while the
//! arm holds still at a few wrist orientations ([`identification_poses`]).
//!
//! ## The model
//! At pose i the TCP has the orientation `R_i` (base ← TCP). The payload (mass `m`, COM `c`
//! in the TCP frame) exerts on the robot, at the TCP, in base axes, the wrench
//!
//! ```text
//! f_i = m g                          (its weight; g = (0, 0, -9.81) m/s²)
//! n_i = (R_i c) × (m g) = -[g]× R_i h,    h = m c   (the moment about the TCP)
//! ```
//!
//! Force and moment decouple: `m` is the least-squares fit of the forces along gravity,
//! `m = Σ f_i · g / (N |g|²)`, and `h` the least-squares solution of the stacked moment
//! equations (linear in h); `c = h / m`, then in the flange frame through the TCP's pose in
//! the flange. `[g]×` removes the component of `R_i h` along gravity: one pose sees only the
//! COM's two components across gravity, so the poses must turn gravity through the TCP frame
//! (at least two directions; [`identification_poses`] gives three, about orthogonal).
//!
//! ## The estimator's bias (a decision)
//! The sensorless wrench has a static model-error bias that depends on the pose: on the
//! simulated Panda, 1.1 N along gravity at 2 % arm mass error, 3.3 N at 6 % (+0.11 / +0.33 kg;
//! `control/tests/payload.rs`). A constant force bias along gravity cannot be told from a
//! mass (gravity does not turn in the base frame), so no fit removes it; what removes it is a
//! reference: the same poses measured with the gripper empty ([`PayloadSample::reference`]),
//! subtracted pose by pose (the bias is static and repeats to ~0.1 N at a pose). With the
//! reference the mass is good to ~1 % and the COM to ~1 mm (the test's table); without it a
//! constant moment bias (base frame) is estimated jointly with `h` — the moment bias is
//! separable (it does not turn with the wrist, the payload's moment does) — but the mass keeps
//! the force bias (≈ +0.11 kg at 2 % arm mass error), and the COM `h / m` its ratio.
//! Orientation differences were not used: they cancel the payload's force too, so they give
//! `h`, never `m`.
//!
//! The diagnostics: the RMS residuals of the fit (a payload that moved in the gripper, or a
//! contact, leaves them large), and the condition number of the COM's regressor (the poses'
//! gravity directions in the TCP frame: > [`MAX_COM_CONDITION`] is refused).

// No heap, no formatting: fixed-size normal equations over a borrowed slice (clippy.toml).
#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use nalgebra::{
    IsometryMatrix3, Matrix3, Point3, Rotation3, SMatrix, SVector, SymmetricEigen, Vector3, Vector6,
};
use osif_hal::JointVector;

/// One static measurement: the arm held still at a pose, the estimator's external wrench
/// averaged (e.g. over 0.5 s, after 1 s of settling).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadSample {
    /// The TCP's orientation (base ← TCP).
    pub tcp_rotation: Rotation3<f64>,
    /// The external wrench on the robot at the TCP, base frame (force N, moment N m), raw
    /// (not tared).
    pub wrench: Vector6<f64>,
    /// The same at the same pose with the gripper empty, if measured: subtracted (the
    /// estimator's bias cancels). Either every sample has one or none.
    pub reference: Option<Vector6<f64>>,
}

/// What [`identify_payload`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PayloadEstimate {
    /// Mass, kg.
    pub mass_kg: f64,
    /// COM in the flange frame, m (what `[controller] payload-com-m` and `set_load` take).
    pub com_flange_m: Vector3<f64>,
    /// COM in the TCP frame, m.
    pub com_tcp_m: Vector3<f64>,
    /// RMS force residual per sample, N (the forces' spread about `m g`).
    pub force_rms_n: f64,
    /// RMS moment residual per sample, N m.
    pub moment_rms_nm: f64,
    /// The constant moment bias fitted (base frame), N m; zero when not fitted.
    pub moment_bias_nm: Vector3<f64>,
    /// Condition number of the COM's least-squares problem (1 is ideal).
    pub com_condition: f64,
    /// The samples carried references (the bias was subtracted).
    pub referenced: bool,
    /// Samples used.
    pub samples: usize,
}

/// Why [`identify_payload`] refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PayloadIdError {
    #[error("TooFewSamples: {found} samples, at least {needed} wrist orientations are needed")]
    TooFewSamples { found: usize, needed: usize },
    #[error("NonFinite: sample {index} has a value that is not finite")]
    NonFinite { index: usize },
    #[error("MixedReferences: sample {index}: either every sample has a reference or none")]
    MixedReferences { index: usize },
    #[error("NoPayload: the fitted mass {mass_kg:.3} kg is below {min_kg} kg")]
    NoPayload { mass_kg: f64, min_kg: f64 },
    #[error(
        "IllConditioned: the poses do not turn gravity through the TCP frame enough (condition \
         {condition:.1} > {max}): use identification_poses"
    )]
    IllConditioned { condition: f64, max: f64 },
    #[error("BadGravity: gravity is not a finite non-zero vector")]
    BadGravity,
}

/// Fewest samples: three orientations (two would do in exact arithmetic).
pub const MIN_SAMPLES: usize = 3;
/// Largest accepted condition number of the COM's problem.
pub const MAX_COM_CONDITION: f64 = 30.0;
/// Smallest mass taken for a payload, kg.
pub const MIN_MASS_KG: f64 = 0.02;

/// The joint offsets (joints 5, 6, 7) of the wrist orientations from the start pose, rad.
///
/// From the ready pose (flange z down) gravity in the TCP frame is +z; tilting joint 6 by
/// ±0.9 rad turns it towards ∓x of the flange, and the same tilts with joint 7 turned by
/// ∓π/2 towards ±y: gravity sweeps the three TCP axes (condition ≈ 2 for the COM, the
/// test's), with the TCP's position moving a few cm only. Every joint stays inside the
/// Panda's limits from the ready pose (joint 6 [-0.02, 3.75], joint 7 ±2.90).
pub const WRIST_OFFSETS: [[f64; 3]; 6] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.9, 0.0],
    [0.0, -0.9, 0.0],
    [0.0, 0.9, -std::f64::consts::FRAC_PI_2],
    [0.0, -0.9, -std::f64::consts::FRAC_PI_2],
    [0.0, 0.0, -std::f64::consts::FRAC_PI_2],
];

/// The wrist orientations of the identification, from `start` (the ready pose: see
/// [`WRIST_OFFSETS`]): the joint targets to move to and hold, in order.
pub fn identification_poses(start: &JointVector) -> [JointVector; WRIST_OFFSETS.len()] {
    WRIST_OFFSETS.map(|d| {
        let mut q = *start;
        q[4] += d[0];
        q[5] += d[1];
        q[6] += d[2];
        q
    })
}

/// Least-squares mass and COM from static samples (module docs). `flange_t_tcp`: the TCP's
/// pose in the flange frame (the model's `tcp_in_flange`); `gravity`: base frame, m/s². A
/// constant moment bias is fitted when the samples carry no reference
/// ([`identify_payload_with`] chooses). Allocation-free (fixed-size normal equations).
pub fn identify_payload(
    samples: &[PayloadSample],
    flange_t_tcp: &IsometryMatrix3<f64>,
    gravity: &Vector3<f64>,
) -> Result<PayloadEstimate, PayloadIdError> {
    let fit = samples.first().is_some_and(|s| s.reference.is_none());
    identify_payload_with(samples, flange_t_tcp, gravity, fit)
}

/// [`identify_payload`], fitting a constant moment bias (base frame) jointly or not. Fit it
/// when the references do not cancel the moment's bias pose by pose: none, or one reference
/// for every pose (the empty gripper's free-space tare at the start pose: it cancels the
/// force's bias, which hardly changes with the wrist, but not the moment's, which does).
pub fn identify_payload_with(
    samples: &[PayloadSample],
    flange_t_tcp: &IsometryMatrix3<f64>,
    gravity: &Vector3<f64>,
    fit_moment_bias: bool,
) -> Result<PayloadEstimate, PayloadIdError> {
    let n = samples.len();
    if n < MIN_SAMPLES {
        return Err(PayloadIdError::TooFewSamples {
            found: n,
            needed: MIN_SAMPLES,
        });
    }
    let g2 = gravity.norm_squared();
    if !(g2.is_finite() && g2 > 0.0) {
        return Err(PayloadIdError::BadGravity);
    }
    let referenced = samples[0].reference.is_some();
    for (index, s) in samples.iter().enumerate() {
        if s.reference.is_some() != referenced {
            return Err(PayloadIdError::MixedReferences { index });
        }
        let finite = s.wrench.iter().all(|v| v.is_finite())
            && s.tcp_rotation.matrix().iter().all(|v| v.is_finite())
            && s.reference.is_none_or(|r| r.iter().all(|v| v.is_finite()));
        if !finite {
            return Err(PayloadIdError::NonFinite { index });
        }
    }
    let wrench = |s: &PayloadSample| s.wrench - s.reference.unwrap_or_else(Vector6::zeros);
    let nf = n as f64;

    // Mass: the forces along gravity.
    let mass_kg = samples
        .iter()
        .map(|s| wrench(s).fixed_rows::<3>(0).dot(gravity))
        .sum::<f64>()
        / (nf * g2);
    // NaN is refused too.
    if mass_kg.is_nan() || mass_kg < MIN_MASS_KG {
        return Err(PayloadIdError::NoPayload {
            mass_kg,
            min_kg: MIN_MASS_KG,
        });
    }
    let force_rms_n = (samples
        .iter()
        .map(|s| (wrench(s).fixed_rows::<3>(0) - gravity * mass_kg).norm_squared())
        .sum::<f64>()
        / nf)
        .sqrt();

    // First moment h = m c (TCP frame), and without references a constant moment bias b:
    // n_i = A_i h + b, A_i = -[g]× R_i. Normal equations, scaled by 1/|g| (dimensionless).
    let g_norm = g2.sqrt();
    let gx = gravity.cross_matrix() / g_norm;
    let k = if fit_moment_bias { 6 } else { 3 };
    let mut ata = SMatrix::<f64, 6, 6>::zeros();
    let mut atb = SVector::<f64, 6>::zeros();
    let rows = |s: &PayloadSample| -> SMatrix<f64, 3, 6> {
        let a: Matrix3<f64> = -(gx * s.tcp_rotation.matrix());
        let mut r = SMatrix::<f64, 3, 6>::zeros();
        r.fixed_view_mut::<3, 3>(0, 0).copy_from(&a);
        if fit_moment_bias {
            r.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&Matrix3::identity());
        }
        r
    };
    for s in samples {
        let r = rows(s);
        let moment: Vector3<f64> = wrench(s).fixed_rows::<3>(3).into_owned() / g_norm;
        ata += r.transpose() * r;
        atb += r.transpose() * moment;
    }
    // The COM's conditioning: the h block (the bias columns are well conditioned by
    // construction, the identity; their coupling shows in the full problem's).
    let com_condition = condition(&ata, k);
    if com_condition.is_nan() || com_condition > MAX_COM_CONDITION {
        return Err(PayloadIdError::IllConditioned {
            condition: com_condition,
            max: MAX_COM_CONDITION,
        });
    }
    let x = solve(&ata, &atb, k).ok_or(PayloadIdError::IllConditioned {
        condition: f64::INFINITY,
        max: MAX_COM_CONDITION,
    })?;
    let h = Vector3::new(x[0], x[1], x[2]);
    let moment_bias_nm = Vector3::new(x[3], x[4], x[5]) * g_norm;
    let moment_rms_nm = (samples
        .iter()
        .map(|s| {
            let predicted = (rows(s) * x) * g_norm;
            (wrench(s).fixed_rows::<3>(3) - predicted).norm_squared()
        })
        .sum::<f64>()
        / nf)
        .sqrt();
    let com_tcp_m = h / mass_kg;
    let com_flange_m = flange_t_tcp
        .transform_point(&Point3::from(com_tcp_m))
        .coords;
    Ok(PayloadEstimate {
        mass_kg,
        com_flange_m,
        com_tcp_m,
        force_rms_n,
        moment_rms_nm,
        moment_bias_nm,
        com_condition,
        referenced,
        samples: n,
    })
}

/// √(λ_max/λ_min) of the leading `k × k` block of a normal matrix (∞ when singular).
fn condition(ata: &SMatrix<f64, 6, 6>, k: usize) -> f64 {
    let eig = if k == 3 {
        let m: Matrix3<f64> = ata.fixed_view::<3, 3>(0, 0).into_owned();
        let e = SymmetricEigen::new(m).eigenvalues;
        (e.max(), e.min())
    } else {
        let e = SymmetricEigen::new(*ata).eigenvalues;
        (e.max(), e.min())
    };
    match eig {
        (hi, lo) if lo > 0.0 && hi.is_finite() => (hi / lo).sqrt(),
        _ => f64::INFINITY,
    }
}

/// The normal equations' solution on the leading `k` unknowns (the rest zero).
fn solve(ata: &SMatrix<f64, 6, 6>, atb: &SVector<f64, 6>, k: usize) -> Option<SVector<f64, 6>> {
    let mut x = SVector::<f64, 6>::zeros();
    if k == 3 {
        let m: Matrix3<f64> = ata.fixed_view::<3, 3>(0, 0).into_owned();
        let b: Vector3<f64> = atb.fixed_rows::<3>(0).into_owned();
        let s = m.cholesky()?.solve(&b);
        x.fixed_rows_mut::<3>(0).copy_from(&s);
    } else {
        x = ata.cholesky()?.solve(atb);
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synthetic(
        mass: f64,
        c_tcp: Vector3<f64>,
        bias: Vector6<f64>,
        reference: bool,
    ) -> [PayloadSample; 6] {
        let g = Vector3::new(0.0, 0.0, -9.81);
        let start = JointVector::from_column_slice(&osif_hal::panda::READY_Q);
        let model = osif_hal::model::PandaModel::from_urdf_str(
            osif_hal::panda::URDF,
            &osif_hal::model::ModelConfig {
                tcp_offset: osif_hal::panda::hand_tcp(),
                ..Default::default()
            },
        )
        .unwrap();
        identification_poses(&start).map(|q| {
            let r = model.forward_kinematics(&q).tcp.rotation;
            let f = g * mass;
            let n = (r * c_tcp).cross(&f);
            let w = Vector6::new(f.x, f.y, f.z, n.x, n.y, n.z) + bias;
            PayloadSample {
                tcp_rotation: r,
                wrench: w,
                reference: reference.then_some(bias),
            }
        })
    }

    #[test]
    fn exact_wrenches_give_the_mass_and_com_back() {
        let g = Vector3::new(0.0, 0.0, -9.81);
        let c = Vector3::new(0.03, -0.05, 0.02);
        let tcp = osif_hal::panda::hand_tcp();
        let bias = Vector6::new(0.3, -0.2, -1.1, 0.2, 0.1, -0.05);
        // With the bias referenced away: exact.
        let e = identify_payload(&synthetic(1.2, c, bias, true), &tcp, &g).unwrap();
        assert!((e.mass_kg - 1.2).abs() < 1e-9, "{e:?}");
        assert!((e.com_tcp_m - c).norm() < 1e-9, "{e:?}");
        let c_flange = tcp.transform_point(&Point3::from(c)).coords;
        assert!((e.com_flange_m - c_flange).norm() < 1e-9);
        assert!(e.com_condition < 3.0, "{e:?}");
        // A pure moment bias without references: fitted away exactly too.
        let moment_only = Vector6::new(0.0, 0.0, 0.0, 0.2, 0.1, -0.05);
        let e = identify_payload(&synthetic(1.2, c, moment_only, false), &tcp, &g).unwrap();
        assert!((e.mass_kg - 1.2).abs() < 1e-9);
        assert!((e.com_tcp_m - c).norm() < 1e-9, "{e:?}");
        assert!((e.moment_bias_nm - Vector3::new(0.2, 0.1, -0.05)).norm() < 1e-9);
    }

    #[test]
    fn bad_inputs_are_refused() {
        let g = Vector3::new(0.0, 0.0, -9.81);
        let tcp = osif_hal::panda::hand_tcp();
        let s = synthetic(1.0, Vector3::zeros(), Vector6::zeros(), false);
        assert_eq!(
            identify_payload(&s[..2], &tcp, &g),
            Err(PayloadIdError::TooFewSamples {
                found: 2,
                needed: 3
            })
        );
        let mut bad = s;
        bad[1].wrench[4] = f64::NAN;
        assert_eq!(
            identify_payload(&bad, &tcp, &g),
            Err(PayloadIdError::NonFinite { index: 1 })
        );
        let mut mixed = s;
        mixed[2].reference = Some(Vector6::zeros());
        assert_eq!(
            identify_payload(&mixed, &tcp, &g),
            Err(PayloadIdError::MixedReferences { index: 2 })
        );
        // One orientation only, three times: the COM along gravity is not observable.
        let same = [s[0]; 3];
        assert!(matches!(
            identify_payload(&same, &tcp, &g),
            Err(PayloadIdError::IllConditioned { .. })
        ));
        let empty = synthetic(0.0, Vector3::zeros(), Vector6::zeros(), false);
        assert!(matches!(
            identify_payload(&empty, &tcp, &g),
            Err(PayloadIdError::NoPayload { .. })
        ));
    }
}
