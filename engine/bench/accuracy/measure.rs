//! One point of the sweep, measured: its bake (reused across points of the same bake
//! settings), its compression into a `.slf`, one frame, its memory and its errors against the
//! ground truth.
//!
//! The image and the probes are answered by a lookup in the maps read back from the `.slf`
//! (so f16 storage is seen as stored), with the point's [`Lookup`]; the frame is timed in a
//! real renderer: the raster renderer when a Vulkan device is open (which always
//! interpolates), else the CPU offline renderer (light field plus path-traced fallbacks).
#![forbid(unsafe_code)]

use super::sweep::{Lookup, Setting};
use super::truth::{FieldQuery, Truth};
use crate::bake::denoise::DenoiseParams;
use crate::bake::plan::{plan, BakePlan, Quality};
use crate::bake::run::{bake, raw_header, BakeOptions};
use crate::bench::fps::{fps_benchmark, FpsParams};
use crate::gpu::Device;
use crate::math::{psnr, relative_rmse};
use crate::pipeline::{
    compress_file, device_or_default, Backend, CompressOptions, Denoise, TermsOverride,
};
use crate::render::image_file::tone_map;
use crate::render::offline::{render_offline, FieldFormat, LightField, OfflineParams};
use crate::render::raster::GpuScene;
use crate::scene::Scene;
use crate::slf::compressed::{CompressedShapeInfo, Precision, SlfReader};
use crate::slf::lookup::{interpolate, CompressedTable, RadianceTable};
use crate::slf::raw::RawReader;
use crate::slf::settings::SettingsOverrides;
use crate::slf::Compressed;
use anyhow::{bail, Context, Result};
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// The words for where a frame is timed: the CPU offline renderer, or the raster renderer on
/// `device` (the `frame_backend` column).
pub fn frame_backend_name(frame: Backend, device: Option<&Arc<Device>>) -> String {
    match (frame, device) {
        (Backend::Gpu, Some(d)) => format!("gpu raster ({})", d.adapter().name),
        (Backend::Gpu, None) => "gpu raster".into(),
        (Backend::Cpu, _) => "cpu offline".into(),
    }
}

/// What every point shares.
pub struct PointContext<'a> {
    pub scene: &'a Scene,
    pub truth: &'a Truth,
    /// The output folder (bakes go to `bakes/`, compressed files to `slf/`).
    pub dir: &'a Path,
    pub seed: u64,
    /// Where compression runs.
    pub compress: Backend,
    /// Where the timed frame is rendered: the CPU offline renderer or the raster renderer.
    pub frame: Backend,
    /// The device of the GPU backends (`Some` whenever either is [`Backend::Gpu`]).
    pub device: Option<Arc<Device>>,
    /// Size of the timed frame.
    pub frame_size: [u32; 2],
    pub cancel: &'a AtomicBool,
    /// The scene the denoiser is guided by (`scene`, shared with the compression options).
    pub denoise_scene: Arc<Scene>,
}

/// The figures of one point (the CSV row; see the module docs of `accuracy`).
#[derive(Clone, Debug)]
pub struct PointResult {
    pub sweep: &'static str,
    pub setting: Setting,
    /// Paths the bake traces, and its seconds (measured when it ran, also when reused).
    pub bake_paths: u64,
    pub bake_seconds: f64,
    pub bake_reused: bool,
    pub compress_seconds: f64,
    pub frame_ms: f64,
    pub frame_backend: String,
    /// Seed Eq. 2.5 memory of every shape at the point's precision.
    pub memory_bytes: u64,
    /// Reconstruction error of the glossy shapes' matrices against their bake.
    pub matrix_rel_rmse: f64,
    pub image_rel_rmse: f64,
    pub image_psnr_db: f64,
    pub probe_rel_rmse: f64,
    pub probe_psnr_db: f64,
    /// A rung of the ladder predicted by the power law, not measured: its bake seconds come
    /// from its path count, its image error from the fit; the other figures are NaN.
    pub extrapolated: bool,
    /// The light-field image (field pixels looked up, the rest copied from the truth).
    pub image: Vec<Vec3>,
}

impl PointResult {
    /// Bake plus compression plus one frame, in seconds: the time the point costs (an
    /// extrapolated rung has no frame time: bake and compression).
    pub fn total_seconds(&self) -> f64 {
        let frame = if self.frame_ms.is_finite() {
            self.frame_ms * 1e-3
        } else {
            0.0
        };
        self.bake_seconds + self.compress_seconds + frame
    }
}

/// The bake plan of `setting`: the draft plan with X×Y on every shape, the planner's diffuse
/// samples times `diffuse_scale` on the view-independent ones, the other knobs on the
/// view-dependent ones, and adaptive sampling to `adaptive_pct` when it is not 0.
pub fn plan_for(scene: &Scene, setting: &Setting, seed: u64) -> Result<BakePlan> {
    let overrides = SettingsOverrides {
        x: Some(setting.xy),
        y: Some(setting.xy),
        ..SettingsOverrides::default()
    };
    let mut plan = plan(scene, Quality::Draft, &overrides, seed)?;
    let glossy = SettingsOverrides {
        z: Some(setting.z),
        w: Some(setting.w),
        s: Some(setting.s),
        spp: Some(setting.spp),
        k: Some(setting.k),
        clusters: Some(setting.clusters),
        ..SettingsOverrides::default()
    };
    for p in plan.shapes.iter_mut() {
        if p.view_dependent {
            p.settings.apply(&glossy);
        } else {
            p.settings.sampling.spp *= setting.diffuse_scale.max(1);
        }
    }
    let percent = (setting.adaptive_pct > 0).then_some(setting.adaptive_pct as f32);
    plan.with_target_error(scene, percent)
}

/// The fewest paths an adaptive bake of `plan` can trace: every cell's minimum batches, each
/// of whole estimates of at least the batch's paths ([`crate::bake::adaptive`]); the fixed
/// path count ([`plan_paths`]) without adaptive sampling.
pub fn plan_min_paths(plan: &BakePlan) -> u64 {
    let Some(adaptive) = plan.adaptive else {
        return plan_paths(plan);
    };
    plan.shapes
        .iter()
        .map(|p| {
            let sampling = p.settings.sampling;
            let estimate = u64::from(sampling.s * sampling.s * sampling.spp).max(1);
            let per_batch = crate::bake::adaptive::estimates_per_batch(&adaptive, estimate);
            p.settings.grid.rows()
                * p.settings.grid.columns()
                * u64::from(adaptive.min_batches)
                * u64::from(per_batch)
                * estimate
        })
        .sum()
}

/// Paths a bake of `plan` traces (below-surface directions counted too: an upper bound).
pub fn plan_paths(plan: &BakePlan) -> u64 {
    plan.shapes
        .iter()
        .map(|p| {
            let sampling = p.settings.sampling;
            p.settings.grid.rows()
                * p.settings.grid.columns()
                * u64::from(sampling.s * sampling.s * sampling.spp)
        })
        .sum()
}

/// The size of the compression work of `plan`: Σ m·n·(k + η), the unit of its cost model.
pub fn compress_units(plan: &BakePlan) -> f64 {
    plan.shapes
        .iter()
        .map(|p| {
            let (grid, compression) = (p.settings.grid, p.settings.compression);
            (grid.rows() as f64)
                * (grid.columns() as f64)
                * f64::from(compression.k + compression.clusters)
        })
        .sum()
}

/// A bake of a point: the file, its seconds and paths (when it ran), whether it was found.
struct Baked {
    raw: PathBuf,
    seconds: f64,
    paths: u64,
    reused: bool,
}

/// The raw bake of `plan`, baked now or found complete in `dir/bakes` (its seconds and paths
/// recorded beside it in `.seconds`).
fn bake_once(ctx: &PointContext, plan: &BakePlan) -> Result<Option<Baked>> {
    let key = raw_header(ctx.scene, plan).settings_hash;
    let bakes = ctx.dir.join("bakes");
    std::fs::create_dir_all(&bakes).with_context(|| format!("creating {}", bakes.display()))?;
    let raw = bakes.join(format!("bake-{key:016x}.slfraw"));
    let seconds_file = raw.with_extension("seconds");
    let recorded = std::fs::read_to_string(&seconds_file).ok().and_then(|t| {
        let mut words = t.split_whitespace();
        let seconds = words.next()?.parse::<f64>().ok()?;
        let paths = words.next().and_then(|w| w.parse::<u64>().ok());
        Some((seconds, paths.unwrap_or_else(|| plan_paths(plan))))
    });
    if let (Some((seconds, paths)), Ok(reader)) = (recorded, RawReader::open(&raw)) {
        if reader.header().settings_hash == key {
            return Ok(Some(Baked {
                raw,
                seconds,
                paths,
                reused: true,
            }));
        }
    }
    let options = BakeOptions {
        output: raw.clone(),
        fresh: recorded.is_none(),
        progress: false,
        shard: None,
    };
    let report = bake(ctx.scene, plan, &options, ctx.cancel)?;
    if report.cancelled {
        return Ok(None);
    }
    let seconds = report.elapsed.as_secs_f64();
    let paths = report.paths;
    let record = format!("{seconds} {paths}\n");
    crate::files::write_bytes_atomically(&seconds_file, record.as_bytes())?;
    Ok(Some(Baked {
        raw,
        seconds,
        paths,
        reused: false,
    }))
}

/// Compresses every shape of `raw` into `slf` with the k and η of `plan` (the setting's on
/// the glossy shapes) at the setting's precision, denoised first when the setting says so
/// (the filter's default settings, as `compress --denoise on`); returns the compression
/// seconds (the backend's stage times summed, filtering included), `None` when cancelled. The errors are measured by the
/// point itself, against the ground truth, so the file's own error figures are left out.
fn compress_into(
    ctx: &PointContext,
    plan: &BakePlan,
    setting: &Setting,
    raw: &Path,
    slf: &Path,
) -> Result<Option<f64>> {
    let overrides = plan
        .shapes
        .iter()
        .map(|p| TermsOverride {
            shape: Some(p.name.clone()),
            terms: Some(p.settings.compression.k),
            clusters: Some(p.settings.compression.clusters),
        })
        .collect();
    let options = CompressOptions {
        device: ctx.device.clone(),
        precision: precision(setting),
        seed: ctx.seed,
        overrides,
        error_figures: false,
        denoise: setting.denoise.then(|| Denoise {
            scene: ctx.denoise_scene.clone(),
            params: DenoiseParams::default(),
        }),
        scene: Some(ctx.denoise_scene.clone()),
        ..CompressOptions::new(ctx.compress)
    };
    let report = compress_file(raw, slf, &options, ctx.cancel);
    if report.is_err() && ctx.cancel.load(Ordering::SeqCst) {
        return Ok(None);
    }
    let report = report.with_context(|| format!("compressing for {setting}"))?;
    Ok(Some(report.shape_seconds().iter().sum()))
}

fn precision(setting: &Setting) -> Precision {
    if setting.f16 {
        Precision::F16
    } else {
        Precision::F32
    }
}

/// The maps of every scene shape the file holds (by name), as stored.
pub fn load_maps(
    scene: &Scene,
    slf: &Path,
) -> Result<Vec<Option<(CompressedShapeInfo, Compressed)>>> {
    let reader = SlfReader::open(slf)?;
    scene
        .shapes
        .iter()
        .map(|shape| match reader.find(&shape.name) {
            Some(i) => {
                let s = reader.read_shape(i)?;
                Ok(Some((s.info, s.data)))
            }
            None => Ok(None),
        })
        .collect()
}

/// The truth's image with its field pixels answered by `maps` with `lookup` (the other pixels
/// copied from the truth).
pub fn field_image(
    maps: &[Option<(CompressedShapeInfo, Compressed)>],
    truth: &Truth,
    lookup: Lookup,
) -> Vec<Vec3> {
    truth
        .pixels
        .par_iter()
        .zip(&truth.image)
        .map(|(q, t)| q.as_ref().map_or(*t, |q| answer(maps, q, lookup)))
        .collect()
}

/// The light field's answer to `query` with `lookup`.
fn answer(
    maps: &[Option<(CompressedShapeInfo, Compressed)>],
    q: &FieldQuery,
    lookup: Lookup,
) -> Vec3 {
    let Some((info, data)) = &maps[q.shape] else {
        return Vec3::ZERO;
    };
    let table = CompressedTable {
        settings: info.settings,
        data,
        terms: data.terms,
    };
    match lookup {
        Lookup::Interpolated => interpolate(&table, q.uv, q.wo, q.normal),
        Lookup::Nearest => nearest(&table, q.uv, q.wo, q.normal),
    }
}

/// The value of the texel nearest to `uv` in the direction cell nearest to `dir` (placed on
/// the map by `normal`).
pub fn nearest<T: RadianceTable + ?Sized>(table: &T, uv: Vec2, dir: Vec3, normal: Vec3) -> Vec3 {
    let (x, y) = table.spatial();
    let uv = uv.clamp(Vec2::ZERO, Vec2::ONE);
    let px = ((uv.x * x as f32) as u32).min(x - 1);
    let py = ((uv.y * y as f32) as u32).min(y - 1);
    let grid = table.grid();
    let column = if grid.len() == 1 {
        0
    } else {
        let (cu, cv) = grid.cell_coords(dir, normal);
        let (u, v) = grid.cell(cu.floor() as i64, cv.floor() as i64);
        grid.column(u, v)
    };
    table.value((py * x + px) as usize, column)
}

/// Measures one point (`None`: cancelled during its bake or its compression).
pub fn measure_point(
    ctx: &PointContext,
    sweep: &'static str,
    setting: &Setting,
    index: usize,
) -> Result<Option<PointResult>> {
    let plan = plan_for(ctx.scene, setting, ctx.seed)?;
    let Some(baked) = bake_once(ctx, &plan)? else {
        return Ok(None);
    };
    let raw = baked.raw;
    let slf_dir = ctx.dir.join("slf");
    std::fs::create_dir_all(&slf_dir).with_context(|| format!("creating {}", slf_dir.display()))?;
    let slf = slf_dir.join(format!("point-{index:03}.slf"));
    let Some(compress_seconds) = compress_into(ctx, &plan, setting, &raw, &slf)? else {
        return Ok(None);
    };
    let maps = load_maps(ctx.scene, &slf)?;
    let truth = ctx.truth;
    let image = field_image(&maps, truth, setting.lookup);
    let probes: Vec<Vec3> = truth
        .probes
        .par_iter()
        .map(|q| answer(&maps, q, setting.lookup))
        .collect();
    let memory_bytes = maps
        .iter()
        .flatten()
        .map(|(_, d)| d.memory_bytes(setting.bytes_per_value()) as u64)
        .sum();
    let measured = truth.measured(ctx.scene);
    let keep = |v: &[Vec3]| -> Vec<Vec3> {
        (v.iter().zip(&measured))
            .filter(|(_, &m)| m)
            .map(|(c, _)| *c)
            .collect()
    };
    let (image_rel_rmse, image_psnr_db) = errors(&keep(&image), &keep(&truth.image));
    let (probe_rel_rmse, probe_psnr_db) = errors(&probes, &truth.probe_radiance);
    Ok(Some(PointResult {
        sweep,
        setting: *setting,
        bake_paths: baked.paths,
        bake_seconds: baked.seconds,
        bake_reused: baked.reused,
        compress_seconds,
        frame_ms: frame_ms(ctx, &slf, setting)?,
        frame_backend: frame_backend_name(ctx.frame, ctx.device.as_ref()),
        memory_bytes,
        matrix_rel_rmse: matrix_error(&plan, &raw, &maps, ctx.scene)?,
        image_rel_rmse,
        image_psnr_db,
        probe_rel_rmse,
        probe_psnr_db,
        extrapolated: false,
        image,
    }))
}

/// Relative RMSE of the linear radiance, and PSNR (dB) of the tone-mapped sRGB values in
/// [0, 1] (exposure 0): what a person sees.
pub fn errors(result: &[Vec3], truth: &[Vec3]) -> (f64, f64) {
    let flat = |v: &[Vec3]| -> Vec<f32> { v.iter().flat_map(|c| c.to_array()).collect() };
    let shown = |v: &[Vec3]| -> Vec<f32> {
        v.iter()
            .flat_map(|c| tone_map(*c, 0.0).map(|b| f32::from(b) / 255.0))
            .collect()
    };
    (
        relative_rmse(&flat(result), &flat(truth)),
        psnr(&shown(result), &shown(truth), 1.0),
    )
}

/// √(Σ(F − F̃)² / ΣF²) over the view-dependent shapes (every shape when none is).
fn matrix_error(
    plan: &BakePlan,
    raw: &Path,
    maps: &[Option<(CompressedShapeInfo, Compressed)>],
    scene: &Scene,
) -> Result<f64> {
    let reader = RawReader::open(raw)?;
    let any_glossy = plan.shapes.iter().any(|p| p.view_dependent);
    let (mut error, mut energy) = (0.0f64, 0.0f64);
    for (index, p) in plan.shapes.iter().enumerate() {
        if any_glossy && !p.view_dependent {
            continue;
        }
        let Some((_, data)) = &maps[p.shape] else {
            bail!(
                "shape {:?} is missing from its compressed file",
                scene.shapes[p.shape].name
            );
        };
        let f = reader.read_shape(index)?;
        let (e, n) = (0..data.rows)
            .into_par_iter()
            .map(|r| {
                let (mut e, mut n) = (0.0f64, 0.0f64);
                for c in 0..data.columns {
                    let rec = data.reconstruct(r, c, data.terms);
                    for ch in 0..3 {
                        let v = f64::from(f[(r * data.columns + c) * 3 + ch]);
                        e += (v - f64::from(rec[ch])).powi(2);
                        n += v * v;
                    }
                }
                (e, n)
            })
            .reduce(|| (0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1));
        error += e;
        energy += n;
    }
    Ok(if energy > 0.0 {
        (error / energy).sqrt()
    } else {
        0.0
    })
}

/// Milliseconds of one frame of the point's `.slf` (the mean of 3 after a warm-up frame on
/// the GPU, one frame on the CPU).
fn frame_ms(ctx: &PointContext, slf: &Path, setting: &Setting) -> Result<f64> {
    let [width, height] = ctx.frame_size;
    match ctx.frame {
        Backend::Gpu => {
            let device = device_or_default(ctx.device.as_ref())?;
            let reader = SlfReader::open(slf)?;
            let gpu_scene = GpuScene::upload(&device, ctx.scene, &reader)?;
            let camera = ctx.scene.camera_or_default(None)?;
            let params = FpsParams::latency(width, height, 3, 1, vec![setting.k]);
            let report = fps_benchmark(&device, ctx.scene, &gpu_scene, &camera, &params)?;
            Ok(report.rows.first().map_or(f64::NAN, |r| r.mean_ms))
        }
        Backend::Cpu => {
            let field = LightField::open(slf, FieldFormat::Compressed, ctx.scene, false)?;
            let params = OfflineParams {
                width,
                height,
                spp: 1,
                camera: None,
                seed: ctx.seed,
                terms: None,
                max_bounces: crate::trace::integrator::SAFETY_MAX_BOUNCES,
                jitter: false,
            };
            let started = Instant::now();
            render_offline(ctx.scene, &field, &params)?;
            Ok(started.elapsed().as_secs_f64() * 1e3)
        }
    }
}
