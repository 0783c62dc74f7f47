//! One point of the ladder measured: a bake compressed on the CPU at one k, η and precision
//! (the measured glossy shapes overridden, every other shape at its plan's), read back as
//! stored, and its rows: per measured glossy shape and for all of them together.
//!
//! - Bytes and fetches come from the shape's [`ShapeLayout`] ([`super::cost`]).
//! - Eq. 2.4 and the matrix error are the figures [`compress_file`] reports against the
//!   compression input (for the reflected map: the bake with its cells below each texel
//!   filled). It measures Eq. 2.4 and the relative RMSE of the f32 maps, and the relative
//!   RMSE of the f16-rounded maps beside them; an f16 row's Eq. 2.4 is that relative RMSE
//!   squared times the input's energy Σ F², which is the f32 pair's Eq. 2.4 / relative RMSE².
//!   Shapes pool as Σ Eq. 2.4 / Σ energy.
//! - The image is `bench chain`'s lookups of the compressed file at the truth's pixel
//!   centres, its errors `bench chain`'s over the shape's measured light-field pixels.
//!
//! Each bake also gets rows of its own, uncompressed ([`raw_rows`], k = η = 0): the raw bake
//! looked up as `bench chain` looks it up, the image error its grid and noise leave before
//! any compression, the floor under that bake's curve. They are no GPU representation: their
//! bytes, fetches and matrix errors are 0.
#![forbid(unsafe_code)]

use super::cost::{fetches_per_pixel, gpu_bytes};
use super::rows::{RdRow, ShapeGrid, ALL_GLOSSY};
use crate::bake::plan::BakePlan;
use crate::bench::accuracy::measure::load_maps;
use crate::bench::accuracy::truth::Truth;
use crate::bench::chain::{image_errors, raw_lookups, slf_lookups, Measured};
use crate::pipeline::{compress_file, Backend, CompressOptions, TermsOverride};
use crate::render::raster::textures::ShapeLayout;
use crate::scene::Scene;
use crate::slf::compressed::{CompressedShapeInfo, Precision, ShapeFigures};
use anyhow::{bail, Context, Result};
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// A glossy shape the bench measures.
#[derive(Clone, Debug)]
pub struct GlossyShape {
    /// Its index in the scene.
    pub shape: usize,
    pub name: String,
}

/// What every point shares.
pub struct PointContext<'a> {
    pub scene: &'a Arc<Scene>,
    pub quality: &'a str,
    pub truth: &'a Truth,
    /// The measured light-field pixels (every shape's).
    pub measured: &'a [Measured],
    pub glossy: &'a [GlossyShape],
    /// Width of the truth's image.
    pub width: u32,
    pub seed: u64,
    /// Where each point's `.slf` is written (and overwritten by the next).
    pub scratch: PathBuf,
    pub cancel: &'a AtomicBool,
}

/// One compression setting of one bake.
#[derive(Clone, Copy, Debug)]
pub struct Point<'a> {
    /// The bake's name (`planner`, `latlong`) and its file.
    pub bake: &'a str,
    pub raw: &'a Path,
    pub terms: u32,
    pub clusters: u32,
    pub precision: Precision,
}

/// One shape's share of a point, before pooling.
struct ShapeFigure {
    row: RdRow,
    /// Σ F² of its compression input (NaN when its error figures cannot give it).
    energy: f64,
}

/// The rows of `point`: one per measured glossy shape, then [`ALL_GLOSSY`].
pub fn measure_point(ctx: &PointContext, point: &Point) -> Result<Vec<RdRow>> {
    let overrides = ctx
        .glossy
        .iter()
        .map(|g| TermsOverride {
            shape: Some(g.name.clone()),
            terms: Some(point.terms),
            clusters: Some(point.clusters),
        })
        .collect();
    let options = CompressOptions {
        precision: point.precision,
        seed: ctx.seed,
        overrides,
        ..CompressOptions::new(Backend::Cpu).with_scene(ctx.scene.clone())
    };
    let what = || {
        format!(
            "the {} bake at k {}, η {}, {}",
            point.bake, point.terms, point.clusters, point.precision
        )
    };
    let report = compress_file(point.raw, &ctx.scratch, &options, ctx.cancel)
        .with_context(|| format!("compressing {}", what()))?;
    let maps = load_maps(ctx.scene, &ctx.scratch)?;
    let image = slf_lookups(ctx.scene, &ctx.scratch, ctx.truth)?;
    let mut shapes = Vec::with_capacity(ctx.glossy.len());
    for g in ctx.glossy {
        let (info, data) = maps[g.shape].as_ref().with_context(|| {
            format!(
                "shape {:?} is missing from the compressed file of {}",
                g.name,
                what()
            )
        })?;
        let figures = report
            .shapes
            .iter()
            .find(|(i, _)| i.name == g.name)
            .map(|(_, f)| f)
            .with_context(|| format!("no figures of shape {:?} for {}", g.name, what()))?;
        let layout = ShapeLayout::new(info, data)?;
        let pixels = pixels_of(ctx.measured, |shape| shape == g.shape);
        shapes.push(shape_figure(
            ctx, point, info, figures, &layout, &pixels, &image,
        ));
    }
    let mut rows: Vec<RdRow> = shapes.iter().map(|s| s.row.clone()).collect();
    let pixels = pixels_of(ctx.measured, |shape| {
        ctx.glossy.iter().any(|g| g.shape == shape)
    });
    rows.push(pooled(ctx, &shapes, &pixels, &image)?);
    Ok(rows)
}

/// The rows of the raw bake `raw` of `plan` (module docs): per measured glossy shape, then
/// [`ALL_GLOSSY`].
pub fn raw_rows(ctx: &PointContext, bake: &str, plan: &BakePlan, raw: &Path) -> Result<Vec<RdRow>> {
    let image = raw_lookups(ctx.scene, raw, ctx.truth)?;
    let mut shapes = Vec::with_capacity(ctx.glossy.len());
    for g in ctx.glossy {
        let planned = plan
            .shapes
            .iter()
            .find(|p| p.shape == g.shape)
            .with_context(|| format!("shape {:?} is not in the {bake} plan", g.name))?;
        let settings = planned.settings;
        let pixels = pixels_of(ctx.measured, |shape| shape == g.shape);
        let (image_rel_rmse, image_psnr_db) = image_figures(ctx, &pixels, &image);
        let row = RdRow {
            scene: ctx.scene.name.clone(),
            quality: ctx.quality.to_string(),
            bake: bake.to_string(),
            shape: g.name.clone(),
            map: settings.grid.map.name().to_string(),
            grid: Some(ShapeGrid::of(&settings)),
            k_asked: 0,
            eta_asked: 0,
            k: None,
            eta: None,
            precision: Precision::F32,
            gpu_bytes: 0,
            fetches_per_pixel: 0,
            eq24_error: 0.0,
            matrix_rel_rmse: 0.0,
            pixels: pixels.len(),
            image_rel_rmse,
            image_psnr_db,
        };
        shapes.push(ShapeFigure { row, energy: 0.0 });
    }
    let mut rows: Vec<RdRow> = shapes.iter().map(|s| s.row.clone()).collect();
    let pixels = pixels_of(ctx.measured, |shape| {
        ctx.glossy.iter().any(|g| g.shape == shape)
    });
    rows.push(pooled(ctx, &shapes, &pixels, &image)?);
    Ok(rows)
}

/// The measured pixels whose shape `pick` picks.
fn pixels_of(measured: &[Measured], pick: impl Fn(usize) -> bool) -> Vec<Measured> {
    measured.iter().filter(|m| pick(m.shape)).copied().collect()
}

/// Relative RMSE and PSNR of `image` over `pixels` (NaN without any).
fn image_figures(ctx: &PointContext, pixels: &[Measured], image: &[Vec3]) -> (f64, f64) {
    if pixels.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let errors = image_errors(pixels, image, &ctx.truth.image, ctx.width);
    (errors.rel_rmse, errors.psnr_db)
}

/// Eq. 2.4, relative RMSE and energy Σ F² of the maps at `precision` (module docs).
fn matrix_figures(figures: &ShapeFigures, precision: Precision) -> (f64, f64, f64) {
    let energy = figures.eq24_error / (figures.relative_rmse * figures.relative_rmse);
    match precision {
        Precision::F32 => (figures.eq24_error, figures.relative_rmse, energy),
        Precision::F16 => {
            let rel = figures.f16_relative_rmse.unwrap_or(f64::NAN);
            (rel * rel * energy, rel, energy)
        }
    }
}

fn shape_figure(
    ctx: &PointContext,
    point: &Point,
    info: &CompressedShapeInfo,
    figures: &ShapeFigures,
    layout: &ShapeLayout,
    pixels: &[Measured],
    image: &[Vec3],
) -> ShapeFigure {
    let settings = info.settings;
    let (eq24_error, matrix_rel_rmse, energy) = matrix_figures(figures, point.precision);
    let (image_rel_rmse, image_psnr_db) = image_figures(ctx, pixels, image);
    let row = RdRow {
        scene: ctx.scene.name.clone(),
        quality: ctx.quality.to_string(),
        bake: point.bake.to_string(),
        shape: info.name.clone(),
        map: settings.grid.map.name().to_string(),
        grid: Some(ShapeGrid::of(&settings)),
        k_asked: point.terms,
        eta_asked: point.clusters,
        k: Some(settings.compression.k),
        eta: Some(settings.compression.clusters),
        precision: point.precision,
        gpu_bytes: gpu_bytes(layout, point.precision),
        fetches_per_pixel: fetches_per_pixel(layout),
        eq24_error,
        matrix_rel_rmse,
        pixels: pixels.len(),
        image_rel_rmse,
        image_psnr_db,
    };
    ShapeFigure { row, energy }
}

/// The [`ALL_GLOSSY`] row of `shapes`: bytes and Eq. 2.4 summed, the matrix error pooled by
/// energy, the most fetches of any shape, the image errors over all their pixels.
fn pooled(
    ctx: &PointContext,
    shapes: &[ShapeFigure],
    pixels: &[Measured],
    image: &[Vec3],
) -> Result<RdRow> {
    let Some(first) = shapes.first().map(|s| &s.row) else {
        bail!("no glossy shape to measure");
    };
    let rows = || shapes.iter().map(|s| &s.row);
    let same = |f: fn(&RdRow) -> Option<u32>| {
        let first = rows().next().and_then(f);
        rows().all(|r| f(r) == first).then_some(first).flatten()
    };
    let mut maps: Vec<&str> = Vec::new();
    for r in rows() {
        if !maps.contains(&r.map.as_str()) {
            maps.push(&r.map);
        }
    }
    let eq24: f64 = rows().map(|r| r.eq24_error).sum();
    let energy: f64 = shapes.iter().map(|s| s.energy).sum();
    let (image_rel_rmse, image_psnr_db) = image_figures(ctx, pixels, image);
    Ok(RdRow {
        shape: ALL_GLOSSY.to_string(),
        map: maps.join("+"),
        grid: None,
        k: same(|r| r.k),
        eta: same(|r| r.eta),
        gpu_bytes: rows().map(|r| r.gpu_bytes).sum(),
        fetches_per_pixel: rows().map(|r| r.fetches_per_pixel).max().unwrap_or(0),
        eq24_error: eq24,
        matrix_rel_rmse: if eq24 == 0.0 {
            0.0
        } else {
            (eq24 / energy).sqrt()
        },
        pixels: pixels.len(),
        image_rel_rmse,
        image_psnr_db,
        ..first.clone()
    })
}
