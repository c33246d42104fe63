//! Validates the fast approach's impact model against the simulator: probes on `probe-10n`
//! with the surface stiffness, the approach speed and the start pose changed in memory, the
//! true impact peak beside the model's `v √(K_e m_eff)`. Prints the Markdown tables of
//! `docs/approach-model.md`:
//!
//! `cargo run --release -p osif-lab --example approach_model`

use osif_control::impact::apparent_mass;
use osif_control::task::TaskKind;
use osif_lab::{Inputs, metrics, shipped, sweep};

const POSES: [(&str, &str); 4] = [
    (
        "ready",
        "[0.0, -0.7853981633974483, 0.0, -2.356194490192345, 0.0, 1.5707963267948966, 0.7853981633974483]",
    ),
    ("raised", "[0.0, -0.3, 0.0, -2.0, 0.0, 1.7, 0.785]"),
    ("turned", "[0.5, -1.0, 0.2, -2.6, 0.1, 1.6, 0.785]"),
    ("reach", "[0.0, 0.3, 0.0, -1.5, 0.0, 1.8, 0.785]"),
];
const STIFFNESS: [f64; 4] = [5e3, 1e4, 3e4, 5e4];

/// `probe-10n` at another start pose (the surface at its default, 3 cm below the TCP), and the
/// true arm's apparent mass along -z there.
fn at_pose(base: &Inputs, q0: &str) -> (Inputs, f64) {
    let text: Vec<String> = base
        .scenario_toml
        .lines()
        .filter(|l| !l.starts_with("height ="))
        .map(|l| {
            if l.starts_with("q0 =") {
                format!("q0 = {q0}")
            } else {
                l.to_owned()
            }
        })
        .collect();
    let mut b = base.clone();
    b.scenario_toml = text.join("\n");
    let sc = b.scenario().unwrap();
    let model = sc.true_model().unwrap();
    let kin = model.forward_kinematics(&sc.q0);
    let n = nalgebra::Vector3::new(0.0, 0.0, -1.0);
    let m_eff = apparent_mass(&model.mass_matrix(&sc.q0), &model.tcp_jacobian(&kin), &n).unwrap();
    (b, m_eff)
}

fn main() {
    let dir = std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/scenarios"));
    let base = shipped(&dir, "probe-10n", TaskKind::Probe).unwrap();
    // (pose, m_eff, K_e, speed or None for the impact model, f_imp)
    let mut cases = Vec::new();
    for (pose, q0) in POSES {
        let (b, m_eff) = at_pose(&base, q0);
        for k in STIFFNESS {
            for v in [Some(0.01), Some(0.02), Some(0.04), None] {
                for f_imp in [10.0, 20.0] {
                    if v.is_some() && f_imp > 10.0 {
                        continue;
                    }
                    let mut i = b.clone();
                    i.f_imp_n = f_imp;
                    i.surface_stiffness_n_per_m = Some(k);
                    i.hold_s = 0.5;
                    if let Some(v) = v {
                        i.config_toml = Some(format!(
                            "[controller.impact]\napproach = \"fixed\"\napproach-speed = {v}\n\
                             max-approach-speed = 0.5\n"
                        ));
                    }
                    cases.push(((pose, m_eff, k, v, f_imp), i));
                }
            }
        }
    }
    let inputs: Vec<Inputs> = cases.iter().map(|(_, i)| i.clone()).collect();
    eprintln!("{} probes ...", inputs.len());
    let runs = sweep::run_parallel(&inputs, 0, false).unwrap();
    println!(
        "| pose | m_eff (kg) | K_e (kN/m) | speed | f_imp (N) | v at contact (mm/s) | impact peak, true (N) | model v√(K_e m_eff) (N) | true / model | impact ratio | contact → force mode (ms) | switches |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (((pose, m_eff, k, v, f_imp), _), r) in cases.iter().zip(&runs) {
        let m = metrics::compute(r);
        let vc = m.approach_speed_mps.unwrap_or(f64::NAN);
        let peak = m.impact_peak_n.unwrap_or(f64::NAN);
        let model = vc * (k * m_eff).sqrt();
        println!(
            "| {pose} | {m_eff:.2} | {:.0} | {} | {f_imp:.0} | {:.1} | {peak:.2} | {model:.2} | {:.2} | {:.2} | {:.0} | {} |",
            k / 1e3,
            v.map_or("impact model".to_owned(), |v| format!(
                "fixed {:.0} mm/s",
                v * 1e3
            )),
            vc * 1e3,
            peak / model,
            peak / f_imp,
            m.contact_to_force_mode_s.unwrap_or(f64::NAN) * 1e3,
            m.phase_switches,
        );
    }
}
