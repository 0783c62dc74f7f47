//! Predictions of a plan from its pilot ([`super::pilot`]): per shape and in total the bake's
//! time, its paths, the raw and compressed memory and the error the bake's noise leaves.
//!
//! # The model
//!
//! Each pilot cell j stands for the shape's cells like it. It knows vⱼ, the variance of the
//! luminance of one estimate of P⁰ⱼ paths (the pilot plan's), its brightness scale
//! sⱼ = max(mean, floor) and the fraction aⱼ of its sub-directions above the surface; the shape
//! knows γ, how fast an estimate's variance falls with its paths (paths^-γ: 1 for independent
//! paths, more for the stratified paths of one Sobol sequence; the pilot measures it). Under
//! a plan with super-sampling s and spp paths per sub-direction, one estimate of the cell
//! traces Pⱼ = spp · max(1, round(aⱼ·s²)) paths and has variance v'ⱼ = vⱼ·(P⁰ⱼ/Pⱼ)^γ, so:
//!
//! - **fixed sampling**: the cell's relative standard error is √v'ⱼ / sⱼ and it costs Pⱼ paths;
//! - **adaptive sampling** (`--target-error t`): batches of E independent estimates (E from
//!   the 32-path minimum) have variance v = v'ⱼ / E; the stop rule takes b = ⌈v / (t·sⱼ)²⌉
//!   batches, clamped to the rule's minimum and cap, leaving √(v / b) / sⱼ at a cost of b·E·Pⱼ
//!   paths.
//!
//! A shape's cells are its covered texels (the pilot's coverage × X·Y) times the columns of its
//! grid above the surface (the pilot's fraction of cells with aⱼ > 0); its time is its paths ×
//! the pilot's seconds per path / the worker threads, plus its position map (the pilot's
//! seconds per texel × X·Y). The shape's error is the spread
//! (median, 95th percentile, RMS) of its pilot cells' errors; the scene's RMS weighs each shape
//! by its covered texels, so a surface point counts once whatever its direction grid (a glossy
//! sphere's 512 cells per texel would otherwise outweigh every wall).
//!
//! What it leaves out: the error of the grid itself (a highlight narrower than a cell), of the
//! compression and of the denoiser, which `slfvk bench chain` and `bench accuracy` measure
//! against a path-traced truth; and the rare paths a pilot of 8 batches per cell misses (a
//! floor lit through a 1 cm gap: the bake's errors then have a heavier tail than predicted).
//! `slfvk bench predict` measures the predictions against what bakes achieve. Compare RMS
//! errors: the predicted median is of standard errors, an achieved median of one error each,
//! which for normal errors is 0.67× as large.
#![forbid(unsafe_code)]

use super::adaptive::{estimates_per_batch, Adaptive};
use super::pilot::{Pilot, PilotCell, ShapePilot};
use super::plan::{BakePlan, ShapePlan};
use anyhow::{Context, Result};
use std::fmt;

/// Median, 95th percentile and RMS of relative errors.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorSpread {
    pub median: f64,
    pub p95: f64,
    pub rms: f64,
}

impl fmt::Display for ErrorSpread {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "median {:.2}%, 95th percentile {:.2}%, RMS {:.2}%",
            100.0 * self.median,
            100.0 * self.p95,
            100.0 * self.rms
        )
    }
}

/// What a plan predicts for one shape.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapePrediction {
    pub name: String,
    /// Covered texels (points that are baked).
    pub texels: f64,
    /// Cells above the surface that are sampled.
    pub cells: f64,
    pub paths: f64,
    pub seconds: f64,
    /// The `.slfraw` matrix (RGB f32, plus 4 bytes of statistics per cell when adaptive).
    pub raw_bytes: u64,
    /// The `.slf` maps at f32 (seed Eq. 2.5: U, V, μ, χ; μ alone for a one-direction shape).
    pub compressed_bytes: u64,
    /// Relative standard error per cell (relative to max(value, floor)).
    pub error: ErrorSpread,
}

/// What a plan predicts.
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    pub shapes: Vec<ShapePrediction>,
    pub paths: f64,
    pub seconds: f64,
    pub raw_bytes: u64,
    pub compressed_bytes: u64,
    /// RMS relative error over the shapes, each weighted by its covered texels.
    pub rms_error: f64,
    /// The spread of the error over every cell of the bake (each shape's pilot cells weighed
    /// by the cells they stand for), as the adaptive summary counts cells.
    pub cell_error: ErrorSpread,
    /// Worker threads the time assumes.
    pub threads: usize,
}

/// The prediction of `plan` (sampling adaptively under `plan.adaptive`) from `pilot`, a pilot
/// of the same scene (of this plan or another plan of the same shapes).
pub fn predict(plan: &BakePlan, pilot: &Pilot) -> Result<Prediction> {
    let threads = pilot.threads.max(1);
    let shapes = plan
        .shapes
        .iter()
        .map(|p| {
            let measured = pilot
                .shape(&p.name)
                .with_context(|| format!("the pilot has no shape {:?}", p.name))?;
            Ok(predict_shape(p, measured, plan.adaptive.as_ref(), threads))
        })
        .collect::<Result<Vec<(ShapePrediction, Vec<f64>)>>>()?;
    let mut weighted = Vec::new();
    for (shape, errors) in &shapes {
        let weight = shape.cells / errors.len().max(1) as f64;
        weighted.extend(errors.iter().map(|&e| (e, weight)));
    }
    let cell_error = weighted_spread(weighted);
    let shapes: Vec<ShapePrediction> = shapes.into_iter().map(|(s, _)| s).collect();
    let weight: f64 = shapes.iter().map(|s| s.texels).sum();
    let square: f64 = shapes.iter().map(|s| s.texels * s.error.rms.powi(2)).sum();
    Ok(Prediction {
        paths: shapes.iter().map(|s| s.paths).sum(),
        seconds: shapes.iter().map(|s| s.seconds).sum(),
        raw_bytes: shapes.iter().map(|s| s.raw_bytes).sum(),
        compressed_bytes: shapes.iter().map(|s| s.compressed_bytes).sum(),
        rms_error: if weight > 0.0 {
            (square / weight).sqrt()
        } else {
            0.0
        },
        cell_error,
        threads,
        shapes,
    })
}

/// [`spread`] of errors each standing for `weight` cells.
fn weighted_spread(mut errors: Vec<(f64, f64)>) -> ErrorSpread {
    let total: f64 = errors.iter().map(|e| e.1).sum();
    if errors.is_empty() || total <= 0.0 {
        return ErrorSpread::default();
    }
    errors.sort_by(|a, b| a.0.total_cmp(&b.0));
    let quantile = |q: f64| {
        let mut seen = 0.0;
        for &(e, w) in &errors {
            seen += w;
            if seen >= q * total {
                return e;
            }
        }
        errors[errors.len() - 1].0
    };
    let square: f64 = errors.iter().map(|(e, w)| e * e * w).sum();
    ErrorSpread {
        median: quantile(0.5),
        p95: quantile(0.95),
        rms: (square / total).sqrt(),
    }
}

/// One pilot cell under a plan, on a shape whose estimates' variance falls as paths^-`gamma`:
/// its error and the paths it costs; `None` for a cell below an opaque surface.
pub fn cell_outcome(
    cell: &PilotCell,
    gamma: f64,
    plan: &ShapePlan,
    adaptive: Option<&Adaptive>,
) -> Option<(f64, f64)> {
    if cell.above <= 0.0 {
        return None;
    }
    let sampling = plan.settings.sampling;
    let subs = f64::from(sampling.s * sampling.s);
    let per_estimate = f64::from(sampling.spp) * (cell.above * subs).round().max(1.0);
    let estimate_variance = cell.variance_at(per_estimate, gamma);
    let scale2 = cell.scale * cell.scale;
    let relative = |variance: f64| {
        if scale2 > 0.0 {
            (variance / scale2).sqrt()
        } else {
            0.0
        }
    };
    let Some(rule) = adaptive else {
        return Some((relative(estimate_variance), per_estimate));
    };
    let per_batch = f64::from(estimates_per_batch(rule, per_estimate as u64));
    let batch_variance = estimate_variance / per_batch;
    let wanted = f64::from(rule.target).powi(2) * scale2;
    let batches = if wanted > 0.0 {
        (batch_variance / wanted).ceil()
    } else {
        f64::from(rule.max_batches)
    };
    let batches = batches.clamp(
        f64::from(rule.min_batches),
        f64::from(rule.max_batches.max(1)),
    );
    Some((
        relative(batch_variance / batches),
        batches * per_batch * per_estimate,
    ))
}

fn predict_shape(
    plan: &ShapePlan,
    pilot: &ShapePilot,
    adaptive: Option<&Adaptive>,
    threads: usize,
) -> (ShapePrediction, Vec<f64>) {
    let grid = plan.settings.grid;
    let (rows, columns) = (grid.rows(), grid.columns());
    let texels = pilot.covered * rows as f64;
    let outcomes: Vec<(f64, f64)> = (pilot.cells.iter())
        .filter_map(|c| cell_outcome(c, pilot.gamma, plan, adaptive))
        .collect();
    let above = outcomes.len() as f64 / pilot.cells.len().max(1) as f64;
    let cells = texels * columns as f64 * above;
    let mean_paths = mean(outcomes.iter().map(|o| o.1));
    let paths = cells * mean_paths;
    let stats_bytes = if adaptive.is_some() { 4 } else { 0 };
    let errors: Vec<f64> = outcomes.iter().map(|o| o.0).collect();
    let prediction = ShapePrediction {
        name: plan.name.clone(),
        texels,
        cells,
        paths,
        seconds: paths * pilot.seconds_per_path / threads as f64
            + rows as f64 * pilot.map_seconds_per_texel,
        raw_bytes: rows * columns * (12 + stats_bytes),
        compressed_bytes: compressed_bytes(plan),
        error: spread(errors.clone()),
    };
    (prediction, errors)
}

/// Seed Eq. 2.5 at f32 for the plan's k and η: a one-direction shape keeps its mean map alone
/// (`cpca::mean_only`).
pub fn compressed_bytes(plan: &ShapePlan) -> u64 {
    let grid = plan.settings.grid;
    let (m, n) = (grid.rows(), grid.columns());
    if n == 1 {
        return m * 3 * 4;
    }
    let c = plan.settings.compression;
    let (k, eta) = (u64::from(c.k), u64::from(c.clusters));
    (m * k * 3 + eta * n * k * 3 + m * 3) * 4 + m * 4
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 {
        0.0
    } else {
        sum / n as f64
    }
}

/// Median, 95th percentile (nearest rank) and RMS of `errors`.
pub fn spread(mut errors: Vec<f64>) -> ErrorSpread {
    if errors.is_empty() {
        return ErrorSpread::default();
    }
    errors.sort_by(f64::total_cmp);
    let rank =
        |q: f64| errors[((q * errors.len() as f64).ceil() as usize).clamp(1, errors.len()) - 1];
    ErrorSpread {
        median: rank(0.5),
        p95: rank(0.95),
        rms: mean(errors.iter().map(|e| e * e)).sqrt(),
    }
}

/// Bytes as MiB for the plan's table.
pub fn mib(bytes: u64) -> f64 {
    bytes as f64 / (1024.0 * 1024.0)
}

impl Prediction {
    /// The table `slfvk plan` prints: per shape and in total.
    pub fn table(&self) -> String {
        let mut out = format!(
            "{:<32} {:>9} {:>8} {:>10} {:>10} {:>8} {:>8}\n",
            "predicted", "paths", "time", "raw MiB", "slf MiB", "err med", "err p95"
        );
        for s in &self.shapes {
            out += &format!(
                "{:<32} {:>9} {:>7.1}s {:>10.2} {:>10.2} {:>7.2}% {:>7.2}%\n",
                truncate(&s.name, 32),
                si(s.paths),
                s.seconds,
                mib(s.raw_bytes),
                mib(s.compressed_bytes),
                100.0 * s.error.median,
                100.0 * s.error.p95
            );
        }
        out += &format!(
            "{:<32} {:>9} {:>7.1}s {:>10.2} {:>10.2}   RMS over texels {:.2}% ({} threads)\n",
            "total",
            si(self.paths),
            self.seconds,
            mib(self.raw_bytes),
            mib(self.compressed_bytes),
            100.0 * self.rms_error,
            self.threads
        );
        out
    }
}

fn truncate(name: &str, width: usize) -> String {
    name.chars().take(width).collect()
}

/// A count with an SI suffix (k, M, G).
fn si(value: f64) -> String {
    match value {
        v if v >= 1e9 => format!("{:.2}G", v / 1e9),
        v if v >= 1e6 => format!("{:.2}M", v / 1e6),
        v if v >= 1e3 => format!("{:.1}k", v / 1e3),
        v => format!("{v:.0}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spreads_take_nearest_ranks_and_weights() {
        let e = spread(vec![0.04, 0.01, 0.03, 0.02]);
        assert_eq!((e.median, e.p95), (0.02, 0.04));
        assert!((e.rms - (0.0030f64 / 4.0).sqrt()).abs() < 1e-12);
        // One error standing for three cells moves the median to it.
        let w = weighted_spread(vec![(0.01, 1.0), (0.05, 3.0)]);
        assert_eq!((w.median, w.p95), (0.05, 0.05));
        assert_eq!(spread(Vec::new()), ErrorSpread::default());
    }
}
