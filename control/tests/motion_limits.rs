//! The motion generator's trajectories, checked from first principles (no golden data): every
//! sample keeps the configured velocity, acceleration and jerk (Ruckig's own values and finite
//! differences of the sampled positions), the move ends exactly at the target, a Cartesian move
//! stays on its straight line and its orientation on the geodesic, `stop()` comes to rest within
//! the limits as fast as they allow, and the default limits move 0.3 m within 1.5 s.

use nalgebra::{Rotation3, Vector3};
use osif_control::motion::{
    AxisLimits, CartesianMotionLimits, JointMotionLimits, MotionConfig, MotionGenerator,
    MotionPhase,
};
use osif_hal::JointVector;

const DT: f64 = 0.001;
/// Relative slack on a limit (float rounding in Ruckig's closed forms).
const REL: f64 = 1e-6;

/// A small deterministic generator (xorshift), uniform in [lo, hi).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
    fn vec3(&mut self, r: f64) -> Vector3<f64> {
        Vector3::new(self.range(-r, r), self.range(-r, r), self.range(-r, r))
    }
}

/// Runs the generator to rest (at most `max_steps`), returning every sample.
fn run(g: &mut MotionGenerator, max_steps: usize) -> Vec<osif_control::motion::MotionSample> {
    let mut out = vec![*g.sample()];
    for _ in 0..max_steps {
        if g.is_done() {
            break;
        }
        out.push(*g.step());
    }
    assert!(g.is_done(), "not at rest after {max_steps} steps");
    out
}

/// Finite-difference derivative magnitudes of a scalar series: max |Δ/dt|, |Δ²/dt²|, |Δ³/dt³|.
fn fd_max(x: &[f64]) -> (f64, f64, f64) {
    let d1: Vec<f64> = x.windows(2).map(|w| (w[1] - w[0]) / DT).collect();
    let d2: Vec<f64> = d1.windows(2).map(|w| (w[1] - w[0]) / DT).collect();
    let d3: Vec<f64> = d2.windows(2).map(|w| (w[1] - w[0]) / DT).collect();
    let m = |v: &[f64]| v.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    (m(&d1), m(&d2), m(&d3))
}

fn check_axis(name: &str, samples: &[(f64, f64, f64, f64)], lim: &AxisLimits) {
    for (k, (_, v, a, j)) in samples.iter().enumerate() {
        assert!(
            v.abs() <= lim.velocity * (1.0 + REL) + 1e-9,
            "{name}: |v| {v} > {} at sample {k}",
            lim.velocity
        );
        assert!(
            a.abs() <= lim.acceleration * (1.0 + REL) + 1e-9,
            "{name}: |a| {a} > {} at sample {k}",
            lim.acceleration
        );
        assert!(
            j.abs() <= lim.jerk * (1.0 + REL) + 1e-9,
            "{name}: |j| {j} > {} at sample {k}",
            lim.jerk
        );
    }
    // Finite differences of the positions: velocity and acceleration stay within the limits
    // (a difference quotient is a mean of the derivative over the step); the third difference is a
    // mean of the jerk over three steps.
    let x: Vec<f64> = samples.iter().map(|s| s.0).collect();
    let (v, a, j) = fd_max(&x);
    assert!(v <= lim.velocity * (1.0 + 1e-6), "{name}: fd |v| {v}");
    assert!(a <= lim.acceleration * (1.0 + 1e-4), "{name}: fd |a| {a}");
    assert!(j <= lim.jerk * (1.0 + 1e-2), "{name}: fd |j| {j}");
}

fn random_joint_limits(rng: &mut Rng) -> JointMotionLimits {
    let p = JointMotionLimits::panda();
    let mut l = p;
    for i in 0..7 {
        l.velocity[i] = p.velocity[i] * rng.range(0.05, 0.6);
        l.acceleration[i] = p.acceleration[i] * rng.range(0.02, 0.4);
        l.jerk[i] = p.jerk[i] * rng.range(0.002, 0.05);
    }
    l
}

#[test]
fn joint_moves_keep_every_limit_and_end_exactly_at_the_target() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut g = MotionGenerator::new(DT).unwrap();
    for case in 0..40 {
        let lim = if case == 0 {
            MotionConfig::default().joint_limits()
        } else {
            random_joint_limits(&mut rng)
        };
        let q0 = JointVector::from_fn(|_, _| rng.range(-1.5, 1.5));
        let q1 = JointVector::from_fn(|_, _| rng.range(-1.5, 1.5));
        let duration = g.start_joint(&q0, &q1, &lim).unwrap();
        assert!(duration > 0.0);
        let samples = run(&mut g, 100_000);
        assert_eq!(g.phase(), MotionPhase::Reached);
        assert_eq!(g.progress(), 1.0);
        let last = samples.last().unwrap();
        assert!((last.q - q1).amax() <= 1e-6, "case {case}: ends off target");
        assert!(last.dq.amax() == 0.0 && last.ddq.amax() == 0.0);
        // The sample count is the duration in periods (it ends on the first period at or past it).
        assert_eq!(samples.len() - 1, (duration / DT).ceil() as usize);
        for i in 0..7 {
            let axis: Vec<_> = samples
                .iter()
                .map(|s| {
                    (
                        s.dof_position[i],
                        s.dof_velocity[i],
                        s.dof_acceleration[i],
                        s.dof_jerk[i],
                    )
                })
                .collect();
            let l = AxisLimits {
                velocity: lim.velocity[i],
                acceleration: lim.acceleration[i],
                jerk: lim.jerk[i],
            };
            check_axis(&format!("case {case} joint {}", i + 1), &axis, &l);
            // The joint never leaves the segment between start and target (no overshoot).
            let (lo, hi) = (q0[i].min(q1[i]), q0[i].max(q1[i]));
            assert!(
                samples
                    .iter()
                    .all(|s| s.q[i] >= lo - 1e-9 && s.q[i] <= hi + 1e-9),
                "case {case}: joint {} overshoots",
                i + 1
            );
        }
    }
}

/// The rotation vector of `R0ᵀ R` (angle × axis, in R0's frame), through the quaternion and
/// `atan2` (precise at small angles, unlike the trace's `acos`: the third differences of the
/// angle divide its rounding by dt³).
fn rel_rotvec(r0: &Rotation3<f64>, r: &Rotation3<f64>) -> Vector3<f64> {
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(&(r0.inverse() * r));
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let n = v.norm();
    if n == 0.0 {
        return Vector3::zeros();
    }
    v / n * (2.0 * n.atan2(w))
}

fn random_rotation(rng: &mut Rng, max_angle: f64) -> Rotation3<f64> {
    let axis = rng.vec3(1.0).normalize();
    Rotation3::from_scaled_axis(axis * rng.range(0.0, max_angle))
}

#[test]
fn cartesian_moves_keep_speed_limits_stay_on_the_line_and_the_geodesic_and_end_at_the_target() {
    let mut rng = Rng(0xdead_beef_cafe_f00d);
    let mut g = MotionGenerator::new(DT).unwrap();
    for case in 0..40 {
        let lim = if case == 0 {
            MotionConfig::default().cartesian_limits()
        } else {
            CartesianMotionLimits {
                linear: AxisLimits {
                    velocity: rng.range(0.05, 1.0),
                    acceleration: rng.range(0.2, 5.0),
                    jerk: rng.range(2.0, 100.0),
                },
                angular: AxisLimits {
                    velocity: rng.range(0.1, 2.0),
                    acceleration: rng.range(0.5, 10.0),
                    jerk: rng.range(5.0, 200.0),
                },
            }
        };
        let p0 = Vector3::new(0.4, 0.0, 0.4) + rng.vec3(0.1);
        let p1 = p0 + rng.vec3(0.2);
        let r0 = random_rotation(&mut rng, 3.0);
        // Cases 1..5: pure translation; 6..10: pure rotation; the rest both.
        let r1 = if (1..=5).contains(&case) {
            r0
        } else {
            r0 * random_rotation(&mut rng, 2.5)
        };
        let p1 = if (6..=10).contains(&case) { p0 } else { p1 };
        g.start_cartesian(&p0, &r0, &p1, &r1, &lim).unwrap();
        let samples = run(&mut g, 100_000);
        assert_eq!(g.phase(), MotionPhase::Reached);
        let last = samples.last().unwrap();
        assert!((last.position - p1).norm() <= 1e-6, "case {case}: position");
        assert!(
            (rel_rotvec(&last.orientation, &r1)).norm() <= 1e-6,
            "case {case}: orientation"
        );
        assert_eq!(last.linear_velocity.norm(), 0.0);
        assert_eq!(last.angular_velocity.norm(), 0.0);

        let d = p1 - p0;
        let total = rel_rotvec(&r0, &r1);
        for (k, s) in samples.iter().enumerate() {
            // On the line: the offset from p0 is parallel to d and between p0 and p1.
            let off = s.position - p0;
            assert!(
                off.cross(&d).norm() <= 1e-9 * (1.0 + d.norm()),
                "case {case}: off the line at {k}"
            );
            assert!(off.dot(&d) >= -1e-12 && off.norm() <= d.norm() + 1e-9);
            // On the geodesic: R0ᵀ R(t) turns about the one axis, by at most the total angle.
            let rv = rel_rotvec(&r0, &s.orientation);
            assert!(
                rv.cross(&total).norm() <= 1e-9,
                "case {case}: off the geodesic at {k}: {rv} vs {total}"
            );
            assert!(rv.dot(&total) >= -1e-12 && rv.norm() <= total.norm() + 1e-9);
        }
        // The TCP's speed along the path (the norm, not per axis) and the rotation rate.
        let lin: Vec<_> = samples
            .iter()
            .map(|s| {
                (
                    (s.position - p0).norm(),
                    s.linear_velocity.norm(),
                    s.linear_acceleration.norm(),
                    s.dof_jerk[0],
                )
            })
            .collect();
        check_axis(&format!("case {case} linear"), &lin, &lim.linear);
        let ang: Vec<_> = samples
            .iter()
            .map(|s| {
                (
                    rel_rotvec(&r0, &s.orientation).norm(),
                    s.angular_velocity.norm(),
                    s.angular_acceleration.norm(),
                    s.dof_jerk[1],
                )
            })
            .collect();
        check_axis(&format!("case {case} angular"), &ang, &lim.angular);
        // The twist is the derivative of the pose: v ≈ Δp/dt, ω ≈ log(R_kᵀ R_k+1)/dt (base).
        for w in samples.windows(2) {
            let v_fd = (w[1].position - w[0].position) / DT;
            let v_mid = (w[1].linear_velocity + w[0].linear_velocity) / 2.0;
            assert!((v_fd - v_mid).norm() <= lim.linear.jerk * DT * DT + 1e-9);
            let w_fd = w[0].orientation * rel_rotvec(&w[0].orientation, &w[1].orientation) / DT;
            let w_mid = (w[1].angular_velocity + w[0].angular_velocity) / 2.0;
            assert!((w_fd - w_mid).norm() <= lim.angular.jerk * DT * DT + 1e-6);
        }
    }
}

#[test]
fn a_0_3_m_cartesian_move_with_the_default_limits_takes_at_most_1_5_s() {
    let cfg = MotionConfig::default();
    let mut g = MotionGenerator::new(DT).unwrap();
    let p0 = Vector3::new(0.3, -0.15, 0.5);
    let r0 = Rotation3::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    for dir in [
        Vector3::x(),
        Vector3::y(),
        -Vector3::z(),
        Vector3::new(1.0, 1.0, -1.0),
    ] {
        let p1 = p0 + dir.normalize() * 0.3;
        let d = g
            .start_cartesian(&p0, &r0, &p1, &r0, &cfg.cartesian_limits())
            .unwrap();
        assert!(d <= 1.5, "0.3 m takes {d} s");
        // And with a 0.3 rad turn on the way (the rotation limits do not lengthen it past 1.5 s).
        let r1 = r0 * Rotation3::from_euler_angles(0.0, 0.0, 0.3);
        let d = g
            .start_cartesian(&p0, &r0, &p1, &r1, &cfg.cartesian_limits())
            .unwrap();
        assert!(d <= 1.5, "0.3 m and 0.3 rad take {d} s");
    }
}

/// The time-optimal stop of one DOF at cruise (v, a = 0): `v/a_max + a_max/j_max` when
/// `v ≥ a_max²/j_max` (a trapezoidal deceleration), else `2 sqrt(v/j_max)`.
fn optimal_stop_time(v: f64, l: &AxisLimits) -> f64 {
    if v >= l.acceleration * l.acceleration / l.jerk {
        v / l.acceleration + l.acceleration / l.jerk
    } else {
        2.0 * (v / l.jerk).sqrt()
    }
}

#[test]
fn stop_comes_to_rest_within_the_limits_as_fast_as_they_allow_and_stays_on_the_path() {
    let cfg = MotionConfig::default();
    let lim = cfg.cartesian_limits();
    let mut g = MotionGenerator::new(DT).unwrap();
    let p0 = Vector3::new(0.3, 0.0, 0.5);
    let p1 = Vector3::new(0.6, 0.1, 0.3);
    let r0 = Rotation3::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    // Stop at every phase of the move: accelerating, cruising, decelerating.
    let duration = g.start_cartesian(&p0, &r0, &p1, &r0, &lim).unwrap();
    let steps = (duration / DT) as usize;
    for stop_at in [5, 60, 150, steps / 2, steps - 150, steps - 5] {
        g.start_cartesian(&p0, &r0, &p1, &r0, &lim).unwrap();
        let mut samples = vec![*g.sample()];
        for _ in 0..stop_at {
            samples.push(*g.step());
        }
        let at_stop = *g.sample();
        g.stop();
        assert_eq!(g.phase(), MotionPhase::Stopping);
        let rest = run(&mut g, 100_000);
        assert_eq!(g.phase(), MotionPhase::Stopped);
        let last = rest.last().unwrap();
        assert_eq!(last.linear_velocity.norm(), 0.0);
        assert!(
            (last.position - p0).norm() <= (p1 - p0).norm() + 1e-9,
            "the stop overshoots the target"
        );
        samples.extend_from_slice(&rest[1..]);
        let lin: Vec<_> = samples
            .iter()
            .map(|s| {
                (
                    (s.position - p0).norm(),
                    s.linear_velocity.norm(),
                    s.linear_acceleration.norm(),
                    s.dof_jerk[0],
                )
            })
            .collect();
        check_axis(&format!("stop at {stop_at}"), &lin, &lim.linear);
        for s in &samples {
            assert!((s.position - p0).cross(&(p1 - p0)).norm() <= 1e-9);
        }
        // Time-optimal at cruise: the stop takes what the limits force, within a period.
        if at_stop.dof_acceleration[0].abs() < 1e-9 && at_stop.dof_velocity[0] > 0.0 {
            let t = optimal_stop_time(at_stop.dof_velocity[0], &lim.linear);
            assert!(
                (g.stop_duration() - t).abs() <= 1e-6,
                "stop takes {} s, optimal {t} s",
                g.stop_duration()
            );
        }
        // Any stop is no slower than braking from the cruise speed with zero acceleration plus
        // the time to take out the acceleration it had (a loose, first-principles bound).
        let v = at_stop.dof_velocity[0].abs();
        let a = at_stop.dof_acceleration[0].abs();
        let bound = optimal_stop_time(v + a * a / (2.0 * lim.linear.jerk), &lim.linear)
            + a / lim.linear.jerk;
        assert!(g.stop_duration() <= bound + 1e-6);
    }
}

#[test]
fn a_joint_stop_comes_to_rest_within_the_limits() {
    let lim = MotionConfig::default().joint_limits();
    let mut g = MotionGenerator::new(DT).unwrap();
    let q0 = JointVector::from([0.0, -0.5, 0.0, -2.2, 0.0, 1.8, 0.8]);
    let q1 = JointVector::from([1.0, 0.2, -0.5, -1.5, 0.6, 2.2, 0.0]);
    let d = g.start_joint(&q0, &q1, &lim).unwrap();
    let mut samples = vec![*g.sample()];
    for _ in 0..(d / DT / 3.0) as usize {
        samples.push(*g.step());
    }
    let progress = g.progress();
    g.stop();
    let rest = run(&mut g, 100_000);
    samples.extend_from_slice(&rest[1..]);
    assert_eq!(g.phase(), MotionPhase::Stopped);
    assert!((g.progress() - progress).abs() < 1e-12);
    let last = samples.last().unwrap();
    assert_eq!(last.dq.amax(), 0.0);
    for i in 0..7 {
        let axis: Vec<_> = samples
            .iter()
            .map(|s| {
                (
                    s.dof_position[i],
                    s.dof_velocity[i],
                    s.dof_acceleration[i],
                    s.dof_jerk[i],
                )
            })
            .collect();
        let l = AxisLimits {
            velocity: lim.velocity[i],
            acceleration: lim.acceleration[i],
            jerk: lim.jerk[i],
        };
        check_axis(&format!("joint {}", i + 1), &axis, &l);
    }
}

#[test]
fn invalid_inputs_are_refused_and_change_nothing() {
    let mut g = MotionGenerator::new(DT).unwrap();
    let lim = MotionConfig::default().joint_limits();
    let q = JointVector::zeros();
    let mut bad = q;
    bad[3] = f64::NAN;
    assert!(g.start_joint(&q, &bad, &lim).is_err());
    let mut zero = lim;
    zero.jerk[2] = 0.0;
    assert!(g.start_joint(&q, &q, &zero).is_err());
    assert_eq!(g.phase(), MotionPhase::Idle);
    let c = MotionConfig::default().cartesian_limits();
    let p = Vector3::zeros();
    let r = Rotation3::identity();
    assert!(
        g.start_cartesian(&p, &r, &Vector3::new(f64::INFINITY, 0.0, 0.0), &r, &c)
            .is_err()
    );
    let not_r = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::identity() * 2.0);
    assert!(g.start_cartesian(&p, &r, &p, &not_r, &c).is_err());
    assert_eq!(g.phase(), MotionPhase::Idle);
    assert!(MotionGenerator::new(0.0).is_err());
    // A zero-length move is reached at once.
    g.start_joint(&q, &q, &lim).unwrap();
    g.step();
    assert_eq!(g.phase(), MotionPhase::Reached);
}

#[test]
fn the_velocity_scale_slows_the_same_path_down() {
    let lim = MotionConfig::default().cartesian_limits();
    let mut g = MotionGenerator::new(DT).unwrap();
    let p0 = Vector3::new(0.3, 0.0, 0.5);
    let p1 = Vector3::new(0.5, 0.0, 0.5);
    let r = Rotation3::identity();
    let full = g.start_cartesian(&p0, &r, &p1, &r, &lim).unwrap();
    let half = g
        .start_cartesian(&p0, &r, &p1, &r, &lim.scaled(0.5))
        .unwrap();
    assert!((half - 2.0 * full).abs() <= 1e-6, "{half} vs 2 × {full}");
}
