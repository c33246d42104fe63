//! Properties of the high-level maths: α stays in [0, 1] and grows with |f̂|; the adaptation is
//! continuous in α; every solvable SDRE state has a Hurwitz closed loop and solves its CARE;
//! the impact gains stabilise for any damping in [1, 1e5] N s/m.

use nalgebra::Matrix3;
use osif_control::adapt::AdaptParams;
use osif_control::force::{QLayout, Sdre, SdreInput, SdreParams};
use osif_control::fuzzy::{Engine, SwitchingParams};
use osif_control::impact::{ImpactLqr, ImpactParams};
use proptest::prelude::*;

fn force_only() -> Engine {
    Engine::osif_force_only(&SwitchingParams::default()).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn alpha_is_in_the_unit_interval_and_non_decreasing_in_the_force(
        f1 in -200.0..200.0_f64,
        f2 in -200.0..200.0_f64,
    ) {
        let e = force_only();
        let (lo, hi) = if f1.abs() <= f2.abs() { (f1, f2) } else { (f2, f1) };
        let a_lo = e.evaluate1(&[lo.abs()]).unwrap();
        let a_hi = e.evaluate1(&[hi.abs()]).unwrap();
        prop_assert!((0.0..=1.0).contains(&a_lo) && (0.0..=1.0).contains(&a_hi));
        prop_assert!(a_lo <= a_hi + 1e-15, "alpha({lo}) = {a_lo} > alpha({hi}) = {a_hi}");
    }

    #[test]
    fn the_adaptation_is_continuous_in_alpha(alpha in -0.5..1.5_f64, delta in 0.0..1e-6_f64) {
        let p = AdaptParams::default();
        let (a, b) = (p.impedance(alpha), p.impedance(alpha + delta));
        let lk = (p.k_max - p.k_min) / (p.alpha_max - p.alpha_min);
        let ld = (p.d_max - p.d_min) / (p.alpha_max - p.alpha_min);
        prop_assert!((b.k_t - a.k_t).abs() <= lk * delta + 1e-9);
        prop_assert!((b.d_t - a.d_t).abs() <= ld * delta + 1e-9);
        prop_assert!(b.k_t >= a.k_t && b.d_t >= a.d_t);
    }

    #[test]
    fn the_impact_gains_stabilise_for_any_damping_from_1_to_1e5(log_d in 0.0..5.0_f64) {
        let d = 10f64.powf(log_d);
        let lqr = ImpactLqr::new(&ImpactParams { d, ..ImpactParams::default() }).unwrap();
        for ev in lqr.a_cl.complex_eigenvalues().iter() {
            prop_assert!(ev.re < 0.0, "D = {d}: eigenvalue {ev}");
        }
        let r = lqr.s * lqr.a + lqr.a.transpose() * lqr.s + lqr.q
            - lqr.s * lqr.b * lqr.b.transpose() * lqr.s;
        let scale = (lqr.s * lqr.a).abs().max().max(lqr.q.abs().max());
        prop_assert!(r.abs().max() <= 1e-9 * scale, "D = {d}: residual {}", r.abs().max());
        prop_assert!(lqr.s.symmetric_eigenvalues().iter().all(|v| *v > 0.0));
    }
}

fn care_residual(
    s: &Matrix3<f64>,
    a: &Matrix3<f64>,
    b: &nalgebra::Vector3<f64>,
    q: &Matrix3<f64>,
) -> f64 {
    let sa = s * a;
    let sbbs = s * b * b.transpose() * s;
    let r = sa + sa.transpose() + q - sbbs;
    r.abs().max() / sa.abs().max().max(q.abs().max()).max(sbbs.abs().max())
}

#[test]
fn every_solvable_sdre_state_on_a_grid_has_a_hurwitz_closed_loop() {
    let adapt = AdaptParams::default();
    let fuzzy = force_only();
    let mut solved = 0;
    let mut states = 0;
    for layout in [QLayout::AsPrinted, QLayout::Semantic] {
        for clamp in [true, false] {
            for beta in [0.0, 0.01, 0.1] {
                let params = SdreParams {
                    beta,
                    q_layout: layout,
                    q_clamp: clamp,
                    ..SdreParams::default()
                };
                let sdre = Sdre::new(params).unwrap();
                for fi in 0..=60 {
                    let f_hat = fi as f64;
                    let imp = adapt.impedance(fuzzy.evaluate1(&[f_hat]).unwrap());
                    for vi in -10..=10 {
                        let xdot = vi as f64 * 0.02;
                        states += 1;
                        let s = sdre.solve(&SdreInput {
                            f_hat,
                            xdot,
                            x: -f_hat / params.k_e,
                            int_f_hat: 0.6 * f_hat,
                            int_f_ref: 24.0,
                            k_t: imp.k_t,
                            d_t: imp.d_t,
                        });
                        if !s.solvable {
                            assert_eq!((s.u, s.x_d), (0.0, -f_hat / params.k_e));
                            // With clamped weights every state past the switch is solvable.
                            if clamp && beta > 0.0 {
                                assert!(imp.k_t < 1.0, "f {f_hat} v {xdot}: {:?}", s.reason);
                            }
                            continue;
                        }
                        solved += 1;
                        for ev in s.a_cl.complex_eigenvalues().iter() {
                            assert!(ev.re < 0.0, "f {f_hat} v {xdot}: {ev}");
                        }
                        assert!(care_residual(&s.s, &s.a_fu, &s.b_f, &s.q_tot) < 1e-9);
                    }
                }
            }
        }
    }
    assert!(solved > states / 2, "{solved} of {states}");
}

#[test]
fn a_stiffness_just_above_zero_is_still_solved_without_the_floor() {
    let sdre = Sdre::new(SdreParams {
        kt_floor: 0.0,
        ..SdreParams::default()
    })
    .unwrap();
    for k_t in [1e-3, 0.04, 0.5, 1.0, 10.0, 1e4, 1e5] {
        let s = sdre.solve(&SdreInput {
            f_hat: 5.0,
            xdot: 0.01,
            x: -5e-4,
            int_f_hat: 3.0,
            int_f_ref: 24.0,
            k_t,
            d_t: 200.0,
        });
        assert!(
            s.solvable,
            "K_t {k_t}: {:?} residual {}",
            s.reason, s.residual
        );
        for ev in s.a_cl.complex_eigenvalues().iter() {
            assert!(ev.re < 0.0, "K_t {k_t}: {ev}");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5000))]

    #[test]
    fn the_fast_quartic_root_is_the_largest_real_root(
        r in proptest::collection::vec(-1e3..1e3_f64, 4),
        complex in any::<bool>(),
        im in 1e-3..1e3_f64,
    ) {
        use osif_control::force::{quartic_largest_root, quartic_real_roots};
        // (t - r0)(t - r1) times (t - r2)(t - r3) or (t - r2)² + im².
        let (s1, p1) = (r[0] + r[1], r[0] * r[1]);
        let (s2, p2) = if complex { (2.0 * r[2], r[2] * r[2] + im * im) } else { (r[2] + r[3], r[2] * r[3]) };
        let c = [-(s1 + s2), p1 + p2 + s1 * s2, -(s1 * p2 + s2 * p1), p1 * p2];
        let (all, n) = quartic_real_roots(c);
        let fast = quartic_largest_root(c);
        prop_assert_eq!(fast.is_some(), n > 0);
        if let Some(t) = fast {
            let slow = all[n - 1];
            let scale = r.iter().fold(1.0_f64, |m, v| m.max(v.abs())).max(im);
            // Close roots are ill-conditioned (error ~ sqrt(eps)): judge against that.
            prop_assert!((t - slow).abs() <= 1e-6 * scale, "fast {t} slow {slow} roots {r:?} {complex} {im}");
        }
    }
}
