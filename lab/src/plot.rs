//! The paper's figures (Figs. 5–9) from a recorded CSV: three stacked panels over time —
//! contact force (estimated, and true when the file has it, with the impact limit and f_ref as
//! horizontal lines), the switching variable α, and the task-axis stiffness K_t. SVG via
//! plotters.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use osif_client::Error;
use osif_client::csv::Row;

/// Horizontal reference lines of the force panel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlotRefs {
    /// The impact force limit f_imp_max, N.
    pub f_imp: Option<f64>,
    /// The force reference f_ref, N.
    pub f_ref: Option<f64>,
}

/// Points per series at most: longer series are reduced to the min and max of each bucket, so
/// peaks survive and the SVG stays small.
pub const MAX_POINTS: usize = 4000;

/// Reduces `pts` (time-ordered) to at most about [`MAX_POINTS`], keeping each bucket's min and
/// max in time order. Non-finite points are dropped.
#[must_use]
pub fn decimate(pts: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let finite: Vec<(f64, f64)> = pts
        .iter()
        .copied()
        .filter(|(t, v)| t.is_finite() && v.is_finite())
        .collect();
    if finite.len() <= MAX_POINTS {
        return finite;
    }
    let bucket = finite.len().div_ceil(MAX_POINTS / 2);
    let mut out = Vec::with_capacity(MAX_POINTS + 2);
    for chunk in finite.chunks(bucket) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = i;
            }
            if p.1 > chunk[hi].1 {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    out
}

fn range_of<'a>(series: impl IntoIterator<Item = &'a [(f64, f64)]>, extra: &[f64]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for s in series {
        for (_, v) in s {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    for v in extra {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    let span = (hi - lo).max(1e-9);
    (lo - 0.05 * span, hi + 0.05 * span)
}

fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::Plot(e.to_string())
}

/// A labelled line: label, colour, points.
type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

struct Panel<'a> {
    y_desc: &'a str,
    caption: &'a str,
    series: Vec<Series<'a>>,
    hlines: Vec<(String, RGBColor, f64)>,
    y_extra: Vec<f64>,
}

fn draw_panel(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    t_range: (f64, f64),
    panel: &Panel<'_>,
) -> Result<(), Error> {
    let (y0, y1) = range_of(
        panel.series.iter().map(|(_, _, s)| s.as_slice()),
        &panel.y_extra,
    );
    let mut chart = ChartBuilder::on(area)
        .caption(panel.caption, ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(60)
        .build_cartesian_2d(t_range.0..t_range.1, y0..y1)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(panel.y_desc)
        .draw()
        .map_err(plot_err)?;
    for (label, color, pts) in &panel.series {
        let color = *color;
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
            .map_err(plot_err)?
            .label(*label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
    }
    for (label, color, y) in &panel.hlines {
        let color = *color;
        let style = ShapeStyle::from(color).stroke_width(1);
        chart
            .draw_series(LineSeries::new(
                vec![(t_range.0, *y), (t_range.1, *y)],
                style,
            ))
            .map_err(plot_err)?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_err)?;
    Ok(())
}

/// Draws the three panels of `rows` into the SVG file `out`.
pub fn plot_svg(rows: &[Row], out: &Path, refs: PlotRefs, title: &str) -> Result<(), Error> {
    if rows.is_empty() {
        return Err(Error::Plot("no rows to plot".into()));
    }
    let t0 = rows[0].time_s;
    let pts = |f: &dyn Fn(&Row) -> Option<f64>| -> Vec<(f64, f64)> {
        let raw: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|r| f(r).map(|v| (r.time_s - t0, v)))
            .collect();
        decimate(&raw)
    };
    let f_hat = pts(&|r| Some(r.f_hat));
    let f_true = pts(&|r| r.f_true);
    let alpha = pts(&|r| Some(r.alpha));
    let k_t = pts(&|r| Some(r.k_t));
    let t_end = rows
        .iter()
        .map(|r| r.time_s - t0)
        .filter(|t| t.is_finite())
        .fold(0.0_f64, f64::max);
    let t_range = (0.0, t_end.max(1e-3));

    let mut force = Panel {
        y_desc: "contact force (N)",
        caption: title,
        series: vec![("f_hat (estimated)", BLUE, f_hat)],
        hlines: Vec::new(),
        y_extra: vec![0.0],
    };
    if !f_true.is_empty() {
        force.series.push(("f_true (ground truth)", RED, f_true));
    }
    if let Some(f) = refs.f_imp {
        force
            .hlines
            .push((format!("impact limit {f} N"), RGBColor(230, 140, 0), f));
        force.y_extra.push(f);
    }
    if let Some(f) = refs.f_ref {
        force
            .hlines
            .push((format!("f_ref {f} N"), RGBColor(0, 150, 0), f));
        force.y_extra.push(f);
    }
    let alpha_panel = Panel {
        y_desc: "alpha",
        caption: "switching variable alpha",
        series: vec![("alpha", BLUE, alpha)],
        hlines: Vec::new(),
        y_extra: vec![0.0, 1.0],
    };
    let k_panel = Panel {
        y_desc: "K_t (N/m)",
        caption: "task-axis stiffness K_t",
        series: vec![("K_t", BLUE, k_t)],
        hlines: Vec::new(),
        y_extra: vec![0.0],
    };

    let root = SVGBackend::new(out, (1000, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let areas = root.split_evenly((3, 1));
    for (area, panel) in areas.iter().zip([&force, &alpha_panel, &k_panel]) {
        draw_panel(area, t_range, panel)?;
    }
    root.present().map_err(plot_err)?;
    Ok(())
}
