//! Trajectories seen from above, as the KITTI devkit draws them: x (right) across, z (forward)
//! up, metres on both axes at the same scale; an SVG file through plotters.

use datasets::geometry::Pose;
use plotters::prelude::*;
use std::path::Path;

const SIZE: (u32, u32) = (800, 800);
const MARGIN: u32 = 15;
const X_LABELS: u32 = 45;
const Y_LABELS: u32 = 60;
/// Ground truth, then the estimates, in this order.
const COLOURS: [RGBColor; 4] = [
    BLACK,
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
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
