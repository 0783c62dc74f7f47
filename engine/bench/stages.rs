//! `slfvk bench stages`: the seed's Table 3.2 for this build. Per shape of a scene's plan: the
//! bake time, and the compression time on the CPU reference and on the Vulkan backend (when a
//! device opens); per scene (our renderers draw a frame, not a shape): the CPU offline render
//! of one frame from the light field, the raster renderer's FPS and the path-traced reference
//! render time. Printed as a table; `--csv` writes one row per shape (scene columns repeated),
//! `--json` the same figures structured. Everything is baked afresh into `--dir` (default a
//! folder under the system temp dir named by the scene and plan hashes).
#![forbid(unsafe_code)]

use crate::bake::plan::{plan, BakePlan, Quality};
use crate::bake::run::{bake, BakeOptions, BakeReport};
use crate::bench::fps::{fps_benchmark, FpsParams};
use crate::files::write_bytes_atomically;
use crate::gpu::Device;
use crate::pipeline::{compress_file, Backend, CompressOptions, SlfKey, DEFAULT_SEED};
use crate::render::offline::{render_offline, FieldFormat, LightField, OfflineParams};
use crate::render::raster::GpuScene;
use crate::render::reference::{render_reference_until, ReferenceParams};
use crate::scene::Scene;
use crate::slf::compressed::SlfReader;
use crate::slf::settings::SettingsOverrides;
use anyhow::{bail, Context, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

/// What `slfvk bench stages` measures.
#[derive(Clone, Debug)]
pub struct StagesParams {
    /// The plan's quality preset.
    pub quality: Quality,
    /// Frame size of the three renders, pixels.
    pub width: u32,
    pub height: u32,
    /// Paths per pixel of the reference render.
    pub spp: u32,
    /// Measured raster frames (after 2 unmeasured ones).
    pub frames: u32,
    /// Working folder of the bake and the compressed files; `None`: a folder under the system
    /// temp dir named by the scene and plan hashes.
    pub dir: Option<PathBuf>,
    /// Also write the figures as CSV (one row per shape) and as JSON to these files.
    pub csv: Option<PathBuf>,
    pub json: Option<PathBuf>,
}

/// One shape's row.
#[derive(Clone, Debug)]
pub struct ShapeStages {
    pub name: String,
    pub grid: String,
    pub bake_s: f64,
    pub compress_cpu_s: f64,
    pub compress_gpu_s: Option<f64>,
}

/// The whole table.
#[derive(Clone, Debug)]
pub struct StagesReport {
    pub scene: String,
    pub device: Option<String>,
    pub shapes: Vec<ShapeStages>,
    pub cpu_render_ms: f64,
    pub gpu_fps: Option<f64>,
    pub reference_s: f64,
    pub size: [u32; 2],
    pub reference_spp: u32,
}

impl std::fmt::Display for StagesReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "stages of {} (seed Table 3.2), GPU: {}",
            self.scene,
            self.device.as_deref().unwrap_or("none")
        )?;
        writeln!(
            f,
            "{:<34} {:>22} {:>8} {:>13} {:>13}",
            "shape", "X×Y Z×W s k η", "bake s", "compress cpu", "compress gpu"
        )?;
        for s in &self.shapes {
            writeln!(
                f,
                "{:<34} {:>22} {:>8.2} {:>13.3} {:>13}",
                s.name,
                s.grid,
                s.bake_s,
                s.compress_cpu_s,
                s.compress_gpu_s.map_or("-".into(), |t| format!("{t:.3}"))
            )?;
        }
        writeln!(
            f,
            "frame {}×{}: CPU offline render {:.1} ms, GPU raster {}, reference ({} spp) {:.2} s",
            self.size[0],
            self.size[1],
            self.cpu_render_ms,
            self.gpu_fps.map_or("-".into(), |v| format!("{v:.1} FPS")),
            self.reference_spp,
            self.reference_s
        )
    }
}

impl StagesReport {
    /// One CSV row per shape, the scene's render figures repeated on each.
    pub fn to_csv(&self) -> String {
        let mut out = String::from(
            "shape,grid,bake_s,compress_cpu_s,compress_gpu_s,cpu_render_ms,gpu_fps,reference_s\n",
        );
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.4}"));
        for s in &self.shapes {
            let _ = writeln!(
                out,
                "{},{},{:.4},{:.4},{},{:.3},{},{:.4}",
                s.name.replace(',', ";"),
                s.grid,
                s.bake_s,
                s.compress_cpu_s,
                opt(s.compress_gpu_s),
                self.cpu_render_ms,
                opt(self.gpu_fps),
                self.reference_s
            );
        }
        out
    }

    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "scene": self.scene,
            "device": self.device,
            "width": self.size[0],
            "height": self.size[1],
            "cpu_render_ms": self.cpu_render_ms,
            "gpu_fps": self.gpu_fps,
            "reference_s": self.reference_s,
            "reference_spp": self.reference_spp,
            "shapes": self.shapes.iter().map(|s| serde_json::json!({
                "name": s.name,
                "grid": s.grid,
                "bake_s": s.bake_s,
                "compress_cpu_s": s.compress_cpu_s,
                "compress_gpu_s": s.compress_gpu_s,
            })).collect::<Vec<_>>(),
        })
    }
}

/// The table of `scene` at `params` (module docs). Everything is baked and compressed afresh
/// into the working folder; the bake stops on `cancel` (an error then).
pub fn stages_benchmark(
    scene: &Scene,
    params: &StagesParams,
    cancel: &AtomicBool,
) -> Result<StagesReport> {
    let plan = plan(
        scene,
        params.quality,
        &SettingsOverrides::default(),
        DEFAULT_SEED,
    )?;
    let dir = work_dir(scene, &plan, params)?;
    let raw = dir.join("stages.slfraw");
    let baked = bake_fresh(scene, &plan, &raw, cancel)?;
    let cpu_slf = dir.join("stages-cpu.slf");
    let shared = Arc::new(scene.clone());
    let cpu_seconds = compress_seconds(&raw, &cpu_slf, &shared, Backend::Cpu, None, cancel)?;
    let device = match Device::open_default() {
        Ok(d) => Some(d),
        Err(e) => {
            eprintln!("no Vulkan device ({e:#}): GPU columns left empty");
            None
        }
    };
    let gpu_seconds = match &device {
        Some(device) => {
            let gpu_slf = dir.join("stages-gpu.slf");
            let seconds =
                compress_seconds(&raw, &gpu_slf, &shared, Backend::Gpu, Some(device), cancel)?;
            Some(seconds)
        }
        None => None,
    };
    let shapes = shape_rows(&plan, &baked, &cpu_seconds, gpu_seconds.as_deref());
    let cpu_render_ms = cpu_frame_ms(scene, &plan, &cpu_slf, params)?;
    let gpu_fps = match &device {
        Some(device) => gpu_fps(device, scene, &plan, &cpu_slf, params)?,
        None => None,
    };
    let report = StagesReport {
        scene: scene.name.clone(),
        device: device.as_ref().map(|d| d.adapter().name.clone()),
        shapes,
        cpu_render_ms,
        gpu_fps,
        reference_s: reference_seconds(scene, &plan, params, cancel)?,
        size: [params.width, params.height],
        reference_spp: params.spp,
    };
    write_files(&report, params)?;
    Ok(report)
}

/// The working folder (created): the one asked for, else one named by the plan's key.
fn work_dir(scene: &Scene, plan: &BakePlan, params: &StagesParams) -> Result<PathBuf> {
    let key = SlfKey::new(scene, plan);
    let dir = params.dir.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!(
            "slfvk-stages-{:016x}-{:016x}",
            key.scene_hash, key.settings_hash
        ))
    });
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

/// A fresh bake of `plan` into `raw`, with progress bars; an error when cancelled.
fn bake_fresh(
    scene: &Scene,
    plan: &BakePlan,
    raw: &Path,
    cancel: &AtomicBool,
) -> Result<BakeReport> {
    let options = BakeOptions {
        output: raw.to_path_buf(),
        fresh: true,
        progress: true,
        shard: None,
    };
    let baked = bake(scene, plan, &options, cancel)?;
    if baked.cancelled {
        bail!("interrupted during the bake");
    }
    Ok(baked)
}

/// Compresses `raw` into `slf` on `backend` (with the plan's settings); per-shape seconds.
fn compress_seconds(
    raw: &Path,
    slf: &Path,
    scene: &Arc<Scene>,
    backend: Backend,
    device: Option<&Arc<Device>>,
    cancel: &AtomicBool,
) -> Result<Vec<f64>> {
    let options = CompressOptions {
        device: device.cloned(),
        ..CompressOptions::new(backend).with_scene(scene.clone())
    };
    Ok(compress_file(raw, slf, &options, cancel)?.shape_seconds())
}

/// One row per planned shape: its grid, bake seconds and compression seconds per backend.
fn shape_rows(
    plan: &BakePlan,
    baked: &BakeReport,
    cpu_seconds: &[f64],
    gpu_seconds: Option<&[f64]>,
) -> Vec<ShapeStages> {
    plan.shapes
        .iter()
        .enumerate()
        .map(|(i, p)| ShapeStages {
            name: p.name.clone(),
            grid: format!(
                "{}² {}×{} {} {} {}",
                p.settings.grid.x,
                p.settings.grid.z,
                p.settings.grid.w,
                p.settings.sampling.s,
                p.settings.compression.k,
                p.settings.compression.clusters
            ),
            bake_s: baked.shape_seconds.get(i).map_or(f64::NAN, |s| s.1),
            compress_cpu_s: cpu_seconds.get(i).copied().unwrap_or(f64::NAN),
            compress_gpu_s: gpu_seconds.and_then(|g| g.get(i).copied()),
        })
        .collect()
}

/// Milliseconds of one CPU offline frame (one primary ray per pixel) from the `.slf`.
fn cpu_frame_ms(scene: &Scene, plan: &BakePlan, slf: &Path, params: &StagesParams) -> Result<f64> {
    let field = LightField::open(slf, FieldFormat::Compressed, scene, false)?;
    let started = Instant::now();
    render_offline(
        scene,
        &field,
        &OfflineParams {
            width: params.width,
            height: params.height,
            spp: 1,
            camera: None,
            seed: DEFAULT_SEED,
            terms: None,
            max_bounces: plan.max_bounces,
            jitter: false,
        },
    )?;
    Ok(started.elapsed().as_secs_f64() * 1e3)
}

/// The raster renderer's frames per second on `device` at the plan's largest k.
fn gpu_fps(
    device: &Arc<Device>,
    scene: &Scene,
    plan: &BakePlan,
    slf: &Path,
    params: &StagesParams,
) -> Result<Option<f64>> {
    let gpu_scene = GpuScene::upload(device, scene, &SlfReader::open(slf)?)?;
    let camera = scene.camera_or_default(None)?;
    let max_k = plan
        .shapes
        .iter()
        .map(|p| p.settings.compression.k)
        .max()
        .unwrap_or(1);
    let fps = FpsParams::latency(
        params.width,
        params.height,
        params.frames.max(1),
        2,
        vec![max_k],
    );
    let report = fps_benchmark(device, scene, &gpu_scene, &camera, &fps)?;
    Ok(report.rows.first().map(|r| 1e3 / r.mean_ms))
}

/// Seconds of the path-traced reference render.
fn reference_seconds(
    scene: &Scene,
    plan: &BakePlan,
    params: &StagesParams,
    cancel: &AtomicBool,
) -> Result<f64> {
    let started = Instant::now();
    render_reference_until(
        scene,
        &ReferenceParams {
            width: params.width,
            height: params.height,
            spp: params.spp,
            camera: None,
            seed: DEFAULT_SEED,
            max_bounces: plan.max_bounces,
        },
        cancel,
    )?;
    Ok(started.elapsed().as_secs_f64())
}

/// The `--csv` and `--json` files, when asked for.
fn write_files(report: &StagesReport, params: &StagesParams) -> Result<()> {
    if let Some(path) = &params.csv {
        write_bytes_atomically(path, report.to_csv().as_bytes())?;
    }
    if let Some(path) = &params.json {
        let text = serde_json::to_string_pretty(&report.to_json())?;
        write_bytes_atomically(path, text.as_bytes())?;
    }
    Ok(())
}
