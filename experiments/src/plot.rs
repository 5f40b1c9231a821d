//! Plots as SVG files through plotters: trajectories seen from above, as the KITTI devkit draws
//! them (x (right) across, z (forward) up, metres on both axes at the same scale), and errors
//! over time.

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use std::path::Path;
use vio_data::pose::Pose;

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

/// The charts here: metres, seconds or projections on both axes.
type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The series' legend at `at`, on a light box with a border, as every plot here has it.
fn legend<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    at: SeriesLabelPosition,
) -> Result<(), Box<dyn std::error::Error>> {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// A range of `span` centred on `mid`.
fn centred(mid: f64, span: f64) -> std::ops::Range<f64> {
    mid - span / 2.0..mid + span / 2.0
}

type DrawResult = Result<(), Box<dyn std::error::Error>>;

/// The SVG file `path` of `size` pixels, white, titled: `body` draws below the title; an error
/// names the file.
fn svg(
    path: &Path,
    size: (u32, u32),
    title: &str,
    body: impl FnOnce(&DrawingArea<SVGBackend, plotters::coord::Shift>) -> DrawResult,
) -> Result<(), Error> {
    let draw = || -> DrawResult {
        let root = SVGBackend::new(path, size).into_drawing_area();
        root.fill(&WHITE)?;
        body(&root.titled(title, ("sans-serif", 20))?)?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| format!("{}: {e}", path.display()).into())
}

/// A chart on `area` over `x` by `y`, with this module's margins and its mesh labelled.
fn chart<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    (x_desc, y_desc): (&str, &str),
) -> Result<Chart<'a, 'b>, Box<dyn std::error::Error>> {
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS)
        .build_cartesian_2d(x, y)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .draw()?;
    Ok(chart)
}

/// Draws each named trajectory's positions in the x-z plane into the SVG file `path`, with a
/// legend, axis labels in metres and a circle at the first frame.
pub fn top_view(path: &Path, title: &str, series: &[(&str, &[Pose])]) -> Result<(), Error> {
    svg(path, SIZE, title, |area| {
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
        let mut chart = chart(
            area,
            centred((x0 + x1) / 2.0, per_px * pw),
            centred((z0 + z1) / 2.0, per_px * ph),
            ("x (m)", "z (m)"),
        )?;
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
        legend(&mut chart, SeriesLabelPosition::UpperLeft)
    })
}

/// A stretch of an over-time plot to shade, e.g. where a corruption was active: from `from` to
/// `to` on the x axis, with `label` written at its foot.
#[derive(Clone, Debug, PartialEq)]
pub struct Band {
    /// Where it starts (x).
    pub from: f64,
    /// Where it ends (x).
    pub to: f64,
    /// What it was, e.g. `blur 3`.
    pub label: String,
}

/// Light tints of the bands, one per distinct label in the order they first appear.
const TINTS: [RGBColor; 7] = [
    RGBColor(222, 235, 247),
    RGBColor(253, 224, 221),
    RGBColor(229, 245, 224),
    RGBColor(255, 237, 204),
    RGBColor(239, 229, 245),
    RGBColor(255, 250, 205),
    RGBColor(230, 230, 230),
];

/// Draws named curves `(x, y)` (time or frame across, an error up) into the SVG file `path`,
/// each of the `bands` (e.g. a corruption segment) shaded in a light tint of its label, with
/// the label at its foot.
pub fn over_time(
    path: &Path,
    title: &str,
    axes: (&str, &str),
    series: &[(&str, &[(f64, f64)])],
    bands: &[Band],
) -> Result<(), Error> {
    svg(path, (1000, 450), title, |area| {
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
        let mut chart = chart(area, x0..x1, 0.0..y1, axes)?;
        // One tint per distinct label, in the order the labels first appear.
        let mut labels: Vec<&str> = Vec::new();
        for b in bands {
            if !labels.contains(&b.label.as_str()) {
                labels.push(&b.label);
            }
        }
        chart.draw_series(bands.iter().map(|b| {
            let i = labels.iter().position(|l| *l == b.label).unwrap_or(0);
            Rectangle::new(
                [(b.from, 0.0), (b.to, y1)],
                TINTS[i % TINTS.len()].mix(0.75).filled(),
            )
        }))?;
        // Each label at the foot of its band, clear of the legend at the top.
        use plotters::style::text_anchor::{HPos, Pos, VPos};
        let font = ("sans-serif", 13)
            .into_font()
            .color(&RGBColor(90, 90, 90))
            .pos(Pos::new(HPos::Left, VPos::Bottom));
        let pad = 0.004 * (x1 - x0);
        chart.draw_series(
            bands
                .iter()
                .map(|b| Text::new(b.label.clone(), (b.from + pad, 0.015 * y1), font.clone())),
        )?;
        for (&(name, p), colour) in series.iter().zip(COLOURS.iter().skip(1).cycle()) {
            let style = colour.stroke_width(2);
            chart
                .draw_series(LineSeries::new(p.iter().copied(), style))?
                .label(name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    })
}

/// Draws named point clouds `(x, y)` into the SVG file `path`, one colour each, with a legend:
/// e.g. the ddf of every pair projected to 2-D, by true domain.
pub fn scatter(
    path: &Path,
    title: &str,
    axes: (&str, &str),
    groups: &[(&str, &[(f64, f64)])],
) -> Result<(), Error> {
    svg(path, SIZE, title, |area| {
        let pts = groups
            .iter()
            .flat_map(|(_, p)| p.iter().copied())
            .filter(|(x, y)| x.is_finite() && y.is_finite());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for (x, y) in pts {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
        let pad = |a: f64, b: f64| {
            if a < b {
                let m = 0.05 * (b - a);
                a - m..b + m
            } else {
                -1.0..1.0
            }
        };
        let mut chart = chart(area, pad(x0, x1), pad(y0, y1), axes)?;
        for (&(name, p), colour) in groups.iter().zip(COLOURS.iter().cycle()) {
            let style = colour.mix(0.5).filled();
            chart
                .draw_series(p.iter().map(|&q| Circle::new(q, 2, style)))?
                .label(name)
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, colour.filled()));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    })
}

/// The two leading principal axes of `points` (each of length `d`), found by power iteration
/// on their covariance with deflation, and every point's coordinates along them (centred).
pub fn project_2d<P: AsRef<[f32]>>(points: &[P]) -> Vec<(f64, f64)> {
    let points: Vec<&[f32]> = points.iter().map(AsRef::as_ref).collect();
    let (n, d) = (points.len(), points.first().map_or(0, |p| p.len()));
    if n == 0 || d == 0 {
        return Vec::new();
    }
    let mean: Vec<f64> = (0..d)
        .map(|j| points.iter().map(|p| f64::from(p[j])).sum::<f64>() / n as f64)
        .collect();
    let mut cov = vec![vec![0.0f64; d]; d];
    for p in &points {
        for a in 0..d {
            let pa = f64::from(p[a]) - mean[a];
            for b in 0..d {
                cov[a][b] += pa * (f64::from(p[b]) - mean[b]);
            }
        }
    }
    let mut axes: Vec<Vec<f64>> = Vec::new();
    for _ in 0..2 {
        let mut v: Vec<f64> = (0..d).map(|j| 1.0 + j as f64 / d as f64).collect();
        for _ in 0..500 {
            let mut w: Vec<f64> = (0..d)
                .map(|a| (0..d).map(|b| cov[a][b] * v[b]).sum())
                .collect();
            for u in &axes {
                let dot: f64 = w.iter().zip(u).map(|(x, y)| x * y).sum();
                w.iter_mut().zip(u).for_each(|(x, y)| *x -= dot * y);
            }
            let norm = w.iter().map(|x| x * x).sum::<f64>().sqrt();
            if norm == 0.0 {
                break;
            }
            v = w.into_iter().map(|x| x / norm).collect();
        }
        axes.push(v);
    }
    points
        .iter()
        .map(|p| {
            let c = |u: &[f64]| {
                (0..d)
                    .map(|j| (f64::from(p[j]) - mean[j]) * u[j])
                    .sum::<f64>()
            };
            (c(&axes[0]), c(&axes[1]))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_finds_the_spread_axis_by_hand() {
        // Points along (1, 1, 0) / sqrt 2 at -2, 0, 2, with a small spread along z: the first
        // coordinate is the position on the line (up to sign), the second the z offset.
        let pts = vec![
            vec![-2.0f32.sqrt(), -2.0f32.sqrt(), 0.1],
            vec![0.0, 0.0, -0.2],
            vec![2.0f32.sqrt(), 2.0f32.sqrt(), 0.1],
        ];
        let p = project_2d(&pts);
        let first: Vec<f64> = p.iter().map(|q| q.0.abs()).collect();
        for (got, want) in first.iter().zip([2.0f64, 0.0, 2.0]) {
            assert!((got - want).abs() < 1e-5, "{first:?}");
        }
        // z centred: 0.1, -0.2, 0.1 minus their mean 0 -> the second axis is z.
        for (q, want) in p.iter().zip([0.1f64, -0.2, 0.1]) {
            assert!((q.1.abs() - want.abs()).abs() < 1e-5, "{p:?}");
        }
        assert!(project_2d::<Vec<f32>>(&[]).is_empty());
    }

    #[test]
    fn an_error_plot_shades_and_labels_each_band() {
        let path = std::env::temp_dir().join(format!("ulvio-bands-{}.svg", std::process::id()));
        let curve: Vec<(f64, f64)> = (0..50).map(|i| (0.1 * i as f64, 0.01 * i as f64)).collect();
        let band = |from, to, label: &str| Band {
            from,
            to,
            label: label.into(),
        };
        let bands = [
            band(1.0, 2.0, "blur 3"),
            band(2.1, 3.0, "rain 3"),
            band(3.5, 4.0, "blur 3"),
        ];
        over_time(&path, "t", ("x", "y"), &[("err", &curve)], &bands).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(svg.matches("blur 3").count(), 2, "{svg}");
        assert_eq!(svg.matches("rain 3").count(), 1, "{svg}");
        // One tint per label: the two blur bands share theirs, rain has another.
        let fill = |c: RGBColor| format!("fill=\"#{:02X}{:02X}{:02X}\"", c.0, c.1, c.2);
        let tinted = |c: RGBColor| svg.matches(&fill(c)).count();
        assert_eq!(tinted(TINTS[0]), 2, "{svg}");
        assert_eq!(tinted(TINTS[1]), 1, "{svg}");
    }
}
