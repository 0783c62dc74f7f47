//! `slfvk bench chain`: the whole chain's picture against a path-traced ground truth. One
//! scene is planned at a quality, baked (fixed or adaptive sampling), compressed on the CPU,
//! and looked up through the scene camera at every pixel centre, as the raster renderer
//! samples; the raw bake is looked up the same way, so the error the bake leaves and the error
//! compression adds are told apart.
//!
//! The ground truth is [`crate::bench::accuracy::truth`]'s pixel-centre image: `truth_spp`
//! paths of L(x→ω) at each pixel's first hit, with the reference integrator (every strategy,
//! the safety bounce cap), cached in the output folder by scene hash and settings, so a second
//! run of other bake settings reuses it. Only *light-field pixels* are measured: the first hit
//! is a baked shape's front face and not an emitter (an emitter's radiance is its own, not a
//! result of the bake). Figures, each over those pixels:
//!
//! - relative RMSE √(Σ‖L − L̃‖² / Σ‖L̃‖²) of the linear radiance, all of them and split into
//!   diffuse shapes (one direction per point) and view-dependent ones;
//! - PSNR of the tone-mapped image (exposure 0), what a person sees;
//! - the mean ratio Σ lum(L) / Σ lum(L̃) (bias shows here, noise mostly averages out);
//! - *speckles*: diffuse-shape pixels whose luminance exceeds by more than half (and by more
//!   than 1% of the mean) both the median of their 7×7 neighbours on the same shape in the
//!   image and the truth at the pixel: isolated bright dots the truth lacks, the coloured dots
//!   of a path tracer's rare paths (the truth's own rare bright pixels are no dots of the
//!   image, so they make none).
//!
//! Beside them, the truth's own noise over the same pixels (all, diffuse, view-dependent):
//! √(Σ‖d‖²/4 / Σ‖L̃‖²), d the difference of its two halves' means, the relative RMSE a perfect
//! light field would still show against it. An error near it is converged as far as this truth
//! can tell.
//!
//! The output folder gets `truth.png`, `raw.png` and `chain.png` (light-field pixels looked up,
//! the others copied from the truth), the bake and the `.slf`.
//!
//! With [`ChainParams::denoise`] the same bake is also denoised ([`crate::bake::denoise`]) and
//! measured both ways again (`raw-denoised.png`, `chain-denoised.png`): the denoiser's effect
//! at equal bake time.
#![forbid(unsafe_code)]

use super::accuracy::measure::{errors, field_image, load_maps};
use super::accuracy::sweep::Lookup;
use super::accuracy::truth::{ground_truth, Truth, TruthDesc};
use crate::bake::adaptive::{luminance, Adaptive, AdaptiveSummary};
use crate::bake::denoise::{denoise_raw_file, DenoiseParams};
use crate::bake::plan::BakePlan;
use crate::bake::run::{bake_adaptive, raw_header_with, BakeOptions, BakeReport};
use crate::pipeline::{compress_file, Backend, CompressOptions};
use crate::render::image_file::Image;
use crate::scene::Scene;
use crate::slf::lookup::{interpolate, RawTable};
use crate::slf::raw::RawReader;
use crate::trace::integrator::{Integrator, PathParams};
use anyhow::{bail, Context, Result};
use glam::Vec3;
use rayon::prelude::*;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// A speckle is a diffuse-shape pixel brighter than its neighbourhood by more than this share.
const SPECKLE_EXCESS: f32 = 0.5;
/// The neighbourhood of a speckle: (2r + 1)² pixels, wide enough that a hot draft texel
/// (about 3 pixels across at 128², spread by the bilinear lookup) is not its own median.
const SPECKLE_RADIUS: usize = 3;

/// What to measure.
#[derive(Clone, Debug)]
pub struct ChainParams {
    /// Size of the pixel-centre image.
    pub width: u32,
    pub height: u32,
    /// Paths per pixel of the ground truth.
    pub truth_spp: u32,
    pub seed: u64,
    /// Adaptive sampling (`None`: the plan's fixed samples).
    pub adaptive: Option<Adaptive>,
    /// Output folder (created).
    pub out: PathBuf,
    pub progress: bool,
    /// Also measure the bake denoised with these settings (`None`: only as baked).
    pub denoise: Option<DenoiseParams>,
    /// Measure the bake already in the output folder (`chain.slfraw`) when it is one of this
    /// scene and plan, instead of baking again (a preview bake takes minutes).
    pub reuse_bake: bool,
}

/// The errors of one image against the truth (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImageErrors {
    pub rel_rmse: f64,
    pub diffuse_rel_rmse: f64,
    pub glossy_rel_rmse: f64,
    pub psnr_db: f64,
    pub mean_ratio: f64,
    pub speckles: usize,
}

/// What a chain run measured.
#[derive(Clone, Debug)]
pub struct ChainReport {
    pub quality: String,
    pub truth_line: String,
    /// Measured pixels: all, and on diffuse shapes.
    pub pixels: usize,
    pub diffuse_pixels: usize,
    pub bake_seconds: f64,
    pub bake_paths: u64,
    /// Whether the bake in the output folder was measured instead of a new one.
    pub bake_reused: bool,
    pub adaptive: Option<AdaptiveSummary>,
    pub compress_seconds: f64,
    /// The truth's own noise (module docs): all, diffuse and view-dependent pixels.
    pub truth_floor: [f64; 3],
    /// The raw bake and the compressed file, looked up.
    pub raw: ImageErrors,
    pub compressed: ImageErrors,
    /// The same, denoised, when asked.
    pub denoised: Option<Denoised>,
    pub out: PathBuf,
}

/// The bake's figures denoised ([`ChainParams::denoise`]).
#[derive(Clone, Copy, Debug)]
pub struct Denoised {
    /// Seconds of filtering the raw bake (every shape).
    pub seconds: f64,
    pub raw: ImageErrors,
    pub compressed: ImageErrors,
}

/// A measured pixel and whether its shape is view-dependent.
#[derive(Clone, Copy)]
pub(crate) struct Measured {
    pub(crate) pixel: usize,
    pub(crate) shape: usize,
    pub(crate) glossy: bool,
}

/// Bakes `plan`, compresses it and measures both against the ground truth.
pub fn chain_benchmark(
    scene: &Scene,
    plan: &BakePlan,
    params: &ChainParams,
    cancel: &AtomicBool,
) -> Result<ChainReport> {
    let out = &params.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let (truth, truth_line) = chain_truth(scene, plan, params)?;
    let measured = measured_pixels(scene, plan, &truth);
    if measured.is_empty() {
        bail!("the camera sees no light-field pixel that is not an emitter: nothing to measure");
    }
    let raw = out.join("chain.slfraw");
    let reused = params.reuse_bake && is_bake_of(&raw, scene, plan, params.adaptive.as_ref());
    let bake = if reused {
        BakeReport::default()
    } else {
        let options = BakeOptions {
            output: raw.clone(),
            fresh: true,
            progress: params.progress,
            shard: None,
        };
        bake_adaptive(scene, plan, &options, params.adaptive, cancel)?
    };
    if bake.cancelled {
        bail!("interrupted during the bake");
    }
    let slf = out.join("chain.slf");
    let options = CompressOptions::new(Backend::Cpu).with_scene(Arc::new(scene.clone()));
    let compress = compress_file(&raw, &slf, &options, cancel)?;
    let raw_image = raw_lookups(scene, &raw, &truth)?;
    let chain_image = slf_lookups(scene, &slf, &truth)?;
    write_png(&truth.image, params, &out.join("truth.png"))?;
    write_png(&raw_image, params, &out.join("raw.png"))?;
    write_png(&chain_image, params, &out.join("chain.png"))?;
    let denoised = match &params.denoise {
        Some(denoise) => Some(denoised_figures(
            scene, &raw, denoise, params, &truth, &measured, cancel,
        )?),
        None => None,
    };
    Ok(ChainReport {
        quality: plan.quality.name().to_string(),
        truth_line,
        pixels: measured.len(),
        diffuse_pixels: measured.iter().filter(|m| !m.glossy).count(),
        bake_seconds: bake.elapsed.as_secs_f64(),
        bake_paths: bake.paths,
        bake_reused: reused,
        adaptive: bake.adaptive,
        compress_seconds: compress.shape_seconds().iter().sum(),
        truth_floor: truth_floor(&measured, &truth),
        raw: image_errors(&measured, &raw_image, &truth.image, params.width),
        compressed: image_errors(&measured, &chain_image, &truth.image, params.width),
        denoised,
        out: out.clone(),
    })
}

/// Whether `raw` is a whole bake of `scene` and `plan` (sampled under `adaptive`).
pub(crate) fn is_bake_of(
    raw: &Path,
    scene: &Scene,
    plan: &BakePlan,
    adaptive: Option<&Adaptive>,
) -> bool {
    let expected = raw_header_with(scene, plan, adaptive);
    RawReader::open(raw).is_ok_and(|reader| {
        let header = reader.header();
        header.scene_hash == expected.scene_hash && header.settings_hash == expected.settings_hash
    })
}

/// The bake `raw` denoised with `denoise`, alone and compressed, measured as the bake is.
fn denoised_figures(
    scene: &Scene,
    raw: &Path,
    denoise: &DenoiseParams,
    params: &ChainParams,
    truth: &Truth,
    measured: &[Measured],
    cancel: &AtomicBool,
) -> Result<Denoised> {
    let out = &params.out;
    let raw_denoised = out.join("chain-denoised.slfraw");
    let seconds = denoise_raw_file(scene, raw, &raw_denoised, denoise, cancel)?;
    // The denoised bake compressed as it is: what `compress --denoise on` makes of `raw`,
    // without filtering it a second time.
    let slf = out.join("chain-denoised.slf");
    let options = CompressOptions::new(Backend::Cpu).with_scene(Arc::new(scene.clone()));
    compress_file(&raw_denoised, &slf, &options, cancel)?;
    let raw_image = raw_lookups(scene, &raw_denoised, truth)?;
    let chain_image = slf_lookups(scene, &slf, truth)?;
    write_png(&raw_image, params, &out.join("raw-denoised.png"))?;
    write_png(&chain_image, params, &out.join("chain-denoised.png"))?;
    Ok(Denoised {
        seconds,
        raw: image_errors(measured, &raw_image, &truth.image, params.width),
        compressed: image_errors(measured, &chain_image, &truth.image, params.width),
    })
}

/// The truth image with its light-field pixels looked up in the `.slf` `slf`.
pub(crate) fn slf_lookups(scene: &Scene, slf: &Path, truth: &Truth) -> Result<Vec<Vec3>> {
    let maps = load_maps(scene, slf)?;
    Ok(field_image(&maps, truth, Lookup::Interpolated))
}

/// The ground truth for the plan's shapes (cached in the output folder) and its description.
pub(crate) fn chain_truth(
    scene: &Scene,
    plan: &BakePlan,
    params: &ChainParams,
) -> Result<(Truth, String)> {
    let max_bounces = PathParams::default().max_bounces;
    let desc = TruthDesc {
        width: params.width,
        height: params.height,
        spp: params.truth_spp,
        probes: 0,
        seed: params.seed,
        max_bounces,
    };
    let field_shapes: Vec<usize> = plan.shapes.iter().map(|p| p.shape).collect();
    let integrator = Integrator::with_max_bounces(scene, max_bounces);
    if params.progress {
        eprintln!(
            "ground truth: {}×{} pixel centres at {} paths",
            desc.width, desc.height, desc.spp
        );
    }
    let truth = ground_truth(&integrator, &field_shapes, &desc, &params.out)?;
    let line = format!(
        "{}×{} pixel centres at {} paths, {} ({:.1} s, {:.2} Mpaths/s)",
        desc.width,
        desc.height,
        desc.spp,
        if truth.cached {
            "from the cache"
        } else {
            "computed now"
        },
        truth.seconds,
        truth.paths_per_second() * 1e-6
    );
    Ok((truth, line))
}

/// The light-field pixels that are not emitters, with whether their shape is view-dependent.
pub(crate) fn measured_pixels(scene: &Scene, plan: &BakePlan, truth: &Truth) -> Vec<Measured> {
    truth
        .pixels
        .iter()
        .enumerate()
        .filter_map(|(pixel, q)| {
            let query = (*q)?;
            let shape = &scene.shapes[query.shape];
            let emissive = scene.materials[shape.material].is_emissive();
            let planned = plan.shapes.iter().find(|p| p.shape == query.shape)?;
            (!emissive).then_some(Measured {
                pixel,
                shape: query.shape,
                glossy: planned.view_dependent,
            })
        })
        .collect()
}

/// The truth image with its light-field pixels looked up in the raw bake `raw`.
pub(crate) fn raw_lookups(scene: &Scene, raw: &Path, truth: &Truth) -> Result<Vec<Vec3>> {
    let reader = RawReader::open(raw)?;
    let header = reader.header().clone();
    let mut shapes: Vec<Option<(usize, Vec<f32>)>> = vec![None; scene.shapes.len()];
    for (index, info) in header.shapes.iter().enumerate() {
        let Some(shape) = scene.shapes.iter().position(|s| s.name == info.name) else {
            bail!(
                "{}: shape {:?} is not in the scene",
                raw.display(),
                info.name
            );
        };
        shapes[shape] = Some((index, reader.read_shape(index)?));
    }
    Ok(truth
        .pixels
        .par_iter()
        .zip(&truth.image)
        .map(|(q, t)| {
            let Some(q) = q else { return *t };
            let Some((index, data)) = &shapes[q.shape] else {
                return Vec3::ZERO;
            };
            let table = RawTable {
                settings: header.shapes[*index].settings,
                data,
            };
            interpolate(&table, q.uv, q.wo, q.normal)
        })
        .collect())
}

/// The truth's own noise (module docs) over the measured pixels: all, diffuse, view-dependent.
fn truth_floor(measured: &[Measured], truth: &Truth) -> [f64; 3] {
    let floor = |glossy: Option<bool>| {
        let pixels = measured
            .iter()
            .filter(|m| glossy.is_none_or(|g| m.glossy == g));
        truth.floor_over(pixels.map(|m| m.pixel))
    };
    [floor(None), floor(Some(false)), floor(Some(true))]
}

/// The errors of `image` against `truth` over the measured pixels.
pub(crate) fn image_errors(
    measured: &[Measured],
    image: &[Vec3],
    truth: &[Vec3],
    width: u32,
) -> ImageErrors {
    let pick = |glossy: Option<bool>| -> (Vec<Vec3>, Vec<Vec3>) {
        measured
            .iter()
            .filter(|m| glossy.is_none_or(|g| m.glossy == g))
            .map(|m| (image[m.pixel], truth[m.pixel]))
            .unzip()
    };
    let (all, all_truth) = pick(None);
    let (diffuse, diffuse_truth) = pick(Some(false));
    let (glossy, glossy_truth) = pick(Some(true));
    let (rel_rmse, psnr_db) = errors(&all, &all_truth);
    let sum = |v: &[Vec3]| v.iter().map(|c| f64::from(luminance(*c))).sum::<f64>();
    let rmse_or_zero = |a: &[Vec3], t: &[Vec3]| if a.is_empty() { 0.0 } else { errors(a, t).0 };
    ImageErrors {
        rel_rmse,
        diffuse_rel_rmse: rmse_or_zero(&diffuse, &diffuse_truth),
        glossy_rel_rmse: rmse_or_zero(&glossy, &glossy_truth),
        psnr_db,
        mean_ratio: sum(&all) / sum(&all_truth).max(f64::MIN_POSITIVE),
        speckles: speckles(measured, image, truth, width),
    }
}

/// The speckles of `image` (see the module docs): diffuse-shape pixels brighter by more than
/// [`SPECKLE_EXCESS`] (and 1% of the mean) than both the median of their neighbours on the
/// same shape in the image and the truth at the pixel. The first makes it an isolated dot (the
/// truth's own rare bright pixels are no dots of the image), the second one the truth lacks
/// (a bright checker cell is in both).
fn speckles(measured: &[Measured], image: &[Vec3], truth: &[Vec3], width: u32) -> usize {
    let width = width as usize;
    let mut shape_of = vec![None; image.len()];
    for m in measured.iter().filter(|m| !m.glossy) {
        shape_of[m.pixel] = Some(m.shape);
    }
    let mean = measured
        .iter()
        .map(|m| luminance(truth[m.pixel]))
        .sum::<f32>()
        / measured.len().max(1) as f32;
    let height = image.len() / width.max(1);
    measured
        .par_iter()
        .filter(|m| !m.glossy)
        .filter(|m| {
            let (x, y) = (m.pixel % width, m.pixel / width);
            let mut near = Vec::new();
            for ny in y.saturating_sub(SPECKLE_RADIUS)..(y + SPECKLE_RADIUS + 1).min(height) {
                for nx in x.saturating_sub(SPECKLE_RADIUS)..(x + SPECKLE_RADIUS + 1).min(width) {
                    let q = ny * width + nx;
                    if q != m.pixel && shape_of[q] == Some(m.shape) {
                        near.push(luminance(image[q]));
                    }
                }
            }
            if near.len() < 8 {
                return false;
            }
            let mid = near.len() / 2;
            let median = *near.select_nth_unstable_by(mid, f32::total_cmp).1;
            let l = luminance(image[m.pixel]);
            let above = |reference: f32| l > (1.0 + SPECKLE_EXCESS) * reference + 0.01 * mean;
            above(median) && above(luminance(truth[m.pixel]))
        })
        .count()
}

fn write_png(pixels: &[Vec3], params: &ChainParams, path: &Path) -> Result<()> {
    let image = Image {
        width: params.width,
        height: params.height,
        pixels: pixels.to_vec(),
    };
    image.write(path, 0.0)
}

impl fmt::Display for ImageErrors {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(
            f,
            "relative RMSE {:.4} (diffuse {:.4}, glossy {:.4}), {:.2} dB, mean ratio {:.4}, {} speckles",
            self.rel_rmse,
            self.diffuse_rel_rmse,
            self.glossy_rel_rmse,
            self.psnr_db,
            self.mean_ratio,
            self.speckles
        )
    }
}

impl fmt::Display for ChainReport {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        writeln!(
            f,
            "quality {}; ground truth {}",
            self.quality, self.truth_line
        )?;
        writeln!(
            f,
            "measured {} light-field pixels ({} on diffuse shapes; emitters left out)",
            self.pixels, self.diffuse_pixels
        )?;
        if self.bake_reused {
            writeln!(
                f,
                "bake reused from the output folder; compression (CPU) {:.1} s",
                self.compress_seconds
            )?;
        } else {
            writeln!(
                f,
                "bake {:.1} s, {} paths; compression (CPU) {:.1} s",
                self.bake_seconds, self.bake_paths, self.compress_seconds
            )?;
        }
        if let Some(summary) = &self.adaptive {
            writeln!(f, "{}", summary.line(""))?;
        }
        let [all, diffuse, glossy] = self.truth_floor;
        writeln!(
            f,
            "truth's own noise: relative RMSE {all:.4} (diffuse {diffuse:.4}, glossy {glossy:.4})"
        )?;
        writeln!(f, "raw bake:   {}", self.raw)?;
        writeln!(f, "compressed: {}", self.compressed)?;
        if let Some(d) = &self.denoised {
            writeln!(f, "denoised ({:.2} s of filtering):", d.seconds)?;
            writeln!(f, "raw bake:   {}", d.raw)?;
            writeln!(f, "compressed: {}", d.compressed)?;
        }
        write!(
            f,
            "images: {} (truth.png, raw.png, chain.png)",
            self.out.display()
        )
    }
}
