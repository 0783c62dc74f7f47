//! What `slfvk bench accuracy` writes besides `report.md` ([`super::report`]): `results.csv`,
//! the plots and the image grids, all from the measured points (nothing in them is canned).
//!
//! Plots are drawn with `plotters` on its bitmap backend. Its text needs a TrueType font,
//! which is looked up among common system paths; without one the plots are drawn without
//! text (and `report.md` says so) rather than not at all.
#![forbid(unsafe_code)]

use super::measure::PointResult;
use super::ranking::{pareto_front, Tradeoff};
use super::sweep::Setting;
use crate::files::{write_atomically, write_bytes_atomically};
use crate::render::image_file::tone_map;
use anyhow::{Context, Result};
use glam::Vec3;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::prelude::*;
use std::io::Write as _;
use std::path::Path;
use std::sync::OnceLock;

/// The header of `results.csv` (documented in the `accuracy` module docs).
pub const CSV_COLUMNS: [&str; 27] = [
    "index",
    "sweep",
    "spp",
    "s",
    "xy",
    "z",
    "w",
    "k",
    "clusters",
    "precision",
    "lookup",
    "diffuse_scale",
    "adaptive_pct",
    "denoise",
    "extrapolated",
    "bake_paths",
    "bake_s",
    "bake_reused",
    "compress_s",
    "frame_ms",
    "frame_backend",
    "memory_bytes",
    "matrix_rel_rmse",
    "image_rel_rmse",
    "image_psnr_db",
    "probe_rel_rmse",
    "probe_psnr_db",
];

/// The CSV fields of a setting, in the order of [`CSV_COLUMNS`] from `spp` to `denoise`.
pub fn setting_fields(s: &Setting) -> [String; 12] {
    [
        s.spp.to_string(),
        s.s.to_string(),
        s.xy.to_string(),
        s.z.to_string(),
        s.w.to_string(),
        s.k.to_string(),
        s.clusters.to_string(),
        if s.f16 { "f16" } else { "f32" }.to_string(),
        s.lookup.name().to_string(),
        s.diffuse_scale.to_string(),
        s.adaptive_pct.to_string(),
        s.denoise.to_string(),
    ]
}

/// Writes `results.csv` (atomically): the measured points, then the extrapolated rungs.
/// Figures are written in full (Rust's shortest exact form), so the report regenerated from
/// the file ([`super::reread`]) is the report of the run.
pub fn write_csv(path: &Path, results: &[PointResult], extrapolated: &[PointResult]) -> Result<()> {
    write_atomically(path, |out| {
        writeln!(out, "{}", CSV_COLUMNS.join(","))?;
        for (i, r) in results.iter().chain(extrapolated).enumerate() {
            writeln!(
                out,
                "{i},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.sweep,
                setting_fields(&r.setting).join(","),
                r.extrapolated,
                r.bake_paths,
                r.bake_seconds,
                r.bake_reused,
                r.compress_seconds,
                r.frame_ms,
                r.frame_backend.replace(',', ";"),
                r.memory_bytes,
                r.matrix_rel_rmse,
                r.image_rel_rmse,
                r.image_psnr_db,
                r.probe_rel_rmse,
                r.probe_psnr_db
            )?;
        }
        Ok(())
    })
}

/// Registers a system TrueType font with plotters once; whether text can be drawn.
pub(crate) fn font_available() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        const CANDIDATES: [&str; 4] = [
            "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
            "/usr/share/fonts/TTF/DejaVuSans.ttf",
            "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
            "/usr/share/fonts/dejavu/DejaVuSans.ttf",
        ];
        CANDIDATES.iter().any(|path| match std::fs::read(path) {
            Ok(bytes) => {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
            }
            Err(_) => false,
        })
    })
}

/// One series of a plot: points (joined by a line when `line`), in one colour.
struct Series {
    label: String,
    points: Vec<(f64, f64)>,
    color: RGBColor,
    line: bool,
}

impl Series {
    fn dots(label: &str, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Series {
            label: label.into(),
            points,
            color,
            line: false,
        }
    }

    fn joined(label: &str, mut points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        Series {
            label: label.into(),
            points,
            color,
            line: true,
        }
    }
}

/// A plot of series over (x, y), each axis linear or logarithmic, with an optional
/// horizontal line (the truth's noise floor).
struct Plot<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    series: Vec<Series>,
    log_x: bool,
    log_y: bool,
    level: Option<(f64, String)>,
}

const GREY: RGBColor = RGBColor(140, 140, 140);
const ORANGE: RGBColor = RGBColor(230, 140, 0);
const PURPLE: RGBColor = RGBColor(140, 60, 200);
const BROWN: RGBColor = RGBColor(140, 80, 20);

fn range(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (1.0, 10.0);
    }
    if log {
        (lo / 1.5, hi * 1.5)
    } else {
        let pad = ((hi - lo) * 0.1).max(hi.abs() * 0.02).max(1e-9);
        (lo - pad, hi + pad)
    }
}

/// Draws `plot` into the PNG `path` (800×600).
fn draw_plot(path: &Path, plot: &Plot) -> Result<()> {
    let text = font_available();
    let mut pixels = vec![0u8; 800 * 600 * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (800, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
        let all = || plot.series.iter().flat_map(|s| s.points.iter().copied());
        let level = plot.level.iter().map(|l| l.0);
        let (x0, x1) = range(all().map(|p| p.0), plot.log_x);
        let (y0, y1) = range(all().map(|p| p.1).chain(level), plot.log_y);
        let mut builder = ChartBuilder::on(&root);
        builder
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(80);
        if text {
            builder.caption(plot.title, ("sans-serif", 22));
        }
        let err = |e: DrawingAreaErrorKind<_>| anyhow::anyhow!("drawing a plot: {e}");
        match (plot.log_x, plot.log_y) {
            (true, true) => {
                let c = builder.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale());
                draw_series(&mut c.map_err(err)?, plot, text, (x0, x1))?;
            }
            (true, false) => {
                let c = builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1);
                draw_series(&mut c.map_err(err)?, plot, text, (x0, x1))?;
            }
            (false, true) => {
                let c = builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale());
                draw_series(&mut c.map_err(err)?, plot, text, (x0, x1))?;
            }
            (false, false) => {
                let c = builder.build_cartesian_2d(x0..x1, y0..y1);
                draw_series(&mut c.map_err(err)?, plot, text, (x0, x1))?;
            }
        }
        root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    write_png(path, 800, 600, &pixels)
}

/// The mesh, every series, the level line and (with text) the legend of `plot`.
fn draw_series<'a, X, Y>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    plot: &Plot,
    text: bool,
    (x0, x1): (f64, f64),
) -> Result<()>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let err = |e: DrawingAreaErrorKind<_>| anyhow::anyhow!("drawing a plot: {e}");
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc(plot.x_label)
            .y_desc(plot.y_label)
            .x_labels(8)
            .y_labels(8)
            .x_label_formatter(&|v| short_number(*v))
            .y_label_formatter(&|v| format!("{v:.4}"));
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(err)?;
    for series in &plot.series {
        let color = series.color;
        let finite: Vec<(f64, f64)> = series
            .points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        if series.line {
            chart
                .draw_series(LineSeries::new(finite.clone(), color.stroke_width(2)))
                .map_err(err)?;
        }
        let dots = chart
            .draw_series(finite.iter().map(|&p| Circle::new(p, 5, color.filled())))
            .map_err(err)?;
        if text {
            dots.label(series.label.clone())
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, color.filled()));
        }
    }
    if let Some((y, label)) = &plot.level {
        let line = chart
            .draw_series(LineSeries::new([(x0, *y), (x1, *y)], BLACK.stroke_width(1)))
            .map_err(err)?;
        if text {
            line.label(label.clone())
                .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
        }
    }
    if text {
        draw_legend(chart)?;
    }
    Ok(())
}

/// An axis label: whole numbers from 10 up, three significant digits below.
fn short_number(v: f64) -> String {
    if v.abs() >= 10.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.3}")
    }
}

/// The legend of the labelled series, lower left (the curves fall to the right).
fn draw_legend<'a, X, Y>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
) -> Result<()>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| anyhow::anyhow!("drawing a legend: {e}"))
}

/// Each point's time and image error, in order: what the front and the ranking compare.
pub fn tradeoffs(results: &[PointResult]) -> Vec<Tradeoff> {
    results
        .iter()
        .map(|r| Tradeoff {
            seconds: r.total_seconds(),
            error: r.image_rel_rmse,
        })
        .collect()
}

/// Writes RGB8 pixels as a PNG (atomically).
fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> Result<()> {
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().context("PNG header")?;
        writer.write_image_data(rgb).context("PNG data")?;
    }
    write_bytes_atomically(path, &bytes)
}

/// The plots (module docs of `accuracy`): error and PSNR against time with the Pareto front,
/// time to error of fixed and adaptive sampling with and without denoising, error against
/// frame time, error against memory, FPS against k. `floor` is the truth's noise floor.
pub fn write_plots(
    dir: &Path,
    results: &[PointResult],
    extrapolated: &[PointResult],
    base: &Setting,
    floor: f64,
) -> Result<()> {
    let level = (floor > 0.0).then(|| (floor, format!("truth's noise floor {floor:.4}")));
    write_front_plots(dir, results, extrapolated, level.clone())?;
    let at = |r: &PointResult| (r.total_seconds(), r.image_rel_rmse);
    // (sweep, adaptive, denoised): the ladder's rungs, and the adaptive phase's fixed and
    // adaptive points.
    let curve = |sweep: &str, adaptive: bool, denoise: bool| -> Vec<(f64, f64)> {
        results
            .iter()
            .filter(|r| r.sweep == sweep && r.setting.denoise == denoise)
            .filter(|r| (r.setting.adaptive_pct > 0) == adaptive)
            .map(at)
            .collect()
    };
    draw_plot(
        &dir.join("time_to_error.png"),
        &Plot {
            title: "time to error: fixed (ladder) vs adaptive sampling, raw vs denoised",
            x_label: "seconds",
            y_label: "relative RMSE",
            series: vec![
                Series::joined("fixed, ladder", curve("ladder", false, false), BLUE),
                Series::joined(
                    "fixed, ladder, denoised",
                    curve("ladder", false, true),
                    GREEN,
                ),
                Series::joined(
                    "fixed, adaptive's grid",
                    curve("adaptive", false, false),
                    RED,
                ),
                Series::joined(
                    "fixed, adaptive's grid, denoised",
                    curve("adaptive", false, true),
                    BROWN,
                ),
                Series::joined("adaptive", curve("adaptive", true, false), ORANGE),
                Series::joined("adaptive, denoised", curve("adaptive", true, true), PURPLE),
                Series::joined(
                    "ladder, extrapolated (power law)",
                    extrapolated.iter().map(at).collect(),
                    GREY,
                ),
            ],
            log_x: true,
            log_y: true,
            level,
        },
    )?;
    write_frame_plots(dir, results, base)
}

/// Error and PSNR against time, the Pareto front (by error) marked.
fn write_front_plots(
    dir: &Path,
    results: &[PointResult],
    extrapolated: &[PointResult],
    level: Option<(f64, String)>,
) -> Result<()> {
    let front = pareto_front(&tradeoffs(results));
    let at = |r: &PointResult| (r.total_seconds(), r.image_rel_rmse);
    draw_plot(
        &dir.join("error_vs_time.png"),
        &Plot {
            title: "image error vs bake + compression + frame time (Pareto front red)",
            x_label: "seconds",
            y_label: "relative RMSE",
            series: vec![
                Series::dots("measured points", results.iter().map(at).collect(), BLUE),
                Series::joined(
                    "Pareto front",
                    front.iter().map(|&i| at(&results[i])).collect(),
                    RED,
                ),
                Series::dots(
                    "extrapolated rungs",
                    extrapolated.iter().map(at).collect(),
                    GREY,
                ),
            ],
            log_x: true,
            log_y: true,
            level,
        },
    )?;
    let psnr = |r: &PointResult| (r.total_seconds(), r.image_psnr_db);
    draw_plot(
        &dir.join("psnr_vs_time.png"),
        &Plot {
            title: "PSNR of the tone-mapped image vs time (Pareto front red)",
            x_label: "seconds",
            y_label: "PSNR dB",
            series: vec![
                Series::dots("measured points", results.iter().map(psnr).collect(), BLUE),
                Series::joined(
                    "Pareto front",
                    front.iter().map(|&i| psnr(&results[i])).collect(),
                    RED,
                ),
            ],
            log_x: true,
            log_y: false,
            level: None,
        },
    )
}

/// Error against frame time (the k × η points), error against memory, FPS against k.
fn write_frame_plots(dir: &Path, results: &[PointResult], base: &Setting) -> Result<()> {
    let frame: Vec<(f64, f64)> = results
        .iter()
        .filter(|r| r.sweep == "frame" || r.sweep == "k×eta")
        .map(|r| (r.frame_ms, r.image_rel_rmse))
        .collect();
    draw_plot(
        &dir.join("error_vs_frame.png"),
        &Plot {
            title: "image error vs frame time (k × η points)",
            x_label: "frame ms",
            y_label: "relative RMSE",
            series: vec![Series::dots("k × η", frame, BLUE)],
            log_x: false,
            log_y: false,
            level: None,
        },
    )?;
    draw_plot(
        &dir.join("error_vs_memory.png"),
        &Plot {
            title: "image error vs memory (seed Eq. 2.5)",
            x_label: "KiB",
            y_label: "relative RMSE",
            series: vec![Series::dots(
                "measured points",
                results
                    .iter()
                    .map(|r| (r.memory_bytes as f64 / 1024.0, r.image_rel_rmse))
                    .collect(),
                BLUE,
            )],
            log_x: true,
            log_y: false,
            level: None,
        },
    )?;
    let fps: Vec<(f64, f64)> = sweep_of(results, base, "k")
        .map(|r| (f64::from(r.setting.k), 1e3 / r.frame_ms))
        .collect();
    draw_plot(
        &dir.join("fps_vs_k.png"),
        &Plot {
            title: "frames per second vs PCA terms k",
            x_label: "k",
            y_label: "FPS",
            series: vec![Series::joined("k sweep", fps, RED)],
            log_x: false,
            log_y: false,
            level: None,
        },
    )
}

/// The points that differ from `base` in `knob` alone, and the base itself.
pub fn sweep_of<'a>(
    results: &'a [PointResult],
    base: &'a Setting,
    knob: &'a str,
) -> impl Iterator<Item = &'a PointResult> + 'a {
    results.iter().filter(move |r| {
        let d = r.setting.differences(base);
        d.is_empty() || d == [knob]
    })
}

/// A row of tone-mapped renders (in increasing `key` order), the truth last, with a 4-pixel
/// white gap, written as a PNG. Returns the order of the tiles.
pub fn write_grid(
    path: &Path,
    size: [u32; 2],
    tiles: &[(String, &[Vec3])],
    truth: &[Vec3],
) -> Result<Vec<String>> {
    let [w, h] = size;
    let gap = 4;
    let count = tiles.len() as u32 + 1;
    let width = count * w + (count - 1) * gap;
    let mut rgb = vec![255u8; (width * h * 3) as usize];
    let all: Vec<&[Vec3]> = tiles.iter().map(|t| t.1).chain([truth]).collect();
    for (t, pixels) in all.iter().enumerate() {
        let x0 = t as u32 * (w + gap);
        for y in 0..h {
            for x in 0..w {
                let c = tone_map(pixels[(y * w + x) as usize], 0.0);
                let at = ((y * width + x0 + x) * 3) as usize;
                rgb[at..at + 3].copy_from_slice(&c);
            }
        }
    }
    write_png(path, width, h, &rgb)?;
    Ok(tiles
        .iter()
        .map(|t| t.0.clone())
        .chain(["truth".to_string()])
        .collect())
}
