//! Prints the mode transitions of one probe (debugging aid): `chatter_trace Q0 K F_IMP`.
use osif_control::task::TaskKind;
use osif_lab::{run, shipped};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/scenarios"));
    let mut i = shipped(&dir, "probe-10n", TaskKind::Probe).unwrap();
    let text: Vec<String> = i.scenario_toml.lines().filter(|l| !l.starts_with("height =")).map(|l| if l.starts_with("q0 =") { format!("q0 = {}", a[1]) } else { l.to_owned() }).collect();
    i.scenario_toml = text.join("\n");
    i.surface_stiffness_n_per_m = Some(a[2].parse().unwrap());
    i.f_imp_n = a[3].parse().unwrap();
    i.hold_s = 0.5;
    let r = run(&i, false).unwrap();
    let s = &r.samples;
    let first = s.iter().position(|x| x.f_true() > 0.1).unwrap();
    for k in first.saturating_sub(5)..(first + 400).min(s.len()) {
        let x = &s[k];
        if k % 5 == 0 || (k > 0 && x.mode != s[k - 1].mode) {
            println!("{:.3} mode={} ftrue={:6.2} fhat={:6.2} alpha={:.3} kt={:7.1} dt={:6.1} vz={:7.4}", x.t, x.mode, x.f_true(), x.f_hat, x.alpha, x.k_t, x.d_t, x.vz_true);
        }
    }
}
