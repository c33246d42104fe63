//! Cartesian impedance, eqs. (1)-(2): step responses against the analytic second-order
//! solutions, rest without force, and bad input.

use nalgebra::{Rotation3, Vector3, Vector6};
use osif_control::impedance::{
    CartesianImpedance, ImpedanceConfig, ImpedanceInput, ImpedanceStepError, euler_xyz,
    rotation_xyz, s_omega,
};

/// Step response from rest of `m x'' + d x' + k x = f`.
fn analytic_step(m: f64, d: f64, k: f64, f: f64, t: f64) -> f64 {
    let w = (k / m).sqrt();
    let z = d / (2.0 * (k * m).sqrt());
    let xs = f / k;
    if (z - 1.0).abs() < 1e-9 {
        xs * (1.0 - (1.0 + w * t) * (-w * t).exp())
    } else if z > 1.0 {
        let r = w * (z * z - 1.0).sqrt();
        let (s1, s2) = (-z * w + r, -z * w - r);
        xs * (1.0 - (s2 * (s1 * t).exp() - s1 * (s2 * t).exp()) / (s2 - s1))
    } else {
        let wd = w * (1.0 - z * z).sqrt();
        xs * (1.0 - (-z * w * t).exp() * ((wd * t).cos() + z * w / wd * (wd * t).sin()))
    }
}

fn target() -> (Vector3<f64>, Rotation3<f64>) {
    // The ready pose's TCP: flange down.
    (
        Vector3::new(0.307, 0.0, 0.487),
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
            * Rotation3::from_axis_angle(&Vector3::z_axis(), -0.3),
    )
}

fn input(wrench: Vector6<f64>, k: Vector3<f64>, d: Vector3<f64>) -> ImpedanceInput {
    let (p_d, r_d) = target();
    ImpedanceInput {
        p_d,
        r_d,
        twist_d: Vector6::zeros(),
        wrench,
        frame: Rotation3::identity(),
        stiffness_t: k,
        damping_t: d,
    }
}

/// A task frame tilted off the base axes is the base-axis impedance rotated: a force along the
/// frame's z axis settles at `f / K_z` along that axis and nowhere else (eq. 1 with
/// `K = R diag(K_t) Rᵀ`), and the trajectory is the base-frame one rotated by R.
#[test]
fn a_tilted_task_frame_is_the_base_impedance_rotated() {
    let cfg = ImpedanceConfig::default();
    let (p_d, r_d) = target();
    let frame = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.4)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), -0.25);
    let k = Vector3::new(2000.0, 2000.0, 500.0);
    let d = Vector3::new(2000.0, 2000.0, 400.0);
    let f = 6.0;
    let axis = frame * Vector3::z();
    let mut base = CartesianImpedance::new(cfg, &p_d, &r_d).unwrap();
    let mut tilted = CartesianImpedance::new(cfg, &p_d, &r_d).unwrap();
    for _ in 0..20_000 {
        let b = *base
            .step(&input(Vector6::new(0.0, 0.0, f, 0.0, 0.0, 0.0), k, d))
            .unwrap();
        let force = axis * f;
        let t = *tilted
            .step(&ImpedanceInput {
                frame,
                wrench: Vector6::new(force.x, force.y, force.z, 0.0, 0.0, 0.0),
                ..input(Vector6::zeros(), k, d)
            })
            .unwrap();
        let expected = p_d + frame * (b.p_c - p_d);
        assert!(
            (t.p_c - expected).norm() < 1e-12,
            "{:?} vs {:?}",
            t.p_c,
            expected
        );
    }
    let dp = tilted.reference().p_c - p_d;
    assert!((dp.dot(&axis) - f / k.z).abs() < 1e-6, "{dp:?}");
    assert!((dp - axis * dp.dot(&axis)).norm() < 1e-9, "{dp:?}");
}

#[test]
fn a_step_force_gives_the_analytic_second_order_response() {
    let cfg = ImpedanceConfig::default();
    let (p_d, r_d) = target();
    let mut imp = CartesianImpedance::new(cfg, &p_d, &r_d).unwrap();
    // x: K_max, D_max (overdamped, ζ = 7.07); y: underdamped; z: critically damped.
    let k = Vector3::new(2000.0, 400.0, 1000.0);
    let d = Vector3::new(2000.0, 20.0, 2.0 * (1000.0f64 * 10.0).sqrt());
    let f = Vector6::new(20.0, -4.0, -30.0, 0.0, 0.0, 0.0);
    let mut worst = [0.0f64; 3];
    for n in 1..=3000 {
        let c = *imp.step(&input(f, k, d)).unwrap();
        let t = n as f64 * cfg.dt;
        for i in 0..3 {
            let want = analytic_step(cfg.mass_t, d[i], k[i], f[i], t);
            let err = ((c.p_c[i] - p_d[i]) - want).abs() / (f[i] / k[i]).abs();
            worst[i] = worst[i].max(err);
        }
    }
    println!("worst relative error per axis (semi-implicit Euler, dt = 1 ms): {worst:?}");
    assert!(worst.iter().all(|e| *e < 0.01), "{worst:?}");
    // Settled at f / K, with the sign of the force.
    let c = imp.reference();
    assert!((c.p_c.z - p_d.z - f[2] / k[2]).abs() < 1e-5);
    assert!(c.p_c.z < p_d.z, "a downward push moves the reference down");
}

#[test]
fn a_step_moment_gives_the_analytic_rotational_response() {
    let cfg = ImpedanceConfig::default();
    let (p_d, r_d) = target();
    let mut imp = CartesianImpedance::new(cfg, &p_d, &r_d).unwrap();
    let mu = Vector3::new(0.3, -0.5, 0.8);
    let f = Vector6::new(0.0, 0.0, 0.0, mu.x, mu.y, mu.z);
    let d_r = imp.rotational_damping();
    assert!((d_r - 2.0 * (100.0f64 * 10.0).sqrt()).abs() < 1e-12);
    let axis_d = r_d.inverse() * mu.normalize();
    let mut worst = 0.0f64;
    let z = Vector3::zeros();
    for n in 1..=4000 {
        let c = *imp.step(&input(f, z, z)).unwrap();
        let t = n as f64 * cfg.dt;
        // Small angle: the rotation vector of R_d^T R_c follows the scalar response along
        // R_d^T mu.
        let rv = (r_d.inverse() * c.r_c).scaled_axis();
        let want = analytic_step(cfg.mass_r, d_r, cfg.stiffness_r, mu.norm(), t);
        let err = (rv - axis_d * want).norm() / (mu.norm() / cfg.stiffness_r);
        worst = worst.max(err);
    }
    println!("worst relative rotational error: {worst:.4}");
    assert!(worst < 0.03, "{worst}");
}

#[test]
fn zero_force_holds_the_target_pose() {
    let (p_d, r_d) = target();
    let mut imp = CartesianImpedance::new(ImpedanceConfig::default(), &p_d, &r_d).unwrap();
    let k = Vector3::new(2000.0, 2000.0, 0.0);
    for _ in 0..1000 {
        imp.step(&input(Vector6::zeros(), k, k)).unwrap();
    }
    let c = imp.reference();
    assert!((c.p_c - p_d).norm() < 1e-15);
    assert!((c.r_c.matrix() - r_d.matrix()).norm() < 1e-14);
    assert!(c.twist_c.norm() < 1e-15);
}

#[test]
fn bad_input_is_refused_and_the_reference_held() {
    let (p_d, r_d) = target();
    let mut imp = CartesianImpedance::new(ImpedanceConfig::default(), &p_d, &r_d).unwrap();
    let k = Vector3::new(100.0, 100.0, 100.0);
    let f = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let held = *imp.step(&input(f, k, k)).unwrap();
    let mut nan = f;
    nan[4] = f64::NAN;
    assert_eq!(
        imp.step(&input(nan, k, k)),
        Err(ImpedanceStepError::NonFiniteInput)
    );
    assert_eq!(
        imp.step(&input(f, -k, k)),
        Err(ImpedanceStepError::NegativeGain)
    );
    assert_eq!(*imp.reference(), held);
    assert!(
        CartesianImpedance::new(
            ImpedanceConfig {
                mass_t: 0.0,
                ..ImpedanceConfig::default()
            },
            &p_d,
            &r_d
        )
        .is_err()
    );
}

#[test]
fn euler_angles_and_s_omega_are_consistent() {
    let phi = Vector3::new(0.3, -0.7, 1.1);
    let r = rotation_xyz(&phi);
    assert!((euler_xyz(r.matrix()) - phi).norm() < 1e-12);
    // ω (in the start frame) = S_ω φ̇: compare with a finite difference of R.
    let dphi = Vector3::new(0.2, -0.1, 0.4);
    // Central difference of R, skew part of dR/dt R^T (not `scaled_axis` of a tiny rotation:
    // its acos loses digits).
    let h = 1e-6;
    let rp = rotation_xyz(&(phi + dphi * h));
    let rm = rotation_xyz(&(phi - dphi * h));
    let wm = (rp.matrix() - rm.matrix()) / (2.0 * h) * r.matrix().transpose();
    let w_fd = Vector3::new(wm[(2, 1)], wm[(0, 2)], wm[(1, 0)]);
    let w = s_omega(&phi) * dphi;
    assert!((w - w_fd).norm() < 1e-6 * w.norm(), "{w} vs {w_fd}");
}
