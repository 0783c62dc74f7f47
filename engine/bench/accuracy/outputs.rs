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
pub const CSV_COLUMNS: [&str; 23] = [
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

/// Writes `results.csv` (atomically).
pub fn write_csv(path: &Path, results: &[PointResult]) -> Result<()> {
    write_atomically(path, |out| {
        writeln!(out, "{}", CSV_COLUMNS.join(","))?;
        for (i, r) in results.iter().enumerate() {
            let s = &r.setting;
            writeln!(
                out,
                "{i},{},{},{},{},{},{},{},{},{},{},{},{:.4},{},{:.4},{:.3},{},{},{:.6e},{:.6e},{:.3},{:.6e},{:.3}",
                r.sweep,
                s.spp,
                s.s,
                s.xy,
                s.z,
                s.w,
                s.k,
                s.clusters,
                if s.f16 { "f16" } else { "f32" },
                s.lookup.name(),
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
pub(super) fn font_available() -> bool {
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

/// A scatter of (x, y) (x on a log axis when `log_x`), the `front` points joined and drawn in red.
struct Scatter<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    points: Vec<(f64, f64)>,
    front: Vec<(f64, f64)>,
    log_x: bool,
}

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
fn draw_scatter(path: &Path, plot: &Scatter) -> Result<()> {
    let text = font_available();
    let mut pixels = vec![0u8; 800 * 600 * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (800, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
        let points = plot.points.iter().chain(&plot.front);
        let (x0, x1) = range(points.clone().map(|p| p.0), plot.log_x);
        let (y0, y1) = range(points.map(|p| p.1), false);
        let mut builder = ChartBuilder::on(&root);
        builder
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(80);
        if text {
            builder.caption(plot.title, ("sans-serif", 24));
        }
        if plot.log_x {
            let mut chart = builder
                .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            mesh_and_series(&mut chart, plot, text)?;
        } else {
            let mut chart = builder
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            mesh_and_series(&mut chart, plot, text)?;
        }
        root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    write_png(path, 800, 600, &pixels)
}

fn mesh_and_series<X, Y>(
    chart: &mut ChartContext<'_, BitMapBackend<'_>, Cartesian2d<X, Y>>,
    plot: &Scatter,
    text: bool,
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
            .x_label_formatter(&|v| format!("{v:.3}"))
            .y_label_formatter(&|v| format!("{v:.4}"));
    } else {
        mesh.x_labels(0).y_labels(0);
    }
    mesh.draw().map_err(err)?;
    chart
        .draw_series(
            plot.points
                .iter()
                .map(|&p| Circle::new(p, 4, BLUE.mix(0.6).filled())),
        )
        .map_err(err)?;
    if !plot.front.is_empty() {
        chart
            .draw_series(LineSeries::new(
                plot.front.iter().copied(),
                RED.stroke_width(2),
            ))
            .map_err(err)?;
        chart
            .draw_series(plot.front.iter().map(|&p| Circle::new(p, 6, RED.filled())))
            .map_err(err)?;
    }
    Ok(())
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

/// The three plots: error vs time (Pareto front in red), error vs memory, FPS vs k.
pub fn write_plots(dir: &Path, results: &[PointResult], base: &Setting) -> Result<()> {
    let front = pareto_front(&tradeoffs(results));
    let at = |i: usize| (results[i].total_seconds(), results[i].image_rel_rmse);
    draw_scatter(
        &dir.join("error_vs_time.png"),
        &Scatter {
            title: "image error vs bake + compression + frame time (Pareto front red)",
            x_label: "seconds",
            y_label: "relative RMSE",
            points: (0..results.len()).map(at).collect(),
            front: front.iter().map(|&i| at(i)).collect(),
            log_x: true,
        },
    )?;
    draw_scatter(
        &dir.join("error_vs_memory.png"),
        &Scatter {
            title: "image error vs memory (seed Eq. 2.5)",
            x_label: "KiB",
            y_label: "relative RMSE",
            points: results
                .iter()
                .map(|r| (r.memory_bytes as f64 / 1024.0, r.image_rel_rmse))
                .collect(),
            front: Vec::new(),
            log_x: true,
        },
    )?;
    let mut fps: Vec<(f64, f64)> = sweep_of(results, base, "k")
        .map(|r| (f64::from(r.setting.k), 1e3 / r.frame_ms))
        .collect();
    fps.sort_by(|a, b| a.0.total_cmp(&b.0));
    draw_scatter(
        &dir.join("fps_vs_k.png"),
        &Scatter {
            title: "frames per second vs PCA terms k",
            x_label: "k",
            y_label: "FPS",
            points: fps.clone(),
            front: fps,
            log_x: false,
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
