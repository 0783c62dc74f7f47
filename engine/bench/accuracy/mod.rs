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
//! - `report.md`: which settings buy the most accuracy per second, computed from the rows.
//!
//! The ground truth ([`truth`]) is cached in the folder by scene hash and settings, bakes in
//! `bakes/` by their settings hash, so a second run re-measures compression and frames only.
//! `--budget-minutes` plans the sweep to fit: each point's cost is estimated from its plan's
//! path count and the path throughput the truth measured, compression from a cost model
//! fitted on the base point; points that do not fit are left out and listed. Ctrl-C stops
//! after the current point (or inside its bake) and writes everything for the points done.
#![forbid(unsafe_code)]

pub mod measure;
pub mod outputs;
pub mod sweep;
pub mod truth;

use crate::files::write_bytes_atomically;
use crate::gpu::Device;
use crate::trace::integrator::Integrator;
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use measure::{
    compress_units, measure_point, plan_for, plan_paths, CompressBackend, FrameBackend,
    PointContext, PointResult,
};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use sweep::{fit_budget, sweep_points, PointCost, Setting, SweepPoint, SWEEPS};
use truth::{ground_truth, TruthDesc};

/// `slfvk bench accuracy` arguments.
#[derive(Args, Clone, Debug)]
pub struct AccuracyArgs {
    /// glTF 2.0 scene; the built-in scene when absent.
    pub scene: Option<PathBuf>,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Plan the sweep to fit this many minutes (estimated; the base point always runs).
    #[arg(long)]
    pub budget_minutes: Option<f64>,
    /// Reference image size (also the size of the grids' tiles).
    #[arg(long, default_value_t = 160)]
    pub width: u32,
    #[arg(long, default_value_t = 120)]
    pub height: u32,
    /// Paths per pixel and per probe of the ground truth.
    #[arg(long, default_value_t = 256)]
    pub spp: u32,
    /// Probes of the ground truth.
    #[arg(long, default_value_t = 1024)]
    pub probes: u32,
    /// Sweeps to run (comma-separated among k, eta, precision, lookup, spp, s, xy, zw, k×eta);
    /// all when absent.
    #[arg(long, value_delimiter = ',')]
    pub sweeps: Option<Vec<String>>,
    /// Compression backend: cpu or gpu.
    #[arg(long, default_value = "cpu")]
    pub compress: String,
    /// Frame timing: auto (GPU raster when a Vulkan device opens, else CPU), gpu or cpu.
    #[arg(long, default_value = "auto")]
    pub frame: String,
    /// Size of the timed frame.
    #[arg(long, default_value_t = 320)]
    pub frame_width: u32,
    #[arg(long, default_value_t = 240)]
    pub frame_height: u32,
    /// Base setting overrides (the rest is the draft plan).
    #[arg(long)]
    pub base_xy: Option<u32>,
    #[arg(long)]
    pub base_zw: Option<String>,
    #[arg(long)]
    pub base_spp: Option<u32>,
    #[arg(long, default_value_t = crate::app::DEFAULT_SEED)]
    pub seed: u64,
    /// Draw no progress bar.
    #[arg(long)]
    pub quiet: bool,
}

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

/// The base setting of `args`.
fn base_setting(args: &AccuracyArgs) -> Result<Setting> {
    let mut base = Setting::draft();
    if let Some(xy) = args.base_xy {
        base.xy = xy;
    }
    if let Some(spp) = args.base_spp {
        base.spp = spp;
    }
    if let Some(zw) = &args.base_zw {
        let parsed = zw
            .split_once('x')
            .and_then(|(z, w)| Some((z.parse().ok()?, w.parse().ok()?)));
        let Some((z, w)) = parsed else {
            bail!("--base-zw {zw:?} is not ZxW (e.g. 16x8)");
        };
        base.z = z;
        base.w = w;
    }
    Ok(base)
}

/// `slfvk bench accuracy`.
pub fn accuracy_command(args: &AccuracyArgs, cancel: &AtomicBool) -> Result<AccuracyReport> {
    if let Some(minutes) = args.budget_minutes {
        if !(minutes > 0.0 && minutes.is_finite()) {
            bail!("--budget-minutes {minutes}: must be a positive number");
        }
    }
    for (flag, value) in [
        ("--width", args.width),
        ("--height", args.height),
        ("--spp", args.spp),
        ("--probes", args.probes),
        ("--frame-width", args.frame_width),
        ("--frame-height", args.frame_height),
    ] {
        if value == 0 {
            bail!("{flag} 0: must be at least 1");
        }
    }
    if let Some(sweeps) = &args.sweeps {
        if let Some(bad) = sweeps.iter().find(|s| !SWEEPS.contains(&s.as_str())) {
            bail!("--sweeps: {bad:?} is not one of {}", SWEEPS.join(", "));
        }
    }
    let scene = crate::app::load_scene(args.scene.as_deref())?;
    let device = || Device::open_default();
    let compress = match args.compress.as_str() {
        "cpu" => CompressBackend::Cpu,
        "gpu" => CompressBackend::Gpu(device().context("--compress gpu needs a Vulkan device")?),
        other => bail!("--compress {other:?} is not cpu or gpu"),
    };
    let frame = match args.frame.as_str() {
        "cpu" => FrameBackend::Cpu,
        "gpu" => FrameBackend::Gpu(device().context("--frame gpu needs a Vulkan device")?),
        "auto" => match device() {
            Ok(d) => FrameBackend::Gpu(d),
            Err(e) => {
                eprintln!("no Vulkan device ({e:#}): frames are timed on the CPU offline renderer");
                FrameBackend::Cpu
            }
        },
        other => bail!("--frame {other:?} is not auto, gpu or cpu"),
    };
    let params = AccuracyParams {
        base: base_setting(args)?,
        truth: TruthDesc {
            width: args.width,
            height: args.height,
            spp: args.spp,
            probes: args.probes,
            seed: args.seed,
            max_bounces: 16,
        },
        budget_seconds: args.budget_minutes.map(|m| m * 60.0),
        sweeps: args.sweeps.clone(),
        compress,
        frame,
        frame_size: [args.frame_width, args.frame_height],
        seed: args.seed,
        progress: !args.quiet,
    };
    run_accuracy(&scene, &params, &args.out, cancel)
}

/// Everything [`run_accuracy`] needs besides the scene.
#[derive(Clone)]
pub struct AccuracyParams {
    pub base: Setting,
    pub truth: TruthDesc,
    pub budget_seconds: Option<f64>,
    /// Sweeps to run (see [`SWEEPS`]); `None`: all.
    pub sweeps: Option<Vec<String>>,
    pub compress: CompressBackend,
    pub frame: FrameBackend,
    pub frame_size: [u32; 2],
    pub seed: u64,
    pub progress: bool,
}

/// The estimated costs of `points`: bakes from their path counts at `paths_per_second`,
/// compression at `seconds_per_unit` of [`compress_units`], plus `fixed` seconds each.
pub fn estimate_costs(
    scene: &crate::scene::Scene,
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

/// The prior of the compression cost model before the base point measures it: seconds per
/// unit of m·n·(k + η).
const PRIOR_SECONDS_PER_UNIT: f64 = 2e-8;
/// The prior of a point's frame and error evaluation, seconds.
const PRIOR_FIXED_SECONDS: f64 = 1.0;

/// Runs the sweep of `params` on `scene` into `out`.
pub fn run_accuracy(
    scene: &crate::scene::Scene,
    params: &AccuracyParams,
    out: &Path,
    cancel: &AtomicBool,
) -> Result<AccuracyReport> {
    let started = Instant::now();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let base_plan = plan_for(scene, &params.base, params.seed)?;
    let field_shapes: Vec<usize> = base_plan.shapes.iter().map(|p| p.shape).collect();
    let integrator = Integrator::with_max_bounces(scene, params.truth.max_bounces);
    if params.progress {
        eprintln!(
            "ground truth: {}×{} image and {} probes at {} paths each",
            params.truth.width, params.truth.height, params.truth.probes, params.truth.spp
        );
    }
    let truth = ground_truth(&integrator, &field_shapes, &params.truth, out)?;
    let throughput = truth.paths_per_second();
    let truth_line = format!(
        "{}×{} pixel-centre image ({} field pixels) and {} probes, {} paths each, {} ({:.1} s, {:.2} Mpaths/s)",
        params.truth.width,
        params.truth.height,
        truth.pixels.iter().filter(|p| p.is_some()).count(),
        params.truth.probes,
        params.truth.spp,
        if truth.cached { "from the cache" } else { "computed now" },
        truth.seconds,
        throughput * 1e-6
    );
    let points = sweep_points(params.base, params.sweeps.as_deref());
    let budget = params.budget_seconds.unwrap_or(f64::INFINITY);
    let spent = started.elapsed().as_secs_f64();
    let costs = estimate_costs(
        scene,
        &points,
        params.seed,
        throughput,
        PRIOR_SECONDS_PER_UNIT,
        PRIOR_FIXED_SECONDS,
    )?;
    let (keep, planned) = fit_budget(&costs, budget - spent);
    let mut dropped: Vec<(Setting, String)> = Vec::new();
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
    let bar = if params.progress {
        ProgressBar::new(queue.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} points, ETA {eta} · {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let ctx = PointContext {
        scene,
        truth: &truth,
        dir: out,
        seed: params.seed,
        compress: params.compress.clone(),
        frame: params.frame.clone(),
        frame_size: params.frame_size,
        cancel,
    };
    let mut results: Vec<PointResult> = Vec::new();
    let (mut seconds_per_unit, mut fixed) = (PRIOR_SECONDS_PER_UNIT, PRIOR_FIXED_SECONDS);
    let mut cancelled = false;
    for (index, point) in queue.iter().enumerate() {
        if cancel.load(Ordering::SeqCst) {
            cancelled = true;
            break;
        }
        let plan = plan_for(scene, &point.setting, params.seed)?;
        let baked = results
            .iter()
            .any(|r| r.setting.bake_key() == point.setting.bake_key());
        let bake_estimate = if baked {
            0.0
        } else {
            plan_paths(&plan) as f64 / throughput.max(1.0)
        };
        let estimate = bake_estimate + compress_units(&plan) * seconds_per_unit + fixed;
        let elapsed = started.elapsed().as_secs_f64();
        if index > 0 && elapsed + estimate > budget {
            dropped.push((
                point.setting,
                format!(
                    "skipped: estimated {estimate:.1} s with {:.1} s of the budget left",
                    budget - elapsed
                ),
            ));
            bar.inc(1);
            continue;
        }
        bar.set_message(format!("{} ({})", point.setting, point.sweep));
        let point_started = Instant::now();
        let Some(result) = measure_point(&ctx, point.sweep, &point.setting, index)? else {
            cancelled = true;
            break;
        };
        if index == 0 {
            let other = point_started.elapsed().as_secs_f64()
                - if result.bake_reused {
                    0.0
                } else {
                    result.bake_seconds
                };
            seconds_per_unit = result.compress_seconds / compress_units(&plan).max(1.0);
            fixed = (other - result.compress_seconds).max(0.0);
        }
        results.push(result);
        outputs::write_csv(&out.join("results.csv"), &results)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    cancelled |= cancel.load(Ordering::SeqCst);
    let report_md = write_outputs(
        scene,
        params,
        out,
        &results,
        &truth,
        OutputsInfo {
            truth_line,
            dropped: &dropped,
            cancelled,
            elapsed_seconds: started.elapsed().as_secs_f64(),
        },
    )?;
    Ok(AccuracyReport {
        results,
        dropped,
        cancelled,
        out: out.to_path_buf(),
        report_md,
    })
}

struct OutputsInfo<'a> {
    truth_line: String,
    dropped: &'a [(Setting, String)],
    cancelled: bool,
    elapsed_seconds: f64,
}

/// CSV, plots, grids and `report.md`; returns the report's text.
fn write_outputs(
    scene: &crate::scene::Scene,
    params: &AccuracyParams,
    out: &Path,
    results: &[PointResult],
    truth: &truth::Truth,
    info: OutputsInfo,
) -> Result<String> {
    outputs::write_csv(&out.join("results.csv"), results)?;
    let mut grids = Vec::new();
    if !results.is_empty() {
        outputs::write_plots(out, results, &params.base)?;
        let size = [params.truth.width, params.truth.height];
        for (knob, file) in [("k", "grid_k.png"), ("s", "grid_s.png")] {
            let mut tiles: Vec<&PointResult> =
                outputs::sweep_of(results, &params.base, knob).collect();
            tiles.sort_by_key(|r| {
                if knob == "k" {
                    r.setting.k
                } else {
                    r.setting.s
                }
            });
            let tiles: Vec<(String, &[glam::Vec3])> = tiles
                .iter()
                .map(|r| {
                    let label = if knob == "k" {
                        format!("k = {}", r.setting.k)
                    } else {
                        format!("s = {}", r.setting.s)
                    };
                    (label, r.image.as_slice())
                })
                .collect();
            let order = outputs::write_grid(&out.join(file), size, &tiles, &truth.image)?;
            grids.push((file.to_string(), order));
        }
    }
    let md = outputs::report_markdown(
        results,
        &outputs::ReportContext {
            scene: &scene.name,
            base: &params.base,
            truth_line: info.truth_line,
            frame_backend: params.frame.name(),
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
