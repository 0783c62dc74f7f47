//! The study's sections of `report.md` ([`super::study`]): the ladder with its extrapolation,
//! adaptive against fixed sampling, raw against denoised, and error against frame time; each
//! a table computed from the rows alone, so `--report-only` writes it again from the CSV.
#![forbid(unsafe_code)]

use super::ladder::fit_power_law;
use super::measure::PointResult;
use super::study::ladder_rows;
use super::sweep::Setting;
use anyhow::Result;
use std::fmt::Write as _;

/// The denoised twin of `raw` among `results` (the same setting, denoised).
fn twin<'a>(results: &'a [PointResult], raw: &PointResult) -> Option<&'a PointResult> {
    let wanted = Setting {
        denoise: true,
        ..raw.setting
    };
    results
        .iter()
        .find(|r| r.setting == wanted && r.sweep == raw.sweep)
}

/// "PSNR | rel. RMSE" of the denoised twin, or dashes.
fn twin_cells(results: &[PointResult], raw: &PointResult) -> String {
    twin(results, raw).map_or("– | –".to_string(), |d| {
        format!("{:.2} | {:.4}", d.image_psnr_db, d.image_rel_rmse)
    })
}

/// The ladder: one row per rung (measured, then extrapolated), and the fit in words.
pub fn write_ladder(
    md: &mut String,
    results: &[PointResult],
    extrapolated: &[PointResult],
    floor: f64,
) -> Result<()> {
    let rungs: Vec<&PointResult> = ladder_rows(results).collect();
    if rungs.is_empty() {
        return Ok(());
    }
    writeln!(
        md,
        "## The ladder: from draft toward the truth's noise floor\n"
    )?;
    writeln!(
        md,
        "Each rung doubles the predicted bake time (paths, X×Y, Z×W in turn; k gains a term and \
         η doubles with every rung). Time: bake + compression + one frame. Denoised: the same bake, \
         filtered before compression with the denoiser's defaults (diffuse shapes only; its \
         time includes the filter).\n"
    )?;
    writeln!(
        md,
        "| rung | time s | bake paths | PSNR dB | rel. RMSE | denoised PSNR dB | denoised rel. RMSE | extrapolated | setting |"
    )?;
    writeln!(md, "|---:|---:|---:|---:|---:|---:|---:|---|---|")?;
    for (i, r) in rungs.iter().enumerate() {
        writeln!(
            md,
            "| {i} | {:.2} | {} | {:.2} | {:.4} | {} | no | {} |",
            r.total_seconds(),
            r.bake_paths,
            r.image_psnr_db,
            r.image_rel_rmse,
            twin_cells(results, r),
            r.setting
        )?;
    }
    for (i, r) in extrapolated.iter().enumerate() {
        writeln!(
            md,
            "| {} | ≈{:.0} | {} | – | ≈{:.4} | – | – | yes | {} |",
            rungs.len() + i,
            r.total_seconds(),
            r.bake_paths,
            r.image_rel_rmse,
            r.setting
        )?;
    }
    write_fit(md, &rungs, extrapolated, floor)
}

/// The power law in words, and whether the ladder reached the floor or was extrapolated.
fn write_fit(
    md: &mut String,
    rungs: &[&PointResult],
    extrapolated: &[PointResult],
    floor: f64,
) -> Result<()> {
    let points: Vec<(f64, f64)> = rungs
        .iter()
        .map(|r| (r.total_seconds(), r.image_rel_rmse))
        .collect();
    let Some(law) = fit_power_law(&points, floor) else {
        writeln!(
            md,
            "\nToo few rungs above the floor to fit a power law of error against time."
        )?;
        return Ok(());
    };
    writeln!(
        md,
        "\nFit on {} measured rungs: error ≈ √((a·t^−b)² + floor²) with a = {:.4}, b = {:.3}, \
         floor {:.4} (t in seconds).",
        law.points, law.a, law.b, floor
    )?;
    let last = points.last().map_or(0.0, |p| p.0);
    match law.seconds_to_floor() {
        Some(t) if t > last => writeln!(
            md,
            "The light field's own error would meet the floor at about {t:.0} s ({:.1} h): \
             **extrapolated**, beyond the measured rungs.",
            t / 3600.0
        )?,
        Some(_) => writeln!(
            md,
            "The light field's own error is already at or below the floor within the measured \
             rungs: more time shows as the truth's noise."
        )?,
        None => writeln!(md, "The fitted error does not fall with time.")?,
    }
    if extrapolated.is_empty() {
        writeln!(md, "The ladder reached its floor rung within the budget.")?;
    } else {
        writeln!(
            md,
            "The budget ended {} rungs before the floor rung: their times are predicted from \
             their path counts at the measured bake throughput and their errors from the fit \
             (**extrapolated**, marked in `results.csv`).",
            extrapolated.len()
        )?;
    }
    Ok(())
}

/// Adaptive sampling's points against the fixed rungs, raw and denoised.
pub fn write_adaptive(md: &mut String, results: &[PointResult]) -> Result<()> {
    let adaptive: Vec<&PointResult> = results
        .iter()
        .filter(|r| r.sweep == "adaptive" && !r.setting.denoise)
        .collect();
    let target = |r: &PointResult| match r.setting.adaptive_pct {
        0 => "fixed".to_string(),
        pct => format!("{pct}%"),
    };
    if adaptive.is_empty() {
        return Ok(());
    }
    writeln!(
        md,
        "\n## Adaptive against fixed sampling, raw and denoised\n"
    )?;
    writeln!(
        md,
        "`--target-error` bakes and fixed bakes (1, 4, 16, 64 × the base's samples) on one \
         grid (`time_to_error.png` draws both against the ladder's rungs).\n"
    )?;
    writeln!(
        md,
        "| target | time s | bake paths | PSNR dB | rel. RMSE | denoised PSNR dB | denoised rel. RMSE | setting |"
    )?;
    writeln!(md, "|---:|---:|---:|---:|---:|---:|---:|---|")?;
    for r in adaptive {
        writeln!(
            md,
            "| {} | {:.2} | {} | {:.2} | {:.4} | {} | {} |",
            target(r),
            r.total_seconds(),
            r.bake_paths,
            r.image_psnr_db,
            r.image_rel_rmse,
            twin_cells(results, r),
            r.setting
        )?;
    }
    let best = |pick: &dyn Fn(&PointResult) -> bool| {
        results
            .iter()
            .filter(|r| pick(r))
            .min_by(|a, b| a.image_rel_rmse.total_cmp(&b.image_rel_rmse))
            .map(|r| (r.image_rel_rmse, r.total_seconds()))
    };
    let on_grid = |adaptive: bool| {
        move |r: &PointResult| r.sweep == "adaptive" && (r.setting.adaptive_pct > 0) == adaptive
    };
    if let (Some(f), Some(a)) = (best(&on_grid(false)), best(&on_grid(true))) {
        writeln!(
            md,
            "\nOn this grid: best fixed point relative RMSE {:.4} in {:.1} s; best adaptive \
             point {:.4} in {:.1} s.",
            f.0, f.1, a.0, a.1
        )?;
    }
    Ok(())
}

/// Error against frame time: the k × η points.
pub fn write_frames(md: &mut String, results: &[PointResult]) -> Result<()> {
    let frames: Vec<&PointResult> = results
        .iter()
        .filter(|r| r.sweep == "frame" || r.sweep == "k×eta")
        .collect();
    if frames.is_empty() {
        return Ok(());
    }
    writeln!(md, "\n## Error against frame time (k × η)\n")?;
    writeln!(
        md,
        "| k | η | frame ms | PSNR dB | rel. RMSE | memory KiB | setting |"
    )?;
    writeln!(md, "|---:|---:|---:|---:|---:|---:|---|")?;
    for r in frames {
        writeln!(
            md,
            "| {} | {} | {:.2} | {:.2} | {:.4} | {:.1} | {} |",
            r.setting.k,
            r.setting.clusters,
            r.frame_ms,
            r.image_psnr_db,
            r.image_rel_rmse,
            r.memory_bytes as f64 / 1024.0,
            r.setting
        )?;
    }
    Ok(())
}
