//! `slfvk bench accuracy`: what accuracy costs in time. Sweeps the knobs of every stage one at
//! a time around a base setting (and k × η as a grid), and per point measures the error
//! against a path-traced ground truth, the time of the bake, the compression and one frame,
//! and the memory; then writes, in the output folder:
//!
//! - `results.csv`, one row per point, columns [`outputs::CSV_COLUMNS`]: `index`; `sweep`
//!   (the sweep that added the point: `base`, `k`, `eta`, `precision`, `lookup`, `spp`, `s`,
//!   `xy`, `zw`, `k×eta`); the setting (`spp` samples per sub-direction, `s`, `xy` = X = Y,
//!   `z`, `w`, `k`, `clusters` η, `precision` f32|f16, `lookup` bilinear|nearest); `bake_paths`
//!   (paths the bake traces), `bake_s`, `bake_reused` (the bake of an earlier point or run
//!   with the same bake settings; `bake_s` is the time it took then), `compress_s` (the
//!   backend's stage times), `frame_ms` and `frame_backend` (GPU raster when a device exists,
//!   else the CPU offline renderer), `memory_bytes` (seed Eq. 2.5 of every shape at the
//!   precision), `matrix_rel_rmse` (reconstruction vs the bake, glossy shapes),
//!   `image_rel_rmse`/`image_psnr_db` (reference image: linear relative RMSE, PSNR of the
//!   tone-mapped image) and `probe_rel_rmse`/`probe_psnr_db` (the probes, alike);
//! - `error_vs_time.png` (Pareto front marked), `error_vs_memory.png`, `fps_vs_k.png`;
//! - `grid_k.png` (renders across k, seed Fig. 3.4) and `grid_s.png` (across s, Fig. 3.5);
//! - `report.md` ([`report`]): which settings buy the most accuracy per second and the Pareto
//!   front, judged by the pure functions of [`ranking`] from the rows.
//!
//! The ground truth ([`truth`]) is cached in the folder by scene hash and settings, bakes in
//! `bakes/` by their settings hash, so a second run re-measures compression and frames only.
//! `--budget-minutes` plans the sweep to fit: each point's cost is estimated from its plan's
//! path count and the path throughput the truth measured, compression from a cost model
//! fitted on the base point; points that do not fit are left out and listed. Every point is
//! compressed by [`crate::pipeline::compress_file`] (the crate's one compression loop). Ctrl-C
//! stops after the current point (or inside its bake or compression) and writes everything for
//! the points done.
#![forbid(unsafe_code)]

pub mod measure;
pub mod outputs;
pub mod ranking;
pub mod report;
pub mod sweep;
pub mod truth;

use crate::bake::plan::BakePlan;
use crate::files::write_bytes_atomically;
use crate::gpu::Device;
use crate::pipeline::{device_or_default, Backend};
use crate::scene::Scene;
use crate::trace::integrator::{Integrator, PathParams, Strategies};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use measure::{
    compress_units, frame_backend_name, measure_point, plan_for, plan_paths, PointContext,
    PointResult,
};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;
use sweep::{fit_budget, sweep_points, PointCost, Setting, SweepPoint};
use truth::{ground_truth, Truth, TruthDesc};

/// What a sweep did.
pub struct AccuracyReport {
    pub results: Vec<PointResult>,
    pub dropped: Vec<(Setting, String)>,
    pub cancelled: bool,
    pub out: PathBuf,
    pub report_md: String,
}

impl std::fmt::Display for AccuracyReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} points measured{}, {} left out; wrote {}/results.csv, plots, grids and report.md",
            self.results.len(),
            if self.cancelled {
                " (stopped by Ctrl-C)"
            } else {
                ""
            },
            self.dropped.len(),
            self.out.display()
        )?;
        write!(f, "{}", self.report_md)
    }
}

/// Everything [`run_accuracy`] needs besides the scene.
#[derive(Clone)]
pub struct AccuracyParams {
    pub base: Setting,
    pub truth: TruthDesc,
    pub budget_seconds: Option<f64>,
    /// Sweeps to run (see [`sweep::SWEEPS`]); `None`: all.
    pub sweeps: Option<Vec<String>>,
    /// Where compression runs.
    pub compress: Backend,
    /// Where the timed frame is rendered (the CPU offline renderer or the raster renderer).
    pub frame: Backend,
    /// The device of the GPU backends; `None`: the default device, opened when one is used.
    pub device: Option<Arc<Device>>,
    /// Size of the timed frame.
    pub frame_size: [u32; 2],
    pub seed: u64,
    pub progress: bool,
}

/// The estimated costs of `points`: bakes from their path counts at `paths_per_second`,
/// compression at `seconds_per_unit` of [`compress_units`], plus `fixed` seconds each.
pub fn estimate_costs(
    scene: &Scene,
    points: &[SweepPoint],
    seed: u64,
    paths_per_second: f64,
    seconds_per_unit: f64,
    fixed: f64,
) -> Result<Vec<PointCost>> {
    points
        .iter()
        .map(|p| {
            let plan = plan_for(scene, &p.setting, seed)?;
            Ok(PointCost {
                bake_key: p.setting.bake_key(),
                bake_seconds: plan_paths(&plan) as f64 / paths_per_second.max(1.0),
                other_seconds: compress_units(&plan) * seconds_per_unit + fixed,
            })
        })
        .collect()
}

/// Runs the sweep of `params` on `scene` into `out`: the ground truth, the points that fit the
/// budget, each measured, then the CSV, plots, grids and `report.md`.
pub fn run_accuracy(
    scene: &Scene,
    params: &AccuracyParams,
    out: &Path,
    cancel: &AtomicBool,
) -> Result<AccuracyReport> {
    let budget = Budget {
        started: Instant::now(),
        seconds: params.budget_seconds.unwrap_or(f64::INFINITY),
    };
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let device = match (params.compress, params.frame) {
        (Backend::Cpu, Backend::Cpu) => None,
        _ => Some(device_or_default(params.device.as_ref())?),
    };
    let (truth, truth_line) = measure_truth(scene, params, out)?;
    let throughput = truth.paths_per_second();
    let points = sweep_points(params.base, params.sweeps.as_deref());
    let SweepPlan { queue, mut dropped } = plan_sweep(scene, params, &points, throughput, &budget)?;
    let frame_backend = frame_backend_name(params.frame, device.as_ref());
    let ctx = PointContext {
        scene,
        truth: &truth,
        dir: out,
        seed: params.seed,
        compress: params.compress,
        frame: params.frame,
        device,
        frame_size: params.frame_size,
        cancel,
    };
    let run = run_points(&ctx, params.progress, &queue, throughput, &budget)?;
    dropped.extend(run.skipped);
    let info = OutputsInfo {
        truth_line,
        frame_backend,
        dropped: &dropped,
        cancelled: run.cancelled || cancel.load(Ordering::SeqCst),
        elapsed_seconds: budget.started.elapsed().as_secs_f64(),
    };
    let report_md = write_outputs(scene, params, out, &run.results, &truth, &info)?;
    Ok(AccuracyReport {
        results: run.results,
        cancelled: info.cancelled,
        dropped,
        out: out.to_path_buf(),
        report_md,
    })
}

/// The time budget of a run, from its start.
struct Budget {
    started: Instant,
    /// Seconds; infinite without a budget.
    seconds: f64,
}

impl Budget {
    /// Seconds since the start.
    fn elapsed(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }
}

/// The ground truth of `params.truth` for the base plan's light-field shapes (from the cache
/// in `out` when there), and the line of `report.md` that describes it.
fn measure_truth(scene: &Scene, params: &AccuracyParams, out: &Path) -> Result<(Truth, String)> {
    let base_plan = plan_for(scene, &params.base, params.seed)?;
    let field_shapes: Vec<usize> = base_plan.shapes.iter().map(|p| p.shape).collect();
    // The integrator the scene needs (each strategy switch is exact), unbiased: no caustic
    // remedy, Russian roulette, the truth's safety cap.
    let path = PathParams {
        max_bounces: params.truth.max_bounces,
        ..PathParams::default()
    };
    let integrator = Integrator::configured(scene, Strategies::required(scene), path)?;
    let desc = &params.truth;
    if params.progress {
        eprintln!(
            "ground truth: {}×{} image and {} probes at {} paths each",
            desc.width, desc.height, desc.probes, desc.spp
        );
    }
    let truth = ground_truth(&integrator, &field_shapes, desc, out)?;
    let line = format!(
        "{}×{} pixel-centre image ({} field pixels) and {} probes, {} paths each, {} ({:.1} s, {:.2} Mpaths/s)",
        desc.width,
        desc.height,
        truth.pixels.iter().filter(|p| p.is_some()).count(),
        desc.probes,
        desc.spp,
        if truth.cached { "from the cache" } else { "computed now" },
        truth.seconds,
        truth.paths_per_second() * 1e-6
    );
    Ok((truth, line))
}

/// The points whose estimated cost fits what is left of the budget (in order), and the others
/// with the reason they were left out.
fn plan_sweep(
    scene: &Scene,
    params: &AccuracyParams,
    points: &[SweepPoint],
    throughput: f64,
    budget: &Budget,
) -> Result<SweepPlan> {
    let left = budget.seconds - budget.elapsed();
    let prior = CostModel::PRIOR;
    let costs = estimate_costs(
        scene,
        points,
        params.seed,
        throughput,
        prior.seconds_per_unit,
        prior.fixed,
    )?;
    let (keep, planned) = fit_budget(&costs, left);
    let mut dropped = Vec::new();
    let mut queue = Vec::new();
    for ((point, cost), kept) in points.iter().zip(&costs).zip(keep) {
        if kept {
            queue.push(*point);
        } else {
            dropped.push((
                point.setting,
                format!(
                    "planned out: estimated {:.1} s (bake {:.1} s) beyond the budget",
                    cost.bake_seconds + cost.other_seconds,
                    cost.bake_seconds
                ),
            ));
        }
    }
    if params.progress {
        eprintln!(
            "{} of {} points planned, estimated {:.0} s{}",
            queue.len(),
            points.len(),
            planned,
            params
                .budget_seconds
                .map_or(String::new(), |b| format!(" (budget {b:.0} s)"))
        );
    }
    Ok(SweepPlan { queue, dropped })
}

/// The points to measure, and the ones left out with the reason.
struct SweepPlan {
    queue: Vec<SweepPoint>,
    dropped: Vec<(Setting, String)>,
}

/// What a point costs besides its bake: seconds per unit of [`compress_units`] and a fixed
/// part (frame and error evaluation). A prior until the first point measures it.
#[derive(Clone, Copy)]
struct CostModel {
    seconds_per_unit: f64,
    fixed: f64,
}

impl CostModel {
    /// The prior: 2e-8 s per unit of m·n·(k + η), 1 s for the frame and the errors.
    const PRIOR: CostModel = CostModel {
        seconds_per_unit: 2e-8,
        fixed: 1.0,
    };

    /// The estimated seconds of a point of `plan` (its bake free when `baked` already).
    fn estimate(&self, plan: &BakePlan, baked: bool, throughput: f64) -> f64 {
        let bake = if baked {
            0.0
        } else {
            plan_paths(plan) as f64 / throughput.max(1.0)
        };
        bake + compress_units(plan) * self.seconds_per_unit + self.fixed
    }

    /// The model fitted to `result`, a point of `plan` that took `point_seconds` in all.
    fn fitted(result: &PointResult, plan: &BakePlan, point_seconds: f64) -> CostModel {
        let bake = if result.bake_reused {
            0.0
        } else {
            result.bake_seconds
        };
        CostModel {
            seconds_per_unit: result.compress_seconds / compress_units(plan).max(1.0),
            fixed: (point_seconds - bake - result.compress_seconds).max(0.0),
        }
    }
}

/// What measuring the queued points gave.
#[derive(Default)]
struct PointsRun {
    results: Vec<PointResult>,
    /// Points skipped because their estimate no longer fitted, and why.
    skipped: Vec<(Setting, String)>,
    cancelled: bool,
}

/// Measures the `queue` in order (the CSV rewritten after each point), skipping a point whose
/// estimate no longer fits the budget; stops on `ctx.cancel`.
fn run_points(
    ctx: &PointContext,
    progress: bool,
    queue: &[SweepPoint],
    throughput: f64,
    budget: &Budget,
) -> Result<PointsRun> {
    let bar = progress_bar(progress, queue.len());
    let mut model = CostModel::PRIOR;
    let mut run = PointsRun::default();
    for (index, point) in queue.iter().enumerate() {
        if ctx.cancel.load(Ordering::SeqCst) {
            run.cancelled = true;
            break;
        }
        let plan = plan_for(ctx.scene, &point.setting, ctx.seed)?;
        let key = point.setting.bake_key();
        let baked = run.results.iter().any(|r| r.setting.bake_key() == key);
        let estimate = model.estimate(&plan, baked, throughput);
        let elapsed = budget.elapsed();
        if index > 0 && elapsed + estimate > budget.seconds {
            let left = budget.seconds - elapsed;
            let why =
                format!("skipped: estimated {estimate:.1} s with {left:.1} s of the budget left");
            run.skipped.push((point.setting, why));
            bar.inc(1);
            continue;
        }
        bar.set_message(format!("{} ({})", point.setting, point.sweep));
        let point_started = Instant::now();
        let Some(result) = measure_point(ctx, point.sweep, &point.setting, index)? else {
            run.cancelled = true;
            break;
        };
        if index == 0 {
            model = CostModel::fitted(&result, &plan, point_started.elapsed().as_secs_f64());
        }
        run.results.push(result);
        outputs::write_csv(&ctx.dir.join("results.csv"), &run.results)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(run)
}

/// The progress bar over `len` points (hidden without `progress`).
fn progress_bar(progress: bool, len: usize) -> ProgressBar {
    let bar = if progress {
        ProgressBar::new(len as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} points, ETA {eta} · {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// What `report.md` says besides the points and the parameters.
struct OutputsInfo<'a> {
    truth_line: String,
    frame_backend: String,
    dropped: &'a [(Setting, String)],
    cancelled: bool,
    elapsed_seconds: f64,
}

/// CSV, plots, grids and `report.md`; returns the report's text.
fn write_outputs(
    scene: &Scene,
    params: &AccuracyParams,
    out: &Path,
    results: &[PointResult],
    truth: &Truth,
    info: &OutputsInfo,
) -> Result<String> {
    outputs::write_csv(&out.join("results.csv"), results)?;
    let mut grids = Vec::new();
    if !results.is_empty() {
        outputs::write_plots(out, results, &params.base)?;
        for (knob, file) in [("k", "grid_k.png"), ("s", "grid_s.png")] {
            let order = write_grid(params, out.join(file), results, truth, knob)?;
            grids.push((file.to_string(), order));
        }
    }
    let md = report::report_markdown(
        results,
        &report::ReportContext {
            scene: &scene.name,
            base: &params.base,
            truth_line: info.truth_line.clone(),
            frame_backend: info.frame_backend.clone(),
            dropped: info.dropped,
            cancelled: info.cancelled,
            grids,
            elapsed_seconds: info.elapsed_seconds,
            budget_seconds: params.budget_seconds,
        },
    )?;
    write_bytes_atomically(&out.join("report.md"), md.as_bytes())?;
    Ok(md)
}

/// The image grid of the sweep of `knob` (`k` or `s`, in increasing order, the truth last)
/// into `path`; the order of its tiles.
fn write_grid(
    params: &AccuracyParams,
    path: PathBuf,
    results: &[PointResult],
    truth: &Truth,
    knob: &str,
) -> Result<Vec<String>> {
    let value = |r: &PointResult| {
        if knob == "k" {
            r.setting.k
        } else {
            r.setting.s
        }
    };
    let mut tiles: Vec<&PointResult> = outputs::sweep_of(results, &params.base, knob).collect();
    tiles.sort_by_key(|r| value(r));
    let tiles: Vec<(String, &[glam::Vec3])> = tiles
        .iter()
        .map(|r| (format!("{knob} = {}", value(r)), r.image.as_slice()))
        .collect();
    let size = [params.truth.width, params.truth.height];
    outputs::write_grid(&path, size, &tiles, &truth.image)
}
