//! `rd.png`: the rate–distortion plot of the glossy shapes together
//! ([`ALL_GLOSSY`](super::rows::ALL_GLOSSY) rows),
//! two panels on log-log axes against MiB on the GPU: the image's relative RMSE against the
//! path-traced truth (top) and seed Eq. 2.4 against the compression input (bottom). One
//! colour per bake × precision; every point is labelled k/η, and each curve's lower envelope
//! (the points no cheaper point of the same curve beats) is joined by a line. Dashed: each
//! bake's raw bake looked up uncompressed, the floor of its curve.
//!
//! Drawn with `plotters` on its bitmap backend as `bench accuracy`'s plots are, with the same
//! system font ([`font_available`]); without a font the plot has no text.
#![forbid(unsafe_code)]

use super::rows::{bakes, RdRow};
use crate::bench::accuracy::outputs::font_available;
use crate::files::write_bytes_atomically;
use crate::slf::compressed::Precision;
use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

const WIDTH: u32 = 900;
const HEIGHT: u32 = 1200;
const ORANGE: RGBColor = RGBColor(230, 140, 0);
const TEAL: RGBColor = RGBColor(0, 150, 140);

/// What a panel plots against bytes.
#[derive(Clone, Copy)]
enum Panel {
    ImageError,
    Eq24,
}

impl Panel {
    fn value(self, r: &RdRow) -> f64 {
        match self {
            Panel::ImageError => r.image_rel_rmse,
            Panel::Eq24 => r.eq24_error,
        }
    }

    fn title(self) -> &'static str {
        match self {
            Panel::ImageError => "glossy pixels: image relative RMSE vs bytes on the GPU",
            Panel::Eq24 => "glossy matrices: seed Eq. 2.4 vs bytes on the GPU",
        }
    }

    /// Where the legend covers no point: above every point in the image panel (its axis
    /// reaches [`Panel::headroom`] above the highest), below the curves in the Eq. 2.4 panel
    /// (they fall from upper left to lower right).
    fn legend_position(self) -> SeriesLabelPosition {
        match self {
            Panel::ImageError => SeriesLabelPosition::UpperRight,
            Panel::Eq24 => SeriesLabelPosition::LowerLeft,
        }
    }

    /// The factor the value axis reaches above the highest value.
    fn headroom(self) -> f64 {
        match self {
            Panel::ImageError => 4.0,
            Panel::Eq24 => 1.5,
        }
    }

    fn y_label(self) -> &'static str {
        match self {
            Panel::ImageError => "relative RMSE against the path-traced truth",
            Panel::Eq24 => "Eq. 2.4: Σ squared error against the compression input",
        }
    }
}

/// One bake at one precision: its points (MiB, value, "k/η").
struct Curve {
    label: String,
    color: RGBColor,
    points: Vec<(f64, f64, String)>,
}

/// The colours of bake number `b`: [f32, f16].
fn colours(b: usize) -> [RGBColor; 2] {
    const PALETTE: [[RGBColor; 2]; 3] = [[BLUE, TEAL], [RED, ORANGE], [MAGENTA, BLACK]];
    PALETTE[b % PALETTE.len()]
}

/// Per bake, its raw bake's image error over the glossy shapes together and its colour (the
/// image panel's floor lines).
fn raw_floors(rows: &[RdRow]) -> Vec<(String, f64, RGBColor)> {
    let bakes = bakes(rows);
    rows.iter()
        .filter(|r| r.is_raw() && r.is_all_glossy())
        .filter(|r| r.image_rel_rmse.is_finite() && r.image_rel_rmse > 0.0)
        .filter_map(|r| {
            let b = bakes.iter().position(|b| *b == r.bake)?;
            let label = format!("{}, raw bake (uncompressed)", r.bake);
            Some((label, r.image_rel_rmse, colours(b)[0]))
        })
        .collect()
}

/// The curves of `panel`, bakes in order of appearance, f32 before f16.
fn curves(rows: &[RdRow], panel: Panel) -> Vec<Curve> {
    let mut curves = Vec::new();
    for (b, bake) in bakes(rows).iter().enumerate() {
        for (p, precision) in [Precision::F32, Precision::F16].into_iter().enumerate() {
            let points: Vec<(f64, f64, String)> = rows
                .iter()
                .filter(|r| r.is_all_glossy() && !r.is_raw())
                .filter(|r| r.bake == *bake && r.precision == precision)
                .map(|r| {
                    (
                        r.mib(),
                        panel.value(r),
                        format!("{}/{}", r.k_asked, r.eta_asked),
                    )
                })
                .filter(|(x, y, _)| x.is_finite() && *x > 0.0 && y.is_finite() && *y > 0.0)
                .collect();
            if points.is_empty() {
                continue;
            }
            curves.push(Curve {
                label: format!("{bake}, {precision}"),
                color: colours(b)[p],
                points,
            });
        }
    }
    curves
}

/// The points of `points` no point with fewer bytes beats, by bytes: the curve's envelope.
fn envelope(points: &[(f64, f64, String)]) -> Vec<(f64, f64)> {
    let mut sorted: Vec<(f64, f64)> = points.iter().map(|p| (p.0, p.1)).collect();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut best = f64::INFINITY;
    sorted
        .into_iter()
        .filter(|p| {
            let keep = p.1 < best;
            best = best.min(p.1);
            keep
        })
        .collect()
}

/// A log axis range around `values` (1..10 without any), reaching down to a power of ten
/// when it would hold fewer than two (plotters labels such an axis at its one power alone).
fn log_range(values: impl Iterator<Item = f64>, pad_high: f64) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        return (1.0, 10.0);
    }
    let (lo, hi) = (lo / 1.5, hi * pad_high);
    let powers = hi.log10().floor() - lo.log10().ceil() + 1.0;
    if powers < 2.0 {
        // Just below the power: plotters finds its first tick by rounding the log up.
        (0.99 * 10f64.powf(lo.log10().floor()), hi)
    } else {
        (lo, hi)
    }
}

/// An axis label: plain decimals from 0.001 to 10⁴, powers of ten beyond.
fn axis_number(v: f64) -> String {
    if v != 0.0 && !(1e-3..1e4).contains(&v.abs()) {
        format!("{v:.0e}")
    } else if v.abs() >= 10.0 {
        format!("{v:.0}")
    } else {
        let text = format!("{v:.3}");
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

fn drawing<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing rd.png: {e}")
}

/// Draws `panel` of `rows` into `area`.
fn draw_panel(
    area: &DrawingArea<BitMapBackend, Shift>,
    rows: &[RdRow],
    panel: Panel,
) -> Result<()> {
    let text = font_available();
    let curves = curves(rows, panel);
    let floors = match panel {
        Panel::ImageError => raw_floors(rows),
        Panel::Eq24 => Vec::new(),
    };
    let all = || curves.iter().flat_map(|c| c.points.iter());
    // Room on the right for the labels of the biggest points.
    let (x0, x1) = log_range(all().map(|p| p.0), 2.0);
    let values = all().map(|p| p.1).chain(floors.iter().map(|f| f.1));
    let (y0, y1) = log_range(values, panel.headroom());
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(90);
    if text {
        builder.caption(panel.title(), ("sans-serif", 20));
    }
    let mut chart = builder
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
        .map_err(drawing)?;
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc("MiB on the GPU, glossy shapes together")
            .y_desc(panel.y_label())
            .x_labels(12)
            .y_labels(12)
            .x_label_formatter(&|v| axis_number(*v))
            .y_label_formatter(&|v| axis_number(*v));
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(drawing)?;
    for curve in &curves {
        let color = curve.color;
        chart
            .draw_series(LineSeries::new(
                envelope(&curve.points),
                color.stroke_width(2),
            ))
            .map_err(drawing)?;
        let dots = chart
            .draw_series((curve.points.iter()).map(|p| Circle::new((p.0, p.1), 4, color.filled())))
            .map_err(drawing)?;
        if text {
            dots.label(curve.label.clone())
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, color.filled()));
            let style = ("sans-serif", 11).into_font().color(&color);
            chart
                .draw_series(curve.points.iter().map(|p| {
                    EmptyElement::at((p.0, p.1)) + Text::new(p.2.clone(), (5, -13), style.clone())
                }))
                .map_err(drawing)?;
        }
    }
    for (label, y, color) in floors {
        let line = chart
            .draw_series(DashedLineSeries::new(
                [(x0, y), (x1, y)],
                8,
                6,
                color.stroke_width(1),
            ))
            .map_err(drawing)?;
        if text {
            line.label(label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color));
        }
    }
    if text {
        chart
            .configure_series_labels()
            .position(panel.legend_position())
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(drawing)?;
    }
    Ok(())
}

/// Writes `rd.png` of `rows` to `path` (atomically).
pub fn write_plot(path: &Path, rows: &[RdRow]) -> Result<()> {
    let mut pixels = vec![0u8; (WIDTH * HEIGHT * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(drawing)?;
        let panels = root.split_evenly((2, 1));
        draw_panel(&panels[0], rows, Panel::ImageError)?;
        draw_panel(&panels[1], rows, Panel::Eq24)?;
        root.present().map_err(drawing)?;
    }
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, WIDTH, HEIGHT);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().context("PNG header of rd.png")?;
        writer
            .write_image_data(&pixels)
            .context("PNG data of rd.png")?;
    }
    write_bytes_atomically(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_envelope_keeps_the_points_no_cheaper_point_beats() {
        let p = |x: f64, y: f64| (x, y, String::new());
        let points = [
            p(4.0, 0.5),
            p(1.0, 1.0),
            p(2.0, 1.2),
            p(8.0, 0.6),
            p(16.0, 0.2),
        ];
        assert_eq!(envelope(&points), [(1.0, 1.0), (4.0, 0.5), (16.0, 0.2)]);
    }
}
