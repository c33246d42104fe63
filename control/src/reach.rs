//! Reachability of a move, checked before it starts (not on the RT thread: the daemon's service
//! thread or a client run it; it allocates nothing either, but its work depends on the pose).
//!
//! * [`solve_ik`]: the joint configuration that puts the TCP at a pose (or a position, any
//!   orientation... kept as near the seed's as the null space allows), by damped least squares
//!   from a seed: `Δq = J⁺ e + (I − J⁺J) k (q_seed − q)`, `J⁺ = Jᵀ(JJᵀ + λ²I)⁻¹`, every
//!   iterate clamped into the joint limits less a margin, the step bounded, at most
//!   [`IK_MAX_ITERATIONS`] iterations. It converges when the position error is below
//!   [`IK_TOLERANCE_M`] and the orientation error below [`IK_TOLERANCE_RAD`]; otherwise the pose
//!   is refused with the residual it reached ([`ReachError::Unreachable`]).
//! * [`check_joint_target`]: every joint at least the margin inside its limits, refused naming
//!   the joint and how far out it is.
//! * [`check_line`]: a Cartesian move's straight line stays reachable: IK at evenly spaced
//!   points along it (each seeded with the previous solution), without a jump of the
//!   configuration between two points (a jump means the line crosses a singularity or a joint
//!   limit forces another branch).
//! * [`plan_move`]: the whole check of one move, from the current configuration: what the
//!   generator is started with.
//! * [`guard_speed`], [`plan_guarded_move`]: with `[motion] guard-speed = "impact-model"`, the
//!   TCP speed at which an obstacle of the stiffest expected surface, met anywhere on the way,
//!   peaks at most the move's contact threshold + [`GUARD_HEADROOM_N`]; the plan and the limits
//!   slowed to it.

#![deny(
    clippy::disallowed_types,
    clippy::disallowed_methods,
    clippy::disallowed_macros
)]

use crate::motion::{CartesianMotionLimits, GuardSpeed, MotionConfig};
use nalgebra::{Rotation3, SMatrix, SVector, Vector3};
use osif_hal::model::{JointLimits, PandaModel};
use osif_hal::{DOF, JointVector};

/// IK iterations per attempt.
pub const IK_MAX_ITERATIONS: usize = 300;
/// IK position tolerance, m.
pub const IK_TOLERANCE_M: f64 = 1e-7;
/// IK orientation tolerance, rad.
pub const IK_TOLERANCE_RAD: f64 = 1e-6;
/// Damping λ of the least squares (m, rad).
const LAMBDA: f64 = 0.01;
/// Null-space gain towards the seed, per iteration.
const K_NULL: f64 = 0.1;
/// Largest joint step of one iteration, rad.
const MAX_STEP: f64 = 0.2;
/// Points checked along a Cartesian move's line (besides its start).
pub const LINE_SAMPLES: usize = 10;
/// Largest joint change between two neighbouring line points, rad: more is a branch change.
pub const LINE_MAX_JUMP_RAD: f64 = 0.5;

/// Why a move was refused before it started.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ReachError {
    #[error(
        "joint {joint} target {value:.4} rad is outside its limits [{lower:.4}, {upper:.4}] less \
         the margin {margin} rad (by {by:.4} rad)"
    )]
    JointLimit {
        /// 1-based joint number.
        joint: usize,
        value: f64,
        lower: f64,
        upper: f64,
        margin: f64,
        /// How far beyond the limit less the margin, rad.
        by: f64,
    },
    #[error(
        "pose unreachable: residual {residual_mm:.2} mm, {residual_rad:.4} rad after \
         {iterations} iterations"
    )]
    Unreachable {
        residual_mm: f64,
        residual_rad: f64,
        iterations: usize,
    },
    #[error(
        "the straight line leaves the reachable workspace at {percent:.0} % of the way \
         ({reason})"
    )]
    LineUnreachable { percent: f64, reason: &'static str },
    #[error("non-finite {0}")]
    NonFinite(&'static str),
}

/// The orientation error `log(R_target Rᵀ)` as a rotation vector in the base frame (the
/// Jacobian's angular rows).
fn orientation_error(r_target: &Rotation3<f64>, r: &Rotation3<f64>) -> Vector3<f64> {
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&(r_target * r.inverse()));
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let n = v.norm();
    if n == 0.0 {
        Vector3::zeros()
    } else {
        v * (2.0 * n.atan2(w) / n)
    }
}

fn clamp_to(q: &mut JointVector, limits: &JointLimits<DOF>, margin: f64) {
    for i in 0..DOF {
        let lo = limits.lower[i] + margin;
        let hi = limits.upper[i] - margin;
        if lo <= hi {
            q[i] = q[i].clamp(lo, hi);
        }
    }
}

/// The exact null-space projector `I − Σ vᵢ vᵢᵀ` over J's right singular vectors with
/// `σᵢ > 1e-9` (all six rows, or the three position rows): the posture pull then leaves the task
/// unchanged to first order (the damped `I − J⁺J` leaks O(λ²/σ²) into it, enough to stall the
/// convergence at ~0.02 mm).
fn null_projector(jac: &SMatrix<f64, 6, DOF>, with_orientation: bool) -> SMatrix<f64, DOF, DOF> {
    let mut j = *jac;
    if !with_orientation {
        // Position only: the angular rows' singular values become 0 and drop out.
        j.fixed_rows_mut::<3>(3).fill(0.0);
    }
    let mut p = SMatrix::<f64, DOF, DOF>::identity();
    let svd = j.svd(false, true);
    if let Some(v_t) = svd.v_t {
        for (i, sigma) in svd.singular_values.iter().enumerate() {
            if *sigma > 1e-9 {
                let v: JointVector = v_t.row(i).transpose();
                p -= v * v.transpose();
            }
        }
    }
    p
}

/// `Jᵀ (J Jᵀ + λ² I)⁻¹ e` for an `M`-row Jacobian.
fn dls<const M: usize>(j: &SMatrix<f64, M, DOF>, e: &SVector<f64, M>) -> Option<JointVector> {
    let mut jjt = j * j.transpose();
    for i in 0..M {
        jjt[(i, i)] += LAMBDA * LAMBDA;
    }
    let chol = nalgebra::Cholesky::new(jjt)?;
    Some(j.tr_mul(&chol.solve(e)))
}

/// The joint configuration that puts the TCP at `p_target` with orientation `r_target`
/// (`None`: any orientation, drawn to the seed's through the null space), inside `limits` less
/// `margin`, from `q_seed` (module docs). Not for the RT thread (up to 300 kinematics).
pub fn solve_ik(
    model: &PandaModel,
    q_seed: &JointVector,
    p_target: &Vector3<f64>,
    r_target: Option<&Rotation3<f64>>,
    limits: &JointLimits<DOF>,
    margin: f64,
) -> Result<JointVector, ReachError> {
    if !q_seed.iter().all(|v| v.is_finite()) {
        return Err(ReachError::NonFinite("seed"));
    }
    if !p_target.iter().all(|v| v.is_finite()) {
        return Err(ReachError::NonFinite("target position"));
    }
    if r_target.is_some_and(|r| !r.matrix().iter().all(|v| v.is_finite())) {
        return Err(ReachError::NonFinite("target orientation"));
    }
    let mut seed = *q_seed;
    clamp_to(&mut seed, limits, margin);
    let mut q = seed;
    let mut residual = (f64::INFINITY, f64::INFINITY);
    for _ in 0..IK_MAX_ITERATIONS {
        let kin = model.forward_kinematics(&q);
        let e_p = p_target - kin.tcp.translation.vector;
        let e_r = r_target
            .map(|r| orientation_error(r, &kin.tcp.rotation))
            .unwrap_or_else(Vector3::zeros);
        residual = (e_p.norm(), e_r.norm());
        if residual.0 <= IK_TOLERANCE_M && residual.1 <= IK_TOLERANCE_RAD {
            return Ok(q);
        }
        let jac = model.tcp_jacobian(&kin);
        let solved = if r_target.is_some() {
            let mut e = nalgebra::Vector6::zeros();
            e.fixed_rows_mut::<3>(0).copy_from(&e_p);
            e.fixed_rows_mut::<3>(3).copy_from(&e_r);
            dls(&jac, &e)
        } else {
            let jp: SMatrix<f64, 3, DOF> = jac.fixed_rows::<3>(0).into_owned();
            dls(&jp, &e_p)
        };
        let Some(dq_task) = solved else {
            break;
        };
        let null = null_projector(&jac, r_target.is_some()) * ((seed - q) * K_NULL);
        let mut dq = dq_task + null;
        let big = dq.amax();
        if big > MAX_STEP {
            dq *= MAX_STEP / big;
        }
        q += dq;
        clamp_to(&mut q, limits, margin);
    }
    Err(ReachError::Unreachable {
        residual_mm: residual.0 * 1e3,
        residual_rad: if residual.1.is_finite() {
            residual.1
        } else {
            0.0
        },
        iterations: IK_MAX_ITERATIONS,
    })
}

/// Every joint of `q` at least `margin` inside `limits` (refused naming the first joint that
/// is not, 1-based, and by how much).
pub fn check_joint_target(
    q: &JointVector,
    limits: &JointLimits<DOF>,
    margin: f64,
) -> Result<(), ReachError> {
    for i in 0..DOF {
        let v = q[i];
        let lo = limits.lower[i] + margin;
        let hi = limits.upper[i] - margin;
        let by = if !v.is_finite() {
            f64::INFINITY
        } else if v < lo {
            lo - v
        } else if v > hi {
            v - hi
        } else {
            continue;
        };
        return Err(ReachError::JointLimit {
            joint: i + 1,
            value: v,
            lower: limits.lower[i],
            upper: limits.upper[i],
            margin,
            by,
        });
    }
    Ok(())
}

/// The straight line from the TCP pose at `q0` to `(p1, r1)` (the orientation along the
/// geodesic, as [`crate::motion`] interpolates it) stays reachable: returns the configuration at
/// its end (module docs).
pub fn check_line(
    model: &PandaModel,
    q0: &JointVector,
    p1: &Vector3<f64>,
    r1: &Rotation3<f64>,
    limits: &JointLimits<DOF>,
    margin: f64,
) -> Result<JointVector, ReachError> {
    let kin = model.forward_kinematics(q0);
    let p0 = kin.tcp.translation.vector;
    let r0 = kin.tcp.rotation;
    let rel = r0.inverse() * orientation_error(r1, &r0);
    let mut q = *q0;
    for k in 1..=LINE_SAMPLES {
        let s = k as f64 / LINE_SAMPLES as f64;
        let p = p0 + (p1 - p0) * s;
        let r = r0 * Rotation3::from_scaled_axis(rel * s);
        let next = solve_ik(model, &q, &p, Some(&r), limits, margin).map_err(|e| match e {
            ReachError::Unreachable { .. } => ReachError::LineUnreachable {
                percent: s * 100.0,
                reason: "no joint configuration reaches that pose",
            },
            other => other,
        })?;
        if (next - q).amax() > LINE_MAX_JUMP_RAD {
            return Err(ReachError::LineUnreachable {
                percent: s * 100.0,
                reason: "the arm would have to change its configuration (a singularity or a \
                         joint limit on the way)",
            });
        }
        q = next;
    }
    Ok(q)
}

/// What a move asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MoveGoal {
    /// A joint configuration, rad.
    Joints(JointVector),
    /// A TCP pose in the base frame; `None`: keep the current orientation.
    Pose {
        position: Vector3<f64>,
        orientation: Option<Rotation3<f64>>,
    },
}

/// How a move is interpolated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// [`MotionConfig::prefers_cartesian`] decides (joint targets always move in joint space).
    Auto,
    Joint,
    Cartesian,
}

/// A checked move: what to start the generator with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MovePlan {
    Joint {
        q_target: JointVector,
        /// The joint limits' time scale (≤ 1) that keeps the TCP's speed along the joint-space
        /// path within [`MotionConfig::max_tcp_speed_m_s`] ([`joint_speed_scale`]).
        speed_scale: f64,
    },
    Cartesian {
        position: Vector3<f64>,
        orientation: Rotation3<f64>,
        /// The IK configuration at the end (for the report; the controller tracks the pose).
        q_end: JointVector,
    },
}

/// The TCP's peak speed along the joint move `q0 → q1` with the config's joint limits scaled by
/// `velocity_scale` (the trajectory computed and sampled every 5 ms: `|J(q) q̇|`), and the time
/// scale `k ≤ 1` that brings it within [`MotionConfig::max_tcp_speed_m_s`]: limits scaled by
/// (k, k², k³) give the same path `k` times slower, so its speeds scale by exactly `k`.
/// Not for the RT thread (builds a generator).
pub fn joint_speed_scale(
    model: &PandaModel,
    cfg: &MotionConfig,
    q0: &JointVector,
    q1: &JointVector,
    velocity_scale: f64,
) -> Result<f64, ReachError> {
    let limits = cfg.joint_limits().scaled(velocity_scale);
    let mut g =
        crate::motion::MotionGenerator::new(0.005).map_err(|_| ReachError::NonFinite("dt"))?;
    g.start_joint(q0, q1, &limits)
        .map_err(|_| ReachError::NonFinite("joint target"))?;
    let mut peak: f64 = 0.0;
    // Bounded: the trajectory's duration in 5 ms steps (at most ~10 min of a move).
    for _ in 0..120_000 {
        if g.is_done() {
            break;
        }
        let s = *g.step();
        let kin = model.forward_kinematics(&s.q);
        let v = model.tcp_jacobian(&kin) * s.dq;
        peak = peak.max(v.fixed_rows::<3>(0).norm());
    }
    Ok(if peak > cfg.max_tcp_speed_m_s {
        cfg.max_tcp_speed_m_s / peak
    } else {
        1.0
    })
}

/// Checks one move from the configuration `q0` (module docs): a joint target inside the limits
/// less the margin; a pose through IK; a Cartesian move's line; for a joint move, the time scale
/// that keeps the TCP within the speed cap ([`joint_speed_scale`]; `velocity_scale` is the
/// move's own, applied by the caller to the limits). Not for the RT thread.
pub fn plan_move(
    model: &PandaModel,
    cfg: &MotionConfig,
    q0: &JointVector,
    goal: &MoveGoal,
    interpolation: Interpolation,
    velocity_scale: f64,
) -> Result<MovePlan, ReachError> {
    let limits = model.limits();
    let margin = cfg.joint_limit_margin_rad;
    let kin = model.forward_kinematics(q0);
    let (p0, r0) = (kin.tcp.translation.vector, kin.tcp.rotation);
    match goal {
        MoveGoal::Joints(q) => {
            check_joint_target(q, limits, margin)?;
            if interpolation == Interpolation::Cartesian {
                let end = model.forward_kinematics(q);
                let (p1, r1) = (end.tcp.translation.vector, end.tcp.rotation);
                check_line(model, q0, &p1, &r1, limits, margin)?;
                return Ok(MovePlan::Cartesian {
                    position: p1,
                    orientation: r1,
                    q_end: *q,
                });
            }
            Ok(MovePlan::Joint {
                q_target: *q,
                speed_scale: joint_speed_scale(model, cfg, q0, q, velocity_scale)?,
            })
        }
        MoveGoal::Pose {
            position,
            orientation,
        } => {
            let r1 = orientation.unwrap_or(r0);
            let q1 = solve_ik(model, q0, position, Some(&r1), limits, margin)?;
            let distance = (position - p0).norm();
            let rotation = orientation_error(&r1, &r0).norm();
            let cartesian = match interpolation {
                Interpolation::Cartesian => true,
                Interpolation::Joint => false,
                Interpolation::Auto => cfg.prefers_cartesian(distance, rotation),
            };
            if cartesian {
                let q_end = check_line(model, q0, position, &r1, limits, margin)?;
                Ok(MovePlan::Cartesian {
                    position: *position,
                    orientation: r1,
                    q_end,
                })
            } else {
                Ok(MovePlan::Joint {
                    q_target: q1,
                    speed_scale: joint_speed_scale(model, cfg, q0, &q1, velocity_scale)?,
                })
            }
        }
    }
}

/// The force a guarded move's impact may add to its contact threshold, N (the goal: the
/// true force at most the threshold + 5 N).
pub const GUARD_HEADROOM_N: f64 = 5.0;

/// The arm's largest apparent mass at the TCP over every direction at `q`, kg: the largest
/// eigenvalue of `(J_v M⁻¹ J_vᵀ)⁻¹` (`None`: M not positive definite or J_v singular).
fn largest_apparent_mass(model: &PandaModel, q: &JointVector) -> Option<f64> {
    let kin = model.forward_kinematics(q);
    let jv: SMatrix<f64, 3, DOF> = model.tcp_jacobian(&kin).fixed_rows::<3>(0).into_owned();
    let chol = nalgebra::Cholesky::new(model.mass_matrix(q))?;
    let m_inv_jt = chol.solve(&jv.transpose());
    let inv_lambda = jv * m_inv_jt;
    let smallest = inv_lambda.symmetric_eigenvalues().min();
    (smallest.is_finite() && smallest > 0.0).then(|| 1.0 / smallest)
}

/// The apparent mass a move's impact is designed for, kg: along the line's direction at the
/// start and at the end configuration (the larger: the conservative one; the mass changes
/// smoothly along a line that [`check_line`] accepted), or, when the direction is not known in
/// advance (a joint-space path, a rotation in place), the largest over every direction at both.
pub fn guard_apparent_mass(
    model: &PandaModel,
    q_start: &JointVector,
    q_end: &JointVector,
    direction: Option<&Vector3<f64>>,
) -> Result<f64, ReachError> {
    let mut m: f64 = 0.0;
    for q in [q_start, q_end] {
        let this = match direction {
            Some(n) => {
                let kin = model.forward_kinematics(q);
                crate::impact::apparent_mass(&model.mass_matrix(q), &model.tcp_jacobian(&kin), n)
            }
            None => largest_apparent_mass(model, q),
        };
        m = m.max(this.ok_or(ReachError::NonFinite("apparent mass"))?);
    }
    Ok(m)
}

/// The guarded TCP speed, m/s: `v = η (f_threshold + 5 N) / √(K_e,max m_eff)`
/// ([`crate::impact::impact_model_speed`]'s inertial term with the move's budget): a mass
/// `m_eff` meeting a spring `K_e,max` at `v` peaks at `v √(K_e,max m_eff)`; η
/// (`MotionConfig::guard_margin`, the daemon's `controller.impact.impact-margin`, 0.7) covers
/// the reaction (the reference keeps pushing until the estimate crosses the threshold, then the
/// brake) and the model's error. The 5 N are the headroom over the threshold, not the whole
/// budget: the contact is detected at the threshold, while the impact's peak is the momentum's.
pub fn guard_speed(cfg: &MotionConfig, contact_force_n: f64, m_eff: f64) -> f64 {
    cfg.guard_margin * (contact_force_n + GUARD_HEADROOM_N) / (cfg.guard_k_e_max * m_eff).sqrt()
}

/// A planned move with the guard applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuardedPlan {
    /// The plan (a joint move's `speed_scale` includes the guard's cap).
    pub plan: MovePlan,
    /// The guard's TCP speed cap, m/s (`None`: `guard-speed = "off"`).
    pub speed_cap: Option<f64>,
    /// The apparent mass it was designed for, kg (0 when off).
    pub m_eff: f64,
}

impl GuardedPlan {
    /// A Cartesian move's limits (already scaled by the move's velocity scale) with the linear
    /// speed capped at the guard's (acceleration and jerk kept: the move reaches the slower
    /// speed sooner, it is not slowed as a whole).
    pub fn cartesian_limits(&self, limits: &CartesianMotionLimits) -> CartesianMotionLimits {
        let mut l = *limits;
        if let Some(v) = self.speed_cap {
            l.linear.velocity = l.linear.velocity.min(v);
        }
        l
    }
}

/// [`plan_move`], then with `cfg.guard_speed` on the guard's speed for the move's
/// `contact_force_n` ([`guard_speed`], the apparent mass by [`guard_apparent_mass`]): a joint
/// move is slowed as a whole until its TCP stays under it (the TCP cap lowered to it); a
/// Cartesian move's line speed is capped ([`GuardedPlan::cartesian_limits`]). Not for the RT
/// thread.
pub fn plan_guarded_move(
    model: &PandaModel,
    cfg: &MotionConfig,
    q0: &JointVector,
    goal: &MoveGoal,
    interpolation: Interpolation,
    velocity_scale: f64,
    contact_force_n: f64,
) -> Result<GuardedPlan, ReachError> {
    let plan = plan_move(model, cfg, q0, goal, interpolation, velocity_scale)?;
    if cfg.guard_speed == GuardSpeed::Off {
        return Ok(GuardedPlan {
            plan,
            speed_cap: None,
            m_eff: 0.0,
        });
    }
    match plan {
        MovePlan::Joint { q_target, .. } => {
            let m_eff = guard_apparent_mass(model, q0, &q_target, None)?;
            let v = guard_speed(cfg, contact_force_n, m_eff);
            let capped = MotionConfig {
                max_tcp_speed_m_s: cfg.max_tcp_speed_m_s.min(v),
                ..*cfg
            };
            Ok(GuardedPlan {
                plan: MovePlan::Joint {
                    q_target,
                    speed_scale: joint_speed_scale(model, &capped, q0, &q_target, velocity_scale)?,
                },
                speed_cap: Some(v),
                m_eff,
            })
        }
        MovePlan::Cartesian {
            position, q_end, ..
        } => {
            let p0 = model.forward_kinematics(q0).tcp.translation.vector;
            let d = position - p0;
            let n = d.norm();
            let dir = (n > 1e-6).then(|| d / n);
            let m_eff = guard_apparent_mass(model, q0, &q_end, dir.as_ref())?;
            Ok(GuardedPlan {
                plan,
                speed_cap: Some(guard_speed(cfg, contact_force_n, m_eff)),
                m_eff,
            })
        }
    }
}
