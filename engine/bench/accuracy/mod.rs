//! `slfvk bench accuracy`: what accuracy costs in time. By default a *study* ([`study`])
//! along a log time axis: a ladder of settings from the draft base to the error floor of the
//! ground truth, each rung about twice the predicted bake time of the one before ([`ladder`]),
//! extrapolated by a fitted power law where the budget ends first; adaptive sampling at
//! 16/8/4/2% against the fixed rungs; every rung and adaptive point also denoised before
//! compression; and a k × η grid on the finest rung for error against frame time. The
//! one-at-a-time sweeps around the base of earlier versions run when `--sweeps` names them.
//! Per point it measures the error against a path-traced ground truth, the time of the bake,
//! the compression and one frame, and the memory; then writes, in the output folder:
//!
//! - `results.csv`, one row per point, columns [`outputs::CSV_COLUMNS`]: `index`; `sweep`
//!   (what added the point: `ladder`, `adaptive`, `frame` (the study's k × η), or `base`,
//!   `k`, `eta`, `precision`, `lookup`, `spp`, `s`, `xy`, `zw`, `k×eta`); the setting (`spp`
//!   samples per sub-direction, `s`, `xy` = X = Y, `z`, `w`, `k`, `clusters` η, `precision`
//!   f32|f16, `lookup` bilinear|nearest, `diffuse_scale` (the planner's diffuse samples times
//!   this), `adaptive_pct` (0: fixed samples), `denoise`); `extrapolated` (a ladder rung
//!   predicted, not measured: time from its path count, error from the fit; other figures
//!   NaN); `bake_paths` (paths the bake traced), `bake_s`, `bake_reused` (the bake of an
//!   earlier point or run with the same bake settings; `bake_s` is the time it took then),
//!   `compress_s` (the backend's stage times, the denoiser's included), `frame_ms` and
//!   `frame_backend` (GPU raster when a device exists, else the CPU offline renderer),
//!   `memory_bytes` (seed Eq. 2.5 of every shape at the precision), `matrix_rel_rmse`
//!   (reconstruction vs the bake, glossy shapes), `image_rel_rmse`/`image_psnr_db` (reference
//!   image over its light-field pixels that do not emit, as `bench chain` measures: linear
//!   relative RMSE, PSNR of the tone-mapped image) and
//!   `probe_rel_rmse`/`probe_psnr_db` (the probes, alike);
//! - `error_vs_time.png` (every point, the Pareto front marked, the extrapolated rungs and the
//!   truth's floor), `psnr_vs_time.png`, `time_to_error.png` (fixed and adaptive, raw and
//!   denoised), `error_vs_frame.png` (k × η), `error_vs_memory.png`, `fps_vs_k.png`;
//! - `grid_k.png` (renders across k, seed Fig. 3.4) and `grid_s.png` (across s, Fig. 3.5);
//! - `report.md` ([`report`], [`tables`]): the ladder and its fit, adaptive against fixed,
//!   error against frame time, the Pareto front, and with the one-at-a-time sweeps which
//!   settings buy the most accuracy per second ([`ranking`]); and `report-context.txt`, what
//!   the report needs besides the rows, so `--report-only DIR` ([`reread`]) writes the same
//!   report and plots again from `results.csv`.
//!
//! The ground truth ([`truth`]) is cached in the folder by scene hash and settings, bakes in
//! `bakes/` by their settings hash, so a second run re-measures compression and frames only.
//! `--budget-minutes` plans the run to fit: each point's cost is estimated from its plan's
//! path count and the path throughput the truth measured, compression from a cost model
//! fitted on the first point; points that do not fit are left out and listed. Every point is
//! compressed by [`crate::pipeline::compress_file`] (the crate's one compression loop). Ctrl-C
//! stops after the current point (or inside its bake or compression) and writes everything for
//! the points done.
#![forbid(unsafe_code)]

pub mod ladder;
pub mod measure;
pub mod outputs;
pub mod ranking;
pub mod report;
pub mod reread;
pub mod study;
pub mod sweep;
pub mod tables;
pub mod truth;

use crate::bake::plan::BakePlan;
use crate::gpu::Device;
use crate::pipeline::{device_or_default, Backend};
use crate::scene::Scene;
use crate::trace::integrator::{Integrator, PathParams, Strategies};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use measure::{
    compress_units, frame_backend_name, plan_for, plan_paths, PointContext, PointResult,
};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;
use study::{
    chosen_phases, ladder_of, phase_deadline, run_adaptive, run_k_eta, run_ladder, Outcome, Runner,
    StudyRun, PHASES,
};
use sweep::{fit_budget, sweep_points, PointCost, Setting, SweepPoint};
use truth::{ground_truth, Truth, TruthDesc};

/// What a sweep did.
pub struct AccuracyReport {
    pub results: Vec<PointResult>,
    /// Rungs of the ladder predicted by the power law (not measured).
    pub extrapolated: Vec<PointResult>,
    pub dropped: Vec<(Setting, String)>,
    pub cancelled: bool,
    pub out: PathBuf,
    pub report_md: String,
}

impl std::fmt::Display for AccuracyReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} points measured{}, {} rungs extrapolated, {} left out; wrote {}/results.csv, \
             plots, grids and report.md",
            self.results.len(),
            if self.cancelled {
                " (stopped by Ctrl-C)"
            } else {
                ""
            },
            self.extrapolated.len(),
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
    /// What to run (names of [`sweep::SWEEPS`]: one-at-a-time sweeps and the study's phases);
    /// `None`: the study's three phases.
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
    /// Also measure every ladder rung and adaptive point denoised before compression.
    pub denoise: bool,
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

/// Runs the study of `params` on `scene` into `out`: the ground truth, the one-at-a-time
/// sweeps named in `params.sweeps` that fit the budget, the phases of [`study`] (all of them
/// without `params.sweeps`), each point measured, then the CSV, plots, grids and `report.md`.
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
    let device = (params.compress, params.frame) != (Backend::Cpu, Backend::Cpu);
    let device = device
        .then(|| device_or_default(params.device.as_ref()))
        .transpose()?;
    let (truth, truth_line) = measure_truth(scene, params, out)?;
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
        denoise_scene: Arc::new(scene.clone()),
    };
    let mut runner = Runner {
        ctx: &ctx,
        budget: &budget,
        throughput: truth.paths_per_second(),
        model: CostModel::PRIOR,
        run: StudyRun::default(),
        bar: progress_bar(params.progress),
    };
    let mut dropped = run_sweeps(&mut runner, scene, params)?;
    run_phases(&mut runner, params)?;
    runner.bar.finish_and_clear();
    let run = runner.run;
    dropped.extend(run.skipped.iter().cloned());
    let info = OutputsInfo {
        truth_line,
        frame_backend,
        dropped: &dropped,
        cancelled: run.cancelled || cancel.load(Ordering::SeqCst),
        elapsed_seconds: budget.started.elapsed().as_secs_f64(),
        floor: truth.image_floor(scene),
    };
    let report_md = write_outputs(params, out, &run, &truth, &scene.name, &info)?;
    Ok(AccuracyReport {
        results: run.results,
        extrapolated: run.extrapolated,
        cancelled: info.cancelled,
        dropped,
        out: out.to_path_buf(),
        report_md,
    })
}

/// The one-at-a-time sweeps of `params.sweeps` (none without it), planned to fit the budget
/// and measured; returns the points planned out.
fn run_sweeps(
    runner: &mut Runner,
    scene: &Scene,
    params: &AccuracyParams,
) -> Result<Vec<(Setting, String)>> {
    let Some(names) = &params.sweeps else {
        return Ok(Vec::new());
    };
    let old: Vec<String> = names
        .iter()
        .filter(|n| !PHASES.iter().any(|p| p.0 == n.as_str()))
        .cloned()
        .collect();
    if old.is_empty() {
        return Ok(Vec::new());
    }
    let points = sweep_points(params.base, Some(&old));
    let SweepPlan { queue, dropped } =
        plan_sweep(scene, params, &points, runner.throughput, runner.budget)?;
    for point in queue {
        if runner.try_point(point, runner.budget.seconds)? == Outcome::Cancelled {
            break;
        }
    }
    Ok(dropped)
}

/// The phases of [`study`] that `params.sweeps` names (all without it), each to its deadline.
fn run_phases(runner: &mut Runner, params: &AccuracyParams) -> Result<()> {
    let phases = chosen_phases(params.sweeps.as_deref());
    let rungs = ladder_of(runner.ctx.scene, params.base, params.truth.spp, params.seed)?;
    for (i, &(phase, share)) in phases.iter().enumerate() {
        if runner.run.cancelled {
            break;
        }
        let now = runner.budget.elapsed();
        let shares_left: f64 = phases[i..].iter().map(|p| p.1).sum();
        let deadline = phase_deadline(now, runner.budget.seconds - now, share, shares_left);
        match phase {
            "ladder" => run_ladder(runner, &rungs, params.denoise, deadline)?,
            "adaptive" => run_adaptive(runner, &params.base, params.denoise, deadline)?,
            _ => run_k_eta(runner, &params.base, deadline)?,
        }
    }
    if phases.iter().any(|p| p.0 == "ladder") && !runner.run.cancelled {
        let whole = runner.budget.seconds;
        run_ladder(runner, &rungs, params.denoise, whole)?;
    }
    let measured = &runner.run.results;
    runner
        .run
        .skipped
        .retain(|(s, _)| !measured.iter().any(|r| r.setting == *s));
    Ok(())
}

/// The time budget of a run, from its start.
pub struct Budget {
    pub(crate) started: Instant,
    /// Seconds; infinite without a budget.
    pub(crate) seconds: f64,
}

impl Budget {
    /// Seconds since the start.
    pub(crate) fn elapsed(&self) -> f64 {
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
pub struct CostModel {
    pub(crate) seconds_per_unit: f64,
    pub(crate) fixed: f64,
}

impl CostModel {
    /// The prior: 2e-8 s per unit of m·n·(k + η), 1 s for the frame and the errors.
    pub(crate) const PRIOR: CostModel = CostModel {
        seconds_per_unit: 2e-8,
        fixed: 1.0,
    };

    /// The model fitted to `result`, a point of `plan` that took `point_seconds` in all.
    pub(crate) fn fitted(result: &PointResult, plan: &BakePlan, point_seconds: f64) -> CostModel {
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

/// The progress bar of the points measured (hidden without `progress`).
fn progress_bar(progress: bool) -> ProgressBar {
    let bar = if progress {
        ProgressBar::new_spinner()
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} {pos} points measured, {elapsed} · {msg}")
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
    floor: f64,
}

/// CSV, plots, grids, `report-context.txt` and `report.md`; returns the report's text.
fn write_outputs(
    params: &AccuracyParams,
    out: &Path,
    run: &StudyRun,
    truth: &Truth,
    scene: &str,
    info: &OutputsInfo,
) -> Result<String> {
    let results = &run.results;
    outputs::write_csv(&out.join("results.csv"), results, &run.extrapolated)?;
    let mut grids = Vec::new();
    if !results.is_empty() {
        for (knob, file) in [("k", "grid_k.png"), ("s", "grid_s.png")] {
            let order = write_grid(params, out.join(file), results, truth, knob)?;
            grids.push((file.to_string(), order));
        }
    }
    let ctx = report::ReportContext {
        scene: scene.to_string(),
        base: params.base,
        truth_line: info.truth_line.clone(),
        frame_backend: info.frame_backend.clone(),
        dropped: info
            .dropped
            .iter()
            .map(|(setting, why)| format!("{setting}: {why}"))
            .collect(),
        cancelled: info.cancelled,
        grids,
        elapsed_seconds: info.elapsed_seconds,
        budget_seconds: params.budget_seconds,
        floor: info.floor,
    };
    reread::write_context(&out.join(reread::CONTEXT_FILE), &ctx)?;
    report::write_report(out, results, &run.extrapolated, &ctx)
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
