//! The impact model of the fast approach (`osif_control::impact::impact_model_speed`) checked
//! from first principles: the apparent mass is the mass the arm shows to a force along a
//! direction (F = m_eff a for the TCP's acceleration along it, from M q̈ = Jᵀ F), it is the same
//! for n and -n, positive and finite away from singularities; the speed meets the limit on
//! the stiffest surface by construction of the model and falls with K_e,max and the mass.

use nalgebra::{SVector, Vector3, Vector6};
use osif_control::impact::{ImpactParams, apparent_mass, impact_model_speed};
use osif_hal::model::{ModelConfig, PandaModel};
use proptest::prelude::*;

fn panda() -> PandaModel {
    PandaModel::from_urdf_file(osif_testkit::paths::panda_urdf(), &ModelConfig::default()).unwrap()
}

const READY: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn the_apparent_mass_is_the_mass_a_force_along_n_meets(
        dq in proptest::array::uniform7(-0.4..0.4_f64),
        dir in proptest::array::uniform3(-1.0..1.0_f64),
    ) {
        let n = Vector3::from(dir);
        prop_assume!(n.norm() > 0.1);
        let n = n.normalize();
        let model = panda();
        let q = SVector::<f64, 7>::from(READY) + SVector::<f64, 7>::from(dq);
        let kin = model.forward_kinematics(&q);
        let m = model.mass_matrix(&q);
        let j = model.tcp_jacobian(&kin);
        let m_eff = apparent_mass(&m, &j, &n).unwrap();
        prop_assert!(m_eff.is_finite() && m_eff > 0.0);
        // Symmetric in the direction's sign.
        let m_neg = apparent_mass(&m, &j, &(-n)).unwrap();
        prop_assert!((m_eff - m_neg).abs() <= 1e-9 * m_eff);
        // A 1 N force along n at the TCP: the joint accelerations M⁻¹ Jᵀ F (no velocity, no
        // gravity), the TCP's acceleration J q̈; along n it is 1 / m_eff.
        let f = Vector6::new(n.x, n.y, n.z, 0.0, 0.0, 0.0);
        let qdd = m.cholesky().unwrap().solve(&(j.transpose() * f));
        let a = j * qdd;
        let a_n = Vector3::new(a[0], a[1], a[2]).dot(&n);
        prop_assert!((a_n * m_eff - 1.0).abs() < 1e-9, "a_n {a_n}, m_eff {m_eff}");
    }
}

#[test]
fn the_model_speed_keeps_the_modelled_impact_within_the_share_of_the_limit() {
    let p = ImpactParams::default();
    let (m_eff, d_min) = (4.6, 200.0);
    for f_imp in [5.0, 10.0, 20.0, 30.0] {
        let v = impact_model_speed(f_imp, &p, m_eff, d_min);
        // The inertial peak on K_e,max and the blocked push, each within η f_imp.
        let peak = v * (p.k_e_max * m_eff).sqrt();
        assert!(
            peak <= p.impact_margin * f_imp * (1.0 + 1e-12),
            "{f_imp}: {peak}"
        );
        assert!(
            osif_control::osif::APPROACH_HEADROOM * d_min * v <= p.impact_margin * f_imp + 1e-9
        );
        // Stiffer expected surfaces and heavier arms approach slower.
        let stiffer = ImpactParams {
            k_e_max: 4.0 * p.k_e_max,
            ..p
        };
        assert!(impact_model_speed(f_imp, &stiffer, m_eff, d_min) < v);
        assert!(impact_model_speed(f_imp, &p, 2.0 * m_eff, d_min) < v);
    }
    // The shipped defaults: 14-15 mm/s at 10 N on the Panda's ~4.6 kg, 3.5× eq. (30)'s.
    let v10 = impact_model_speed(10.0, &p, m_eff, d_min);
    assert!((0.014..0.016).contains(&v10), "{v10}");
}

#[test]
fn the_ready_pose_shows_the_panda_about_4_to_5_kg_along_z() {
    let model = panda();
    let q = SVector::<f64, 7>::from(READY);
    let kin = model.forward_kinematics(&q);
    let m_eff = apparent_mass(
        &model.mass_matrix(&q),
        &model.tcp_jacobian(&kin),
        &Vector3::new(0.0, 0.0, -1.0),
    )
    .unwrap();
    assert!((2.0..8.0).contains(&m_eff), "{m_eff}");
}
