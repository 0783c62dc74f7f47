//! `slfvk bench stages`: the seed's Table 3.2 for this build. Per shape of a scene's plan: the
//! bake time, and the compression time on the CPU reference and on the Vulkan backend (when a
//! device opens); per scene (our renderers draw a frame, not a shape): the CPU offline render
//! of one frame from the light field, the raster renderer's FPS and the path-traced reference
//! render time. Printed as a table; `--csv` writes one row per shape (scene columns repeated),
//! `--json` the same figures structured. Everything is baked afresh into `--dir` (default a
//! folder under the system temp dir named by the scene and plan hashes).
#![forbid(unsafe_code)]

use crate::app::{compress_command, load_scene, CompressArgs, SlfKey, DEFAULT_SEED};
use crate::bake::plan::{plan, Quality};
use crate::bake::run::{bake, BakeOptions};
use crate::bench::fps::{fps_benchmark, FpsParams};
use crate::files::write_bytes_atomically;
use crate::gpu::Device;
use crate::render::offline::{render_offline, FieldFormat, LightField, OfflineParams};
use crate::render::raster::GpuScene;
use crate::render::reference::{render_reference_until, ReferenceParams};
use crate::slf::compressed::SlfReader;
use crate::slf::settings::SettingsOverrides;
use anyhow::{bail, Context, Result};
use clap::Args;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// `slfvk bench stages` arguments.
#[derive(Args, Clone, Debug)]
pub struct StagesArgs {
    /// glTF 2.0 scene; the built-in scene when absent.
    pub scene: Option<PathBuf>,
    /// Plan quality: draft | preview | final | paper.
    #[arg(long, default_value = "draft")]
    pub quality: String,
    /// Frame size of the three renders.
    #[arg(long, default_value_t = 320)]
    pub width: u32,
    #[arg(long, default_value_t = 240)]
    pub height: u32,
    /// Paths per pixel of the reference render.
    #[arg(long, default_value_t = 16)]
    pub spp: u32,
    /// Measured raster frames.
    #[arg(long, default_value_t = 10)]
    pub frames: u32,
    /// Working folder of the bake and the compressed files.
    #[arg(long)]
    pub dir: Option<PathBuf>,
    #[arg(long)]
    pub csv: Option<PathBuf>,
    #[arg(long)]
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

/// Per-shape compression seconds (stage times summed) of the `.slf` at `path`.
fn compress_seconds(path: &Path) -> Result<Vec<f64>> {
    let reader = SlfReader::open(path)?;
    Ok(reader
        .shapes()
        .iter()
        .map(|(_, f)| f.stage_seconds.iter().map(|(_, t)| t).sum())
        .collect())
}

/// `slfvk bench stages`.
pub fn stages_command(args: &StagesArgs, cancel: &AtomicBool) -> Result<StagesReport> {
    // Checked before the bake, which would otherwise run first and take minutes.
    for (flag, value) in [
        ("--width", args.width),
        ("--height", args.height),
        ("--spp", args.spp),
        ("--frames", args.frames),
    ] {
        if value == 0 {
            bail!("{flag} 0: must be at least 1");
        }
    }
    let scene = load_scene(args.scene.as_deref())?;
    let quality = Quality::parse(&args.quality)?;
    let plan = plan(&scene, quality, &SettingsOverrides::default(), DEFAULT_SEED)?;
    let key = SlfKey::new(&scene, &plan);
    let dir = args.dir.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!(
            "slfvk-stages-{:016x}-{:016x}",
            key.scene_hash, key.settings_hash
        ))
    });
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let raw = dir.join("stages.slfraw");
    let options = BakeOptions {
        output: raw.clone(),
        fresh: true,
        progress: true,
        shard: None,
    };
    let baked = bake(&scene, &plan, &options, cancel)?;
    if baked.cancelled {
        bail!("interrupted during the bake");
    }
    let compress = |backend: &str, output: &Path| {
        compress_command(
            &CompressArgs {
                input: raw.clone(),
                output: output.to_path_buf(),
                backend: backend.into(),
                terms: None,
                clusters: None,
                shape: None,
                precision: "f32".into(),
                seed: crate::cpca::CpcaParams::new(1, 1).seed,
            },
            cancel,
        )
    };
    let cpu_slf = dir.join("stages-cpu.slf");
    compress("cpu", &cpu_slf)?;
    let cpu_seconds = compress_seconds(&cpu_slf)?;
    let device = match Device::open_default() {
        Ok(d) => Some(d),
        Err(e) => {
            eprintln!("no Vulkan device ({e:#}): GPU columns left empty");
            None
        }
    };
    let gpu_seconds = match &device {
        Some(_) => {
            let gpu_slf = dir.join("stages-gpu.slf");
            compress("gpu", &gpu_slf)?;
            Some(compress_seconds(&gpu_slf)?)
        }
        None => None,
    };
    let shapes = plan
        .shapes
        .iter()
        .enumerate()
        .map(|(i, p)| ShapeStages {
            name: p.name.clone(),
            grid: {
                let (g, c) = (p.settings.grid, p.settings.compression);
                let s = p.settings.sampling.s;
                format!("{}² {}×{} {s} {} {}", g.x, g.z, g.w, c.k, c.clusters)
            },
            bake_s: baked.shape_seconds.get(i).map_or(f64::NAN, |s| s.1),
            compress_cpu_s: cpu_seconds.get(i).copied().unwrap_or(f64::NAN),
            compress_gpu_s: gpu_seconds.as_ref().and_then(|g| g.get(i).copied()),
        })
        .collect();
    let (width, height) = (args.width, args.height);
    let field = LightField::open(&cpu_slf, FieldFormat::Compressed, &scene, false)?;
    let started = Instant::now();
    render_offline(
        &scene,
        &field,
        &OfflineParams {
            width,
            height,
            spp: 1,
            camera: None,
            seed: DEFAULT_SEED,
            terms: None,
            max_bounces: plan.max_bounces,
            jitter: false,
        },
    )?;
    let cpu_render_ms = started.elapsed().as_secs_f64() * 1e3;
    let gpu_fps = match &device {
        Some(device) => {
            let gpu_scene = GpuScene::upload(device, &scene, &SlfReader::open(&cpu_slf)?)?;
            let camera = scene.camera_or_default(None)?;
            let max_k = plan
                .shapes
                .iter()
                .map(|p| p.settings.compression.k)
                .max()
                .unwrap_or(1);
            let report = fps_benchmark(
                device,
                &scene,
                &gpu_scene,
                &camera,
                &FpsParams {
                    width,
                    height,
                    frames: args.frames.max(1),
                    warmup: 2,
                    terms: vec![max_k],
                },
            )?;
            report.rows.first().map(|r| 1e3 / r.mean_ms)
        }
        None => None,
    };
    let started = Instant::now();
    render_reference_until(
        &scene,
        &ReferenceParams {
            width,
            height,
            spp: args.spp,
            camera: None,
            seed: DEFAULT_SEED,
            max_bounces: plan.max_bounces,
        },
        cancel,
    )?;
    let report = StagesReport {
        scene: scene.name.clone(),
        device: device.as_ref().map(|d| d.adapter().name.clone()),
        shapes,
        cpu_render_ms,
        gpu_fps,
        reference_s: started.elapsed().as_secs_f64(),
        size: [width, height],
        reference_spp: args.spp,
    };
    if let Some(path) = &args.csv {
        write_bytes_atomically(path, report.to_csv().as_bytes())?;
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report.to_json())?;
        write_bytes_atomically(path, text.as_bytes())?;
    }
    Ok(report)
}
