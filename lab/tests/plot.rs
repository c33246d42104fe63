//! The paper's force / α / K_t figure: a recorded CSV turned into an SVG with its three panels.

use osif_client::csv::{CsvWriter, read_rows};
use osif_lab::plot::{PlotRefs, plot_svg};
use osif_msgs::{StateV2, TaskPhaseCode};

fn temp_path(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("osif-lab-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn synthetic_states() -> Vec<StateV2> {
    // 2 s: free space, contact at 0.5 s (true force ramps), force mode from 0.52 s, hold at 30 N
    (0..2000u64)
        .map(|i| {
            let t = i as f64 * 1e-3;
            let mut s = StateV2::new();
            s.seq = i;
            s.daemon_instance_id = 7;
            s.time_s = 10.0 + t;
            let f_true = if t < 0.5 {
                0.0
            } else {
                (200.0 * (t - 0.5)).min(30.0)
            };
            s.has_ground_truth = true;
            s.f_ext_true_o[2] = f_true;
            s.f_hat = f_true + 0.1;
            let force = t >= 0.52;
            s.mode = if force { 1 } else { 0 };
            s.alpha = if force { 0.9 } else { 0.0 };
            s.k_t = if force {
                2000.0 * (t - 0.52).min(1.0)
            } else {
                0.0
            };
            s.phase_switches = u32::from(force);
            s.task_phase = if t < 0.5 {
                TaskPhaseCode::Approach.as_u32()
            } else if t < 0.8 {
                TaskPhaseCode::Contact.as_u32()
            } else {
                TaskPhaseCode::Hold.as_u32()
            };
            s
        })
        .collect()
}

#[test]
fn the_plot_is_a_non_empty_svg_with_three_panels() {
    let csv_path = temp_path("plot.csv");
    let mut csv = CsvWriter::create(&csv_path).unwrap();
    for s in synthetic_states() {
        csv.write_state(&s).unwrap();
    }
    csv.finish().unwrap();
    let rows = read_rows(&csv_path).unwrap();
    assert_eq!(rows.len(), 2000);
    let svg = temp_path("plot.svg");
    let refs = PlotRefs {
        f_imp: Some(10.0),
        f_ref: Some(30.0),
    };
    plot_svg(&rows, &svg, refs, "test probe").unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("<svg"), "not an svg");
    assert!(text.len() > 5_000, "{} bytes", text.len());
    for label in ["alpha", "K_t", "f_ref 30 N", "impact limit 10 N", "f_true"] {
        assert!(text.contains(label), "{label} missing");
    }
}
