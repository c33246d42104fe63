//! A plain x-y SVG chart (several labelled series, lines or lines with markers) for the
//! report's figures that are not the force / α / K_t panels of [`crate::plot`].

use std::path::Path;

use plotters::prelude::*;

use crate::ExperimentError;
use crate::plot::decimate;

/// One labelled series.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Draw a marker at every point (for a few points, e.g. a tuning curve).
    pub markers: bool,
}

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
];

fn perr(e: impl std::fmt::Display) -> ExperimentError {
    ExperimentError::Client(osif_client::Error::Plot(e.to_string()))
}

fn span(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let d = (hi - lo).max(1e-9);
    (lo - 0.05 * d, hi + 0.05 * d)
}

/// Draws `series` into the SVG file `out`.
pub fn xy_svg(
    out: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[Series],
) -> Result<(), ExperimentError> {
    let reduced: Vec<Vec<(f64, f64)>> = series.iter().map(|s| decimate(&s.points)).collect();
    let (x0, x1) = span(reduced.iter().flatten().map(|p| p.0));
    let (y0, y1) = span(reduced.iter().flatten().map(|p| p.1));
    let root = SVGBackend::new(out, (900, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(perr)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(perr)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .draw()
        .map_err(perr)?;
    for (i, (s, pts)) in series.iter().zip(&reduced).enumerate() {
        let c = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(perr)?
            .label(s.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
        if s.markers {
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 4, c.filled())))
                .map_err(perr)?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(perr)?;
    root.present().map_err(perr)?;
    Ok(())
}

/// A scan's height map: one cell per probed point (base x, y in mm), coloured by its contact
/// height relative to the lowest (blue low, red high), labelled with the height in mm; points
/// without a contact are grey crosses. `step` is the grid pitch, m.
pub fn height_map_svg(
    out: &Path,
    title: &str,
    points: &[([f64; 2], Option<f64>)],
    step: f64,
) -> Result<(), ExperimentError> {
    let mm = |v: f64| v * 1e3;
    let half = mm(step.max(1e-4)) / 2.0;
    let (x0, x1) = span(points.iter().map(|p| mm(p.0[0])));
    let (y0, y1) = span(points.iter().map(|p| mm(p.0[1])));
    let (z0, z1) = span(points.iter().filter_map(|p| p.1));
    let root = SVGBackend::new(out, (760, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(perr)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(16)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d((x0 - half)..(x1 + half), (y0 - half)..(y1 + half))
        .map_err(perr)?;
    chart
        .configure_mesh()
        .x_desc("base x, mm")
        .y_desc("base y, mm")
        .draw()
        .map_err(perr)?;
    let colour = |z: f64| {
        let t = ((z - z0) / (z1 - z0).max(1e-12)).clamp(0.0, 1.0);
        RGBColor((40.0 + 215.0 * t) as u8, 90, (255.0 - 215.0 * t) as u8)
    };
    for (xy, z) in points {
        let (x, y) = (mm(xy[0]), mm(xy[1]));
        match z {
            Some(z) => {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - half, y - half), (x + half, y + half)],
                        colour(*z).filled(),
                    )))
                    .map_err(perr)?;
                chart
                    .draw_series(std::iter::once(Text::new(
                        format!("{:.2}", mm(*z)),
                        (x - half * 0.6, y),
                        ("sans-serif", 14).into_font().color(&WHITE),
                    )))
                    .map_err(perr)?;
            }
            None => {
                chart
                    .draw_series(std::iter::once(Cross::new(
                        (x, y),
                        8,
                        RGBColor(128, 128, 128),
                    )))
                    .map_err(perr)?;
            }
        }
    }
    root.present().map_err(perr)?;
    Ok(())
}
