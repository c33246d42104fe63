//! The paper's force / α / K_t figure: a recorded CSV turned into an SVG with its three panels.

use osif_client::csv::{CsvWriter, read_rows};
use osif_lab::plot::{PlotRefs, plot_svg};
use osif_testkit::states::synthetic_probe_states;

fn temp_path(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("osif-lab-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn the_plot_is_a_non_empty_svg_with_three_panels() {
    let csv_path = temp_path("plot.csv");
    let mut csv = CsvWriter::create(&csv_path).unwrap();
    for s in synthetic_probe_states() {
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
