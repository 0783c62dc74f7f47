//! `slfvk bench highlight`: how much of a glossy highlight's energy a light field keeps, raw
//! and after compression, against a path-traced reference at the same points and directions
//! (issue 17's table).
//!
//! A scene's plan is baked at its preset's fixed samples and compressed on the CPU with the
//! plan's k and η, as `bench chain` does (or a given `.slfraw` / `.slf` of the same scene is
//! measured). On every view-dependent shape of the plan, N points that see the brightest light
//! are probed in the light's mirror direction and in directions well away from it
//! ([`probes`]); the reference is [`crate::pipeline::probe`]'s path tracer at those probes, in
//! batches so it states its own noise ([`figures`]). Per shape and class (mirror, off), for
//! the raw bake and the compressed file: the energy ratio, the median per-probe ratio and the
//! reference's relative standard error, printed as a markdown table and written to
//! `highlight.json`, with every probe in `probes.csv` (both written atomically).
//!
//! Point probes rather than pixels (as `bench chain` measures): a camera sees a highlight in
//! a handful of pixels, if at all, while probes put it where it is on every point; and the
//! figure asked for is the *energy* in the highlight, which a sum over probes measures and an
//! image's RMSE hides among the pixels around it.
//!
//! The benchmark reads radiance only through [`crate::pipeline::probe::probe`] (lookups and the
//! reference alike), so it measures what `slfvk probe` answers, whatever the direction maps.
#![forbid(unsafe_code)]

pub mod figures;
pub mod light;
pub mod probes;
mod report;

use self::figures::{class_figures, reference, write_probe_csv, ClassFigures, ProbeRows};
use self::light::LightChoice;
use self::probes::{highlight_probes, ProbeClass, ProbeSet, ShapeDraw};
use crate::bake::plan::BakePlan;
use crate::bake::run::{bake_adaptive, raw_header_with, BakeOptions};
use crate::files::write_bytes_atomically;
use crate::pipeline::probe::{probe, ProbeSource};
use crate::pipeline::{compress_file, Backend, CompressOptions, DEFAULT_SEED};
use crate::scene::Scene;
use crate::slf::compressed::SlfReader;
use crate::slf::raw::RawReader;
use crate::slf::settings::{Compression, ShapeSettings};
use crate::trace::probe::ProbeRay;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// Where the light field measured comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum FieldFiles {
    /// Bake the plan into the output folder (`highlight.slfraw`) and compress it there
    /// (`highlight.slf`). With `reuse`, a bake already there of this scene and plan is
    /// measured instead of baking again (a preview bake takes minutes).
    Bake { reuse: bool },
    /// A raw bake of the scene, and its compressed file (`None`: compressed into the output
    /// folder as `highlight.slf`).
    Given { raw: PathBuf, slf: Option<PathBuf> },
}

/// What to measure.
#[derive(Clone, Debug)]
pub struct HighlightParams {
    /// Points per glossy shape. Default 64.
    pub points: usize,
    /// Paths per probe of the reference (rounded up to whole batches). Default 4096: probes
    /// are few, and the reference must be well below the errors it measures.
    pub reference_spp: u32,
    /// Seed of the point and direction draws and of the reference. Default [`DEFAULT_SEED`].
    pub seed: u64,
    /// Output folder (created).
    pub out: PathBuf,
    /// The light field's files. Default a fresh bake.
    pub files: FieldFiles,
    /// Say on stderr what is being done.
    pub progress: bool,
}

impl HighlightParams {
    /// The defaults, writing into `out`.
    pub fn new(out: PathBuf) -> Self {
        Self {
            points: 64,
            reference_spp: 4096,
            seed: DEFAULT_SEED,
            out,
            files: FieldFiles::Bake { reuse: false },
            progress: false,
        }
    }
}

/// How the measured files came to be.
#[derive(Clone, Debug, PartialEq)]
pub enum FieldOrigin {
    /// Baked by this run: seconds and paths.
    Baked { seconds: f64, paths: u64 },
    /// The bake in the output folder, of this scene and plan.
    Reused,
    /// Given on the command line.
    Given,
}

/// The light field measured.
#[derive(Clone, Debug, PartialEq)]
pub struct FieldReport {
    pub raw: PathBuf,
    pub slf: PathBuf,
    pub origin: FieldOrigin,
    /// Seconds of CPU compression when this run compressed.
    pub compress_seconds: Option<f64>,
    /// The raw bake's quality preset.
    pub quality: String,
}

/// One glossy shape's figures.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeReport {
    pub draw: ShapeDraw,
    /// Its settings in the raw bake, and k and η in the compressed file.
    pub settings: Option<ShapeSettings>,
    pub compression: Option<Compression>,
    /// Mirror, then off.
    pub classes: [ClassFigures; 2],
}

/// What a highlight run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct HighlightReport {
    pub scene: String,
    pub scene_hash: u64,
    pub seed: u64,
    pub light: LightChoice,
    /// `area`, `point`, `spot` or `directional`.
    pub light_kind: &'static str,
    pub field: FieldReport,
    /// Probes, and the reference's batches, paths per batch and seconds.
    pub probes: usize,
    pub batches: u32,
    pub spp_per_batch: u32,
    pub reference_seconds: f64,
    pub shapes: Vec<ShapeReport>,
    pub out: PathBuf,
}

/// Measures the highlights of `scene`'s glossy shapes under `plan` (module docs). Errors
/// come before any bake for what can be checked first: a probe count of 0, a scene without
/// light or glossy shape, a given file of another scene.
pub fn highlight_benchmark(
    scene: &Scene,
    plan: &BakePlan,
    params: &HighlightParams,
    cancel: &AtomicBool,
) -> Result<HighlightReport> {
    if params.reference_spp == 0 {
        bail!("reference spp 0: the reference needs at least one path per probe");
    }
    if let FieldFiles::Given { raw, slf } = &params.files {
        check_raw_scene(raw, scene)?;
        if let Some(slf) = slf {
            check_slf_scene(slf, scene)?;
        }
    }
    let set = highlight_probes(scene, plan, params.points, params.seed)?;
    let out = &params.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let field = light_field(scene, plan, params, cancel)?;
    let rays: Vec<ProbeRay> = set.probes.iter().map(|p| p.ray).collect();
    if params.progress {
        eprintln!(
            "reference: {} probes at {} paths each",
            rays.len(),
            params.reference_spp
        );
    }
    let reference = reference(scene, &rays, params.reference_spp, params.seed, cancel)?;
    let raw = probe(scene, &rays, ProbeSource::Raw(&field.raw))?;
    let compressed = probe(scene, &rays, ProbeSource::Compressed(&field.slf))?;
    write_probe_csv(
        &out.join("probes.csv"),
        &ProbeRows {
            scene,
            probes: &set.probes,
            reference: &reference,
            raw: &raw,
            compressed: &compressed,
        },
    )?;
    let shapes = shape_reports(&set, &field, &reference, &raw, &compressed)?;
    let report = HighlightReport {
        scene: scene.name.clone(),
        scene_hash: scene.content_hash(),
        seed: params.seed,
        light_kind: set.light.light.kind(scene),
        light: set.light,
        field,
        probes: rays.len(),
        batches: reference.batches,
        spp_per_batch: reference.spp_per_batch,
        reference_seconds: reference.seconds,
        shapes,
        out: out.clone(),
    };
    let text = serde_json::to_string_pretty(&report.to_json())?;
    write_bytes_atomically(&out.join("highlight.json"), text.as_bytes())?;
    Ok(report)
}

/// Refuses a `.slfraw` baked from another scene, naming it.
fn check_raw_scene(raw: &Path, scene: &Scene) -> Result<()> {
    let hash = RawReader::open(raw)?.header().scene_hash;
    check_hash(raw, hash, scene)
}

/// Refuses a `.slf` compressed from a bake of another scene, naming it.
fn check_slf_scene(slf: &Path, scene: &Scene) -> Result<()> {
    let hash = SlfReader::open(slf)?.header().scene_hash;
    check_hash(slf, hash, scene)
}

fn check_hash(path: &Path, hash: u64, scene: &Scene) -> Result<()> {
    if hash != scene.content_hash() {
        bail!(
            "{} was baked from another scene (scene hash {hash:016x}; scene {:?} has {:016x}, \
             its environment included): give the files of this scene",
            path.display(),
            scene.name,
            scene.content_hash()
        );
    }
    Ok(())
}

/// The raw and compressed files to measure: given, reused or baked and compressed now.
fn light_field(
    scene: &Scene,
    plan: &BakePlan,
    params: &HighlightParams,
    cancel: &AtomicBool,
) -> Result<FieldReport> {
    let out = &params.out;
    let (raw, slf, origin) = match &params.files {
        FieldFiles::Given { raw, slf } => (raw.clone(), slf.clone(), FieldOrigin::Given),
        FieldFiles::Bake { reuse } => {
            let raw = out.join("highlight.slfraw");
            let origin = if *reuse && is_bake_of(&raw, scene, plan) {
                FieldOrigin::Reused
            } else {
                bake_into(scene, plan, &raw, params.progress, cancel)?
            };
            (raw, None, origin)
        }
    };
    let (slf, compress_seconds) = match slf {
        Some(slf) => (slf, None),
        None => {
            let slf = out.join("highlight.slf");
            if params.progress {
                eprintln!("compressing {} on the CPU", raw.display());
            }
            // The reflected map's fill reads the scene's geometry.
            let options =
                CompressOptions::new(Backend::Cpu).with_scene(std::sync::Arc::new(scene.clone()));
            let report = compress_file(&raw, &slf, &options, cancel)?;
            (slf, Some(report.shape_seconds().iter().sum()))
        }
    };
    let quality = RawReader::open(&raw)?.header().quality.clone();
    Ok(FieldReport {
        raw,
        slf,
        origin,
        compress_seconds,
        quality,
    })
}

/// Whether `raw` is a whole fixed-sample bake of `scene` and `plan`.
fn is_bake_of(raw: &Path, scene: &Scene, plan: &BakePlan) -> bool {
    let expected = raw_header_with(scene, plan, None);
    RawReader::open(raw).is_ok_and(|reader| {
        let header = reader.header();
        header.scene_hash == expected.scene_hash && header.settings_hash == expected.settings_hash
    })
}

/// Bakes `plan` at its fixed samples into `raw`.
fn bake_into(
    scene: &Scene,
    plan: &BakePlan,
    raw: &Path,
    progress: bool,
    cancel: &AtomicBool,
) -> Result<FieldOrigin> {
    let options = BakeOptions {
        output: raw.to_path_buf(),
        fresh: true,
        progress,
        shard: None,
    };
    let bake = bake_adaptive(scene, plan, &options, None, cancel)?;
    if bake.cancelled || cancel.load(Ordering::SeqCst) {
        bail!("interrupted during the bake");
    }
    Ok(FieldOrigin::Baked {
        seconds: bake.elapsed.as_secs_f64(),
        paths: bake.paths,
    })
}

/// Every glossy shape's figures, with its settings as the files hold them.
fn shape_reports(
    set: &ProbeSet,
    field: &FieldReport,
    reference: &figures::Reference,
    raw: &[glam::Vec3],
    compressed: &[glam::Vec3],
) -> Result<Vec<ShapeReport>> {
    let raw_shapes = RawReader::open(&field.raw)?.header().shapes.clone();
    let slf = SlfReader::open(&field.slf)?;
    Ok(set
        .shapes
        .iter()
        .map(|draw| {
            let figures = |class| class_figures(set, draw.shape, class, reference, raw, compressed);
            ShapeReport {
                draw: draw.clone(),
                settings: raw_shapes
                    .iter()
                    .find(|s| s.name == draw.name)
                    .map(|s| s.settings),
                compression: slf
                    .shapes()
                    .iter()
                    .find(|(info, _)| info.name == draw.name)
                    .map(|(info, _)| info.settings.compression),
                classes: [figures(ProbeClass::Mirror), figures(ProbeClass::Off)],
            }
        })
        .collect())
}
