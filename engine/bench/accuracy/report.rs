//! `report.md` of `slfvk bench accuracy`: the conclusions in plain words, computed from the
//! measured points by the two judgements of [`super::ranking`] (which knob buys the most
//! accuracy per second, and the Pareto front), then the points left out and the files.
#![forbid(unsafe_code)]

use super::measure::PointResult;
use super::outputs::{font_available, tradeoffs, write_plots};
use super::ranking::{pareto_front, rank_steps, Candidate, Step, FREE_FRACTION, MIN_GAIN_DB};
use super::sweep::Setting;
use super::tables::{write_adaptive, write_frames, write_ladder};
use crate::files::write_bytes_atomically;
use anyhow::Result;
use std::fmt::Write as _;
use std::path::Path;

/// The sweeps that move one knob away from the base (the ranking is about them).
const ONE_AT_A_TIME: [&str; 8] = ["k", "eta", "precision", "lookup", "spp", "s", "xy", "zw"];

/// What `report.md` is computed from besides the points (kept in `report-context.txt` so
/// that `--report-only` can write the same report again, [`super::reread`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ReportContext {
    pub scene: String,
    pub base: Setting,
    pub truth_line: String,
    pub frame_backend: String,
    /// The points left out, each as "setting: why".
    pub dropped: Vec<String>,
    pub cancelled: bool,
    /// Each grid file and the order of its tiles.
    pub grids: Vec<(String, Vec<String>)>,
    pub elapsed_seconds: f64,
    pub budget_seconds: Option<f64>,
    /// The truth's noise floor ([`super::truth::Truth::image_floor`]).
    pub floor: f64,
}

/// Writes the plots and `report.md` into `dir` from the rows; returns the report's text.
pub fn write_report(
    dir: &Path,
    results: &[PointResult],
    extrapolated: &[PointResult],
    ctx: &ReportContext,
) -> Result<String> {
    if !results.is_empty() {
        write_plots(dir, results, extrapolated, &ctx.base, ctx.floor)?;
    }
    let md = report_markdown(results, extrapolated, ctx)?;
    write_bytes_atomically(&dir.join("report.md"), md.as_bytes())?;
    Ok(md)
}

/// The knobs whose moves are ranked, in the order ties are broken.
const KNOBS: [&str; 8] = ["spp", "s", "xy", "zw", "k", "eta", "precision", "lookup"];

/// The ranked moves away from the base point: (its index in `results`, paid moves, free moves);
/// `None` when the base point was not measured.
pub fn ranked_steps(
    results: &[PointResult],
    base: &Setting,
) -> Option<(usize, Vec<Step>, Vec<Step>)> {
    let base_index = results.iter().position(|r| r.setting == *base)?;
    let points = &tradeoffs(results);
    let candidates: Vec<Candidate> = KNOBS
        .iter()
        .flat_map(|&knob| {
            let moved = results
                .iter()
                .enumerate()
                .filter(move |(_, r)| r.setting.differences(base) == [knob]);
            moved.map(move |(point, _)| Candidate {
                knob,
                point,
                tradeoff: points[point],
            })
        })
        .collect();
    let (paid, free) = rank_steps(points[base_index], &candidates);
    Some((base_index, paid, free))
}

/// `report.md`: the conclusions in plain words, computed from `results` (measured) and
/// `extrapolated` (the ladder's predicted rungs).
pub fn report_markdown(
    results: &[PointResult],
    extrapolated: &[PointResult],
    ctx: &ReportContext,
) -> Result<String> {
    let mut md = String::new();
    write_intro(&mut md, results, ctx)?;
    write_ladder(&mut md, results, extrapolated, ctx.floor)?;
    write_adaptive(&mut md, results)?;
    write_frames(&mut md, results)?;
    if results.iter().any(|r| ONE_AT_A_TIME.contains(&r.sweep)) {
        let (base, paid, free) = ranked_steps(results, &ctx.base).unwrap_or_default();
        write_ranking(&mut md, results, base, &paid, &free)?;
    }
    write_pareto(&mut md, results)?;
    if !ctx.dropped.is_empty() {
        writeln!(md, "\n## Points left out to fit the budget\n")?;
        for line in &ctx.dropped {
            writeln!(md, "- {line}")?;
        }
    }
    writeln!(md, "\n## Files\n")?;
    writeln!(
        md,
        "`results.csv` (one row per point, columns in the `slfvk::bench::accuracy` docs; \
         `slfvk bench accuracy --report-only DIR` writes this report and the plots again from \
         it), `error_vs_time.png` (the Pareto front), `psnr_vs_time.png`, \
         `time_to_error.png`, `error_vs_frame.png`, `error_vs_memory.png`, `fps_vs_k.png`."
    )?;
    for (file, order) in &ctx.grids {
        writeln!(md, "`{file}`: left to right {}.", order.join(", "))?;
    }
    Ok(md)
}

/// The title, what was measured and how the figures are defined.
fn write_intro(md: &mut String, results: &[PointResult], ctx: &ReportContext) -> Result<()> {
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
        "The truth's noise floor: image relative RMSE {:.4}, what a perfect light field would \
         still measure against it (each pixel's paths summed in two halves; the squared \
         difference of the half means over 4 estimates its noise).",
        ctx.floor
    )?;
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
    Ok(())
}

/// The section "which settings buy the most accuracy per second": the free moves, the paid
/// ones ranked, and the same in plain words.
fn write_ranking(
    md: &mut String,
    results: &[PointResult],
    base: usize,
    paid: &[Step],
    free: &[Step],
) -> Result<()> {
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
        return Ok(());
    }
    let from = &results[base];
    for s in free {
        write_free_step(md, from, &results[s.point], s)?;
    }
    for (rank, s) in paid.iter().enumerate() {
        let to = &results[s.point];
        writeln!(
            md,
            "{}. **{}** ({}): removes {:.2} dB of error (relative RMSE {:.4} → {:.4}) for \
             {:.2} s more, {:.3} dB per second.",
            rank + 1,
            knob_words(s.knob),
            describe(s.knob, &to.setting),
            s.gain_db,
            from.image_rel_rmse,
            to.image_rel_rmse,
            to.total_seconds() - from.total_seconds(),
            s.db_per_second
        )?;
    }
    write_plain_words(md, results, paid, free)
}

/// One free move (less error at no more time) as a list item.
fn write_free_step(md: &mut String, from: &PointResult, to: &PointResult, s: &Step) -> Result<()> {
    writeln!(
        md,
        "- **Free**: {} ({}) removes {:.2} dB of error (relative RMSE {:.4} → {:.4}, PSNR \
         {:.2} → {:.2} dB{}) at no more time ({:.2} s vs {:.2} s), for {:.0} KiB instead \
         of {:.0} KiB.",
        knob_words(s.knob),
        describe(s.knob, &to.setting),
        s.gain_db,
        from.image_rel_rmse,
        to.image_rel_rmse,
        from.image_psnr_db,
        to.image_psnr_db,
        if to.image_psnr_db < from.image_psnr_db {
            ": the tone-mapped PSNR disagrees"
        } else {
            ""
        },
        to.total_seconds(),
        from.total_seconds(),
        to.memory_bytes as f64 / 1024.0,
        from.memory_bytes as f64 / 1024.0
    )?;
    Ok(())
}

/// The ranking in one or two sentences: the free moves first, then the best and the worst
/// paid move.
fn write_plain_words(
    md: &mut String,
    results: &[PointResult],
    paid: &[Step],
    free: &[Step],
) -> Result<()> {
    let named = |s: &Step| {
        let setting = &results[s.point].setting;
        format!("{} ({})", knob_words(s.knob), describe(s.knob, setting))
    };
    let free_words: Vec<String> = free.iter().map(named).collect();
    if !free_words.is_empty() {
        writeln!(
            md,
            "\nIn plain words: take {} first: they add no time (only memory, or none).",
            free_words.join(" and ")
        )?;
    }
    let Some(best) = paid.first() else {
        return Ok(());
    };
    let least = match paid.last() {
        Some(worst) if paid.len() > 1 => format!(
            "; {} buys the least ({:.3} dB per second, {:.0}× less).",
            knob_words(worst.knob),
            worst.db_per_second,
            best.db_per_second / worst.db_per_second
        ),
        _ => ".".to_string(),
    };
    writeln!(
        md,
        "{}Of the settings that cost time, {} buys the most accuracy per second{least}",
        if free_words.is_empty() {
            "\nIn plain words: "
        } else {
            ""
        },
        named(best)
    )?;
    Ok(())
}

/// The Pareto front as a table, and the most accurate point.
fn write_pareto(md: &mut String, results: &[PointResult]) -> Result<()> {
    writeln!(
        md,
        "\n## Pareto front (no point is both faster and more accurate)\n"
    )?;
    writeln!(
        md,
        "| time s | image PSNR dB | image rel. RMSE | probe rel. RMSE | memory KiB | setting |"
    )?;
    writeln!(md, "|---:|---:|---:|---:|---:|---|")?;
    for i in pareto_front(&tradeoffs(results)) {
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
    Ok(())
}

/// A knob in words.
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

/// The value of `knob` in `s`, in words.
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
