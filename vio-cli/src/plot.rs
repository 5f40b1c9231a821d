//! Plots as SVG files through plotters: trajectories seen from above, as the KITTI devkit draws
//! them (x (right) across, z (forward) up, metres on both axes at the same scale), and errors
//! over time.

use datasets::geometry::Pose;
use plotters::prelude::*;
use std::path::Path;

const SIZE: (u32, u32) = (800, 800);
const MARGIN: u32 = 15;
const X_LABELS: u32 = 45;
const Y_LABELS: u32 = 60;
/// Ground truth, then the estimates, in this order.
const COLOURS: [RGBColor; 6] = [
    BLACK,
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

type Error = Box<dyn std::error::Error + Send + Sync>;

/// A range of `span` centred on `mid`.
fn centred(mid: f64, span: f64) -> std::ops::Range<f64> {
    mid - span / 2.0..mid + span / 2.0
}

/// Draws each named trajectory's positions in the x-z plane into the SVG file `path`, with a
/// legend, axis labels in metres and a circle at the first frame.
pub fn top_view(path: &Path, title: &str, series: &[(&str, &[Pose])]) -> Result<(), Error> {
    let named = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = SVGBackend::new(path, SIZE).into_drawing_area();
        root.fill(&WHITE)?;
        let area = root.titled(title, ("sans-serif", 20))?;
        // Ranges in proportion to the plotting area, so a metre is as long across as up.
        let (w, h) = area.dim_in_pixel();
        let (pw, ph) = (
            f64::from(w - 2 * MARGIN - Y_LABELS),
            f64::from(h - 2 * MARGIN - X_LABELS),
        );
        let pts = series
            .iter()
            .flat_map(|(_, p)| p.iter().map(|p| (p.t[0], p.t[2])));
        let (mut x0, mut x1, mut z0, mut z1) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for (x, z) in pts.filter(|(x, z)| x.is_finite() && z.is_finite()) {
            (x0, x1, z0, z1) = (x0.min(x), x1.max(x), z0.min(z), z1.max(z));
        }
        let per_px = ((x1 - x0) / pw).max((z1 - z0) / ph).max(1e-3) * 1.1;
        let mut chart = ChartBuilder::on(&area)
            .margin(MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(
                centred((x0 + x1) / 2.0, per_px * pw),
                centred((z0 + z1) / 2.0, per_px * ph),
            )?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("z (m)")
            .draw()?;
        for (&(name, poses), colour) in series.iter().zip(COLOURS.iter().cycle()) {
            let style = colour.stroke_width(2);
            let line = poses.iter().map(|p| (p.t[0], p.t[2]));
            chart
                .draw_series(LineSeries::new(line, style))?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
        if let Some(p) = series.first().and_then(|(_, p)| p.first()) {
            chart.draw_series(std::iter::once(Circle::new(
                (p.t[0], p.t[2]),
                5,
                BLACK.stroke_width(2),
            )))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| named(&e).into())
}

/// Draws named curves `(x, y)` (time or frame across, an error up) into the SVG file `path`,
/// with grey bands over the `spans` (e.g. where a corruption is active).
pub fn over_time(
    path: &Path,
    title: &str,
    (x_desc, y_desc): (&str, &str),
    series: &[(&str, &[(f64, f64)])],
    spans: &[(f64, f64)],
) -> Result<(), Error> {
    let named = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = SVGBackend::new(path, (1000, 450)).into_drawing_area();
        root.fill(&WHITE)?;
        let area = root.titled(title, ("sans-serif", 20))?;
        let pts = || series.iter().flat_map(|(_, p)| p.iter());
        let fin = |v: f64| v.is_finite();
        let x0 = pts()
            .map(|p| p.0)
            .filter(|v| fin(*v))
            .fold(f64::MAX, f64::min);
        let x1 = pts()
            .map(|p| p.0)
            .filter(|v| fin(*v))
            .fold(f64::MIN, f64::max);
        let y1 = pts().map(|p| p.1).filter(|v| fin(*v)).fold(0.0, f64::max);
        let (x0, x1) = if x0 < x1 { (x0, x1) } else { (0.0, 1.0) };
        let y1 = if y1 > 0.0 { y1 * 1.05 } else { 1.0 };
        let mut chart = ChartBuilder::on(&area)
            .margin(MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(x0..x1, 0.0..y1)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .draw()?;
        chart.draw_series(spans.iter().map(|&(a, b)| {
            Rectangle::new([(a, 0.0), (b, y1)], RGBColor(220, 220, 220).filled())
        }))?;
        for (&(name, p), colour) in series.iter().zip(COLOURS.iter().skip(1).cycle()) {
            let style = colour.stroke_width(2);
            chart
                .draw_series(LineSeries::new(p.iter().copied(), style))?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| named(&e).into())
}
