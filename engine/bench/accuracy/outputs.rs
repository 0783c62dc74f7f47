//! What `slfvk bench accuracy` writes: `results.csv`, the plots, the image grids and
//! `report.md`, all from the measured points (nothing in them is canned).
//!
//! Plots are drawn with `plotters` on its bitmap backend. Its text needs a TrueType font,
//! which is looked up among common system paths; without one the plots are drawn without
//! text (and `report.md` says so) rather than not at all.
#![forbid(unsafe_code)]

use super::measure::PointResult;
use super::sweep::Setting;
use crate::files::{write_atomically, write_bytes_atomically};
use crate::render::image_file::tone_map;
use anyhow::{Context, Result};
use glam::Vec3;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::prelude::*;
use std::fmt::Write as _;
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

/// The indices of the points no other point beats in both time and image error.
pub fn pareto_front(results: &[PointResult]) -> Vec<usize> {
    let mut front: Vec<usize> = (0..results.len())
        .filter(|&i| {
            let a = &results[i];
            !results.iter().any(|b| {
                b.total_seconds() <= a.total_seconds()
                    && b.image_rel_rmse <= a.image_rel_rmse
                    && (b.total_seconds() < a.total_seconds()
                        || b.image_rel_rmse < a.image_rel_rmse)
            })
        })
        .collect();
    front.sort_by(|&a, &b| {
        results[a]
            .total_seconds()
            .total_cmp(&results[b].total_seconds())
    });
    front
}

/// Registers a system TrueType font with plotters once; whether text can be drawn.
fn font_available() -> bool {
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
    let front = pareto_front(results);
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

/// What `report.md` is computed from besides the points.
pub struct ReportContext<'a> {
    pub scene: &'a str,
    pub base: &'a Setting,
    pub truth_line: String,
    pub frame_backend: String,
    pub dropped: &'a [(Setting, String)],
    pub cancelled: bool,
    pub grids: Vec<(String, Vec<String>)>,
    pub elapsed_seconds: f64,
    pub budget_seconds: Option<f64>,
}

/// One knob's best step from the base: error reduction per second of extra time.
struct Step<'a> {
    knob: &'static str,
    from: &'a PointResult,
    to: &'a PointResult,
    /// 20·log10(base relative RMSE / this relative RMSE): dB of error removed.
    gain_db: f64,
    db_per_second: f64,
}

/// Error reductions below this (dB of relative RMSE) are treated as noise.
const MIN_GAIN_DB: f64 = 0.1;
/// Extra time below this fraction of the base point's time counts as no extra time (the
/// compression and frame times of a few milliseconds vary by more between runs).
const FREE_FRACTION: f64 = 0.05;

/// dB of image error removed going from `from` to `to`.
fn gain_db(from: &PointResult, to: &PointResult) -> f64 {
    20.0 * (from.image_rel_rmse / to.image_rel_rmse).log10()
}

/// For each knob, the point of its sweep with the most error removed per added second over
/// the base (best first); and the free wins (less error, no more than [`FREE_FRACTION`] more
/// time), the largest gain of each knob.
fn steps<'a>(results: &'a [PointResult], base: &'a Setting) -> (Vec<Step<'a>>, Vec<Step<'a>>) {
    let Some(base_result) = results.iter().find(|r| r.setting == *base) else {
        return (Vec::new(), Vec::new());
    };
    let knobs = ["spp", "s", "xy", "zw", "k", "eta", "precision", "lookup"];
    let (mut paid, mut free) = (Vec::new(), Vec::new());
    let slack = FREE_FRACTION * base_result.total_seconds();
    for knob in knobs {
        let (mut best_paid, mut best_free): (Option<Step>, Option<Step>) = (None, None);
        for r in sweep_of(results, base, knob).filter(|r| r.setting != *base) {
            let gain = gain_db(base_result, r);
            let extra = r.total_seconds() - base_result.total_seconds();
            if gain.is_nan() || gain <= MIN_GAIN_DB {
                continue;
            }
            let is_free = extra <= slack;
            let step = Step {
                knob,
                from: base_result,
                to: r,
                gain_db: gain,
                db_per_second: if is_free { f64::INFINITY } else { gain / extra },
            };
            if is_free {
                if best_free.as_ref().is_none_or(|b| gain > b.gain_db) {
                    best_free = Some(step);
                }
            } else if best_paid
                .as_ref()
                .is_none_or(|b| step.db_per_second > b.db_per_second)
            {
                best_paid = Some(step);
            }
        }
        paid.extend(best_paid);
        free.extend(best_free);
    }
    paid.sort_by(|a, b| b.db_per_second.total_cmp(&a.db_per_second));
    free.sort_by(|a, b| b.gain_db.total_cmp(&a.gain_db));
    (paid, free)
}

/// `report.md`: the conclusions in plain words, computed from `results`.
pub fn report_markdown(results: &[PointResult], ctx: &ReportContext) -> Result<String> {
    let mut md = String::new();
    writeln!(md, "# Accuracy versus time: {}\n", ctx.scene)?;
    writeln!(
        md,
        "{} points measured in {:.0} s{}{}. Bake, compression and frame times are wall \
         clock on this machine; a reused bake reports the time it took when it ran.",
        results.len(),
        ctx.elapsed_seconds,
        ctx.budget_seconds
            .map_or(String::new(), |b| format!(" (budget {:.0} s)", b)),
        if ctx.cancelled {
            "; stopped early by Ctrl-C, the points done so far are below"
        } else {
            ""
        }
    )?;
    writeln!(md, "Base setting: {}.", ctx.base)?;
    writeln!(md, "Ground truth: {}.", ctx.truth_line)?;
    writeln!(
        md,
        "Frame times: {}. Error: image PSNR in dB of the tone-mapped image (higher is \
         better) and relative RMSE of the linear radiance; time of a point: bake + \
         compression + one frame.\n",
        ctx.frame_backend
    )?;
    if !font_available() {
        writeln!(md, "No TrueType font was found: the plots carry no text.\n")?;
    }
    let (paid, free) = steps(results, ctx.base);
    writeln!(md, "## Which settings buy the most accuracy per second\n")?;
    writeln!(
        md,
        "Gains are dB of image error removed, 20·log10(relative RMSE before / after), over the \
         base point; changes under {MIN_GAIN_DB} dB count as noise, extra time under {:.0}% of \
         the base point's as none.\n",
        FREE_FRACTION * 100.0
    )?;
    if paid.is_empty() && free.is_empty() {
        writeln!(
            md,
            "No measured change of a setting improved on the base.\n"
        )?;
    }
    for s in &free {
        writeln!(
            md,
            "- **Free**: {} ({}) removes {:.2} dB of error (relative RMSE {:.4} → {:.4}, PSNR \
             {:.2} → {:.2} dB{}) at no more time ({:.2} s vs {:.2} s), for {:.0} KiB instead \
             of {:.0} KiB.",
            knob_words(s.knob),
            describe(s.knob, &s.to.setting),
            s.gain_db,
            s.from.image_rel_rmse,
            s.to.image_rel_rmse,
            s.from.image_psnr_db,
            s.to.image_psnr_db,
            if s.to.image_psnr_db < s.from.image_psnr_db {
                ": the tone-mapped PSNR disagrees"
            } else {
                ""
            },
            s.to.total_seconds(),
            s.from.total_seconds(),
            s.to.memory_bytes as f64 / 1024.0,
            s.from.memory_bytes as f64 / 1024.0
        )?;
    }
    for (rank, s) in paid.iter().enumerate() {
        writeln!(
            md,
            "{}. **{}** ({}): removes {:.2} dB of error (relative RMSE {:.4} → {:.4}) for \
             {:.2} s more, {:.3} dB per second.",
            rank + 1,
            knob_words(s.knob),
            describe(s.knob, &s.to.setting),
            s.gain_db,
            s.from.image_rel_rmse,
            s.to.image_rel_rmse,
            s.to.total_seconds() - s.from.total_seconds(),
            s.db_per_second
        )?;
    }
    let free_words: Vec<String> = free
        .iter()
        .map(|s| {
            format!(
                "{} ({})",
                knob_words(s.knob),
                describe(s.knob, &s.to.setting)
            )
        })
        .collect();
    if !free_words.is_empty() {
        writeln!(
            md,
            "\nIn plain words: take {} first: they add no time (only memory, or none).",
            free_words.join(" and ")
        )?;
    }
    if let Some(best) = paid.first() {
        writeln!(
            md,
            "{}Of the settings that cost time, {} ({}) buys the most accuracy per second{}",
            if free_words.is_empty() {
                "\nIn plain words: "
            } else {
                ""
            },
            knob_words(best.knob),
            describe(best.knob, &best.to.setting),
            match paid.last() {
                Some(worst) if paid.len() > 1 => format!(
                    "; {} buys the least ({:.3} dB per second, {:.0}× less).",
                    knob_words(worst.knob),
                    worst.db_per_second,
                    best.db_per_second / worst.db_per_second
                ),
                _ => ".".to_string(),
            }
        )?;
    }
    writeln!(
        md,
        "\n## Pareto front (no point is both faster and more accurate)\n"
    )?;
    writeln!(
        md,
        "| time s | image PSNR dB | image rel. RMSE | probe rel. RMSE | memory KiB | setting |"
    )?;
    writeln!(md, "|---:|---:|---:|---:|---:|---|")?;
    for i in pareto_front(results) {
        let r = &results[i];
        writeln!(
            md,
            "| {:.2} | {:.2} | {:.4} | {:.4} | {:.1} | {} |",
            r.total_seconds(),
            r.image_psnr_db,
            r.image_rel_rmse,
            r.probe_rel_rmse,
            r.memory_bytes as f64 / 1024.0,
            r.setting
        )?;
    }
    if let Some(most) = results
        .iter()
        .min_by(|a, b| a.image_rel_rmse.total_cmp(&b.image_rel_rmse))
    {
        writeln!(
            md,
            "\nMost accurate point: {} (relative RMSE {:.4}, PSNR {:.2} dB, {:.2} s).",
            most.setting,
            most.image_rel_rmse,
            most.image_psnr_db,
            most.total_seconds()
        )?;
    }
    if !ctx.dropped.is_empty() {
        writeln!(md, "\n## Points left out to fit the budget\n")?;
        for (setting, why) in ctx.dropped {
            writeln!(md, "- {setting}: {why}")?;
        }
    }
    writeln!(md, "\n## Files\n")?;
    writeln!(
        md,
        "`results.csv` (one row per point, columns in the `slfvk::bench::accuracy` docs), \
         `error_vs_time.png`, `error_vs_memory.png`, `fps_vs_k.png`."
    )?;
    for (file, order) in &ctx.grids {
        writeln!(md, "`{file}`: left to right {}.", order.join(", "))?;
    }
    Ok(md)
}

fn knob_words(knob: &str) -> &'static str {
    match knob {
        "spp" => "the bake samples per direction",
        "s" => "the super-sampling s",
        "xy" => "the spatial grid X×Y",
        "zw" => "the direction grid Z×W",
        "k" => "the PCA terms k",
        "eta" => "the clusters η",
        "precision" => "f16 maps",
        _ => "nearest-texel lookup",
    }
}

fn describe(knob: &str, s: &Setting) -> String {
    match knob {
        "spp" => format!("{} samples", s.spp),
        "s" => format!("s = {}", s.s),
        "xy" => format!("X×Y = {}²", s.xy),
        "zw" => format!("Z×W = {}×{}", s.z, s.w),
        "k" => format!("k = {}", s.k),
        "eta" => format!("η = {}", s.clusters),
        "precision" => "f16".into(),
        _ => s.lookup.name().into(),
    }
}
