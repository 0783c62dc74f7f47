//! [`compress_file`]: every shape of a raw bake (`.slfraw`) compressed with clustered PCA into a
//! `.slf`, the crate's one compression loop (`slfvk compress`, find-or-build, the benchmarks).
//!
//! Every shape's k and η are the plan the bake carries, or an override
//! ([`CompressOptions::overrides`]), fitted to its matrix ([`fit_compression`]: clamped with a
//! note, refused when the maps would not fit in memory) before the first shape is read.
//! Compression stops when the cancel flag is set (Ctrl-C: between shapes, and inside one
//! between Lloyd iterations and between clusters' PCA, on either backend) and writes nothing
//! then: a `.slf` holds every shape of its bake or none. A lost GPU device is reported by what
//! was being compressed when it went.
//!
//! A shape on the reflected direction map has the cells below each texel's surface filled
//! before it is compressed ([`crate::bake::horizon`]: what the other texels say about the same
//! mirror direction), which needs the scene it was baked from ([`CompressOptions::scene`]); the
//! error figures are then measured against the filled matrix, the compression's input.
//!
//! With [`CompressOptions::denoise`] every shape is denoised in memory before it is compressed
//! ([`crate::bake::denoise`]: why there, and not in the bake), the `.slf`'s settings hash is
//! [`denoised_settings_hash`] of the bake's (so the cache tells the two apart), and the error
//! figures are measured against the denoised matrix, the compression's input.
#![forbid(unsafe_code)]

use crate::bake::denoise::{
    bake_guides, denoise_shape, denoised_settings_hash, DenoiseParams, ShapeGuide,
};
use crate::bake::horizon::{fill_below, needs_fill, transmits};
use crate::bake::plan::{fit_compression, CompressionFit};
use crate::bake::position_map::{rasterize, PositionMap, PositionMapParams};
use crate::cpca::{self, CpcaParams, ShapeMatrix};
use crate::gpu::{explain_device_lost, Device, DeviceType};
use crate::math::DirectionMap;
use crate::scene::Scene;
use crate::slf::compressed::{
    quantize_f16, write_slf, CompressedShapeInfo, Precision, ShapeFigures, SlfShape,
};
use crate::slf::raw::{RawHeader, RawReader, RawShapeInfo};
use crate::slf::Compressed;
use anyhow::{bail, Context, Result};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Where compression (and any other work with both implementations) runs: the CPU reference
/// or Vulkan compute. The crate's one backend choice; `app` parses it from `cpu` / `gpu`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// The CPU implementation (the specification).
    Cpu,
    /// A Vulkan device.
    Gpu,
}

impl Backend {
    /// `cpu` or `gpu`, as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
        }
    }
}

/// The backend a command was asked for: one of the two, or `auto`, which the device decides
/// ([`choose_backend`]). `app` parses it from `auto` / `cpu` / `gpu`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BackendRequest {
    /// The GPU backend on a discrete, integrated or virtual GPU; the CPU backend on a CPU
    /// implementation of Vulkan (lavapipe), where the same arithmetic runs about 79× slower
    /// than the CPU backend (BENCHMARKS.md, "CPCA"), or when no Vulkan device exists.
    #[default]
    Auto,
    /// The CPU backend, whatever the device.
    Cpu,
    /// The GPU backend on the default device (`SLFVK_DEVICE` picks another), even a CPU one.
    Gpu,
}

impl BackendRequest {
    /// `auto`, `cpu` or `gpu`, as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            BackendRequest::Auto => "auto",
            BackendRequest::Cpu => Backend::Cpu.name(),
            BackendRequest::Gpu => Backend::Gpu.name(),
        }
    }
}

/// The backend chosen for a request, its device (for the GPU backend), and why.
#[derive(Clone)]
pub struct BackendChoice {
    pub backend: Backend,
    /// The opened device when `backend` is the GPU.
    pub device: Option<Arc<Device>>,
    /// Why, in a few words: `asked for`, `auto: llvmpipe is a CPU device`, ….
    pub reason: String,
}

impl BackendChoice {
    /// The one line a command prints about its choice, e.g. `compress: CPU backend (auto:
    /// llvmpipe (LLVM 15.0.6, 256 bits) is a CPU device)`.
    pub fn line(&self, command: &str) -> String {
        let backend = match (&self.backend, &self.device) {
            (Backend::Cpu, _) => "CPU backend".to_string(),
            (Backend::Gpu, Some(d)) => format!("GPU backend on {}", d.adapter().name),
            (Backend::Gpu, None) => "GPU backend".to_string(),
        };
        format!("{command}: {backend} ({})", self.reason)
    }

    /// Options on the chosen backend and its device, the rest [`CompressOptions::new`]'s.
    pub fn options(&self) -> CompressOptions {
        CompressOptions {
            device: self.device.clone(),
            ..CompressOptions::new(self.backend)
        }
    }
}

/// The backend for `request` ([`BackendRequest`]): `cpu` as asked; `gpu` on the default
/// device (an error when none opens); `auto` by the default device's type, the CPU backend
/// when no Vulkan device exists (any other failure to open one is an error).
pub fn choose_backend(request: BackendRequest) -> Result<BackendChoice> {
    let choice = |backend, device, reason: &str| BackendChoice {
        backend,
        device,
        reason: reason.to_string(),
    };
    match request {
        BackendRequest::Cpu => Ok(choice(Backend::Cpu, None, "asked for")),
        BackendRequest::Gpu => {
            let device = Device::open_default()
                .context("--backend gpu needs a Vulkan device (or use --backend cpu or auto)")?;
            Ok(choice(Backend::Gpu, Some(device), "asked for"))
        }
        BackendRequest::Auto => match Device::open_default() {
            Ok(device) => {
                let adapter = device.adapter();
                let kind = adapter.device_type;
                if kind == DeviceType::Cpu {
                    let why = format!("auto: {} is a CPU device", adapter.name);
                    Ok(choice(Backend::Cpu, None, &why))
                } else {
                    let why = format!("auto: {} is a {kind}", adapter.name);
                    Ok(choice(Backend::Gpu, Some(device), &why))
                }
            }
            Err(e) if crate::gpu::is_no_device(&e) => {
                let why = format!("auto: no Vulkan device ({e:#})");
                Ok(choice(Backend::Cpu, None, &why))
            }
            Err(e) => Err(e.context("opening the Vulkan device to choose the backend")),
        },
    }
}

/// k and η for some shapes instead of the plan the bake carries.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct TermsOverride {
    /// The shape it applies to (it must exist in the bake); `None`: every shape.
    pub shape: Option<String>,
    /// PCA terms k; `None`: keep the plan's.
    pub terms: Option<u32>,
    /// Clusters η; `None`: keep the plan's.
    pub clusters: Option<u32>,
}

/// How [`compress_file`] compresses.
#[derive(Clone)]
pub struct CompressOptions {
    /// CPU reference or Vulkan compute.
    pub backend: Backend,
    /// The device of [`Backend::Gpu`]; `None`: the default device, opened by the call.
    pub device: Option<Arc<Device>>,
    /// Map storage in the file. Default f32.
    pub precision: Precision,
    /// Seed of the k-means++ initialisation. Default `CpcaParams`'s.
    pub seed: u64,
    /// Overrides of k and η, applied in order (a later one wins for the fields it sets).
    /// Default none: the plan's.
    pub overrides: Vec<TermsOverride>,
    /// Measure each shape's error against its bake (Eq. 2.4, relative RMSE, PSNR, and the f16
    /// relative RMSE): two more passes over every matrix. Default `true`; `false` stores NaN.
    pub error_figures: bool,
    /// Denoise each shape before compressing it, guided by the scene it was baked from.
    /// Default `None`: compress the bake as it is.
    pub denoise: Option<Denoise>,
    /// The scene the bake was made from, whose geometry a shape on the reflected map needs
    /// (module docs; the denoiser's scene serves too). Default `None`: such a shape is refused.
    pub scene: Option<Arc<Scene>>,
    /// Record each shape's stage times in the file (`slfvk info` shows them). Default `true`;
    /// `false` leaves them out, so two compressions of one bake with the same options on the
    /// same device give the same bytes (the times are the only bytes they differ in).
    pub stage_times: bool,
}

/// What denoising before compression needs: the scene the bake was made from (its position
/// maps and albedo guide the filter) and the filter's settings.
#[derive(Clone)]
pub struct Denoise {
    pub scene: Arc<Scene>,
    pub params: DenoiseParams,
}

impl CompressOptions {
    /// The defaults on `backend`: the plan's k and η, f32 maps, the default seed, errors measured.
    pub fn new(backend: Backend) -> Self {
        Self {
            backend,
            device: None,
            precision: Precision::F32,
            seed: CpcaParams::new(1, 1).seed,
            overrides: Vec::new(),
            error_figures: true,
            stage_times: true,
            denoise: None,
            scene: None,
        }
    }

    /// These options with the scene the bake was made from ([`CompressOptions::scene`]).
    pub fn with_scene(mut self, scene: Arc<Scene>) -> Self {
        self.scene = Some(scene);
        self
    }

    /// The scene whose geometry the fill and the denoiser read.
    fn geometry(&self) -> Option<&Arc<Scene>> {
        self.scene
            .as_ref()
            .or(self.denoise.as_ref().map(|d| &d.scene))
    }
}

/// What [`compress_file`] wrote; its `Display` is what `slfvk compress` prints.
#[derive(Clone, Debug)]
pub struct CompressReport {
    /// The `.slf` written.
    pub output: PathBuf,
    pub precision: Precision,
    /// Notes of fitting k and η to each matrix (a clamp) and the backend's warnings (a
    /// cluster's power iteration at its step cap), as (shape name, note).
    pub notes: Vec<(String, String)>,
    /// Every shape's grid and figures, in the bake's order.
    pub shapes: Vec<(CompressedShapeInfo, ShapeFigures)>,
}

impl CompressReport {
    /// Per shape, the compression seconds (the backend's stage times summed).
    pub fn shape_seconds(&self) -> Vec<f64> {
        self.shapes
            .iter()
            .map(|(_, f)| f.stage_seconds.iter().map(|(_, t)| t).sum())
            .collect()
    }
}

impl fmt::Display for CompressReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (shape, note) in &self.notes {
            writeln!(f, "warning: shape {shape:?}: {note}")?;
        }
        for (info, figures) in &self.shapes {
            write!(f, "{}", ShapeSummary { info, figures })?;
        }
        writeln!(
            f,
            "wrote {} ({} shapes, {:?})",
            self.output.display(),
            self.shapes.len(),
            self.precision
        )
    }
}

/// One compressed shape in words (three lines): grid and terms, memory and errors, stage
/// times. What `slfvk compress` and `slfvk info` print per shape.
pub struct ShapeSummary<'a> {
    pub info: &'a CompressedShapeInfo,
    pub figures: &'a ShapeFigures,
}

impl fmt::Display for ShapeSummary<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (i, g) = (self.info, self.figures);
        writeln!(
            f,
            "{} ({}, k={}{}, η={}, {})",
            i.name,
            i.settings.grid,
            i.settings.compression.k,
            if i.settings.compression.k == 0 {
                " (mean only)"
            } else {
                ""
            },
            i.settings.compression.clusters,
            g.backend
        )?;
        writeln!(
            f,
            "    memory {:.2} MiB (Eq. 2.5, f32), ratio {:.1}:1, Eq. 2.4 error {:.4e}, relative RMSE {:.3e}, PSNR {:.1} dB, f16 relative RMSE {:.3e}",
            g.memory_bytes as f64 / (1 << 20) as f64,
            g.compression_ratio,
            g.eq24_error,
            g.relative_rmse,
            g.psnr_db,
            g.f16_relative_rmse.unwrap_or(f64::NAN)
        )?;
        let stages: Vec<String> = g
            .stage_seconds
            .iter()
            .map(|(s, t)| format!("{s} {t:.3} s"))
            .collect();
        writeln!(f, "    {}", stages.join(", "))
    }
}

/// Compresses every shape of the raw bake `raw` into the `.slf` `output` (see the module
/// docs); stops before the next shape once `cancel` is set, without writing the output.
pub fn compress_file(
    raw: &Path,
    output: &Path,
    options: &CompressOptions,
    cancel: &AtomicBool,
) -> Result<CompressReport> {
    let device = match options.backend {
        Backend::Cpu => None,
        Backend::Gpu => Some(super::device_or_default(options.device.as_ref())?),
    };
    let reader = RawReader::open(raw)?;
    let header = reader.header().clone();
    check_override_shapes(raw, &header, &options.overrides)?;
    let fits = fit_shapes(raw, &header, &options.overrides)?;
    let guides = denoise_guides(raw, &header, options.denoise.as_ref())?;
    let horizons = horizon_maps(raw, &header, options.geometry().map(|s| &**s))?;
    let job = Job {
        reader: &reader,
        device: device.as_ref(),
        options,
        guides: guides.as_deref(),
        horizons: &horizons,
        output,
        cancel,
    };
    let (shapes, warnings) = job.compress_all(&fits)?;
    if cancel.load(Ordering::SeqCst) {
        bail!("interrupted: {} was not written", output.display());
    }
    let precision = options.precision;
    let settings_hash = match &options.denoise {
        Some(d) => denoised_settings_hash(header.settings_hash, &d.params),
        None => header.settings_hash,
    };
    write_slf(output, header.scene_hash, settings_hash, precision, &shapes)?;
    let notes = header
        .shapes
        .iter()
        .zip(&fits)
        .flat_map(|(info, fit)| fit.notes.iter().map(|n| (info.name.clone(), n.clone())))
        .chain(warnings)
        .collect();
    Ok(CompressReport {
        output: output.to_path_buf(),
        precision,
        notes,
        shapes: shapes.into_iter().map(|s| (s.info, s.figures)).collect(),
    })
}

/// Every shape's denoising guides when `denoise` asks (`None` otherwise); refuses a bake of
/// another scene.
fn denoise_guides(
    raw: &Path,
    header: &RawHeader,
    denoise: Option<&Denoise>,
) -> Result<Option<Vec<ShapeGuide>>> {
    let Some(denoise) = denoise else {
        return Ok(None);
    };
    let scene = &denoise.scene;
    if header.scene_hash != scene.content_hash() {
        bail!(
            "{} was baked from another scene (scene hash {:016x}; scene {:?} has {:016x}): \
             denoise it with the scene it was baked from",
            raw.display(),
            header.scene_hash,
            scene.name,
            scene.content_hash()
        );
    }
    let guides = bake_guides(scene, header, &denoise.params)
        .with_context(|| format!("denoising {}", raw.display()))?;
    Ok(Some(guides))
}

/// Per shape, the position map whose texels [`fill_below`] reads, for the shapes that need the
/// fill ([`needs_fill`]); an error naming the shape when one does and no scene (or another
/// scene) is given.
fn horizon_maps(
    raw: &Path,
    header: &RawHeader,
    scene: Option<&Scene>,
) -> Result<Vec<Option<PositionMap>>> {
    header
        .shapes
        .iter()
        .map(|info| {
            let grid = info.settings.directions();
            if grid.map != DirectionMap::Reflected || grid.len() == 1 {
                return Ok(None);
            }
            let Some(scene) = scene else {
                bail!(
                    "{}: shape {:?} lies on the reflected direction map, whose cells below each \
                     texel's surface are filled from the scene's geometry before compression: \
                     give the scene it was baked from (--scene)",
                    raw.display(),
                    info.name
                );
            };
            if header.scene_hash != scene.content_hash() {
                bail!(
                    "{} was baked from another scene (scene hash {:016x}; scene {:?} has \
                     {:016x}): compress it with the scene it was baked from",
                    raw.display(),
                    header.scene_hash,
                    scene.name,
                    scene.content_hash()
                );
            }
            let Some(shape) = scene.shapes.iter().find(|s| s.name == info.name) else {
                bail!(
                    "{}: shape {:?} is not in scene {:?}",
                    raw.display(),
                    info.name,
                    scene.name
                );
            };
            if !needs_fill(grid, transmits(scene, shape)) {
                return Ok(None);
            }
            let g = info.settings.grid;
            rasterize(shape, g.x, g.y, &PositionMapParams::default())
                .with_context(|| format!("position map of shape {:?}", shape.name))
                .map(Some)
        })
        .collect()
}

/// Refuses an override naming a shape the bake does not hold, listing the ones it does.
fn check_override_shapes(
    raw: &Path,
    header: &RawHeader,
    overrides: &[TermsOverride],
) -> Result<()> {
    for name in overrides.iter().filter_map(|o| o.shape.as_ref()) {
        if !header.shapes.iter().any(|s| &s.name == name) {
            let names: Vec<&str> = header.shapes.iter().map(|s| s.name.as_str()).collect();
            bail!(
                "{}: no shape {name:?}; the shapes are {names:?}",
                raw.display()
            );
        }
    }
    Ok(())
}

/// Every shape's k and η (the plan's, then the overrides that apply), fitted to its matrix.
fn fit_shapes(
    raw: &Path,
    header: &RawHeader,
    overrides: &[TermsOverride],
) -> Result<Vec<CompressionFit>> {
    header
        .shapes
        .iter()
        .map(|info| {
            let (mut terms, mut clusters) = (
                info.settings.compression.k,
                info.settings.compression.clusters,
            );
            for o in overrides {
                if o.shape.as_ref().is_none_or(|n| n == &info.name) {
                    terms = o.terms.unwrap_or(terms);
                    clusters = o.clusters.unwrap_or(clusters);
                }
            }
            let (rows, columns) = (info.rows() as u64, info.columns() as u64);
            fit_compression(&info.name, rows, columns, terms, clusters)
                .with_context(|| format!("{}", raw.display()))
        })
        .collect()
}

/// Notes or warnings as (shape name, text).
type Notes = Vec<(String, String)>;

/// One shape's compression on a backend: the maps, the stage times and the backend's
/// warnings.
struct BackendRun {
    compressed: Compressed,
    stage_seconds: Vec<(String, f64)>,
    warnings: Vec<String>,
}

/// What compressing the shapes of one file shares.
struct Job<'a> {
    reader: &'a RawReader,
    /// The device when the backend is the GPU.
    device: Option<&'a Arc<Device>>,
    options: &'a CompressOptions,
    /// Per shape, the denoising guides when the options ask for denoising.
    guides: Option<&'a [ShapeGuide]>,
    /// Per shape, the position map of its below-surface fill, if it needs one.
    horizons: &'a [Option<PositionMap>],
    output: &'a Path,
    cancel: &'a AtomicBool,
}

impl Job<'_> {
    /// Every shape with its fitted k and η, in order, and the backend's warnings as (shape
    /// name, warning); an error once `cancel` is set.
    fn compress_all(&self, fits: &[CompressionFit]) -> Result<(Vec<SlfShape>, Notes)> {
        let header = self.reader.header();
        let count = header.shapes.len();
        let mut shapes = Vec::with_capacity(count);
        let mut warnings = Vec::new();
        for ((index, info), fit) in header.shapes.iter().enumerate().zip(fits) {
            if self.cancel.load(Ordering::SeqCst) {
                bail!(
                    "interrupted after {index} of {count} shapes: {} was not written",
                    self.output.display()
                );
            }
            let shape = self.compress_one(index, info, fit);
            if shape.is_err() && self.cancel.load(Ordering::SeqCst) {
                bail!(
                    "interrupted in shape {index} of {count} ({:?}): {} was not written",
                    info.name,
                    self.output.display()
                );
            }
            let shape = shape
                .with_context(|| {
                    format!(
                        "compressing shape {:?} of {}",
                        info.name,
                        self.reader.path().display()
                    )
                })
                .map_err(explain_device_lost)?;
            let (shape, shape_warnings) = shape;
            warnings.extend(shape_warnings.into_iter().map(|w| (info.name.clone(), w)));
            shapes.push(shape);
        }
        Ok((shapes, warnings))
    }

    /// Shape `index` of the bake, compressed with `fit`, and its figures; the backend's
    /// warnings.
    fn compress_one(
        &self,
        index: usize,
        info: &RawShapeInfo,
        fit: &CompressionFit,
    ) -> Result<(SlfShape, Vec<String>)> {
        let mut data = self.reader.read_shape(index)?;
        if let (Some(guides), Some(denoise)) = (self.guides, &self.options.denoise) {
            // An adaptive bake's own error estimate steers the filter (`None` for fixed spp).
            let stats = self.reader.cell_stats(index)?;
            let errors = stats.as_ref().map(|s| s.relative_error.as_slice());
            data = denoise_shape(&guides[index], &data, errors, &denoise.params)?;
        }
        if let Some(map) = &self.horizons[index] {
            fill_below(&mut data, map, info.settings.directions());
        }
        let matrix = ShapeMatrix {
            name: &info.name,
            rows: info.rows(),
            columns: info.columns(),
            data: &data,
        };
        let params = CpcaParams {
            seed: self.options.seed,
            ..CpcaParams::new(
                fit.compression.k as usize,
                fit.compression.clusters as usize,
            )
        };
        let run = self.run_backend(&matrix, &params)?;
        let shape = SlfShape {
            info: CompressedShapeInfo::of(info, &run.compressed),
            figures: self.figures(
                &matrix,
                &run.compressed,
                if self.options.stage_times {
                    run.stage_seconds
                } else {
                    Vec::new()
                },
            ),
            data: run.compressed,
        };
        Ok((shape, run.warnings))
    }

    /// The CPCA of `matrix` on the chosen backend, with its stage times and warnings.
    fn run_backend(&self, matrix: &ShapeMatrix, params: &CpcaParams) -> Result<BackendRun> {
        let named =
            |stages: &[(&str, f64)]| stages.iter().map(|(s, t)| (s.to_string(), *t)).collect();
        match self.device {
            None => {
                let (c, report) = cpca::cpu::compress_until(matrix, params, self.cancel)?;
                Ok(BackendRun {
                    compressed: c,
                    stage_seconds: named(&report.stage_seconds),
                    warnings: Vec::new(),
                })
            }
            Some(device) => {
                let (c, report) = cpca::gpu::compress_until(device, matrix, params, self.cancel)?;
                Ok(BackendRun {
                    compressed: c,
                    stage_seconds: named(&report.stage_seconds),
                    warnings: report.warnings,
                })
            }
        }
    }

    /// The figures stored beside a shape's maps (errors only when the options ask for them).
    fn figures(
        &self,
        matrix: &ShapeMatrix,
        data: &Compressed,
        stage_seconds: Vec<(String, f64)>,
    ) -> ShapeFigures {
        let raw_bytes = (matrix.data.len() * 4) as u64;
        let memory_bytes = data.memory_bytes(4) as u64;
        let (eq24_error, relative_rmse, psnr_db, f16_relative_rmse) = if self.options.error_figures
        {
            let stats = cpca::cpu::error_stats(matrix, data);
            let f16_stats = cpca::cpu::error_stats(matrix, &quantize_f16(data));
            let f16 = Some(f16_stats.relative_rmse);
            (stats.eq24_error, stats.relative_rmse, stats.psnr_db, f16)
        } else {
            (f64::NAN, f64::NAN, f64::NAN, None)
        };
        ShapeFigures {
            memory_bytes,
            raw_bytes,
            compression_ratio: raw_bytes as f64 / memory_bytes.max(1) as f64,
            eq24_error,
            relative_rmse,
            psnr_db,
            f16_relative_rmse,
            backend: match self.device {
                None => Backend::Cpu.name().to_string(),
                Some(device) => format!("gpu ({})", device.adapter().name),
            },
            stage_seconds,
        }
    }
}
