use osif_control::impact::apparent_mass;
use osif_control::task::TaskKind;
use osif_lab::{Inputs, metrics, shipped, sweep};
fn main() {
    let dir = std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/scenarios"));
    let base = shipped(&dir, "probe-10n", TaskKind::Probe).unwrap();
    let args: Vec<String> = std::env::args().collect();
    let f_imp: f64 = args.get(1).map_or(10.0, |s| s.parse().unwrap());
    let poses = [
        "[0.0, -0.7853981633974483, 0.0, -2.356194490192345, 0.0, 1.5707963267948966, 0.7853981633974483]",
        "[0.0, -0.3, 0.0, -2.0, 0.0, 1.7, 0.785]",
        "[0.5, -1.0, 0.2, -2.6, 0.1, 1.6, 0.785]",
    ];
    let mut inputs = Vec::new();
    let mut meff = Vec::new();
    for pose in poses {
        let text: String = base
            .scenario_toml
            .lines()
            .map(|l| {
                if l.starts_with("q0 =") {
                    format!("q0 = {pose}")
                } else if l.starts_with("height =") {
                    String::new()
                } else {
                    l.to_owned()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        let mut b = base.clone();
        b.scenario_toml = text;
        let sc = b.scenario().unwrap();
        let model = sc.true_model().unwrap();
        let kin = model.forward_kinematics(&sc.q0);
        let m = model.mass_matrix(&sc.q0);
        let j = model.tcp_jacobian(&kin);
        let me = apparent_mass(&m, &j, &nalgebra::Vector3::new(0.0, 0.0, -1.0)).unwrap();
        for &k in &[5e3, 1e4, 3e4, 5e4] {
            for &v in &[0.0] {
                let mut i: Inputs = b.clone();
                i.f_imp_n = f_imp;
                i.surface_stiffness_n_per_m = Some(k);
                i.hold_s = 0.5;
                if v > 0.0 {
                    i.config_toml = Some(format!(
                        "[controller.impact]\napproach = \"fixed\"\napproach-speed = {v}\nmax-approach-speed = 0.5\n"
                    ));
                }
                i.name = format!("{} K{k} v{v}", &pose[..12]);
                inputs.push(i);
                meff.push(me);
            }
        }
    }
    let runs = sweep::run_parallel(&inputs, 0, false).unwrap();
    for ((i, r), me) in inputs.iter().zip(&runs).zip(&meff) {
        let m = metrics::compute(r);
        let k = i.surface_stiffness_n_per_m.unwrap();
        let vc = m.approach_speed_mps.unwrap_or(0.0);
        let peak = m.impact_peak_n.unwrap_or(-1.0);
        println!(
            "{:>28} meff={me:.2} vc={:>5.1}mm/s peak={:>6.2} model={:>6.2} meq={:.2} c2f={:>6.1}ms sw={} ttc={:.2} lag={:.0} ov={:.1} out={:?}",
            i.name,
            vc * 1e3,
            peak,
            vc * (k * me).sqrt(),
            (peak / vc).powi(2) / k,
            m.contact_to_force_mode_s.unwrap_or(-1.0) * 1e3,
            m.phase_switches,
            m.time_to_contact_s.unwrap_or(-1.0),
            m.estimate_lag_s.unwrap_or(-1.0) * 1e3,
            m.force_overshoot_pct.unwrap_or(-1.0),
            r.outcome
        );
    }
}
