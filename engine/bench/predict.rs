//! `slfvk bench predict`: what plans predict against what their bakes achieve. For each case
//! (a scene and a plan with its pilot's prediction, [`crate::bake::predict`]) it bakes the
//! plan, times it, and measures the noise the bake left at check cells: cells chosen as the
//! pilot chooses them but from another seed, each estimated again independently with about
//! 16 times the paths the bake gave it (`bake::pilot`'s salted batches). A cell's
//! squared error is (baked − reference)² minus the reference's own variance, relative to the
//! cell's brightness as the prediction's is (max(value, floor)); a shape's achieved error is
//! the median and RMS of those over its check cells, the scene's RMS weighs shapes by covered
//! texels as the prediction does. So predicted and achieved error are the same quantity, and
//! their ratio says how far the pilot's per-path model (`bake::predict`'s docs) is off.
#![forbid(unsafe_code)]

use crate::bake::adaptive::{luminance, scene_brightness, FLOOR_FRACTION};
use crate::bake::pilot::{
    batch_rule, cell_paths, mean_and_variance, salted_batches, sample_cells, PILOT_CELLS,
};
use crate::bake::plan::BakePlan;
use crate::bake::predict::{spread, Prediction};
use crate::bake::run::{bake, BakeOptions, ShapeJob};
use crate::scene::Scene;
use crate::slf::raw::RawReader;
use anyhow::{bail, Result};
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// Salt of the check cells' choice and of their reference estimates.
const CHECK_SALT: u64 = 0xc4ec_0000_0bad_5eed;
/// The reference of a check cell traces this many times the paths the bake traced for it.
const REFERENCE_FACTOR: f64 = 16.0;
/// Reference batches at least and at most.
const REFERENCE_BATCHES: (u32, u32) = (8, 512);

/// One case to check.
pub struct Case<'a> {
    pub scene_label: String,
    pub label: String,
    pub scene: &'a Scene,
    pub plan: &'a BakePlan,
    pub prediction: &'a Prediction,
    /// `--budget` in seconds, when a budget chose the plan.
    pub budget: Option<f64>,
    /// The bake's file.
    pub output: PathBuf,
}

/// Predicted against achieved on one shape.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeCheck {
    pub name: String,
    pub predicted_median: f64,
    pub predicted_rms: f64,
    pub achieved_median: f64,
    pub achieved_rms: f64,
    pub check_cells: usize,
}

/// Predicted against achieved on one case.
#[derive(Clone, Debug, PartialEq)]
pub struct CaseResult {
    pub scene: String,
    pub case: String,
    pub budget: Option<f64>,
    pub predicted_seconds: f64,
    pub achieved_seconds: f64,
    pub predicted_paths: f64,
    pub achieved_paths: u64,
    pub predicted_rms: f64,
    pub achieved_rms: f64,
    pub shapes: Vec<ShapeCheck>,
    /// Seconds the check's reference estimates took.
    pub check_seconds: f64,
}

impl CaseResult {
    /// Achieved over predicted time.
    pub fn time_ratio(&self) -> f64 {
        self.achieved_seconds / self.predicted_seconds.max(1e-9)
    }

    /// Achieved over predicted RMS error over texels.
    pub fn error_ratio(&self) -> f64 {
        self.achieved_rms / self.predicted_rms.max(1e-12)
    }
}

/// Bakes `case` and measures it against its prediction.
pub fn check_case(case: &Case, cancel: &AtomicBool) -> Result<CaseResult> {
    let options = BakeOptions {
        output: case.output.clone(),
        fresh: true,
        progress: false,
        shard: None,
    };
    let report = bake(case.scene, case.plan, &options, cancel)?;
    if report.cancelled {
        bail!("cancelled");
    }
    let started = Instant::now();
    let shapes = check_shapes(case, cancel)?;
    let weights: Vec<f64> = (case.prediction.shapes.iter()).map(|s| s.texels).collect();
    let total: f64 = weights.iter().sum();
    let mean_square = |f: &dyn Fn(&ShapeCheck) -> f64| -> f64 {
        let sum: f64 = shapes
            .iter()
            .zip(&weights)
            .map(|(s, w)| w * f(s).powi(2))
            .sum();
        (sum / total.max(1e-12)).sqrt()
    };
    Ok(CaseResult {
        scene: case.scene_label.clone(),
        case: case.label.clone(),
        budget: case.budget,
        predicted_seconds: case.prediction.seconds,
        achieved_seconds: report.elapsed.as_secs_f64(),
        predicted_paths: case.prediction.paths,
        achieved_paths: report.paths,
        predicted_rms: mean_square(&|s| s.predicted_rms),
        achieved_rms: mean_square(&|s| s.achieved_rms),
        check_seconds: started.elapsed().as_secs_f64(),
        shapes,
    })
}

/// Every shape's check cells against the bake in `case.output`.
fn check_shapes(case: &Case, cancel: &AtomicBool) -> Result<Vec<ShapeCheck>> {
    let reader = RawReader::open(&case.output)?;
    let integrator = case.plan.integrator(case.scene)?;
    let floor = f64::from(FLOOR_FRACTION * scene_brightness(case.scene));
    let rule = batch_rule(floor as f32);
    let mut out = Vec::new();
    for (index, shape_plan) in case.plan.shapes.iter().enumerate() {
        if cancel.load(std::sync::atomic::Ordering::SeqCst) {
            bail!("cancelled");
        }
        let map = shape_plan.position_map(case.scene)?;
        let job = ShapeJob {
            integrator: &integrator,
            plan: shape_plan,
            map: &map,
            shape_index: index as u64,
            seed: case.plan.seed,
            adaptive: None,
        };
        let values = reader.read_shape(index)?;
        let stats = reader.cell_stats(index)?;
        let columns = shape_plan.settings.grid.columns() as usize;
        let cells = sample_cells(&job, CHECK_SALT, PILOT_CELLS);
        let errors: Vec<f64> = cells
            .par_iter()
            .filter_map(|&(texel, column)| {
                let cell = texel * columns + column;
                let baked = &values[cell * 3..cell * 3 + 3];
                let baked = f64::from(luminance(glam::Vec3::from_slice(baked)));
                // The paths the bake gave the cell: its batches when adaptive, one estimate else.
                let (per_estimate, batch_paths) = cell_paths(&job, (texel, column), &rule)?;
                let bake_paths = match &stats {
                    Some(s) => f64::from(s.batches[cell].max(1)) * batch_paths as f64,
                    None => per_estimate as f64,
                };
                let wanted = (REFERENCE_FACTOR * bake_paths / batch_paths as f64).ceil() as u32;
                let count = wanted.clamp(REFERENCE_BATCHES.0, REFERENCE_BATCHES.1);
                let b = salted_batches(&job, (texel, column), count, &rule, CHECK_SALT)?;
                let (reference, variance) = mean_and_variance(&b.lums);
                let scale = reference.max(floor);
                let square = (baked - reference).powi(2) - variance / f64::from(count);
                Some(square / (scale * scale))
            })
            .collect();
        let predicted = case.prediction.shapes.get(index);
        let magnitudes: Vec<f64> = errors.iter().map(|e| e.max(0.0).sqrt()).collect();
        let rms = (errors.iter().sum::<f64>() / errors.len().max(1) as f64)
            .max(0.0)
            .sqrt();
        out.push(ShapeCheck {
            name: shape_plan.name.clone(),
            predicted_median: predicted.map_or(0.0, |p| p.error.median),
            predicted_rms: predicted.map_or(0.0, |p| p.error.rms),
            achieved_median: spread(magnitudes).median,
            achieved_rms: rms,
            check_cells: errors.len(),
        });
    }
    Ok(out)
}

/// `results.csv`'s header: one row per shape of each case, then one `total` row per case.
pub const CSV_HEADER: &str = "scene,case,shape,budget_s,predicted_s,achieved_s,predicted_paths,\
achieved_paths,predicted_median,achieved_median,predicted_rms,achieved_rms,check_cells";

/// The CSV rows of `result`.
pub fn csv_rows(result: &CaseResult) -> Vec<String> {
    let budget = result.budget.map_or(String::new(), |b| format!("{b:.1}"));
    let mut rows: Vec<String> = (result.shapes.iter())
        .map(|s| {
            format!(
                "{},{},{},{budget},,,,,{:.6},{:.6},{:.6},{:.6},{}",
                result.scene,
                result.case,
                s.name,
                s.predicted_median,
                s.achieved_median,
                s.predicted_rms,
                s.achieved_rms,
                s.check_cells
            )
        })
        .collect();
    rows.push(format!(
        "{},{},total,{budget},{:.3},{:.3},{:.0},{},,,{:.6},{:.6},",
        result.scene,
        result.case,
        result.predicted_seconds,
        result.achieved_seconds,
        result.predicted_paths,
        result.achieved_paths,
        result.predicted_rms,
        result.achieved_rms
    ));
    rows
}

/// The markdown table of `results`: time and error, predicted against achieved, per case.
pub fn table(results: &[CaseResult]) -> String {
    let mut out = String::from(
        "| scene | case | predicted time | achieved | ratio | predicted RMS error | achieved | ratio |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for r in results {
        out += &format!(
            "| {} | {} | {:.1} s | {:.1} s | {:.2} | {:.2}% | {:.2}% | {:.2} |\n",
            r.scene,
            r.case,
            r.predicted_seconds,
            r.achieved_seconds,
            r.time_ratio(),
            100.0 * r.predicted_rms,
            100.0 * r.achieved_rms,
            r.error_ratio()
        );
    }
    out
}
