//! `slfvk compress`, `slfvk info` and the probe of `.slf`/`.slfraw` files.
//!
//! Compression stops when Ctrl-C sets the cancel flag (between shapes, and inside one between
//! Lloyd iterations and between clusters' PCA, on either backend) and writes nothing then: a
//! `.slf` holds every shape of its bake or none. A lost GPU device is reported by what was
//! being compressed when it went.

use crate::bake::plan::fit_compression;
use crate::cpca::{self, CpcaParams, ShapeMatrix};
use crate::gpu::{explain_device_lost, Device};
use crate::slf::compressed::{
    quantize_f16, write_slf, CompressedShapeInfo, Precision, ShapeFigures, SlfReader, SlfShape,
};
use crate::slf::lookup::{interpolate, CompressedTable, RadianceTable, RawTable};
use crate::slf::raw::{RawReader, RawShapeInfo, MAGIC, PART_MAGIC};
use crate::slf::settings::ShapeSettings;
use crate::slf::Compressed;
use anyhow::{bail, Context, Result};
use clap::Args;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// `slfvk compress` arguments.
#[derive(Args, Clone, Debug)]
pub struct CompressArgs {
    /// The raw bake (`.slfraw`).
    pub input: PathBuf,
    /// Output `.slf`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// gpu (Vulkan compute) or cpu (the reference).
    #[arg(long, default_value = "gpu")]
    pub backend: String,
    /// PCA terms k (overrides the plan carried in the bake).
    #[arg(long)]
    pub terms: Option<u32>,
    /// Clusters η (overrides the plan).
    #[arg(long)]
    pub clusters: Option<u32>,
    /// Apply --terms/--clusters to this shape only.
    #[arg(long)]
    pub shape: Option<String>,
    /// Map storage: f32 or f16 (the f16 error is measured and reported either way).
    #[arg(long, default_value = "f32")]
    pub precision: String,
    /// Seed of the k-means++ initialisation.
    #[arg(long, default_value_t = CpcaParams::new(1, 1).seed)]
    pub seed: u64,
}

enum Backend {
    Cpu,
    Gpu(Arc<Device>),
}

impl Backend {
    fn run(
        &self,
        matrix: &ShapeMatrix,
        params: &CpcaParams,
        cancel: &AtomicBool,
    ) -> Result<(Compressed, Vec<(String, f64)>)> {
        match self {
            Backend::Cpu => {
                let (c, report) = cpca::cpu::compress_until(matrix, params, cancel)?;
                Ok((
                    c,
                    report
                        .stage_seconds
                        .iter()
                        .map(|(s, t)| (s.to_string(), *t))
                        .collect(),
                ))
            }
            Backend::Gpu(device) => {
                let (c, report) = cpca::gpu::compress_until(device, matrix, params, cancel)?;
                Ok((
                    c,
                    report
                        .stage_seconds
                        .iter()
                        .map(|(s, t)| (s.to_string(), *t))
                        .collect(),
                ))
            }
        }
    }

    fn name(&self) -> String {
        match self {
            Backend::Cpu => "cpu".into(),
            Backend::Gpu(device) => format!("gpu ({})", device.adapter().name),
        }
    }
}

/// `slfvk compress`: every shape of a bake, with its figures. Every shape's k and η are
/// fitted to its matrix ([`fit_compression`]: clamped with a warning, refused when the maps
/// would not fit in memory) before the first shape is read. Stops before the next shape once
/// `cancel` is set (Ctrl-C), without writing the output.
pub fn compress_command(args: &CompressArgs, cancel: &AtomicBool) -> Result<String> {
    for (flag, value) in [("--terms", args.terms), ("--clusters", args.clusters)] {
        if value == Some(0) {
            bail!("{flag} 0: compression needs at least one");
        }
    }
    let precision = match args.precision.as_str() {
        "f32" => Precision::F32,
        "f16" => Precision::F16,
        other => bail!("--precision {other:?} is not f32 or f16"),
    };
    let backend = match args.backend.as_str() {
        "cpu" => Backend::Cpu,
        "gpu" => Backend::Gpu(
            Device::open_default()
                .context("--backend gpu needs a Vulkan device (or use --backend cpu)")?,
        ),
        other => bail!("--backend {other:?} is not gpu or cpu"),
    };
    let reader = RawReader::open(&args.input)?;
    let header = reader.header().clone();
    if let Some(name) = &args.shape {
        if !header.shapes.iter().any(|s| &s.name == name) {
            let names: Vec<&str> = header.shapes.iter().map(|s| s.name.as_str()).collect();
            bail!(
                "{}: no shape {name:?}; the shapes are {names:?}",
                args.input.display()
            );
        }
    }
    let mut out = String::new();
    let mut fits = Vec::new();
    for info in &header.shapes {
        let applies = args.shape.as_ref().is_none_or(|n| n == &info.name);
        let planned = info.settings.compression;
        let (terms, clusters) = if applies {
            (
                args.terms.unwrap_or(planned.k),
                args.clusters.unwrap_or(planned.clusters),
            )
        } else {
            (planned.k, planned.clusters)
        };
        let fit = fit_compression(
            &info.name,
            info.rows() as u64,
            info.columns() as u64,
            terms,
            clusters,
        )
        .with_context(|| format!("{}", args.input.display()))?;
        for note in &fit.notes {
            writeln!(out, "warning: shape {:?}: {note}", info.name)?;
        }
        fits.push(fit);
    }
    let mut shapes = Vec::new();
    for ((index, info), fit) in header.shapes.iter().enumerate().zip(&fits) {
        if cancel.load(Ordering::SeqCst) {
            bail!(
                "interrupted after {index} of {} shapes: {} was not written",
                header.shapes.len(),
                args.output.display()
            );
        }
        let data = reader.read_shape(index)?;
        let matrix = ShapeMatrix {
            name: &info.name,
            rows: info.rows(),
            columns: info.columns(),
            data: &data,
        };
        let params = CpcaParams {
            seed: args.seed,
            ..CpcaParams::new(
                fit.compression.k as usize,
                fit.compression.clusters as usize,
            )
        };
        let shape = compress_shape(&backend, &matrix, info, &params, cancel);
        if shape.is_err() && cancel.load(Ordering::SeqCst) {
            bail!(
                "interrupted in shape {index} of {} ({:?}): {} was not written",
                header.shapes.len(),
                info.name,
                args.output.display()
            );
        }
        let shape = shape
            .with_context(|| {
                format!(
                    "compressing shape {:?} of {}",
                    info.name,
                    args.input.display()
                )
            })
            .map_err(explain_device_lost)?;
        describe(&mut out, &shape.info, &shape.figures)?;
        shapes.push(shape);
    }
    if cancel.load(Ordering::SeqCst) {
        bail!("interrupted: {} was not written", args.output.display());
    }
    write_slf(
        &args.output,
        header.scene_hash,
        header.settings_hash,
        precision,
        &shapes,
    )?;
    writeln!(
        out,
        "wrote {} ({} shapes, {:?})",
        args.output.display(),
        shapes.len(),
        precision
    )?;
    Ok(out)
}

fn compress_shape(
    backend: &Backend,
    matrix: &ShapeMatrix,
    info: &RawShapeInfo,
    params: &CpcaParams,
    cancel: &AtomicBool,
) -> Result<SlfShape> {
    let (data, stage_seconds) = backend.run(matrix, params, cancel)?;
    let stats = cpca::cpu::error_stats(matrix, &data);
    let f16_stats = cpca::cpu::error_stats(matrix, &quantize_f16(&data));
    let raw_bytes = (matrix.data.len() * 4) as u64;
    let memory_bytes = data.memory_bytes(4) as u64;
    Ok(SlfShape {
        info: CompressedShapeInfo::of(info, &data),
        figures: ShapeFigures {
            memory_bytes,
            raw_bytes,
            compression_ratio: raw_bytes as f64 / memory_bytes.max(1) as f64,
            eq24_error: stats.eq24_error,
            relative_rmse: stats.relative_rmse,
            psnr_db: stats.psnr_db,
            f16_relative_rmse: Some(f16_stats.relative_rmse),
            backend: backend.name(),
            stage_seconds,
        },
        data,
    })
}

fn describe(out: &mut String, i: &CompressedShapeInfo, f: &ShapeFigures) -> Result<()> {
    let (g, c) = (i.settings.grid, i.settings.compression);
    writeln!(
        out,
        "{} ({}×{} points, {}×{} directions, k={}{}, η={}, {})",
        i.name,
        g.x,
        g.y,
        g.z,
        g.w,
        c.k,
        if c.k == 0 { " (mean only)" } else { "" },
        c.clusters,
        f.backend
    )?;
    writeln!(
        out,
        "    memory {:.2} MiB (Eq. 2.5, f32), ratio {:.1}:1, Eq. 2.4 error {:.4e}, relative RMSE {:.3e}, PSNR {:.1} dB, f16 relative RMSE {:.3e}",
        f.memory_bytes as f64 / (1 << 20) as f64,
        f.compression_ratio,
        f.eq24_error,
        f.relative_rmse,
        f.psnr_db,
        f.f16_relative_rmse.unwrap_or(f64::NAN)
    )?;
    let stages: Vec<String> = f
        .stage_seconds
        .iter()
        .map(|(s, t)| format!("{s} {t:.3} s"))
        .collect();
    writeln!(out, "    {}", stages.join(", "))?;
    Ok(())
}

/// `slfvk info` arguments.
#[derive(Args, Clone, Debug)]
pub struct InfoArgs {
    /// A `.slfraw` or `.slf` file.
    pub file: PathBuf,
}

/// `slfvk info`: the contents of a `.slfraw` or `.slf` file.
pub fn info_command(args: &InfoArgs) -> Result<String> {
    let mut magic = [0u8; 8];
    std::io::Read::read_exact(
        &mut std::fs::File::open(&args.file)
            .with_context(|| format!("opening {}", args.file.display()))?,
        &mut magic,
    )
    .with_context(|| format!("{}: too short for a slfvk file", args.file.display()))?;
    let mut out = String::new();
    if magic == MAGIC || magic == PART_MAGIC {
        let reader = if magic == MAGIC {
            RawReader::open(&args.file)?
        } else {
            RawReader::open_shard(&args.file)?
        };
        let h = reader.header();
        let kind = match reader.part() {
            Some(part) => format!("{part} of a raw bake"),
            None => "raw bake".to_string(),
        };
        writeln!(
            out,
            "{}: {kind}, quality {}, scene {:016x}, settings {:016x}, seed {}",
            args.file.display(),
            h.quality,
            h.scene_hash,
            h.settings_hash,
            h.seed
        )?;
        for (index, s) in h.shapes.iter().enumerate() {
            let rows = reader.stored_rows(index);
            let held = match reader.part() {
                Some(_) => format!(", {rows} of its {} rows here", s.rows()),
                None => String::new(),
            };
            let ShapeSettings {
                grid: g,
                sampling,
                compression: c,
            } = s.settings;
            writeln!(
                out,
                "  {:<32} {}×{} points, {}×{} directions, s={}, spp={}, plan k={} η={}, {:.1} MiB{held}",
                s.name,
                g.x,
                g.y,
                g.z,
                g.w,
                sampling.s,
                sampling.spp,
                c.k,
                c.clusters,
                (rows * s.row_floats() * 4) as f64 / (1 << 20) as f64
            )?;
        }
    } else {
        let reader = SlfReader::open(&args.file)?;
        let h = reader.header();
        writeln!(
            out,
            "{}: compressed, {:?}, scene {:016x}, settings {:016x}",
            args.file.display(),
            h.precision,
            h.scene_hash,
            h.settings_hash
        )?;
        for (info, figures) in reader.shapes() {
            describe(&mut out, info, figures)?;
        }
    }
    Ok(out)
}

/// A shape's radiance from a `.slf` or `.slfraw` file, for probes.
pub(crate) enum ShapeTable {
    Raw {
        info: RawShapeInfo,
        data: Vec<f32>,
    },
    Compressed {
        info: CompressedShapeInfo,
        data: Compressed,
    },
}

impl ShapeTable {
    pub(crate) fn lookup(&self, uv: glam::Vec2, dir: glam::Vec3) -> glam::Vec3 {
        match self {
            ShapeTable::Raw { info, data } => interpolate(
                &RawTable {
                    settings: info.settings,
                    data,
                },
                uv,
                dir,
            ),
            ShapeTable::Compressed { info, data } => {
                let table = CompressedTable {
                    settings: info.settings,
                    data,
                    terms: data.terms,
                };
                interpolate(&table as &dyn RadianceTable, uv, dir)
            }
        }
    }
}

/// Every shape of a `.slf` (`compressed`) or `.slfraw` file by name.
pub(crate) fn load_tables(path: &Path, compressed: bool) -> Result<Vec<(String, ShapeTable)>> {
    if compressed {
        let reader = SlfReader::open(path)?;
        (0..reader.shapes().len())
            .map(|i| {
                let shape = reader.read_shape(i)?;
                Ok((
                    shape.info.name.clone(),
                    ShapeTable::Compressed {
                        info: shape.info,
                        data: shape.data,
                    },
                ))
            })
            .collect()
    } else {
        let reader = RawReader::open(path)?;
        let shapes = reader.header().shapes.clone();
        shapes
            .into_iter()
            .enumerate()
            .map(|(i, info)| {
                Ok((
                    info.name.clone(),
                    ShapeTable::Raw {
                        data: reader.read_shape(i)?,
                        info,
                    },
                ))
            })
            .collect()
    }
}

/// Probe answers looked up in a `.slf` (`compressed`) or `.slfraw` file baked from `scene`:
/// each hit's shape is found by name, its lightmap UV addresses the maps.
pub(crate) fn probe_file(
    scene: &crate::scene::Scene,
    path: &Path,
    compressed: bool,
    rays: &[crate::trace::probe::ProbeRay],
    hits: &[crate::trace::tracer::SurfaceHit],
) -> Result<Vec<glam::Vec3>> {
    let tables = load_tables(path, compressed)?;
    rays.iter()
        .zip(hits)
        .enumerate()
        .map(|(i, (probe, hit))| {
            let shape = &scene.shapes[hit.shape as usize];
            let Some((_, table)) = tables.iter().find(|(name, _)| name == &shape.name) else {
                bail!(
                    "probe data row {}: shape {:?} is not in {}",
                    i + 1,
                    shape.name,
                    path.display()
                );
            };
            let uv = if shape.uv1.is_empty() {
                hit.uv0
            } else {
                hit.uv1
            };
            Ok(table.lookup(uv, probe.direction))
        })
        .collect()
}
