//! The high-level controller maths of osif-control (fuzzy switching, impact LQR, SDRE force
//! control, adaptation) equal the golden values of bench/data/osif_math.json (numpy/scipy and
//! pyfuzzylite) at the file's recommended tolerances, every case configured from its own
//! options, judged by the same module as the `math-check` tool (osif_bench::math_check).

use osif_bench::math_check;
use osif_control::force::{Sdre, SdreInput, SdreParams, Unsolvable};

const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/osif_math.json");

fn setup() -> math_check::Setup {
    math_check::load(GOLDEN).unwrap()
}

fn assert_all_pass(report: &math_check::Report, names: &[&str]) {
    for name in names {
        let q = report
            .get(name)
            .unwrap_or_else(|| panic!("{name} not checked"));
        assert!(q.compared > 0, "{name} compared nothing");
        assert!(
            q.passed(),
            "{name}: {} > {} at {}",
            q.max_err,
            q.tolerance,
            q.worst
        );
    }
}

#[test]
fn every_impact_design_and_case_is_within_tolerance() {
    let report = math_check::check(&setup());
    assert_all_pass(
        &report,
        &[
            "impact.v_ref",
            "impact.A_b_Q_c",
            "impact.S",
            "impact.K_G1_G2",
            "impact.A_cl",
            "impact.M_ff_c_ff",
            "impact.analytic",
            "impact.eigenvalues",
            "impact.flags",
            "impact.eta_eta_ref",
            "impact.eta_d",
            "impact.u_lqt",
            "impact.u_pi",
            "impact.u_eq54_as_printed",
        ],
    );
    assert_eq!(report.get("impact.u_pi").unwrap().compared, 24);
}

#[test]
fn every_sdre_case_including_the_unsolvable_ones_is_within_tolerance() {
    let s = setup();
    let report = math_check::check(&s);
    assert_all_pass(
        &report,
        &[
            "sdre.A_f_A_fU_b_DeltaA",
            "sdre.Q_f_F_f_Q_tot",
            "sdre.quartic_F1_F5",
            "sdre.selected_s11",
            "sdre.S_f",
            "sdre.K_G1_G2_G3",
            "sdre.A_cl",
            "sdre.eigenvalues",
            "sdre.eta_eta_ref",
            "sdre.eta_d",
            "sdre.eta_d_literal51",
            "sdre.u",
            "sdre.x_d",
            "sdre.u_literal51",
            "sdre.int_e_f",
            "sdre.flags",
        ],
    );
    let cases = s.file.sdre.cases.len();
    assert_eq!(report.get("sdre.u").unwrap().compared, cases);
    let unsolvable = s.file.sdre.cases.iter().filter(|c| !c.solvable).count();
    assert!(unsolvable >= 2);
    assert_eq!(report.sdre_fallbacks, unsolvable);
    assert_eq!(report.sdre_solved, cases - unsolvable);
}

#[test]
fn every_fuzzy_point_and_adaptation_step_is_within_tolerance() {
    let report = math_check::check(&setup());
    assert_all_pass(
        &report,
        &[
            "fuzzy.force_only.alpha",
            "fuzzy.force_only.mu_w",
            "fuzzy.two_input.alpha",
            "fuzzy.two_input.mu_w",
            "adaptation.fuzzy_K_t_D_t",
            "adaptation.fuzzy_mode",
            "adaptation.sdre_K_t_D_t",
            "adaptation.chain_K_t_D_t",
            "adaptation.chain_mode",
        ],
    );
    assert_eq!(report.get("fuzzy.force_only.alpha").unwrap().compared, 121);
    assert!(report.passed(), "{report}");
}

#[test]
fn unsolvable_states_fall_back_to_u_zero_and_x_d_equal_x() {
    let s = setup();
    for c in s.file.sdre.cases.iter().filter(|c| !c.solvable) {
        let (sdre, input) = math_check::sdre_for(&s, c);
        let sol = sdre.unwrap().solve(&input);
        assert!(!sol.solvable, "{}", c.id);
        assert!(sol.reason.is_some());
        assert_eq!(sol.u, 0.0);
        assert_eq!(sol.x_d, c.inputs.x);
    }
    // With the spec's 1 N/m floor, a tiny stiffness is not solved either.
    let sdre = Sdre::new(SdreParams::default()).unwrap();
    let sol = sdre.solve(&SdreInput {
        f_hat: 5.0,
        x: -5e-4,
        k_t: 0.5,
        d_t: 200.0,
        ..SdreInput::default()
    });
    assert_eq!(sol.reason, Some(Unsolvable::KtBelowFloor));
}
