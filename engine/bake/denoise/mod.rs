//! A texture-space denoiser for the raw bake (issue 15 item 3): per shape and per direction
//! cell (a column of F), an edge-aware à-trous wavelet filter over the shape's X×Y texels,
//! guided by the position map and the surface albedo, never across UV charts or shapes.
//!
//! # Where it runs, and why there
//!
//! On the compression input: [`crate::pipeline::compress_file`] reads a shape of the raw bake,
//! denoises it in memory when [`crate::pipeline::CompressOptions::denoise`] asks, and
//! compresses that. The `.slfraw` keeps the unbiased estimate (resume, shards, merge, the
//! adaptive statistics and the viewer's error view all stay about what the path tracer
//! computed), and the filter is cheap beside the bake, so it can be switched without baking
//! again. A denoised result names itself: its settings hash is [`denoised_settings_hash`] of
//! the bake's, so a cache key or a file check never mistakes one for the other. To look at
//! the denoised bake alone, `slfvk denoise in.slfraw -o out.slfraw` writes it as a raw bake
//! ([`denoise_raw_file`]) that `slfvk render --slfraw` draws.
//!
//! # Guides
//!
//! From the shape's position map ([`ShapeGuide`]): each texel's kind, its UV chart (the
//! connected component, through shared lightmap-UV edges, of the triangle its sample lies on),
//! world position, shading normal, and albedo (base colour × base-colour texture at the texel's
//! UV, as the path tracer shades it; normal maps are not looked at).
//!
//! # The filter
//!
//! Per cell, the radiance of every covered texel is divided by its albedo and by its coverage
//! (the fraction of the cell's s×s sub-directions above the geometric surface: the bake counts
//! the rest zero, DESIGN §1), giving an irradiance-like value that is smooth across texture
//! detail: a checker wall filters as one flat wall and gets its checker back when the value is
//! multiplied by the albedo again, which is why demodulation is on by default. Then
//! [`DenoiseParams::levels`] levels of the à-trous transform (Dammertz et al. 2010, as in SVGF,
//! Schied et al. 2017): level i averages the 5×5 taps 2^i texels apart with the B3-spline
//! kernel times
//!
//! - position: exp(−|x_p − x_q|² / 2(σ_x·2^i·t)²), t the median world distance between adjacent
//!   texels of the shape: guards against UV distortion and folds;
//! - normal: max(0, n_p·n_q)^σ_n: creases and the far side of a sphere;
//! - albedo: exp(−|a_p − a_q|² / 2σ_a²): a safeguard where demodulation is imperfect;
//! - luminance: exp(−|ℓ_p − ℓ_q| / (σ_ℓ·σ_p)), σ_p the standard deviation of the centre's
//!   demodulated luminance: neighbours that differ by much more than the noise are real
//!   detail (a shadow edge, a highlight) and are left out.
//!
//! Each level carries the variance along, Σw²σ_q²/(Σw)², so later levels stop on the noise
//! that is left, not the noise that was. Texel pairs of different charts have weight zero
//! (and shapes are filtered apart), so charts never mix, whatever the guides say. Texels with
//! no coverage of the cell (zero by construction) are neither filtered nor read.
//!
//! # Noise
//!
//! With the bake's per-cell relative standard errors (the adaptive bake's statistics, an
//! `Option<&[f32]>`, m·n values) a texel's σ is its error times its luminance. Without them
//! one relative level per cell is estimated from the data: the residual of each texel against
//! the mean of its same-chart 4-neighbours, relative to that mean and scaled by √(1 + 1/k) for
//! k neighbours, and σ_rel = 1.4826·median|r| (the MAD, so edges and fireflies do not inflate
//! it). Either way σ_p = σ_rel·max(ℓ_p, median of its 3×3 same-chart neighbourhood): a
//! firefly gets a σ in proportion to its own value and is averaged away, a dark speckle gets
//! its neighbourhood's σ and is pulled up, instead of each protecting itself as an "edge".
//! The firefly rule holds where σ_ℓ·σ_rel is about 1 or more (a low-spp bake, σ_rel ≳ 25%);
//! in a cleaner cell a texel many times brighter than its neighbours is kept as detail.
//!
//! # Energy
//!
//! The luminance weight is asymmetric on purpose, and that alone would lose energy: a
//! firefly's neighbours leave it out while it averages them in, so the rare paths' light (on
//! `cornell-metal.gltf`, caustics off the metal spheres) would vanish, about 4% of the image's
//! mean at draft. After the last level each chart's values are therefore scaled so that its
//! total luminance over its filtered texels equals the bake's: the rare paths' energy is
//! spread over their chart instead of lost. Measured at draft on `cornell-metal.gltf` this
//! also gave the lowest wall error of the variants tried (BENCHMARKS.md, "Denoising").
//!
//! # Borders, gutter, empty texels
//!
//! Only covered texels are filtered. A gutter texel is refilled, after filtering, from the
//! nearest covered texel of its own chart (its demodulated value times the gutter texel's own
//! albedo and coverage), so bilinear reconstruction at a chart border reads the chart's own
//! denoised radiance. Empty texels keep their baked value (zero, no sample).
//!
//! # Which shapes
//!
//! By default only view-independent shapes (one direction cell: the diffuse walls) are
//! filtered. On a view-dependent shape each cell's image over the texels holds the highlight
//! as a few bright texels, which the filter reads as fireflies and flattens: on
//! `cornell-metal.gltf` at draft that lowered the metal spheres' brightness by several percent
//! and raised their error, where the walls' error fell to less than a third
//! (BENCHMARKS.md, "Denoising"). [`DenoiseParams::view_dependent`] filters them too.
//!
//! # Cost
//!
//! The geometric weights do not depend on the cell: for a shape of several cells
//! [`ShapeGuide`] computes them once, 25 per texel and level (400 bytes per texel at the
//! default 4 levels, at most a few times the matrix itself for Z·W ≥ 8 cells). A shape of one
//! cell computes each level's as it filters it and drops it (100 bytes per texel at a time).
//! Filtering costs 25 taps per texel, level and cell, in parallel over cells and over texels.
//!
//! # Determinism
//!
//! The filter has no random numbers; cells and the texels of a level are filtered in
//! parallel, each into its own slot, and each chart's energy is summed in texel order, so the
//! result is bit-identical for any thread count.
#![forbid(unsafe_code)]

mod filter;
mod guide;

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{bail, ensure, Context, Result};
use rayon::prelude::*;

pub use guide::ShapeGuide;

use crate::bake::position_map::{rasterize, PositionMapParams};
use crate::math::hash_words;
use crate::scene::Scene;
use crate::slf::raw::{RawHeader, RawReader, RawWriter};

/// Settings of the filter (module docs: "The filter").
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DenoiseParams {
    /// À-trous levels; level i reaches 2^(i+1) texels. Default 4 (a 31-texel footprint).
    pub levels: u32,
    /// σ_ℓ: how many standard deviations of the centre's noise a neighbour's luminance may
    /// differ by before it is left out. Default 4.
    pub sigma_luminance: f32,
    /// σ_x: the position weight's width in tap spacings (2^i texel spacings at level i).
    /// Default 2.
    pub sigma_position: f32,
    /// σ_n: the exponent of the normal weight max(0, n_p·n_q)^σ_n. Default 32.
    pub normal_power: f32,
    /// σ_a: the albedo weight's width in linear albedo. Default 0.1.
    pub sigma_albedo: f32,
    /// Filter radiance divided by albedo (and multiply back). Default `true`.
    pub demodulate: bool,
    /// Filter view-dependent shapes (more than one direction cell) too. Default `false`: on
    /// the measured scenes it raised their error (BENCHMARKS.md, "Denoising"; module docs,
    /// "Which shapes").
    pub view_dependent: bool,
}

impl Default for DenoiseParams {
    fn default() -> Self {
        Self {
            levels: 4,
            sigma_luminance: 4.0,
            sigma_position: 2.0,
            normal_power: 32.0,
            sigma_albedo: 0.1,
            demodulate: true,
            view_dependent: false,
        }
    }
}

/// The most levels accepted (a 2^13-texel step is beyond any map's side that fits in memory).
pub const MAX_LEVELS: u32 = 12;

impl DenoiseParams {
    /// Errors on a setting outside its range, naming it.
    pub fn check(&self) -> Result<()> {
        ensure!(
            (1..=MAX_LEVELS).contains(&self.levels),
            "denoise levels {} is outside 1..={MAX_LEVELS}",
            self.levels
        );
        for (name, value) in [
            ("sigma_luminance", self.sigma_luminance),
            ("sigma_position", self.sigma_position),
            ("normal_power", self.normal_power),
            ("sigma_albedo", self.sigma_albedo),
        ] {
            ensure!(
                value.is_finite() && value > 0.0,
                "denoise {name} {value} must be positive and finite"
            );
        }
        Ok(())
    }

    /// The words a denoised result's settings hash adds to the bake's.
    fn hash_words(&self) -> [u64; 7] {
        [
            u64::from(self.levels),
            u64::from(self.sigma_luminance.to_bits()),
            u64::from(self.sigma_position.to_bits()),
            u64::from(self.normal_power.to_bits()),
            u64::from(self.sigma_albedo.to_bits()),
            u64::from(self.demodulate),
            u64::from(self.view_dependent),
        ]
    }
}

/// Tags a settings hash as denoised (an arbitrary constant: "denoise" in ASCII).
const DENOISE_TAG: u64 = 0x0064_656e_6f69_7365;

/// The settings hash of a result denoised with `params` from a bake of `settings_hash`.
pub fn denoised_settings_hash(settings_hash: u64, params: &DenoiseParams) -> u64 {
    let mut words = vec![settings_hash, DENOISE_TAG];
    words.extend(params.hash_words());
    hash_words(&words)
}

/// One shape's matrix `data` (m·n·3 floats, row-major: the raw bake's layout) denoised over
/// `guide` (module docs); `relative_error`: the bake's relative standard error per cell (m·n)
/// when it has one. A view-dependent shape comes back as it is unless
/// [`DenoiseParams::view_dependent`].
pub fn denoise_shape(
    guide: &ShapeGuide,
    data: &[f32],
    relative_error: Option<&[f32]>,
    params: &DenoiseParams,
) -> Result<Vec<f32>> {
    params.check()?;
    let (m, n) = (guide.texels(), guide.columns());
    ensure!(
        data.len() == m * n * 3,
        "denoise: a matrix of {} floats for {m} texels × {n} directions × RGB",
        data.len()
    );
    if n > 1 && !params.view_dependent {
        return Ok(data.to_vec());
    }
    if let Some(errors) = relative_error {
        ensure!(
            errors.len() == m * n,
            "denoise: {} relative errors for {m} texels × {n} directions",
            errors.len()
        );
    }
    let columns: Vec<Vec<glam::Vec3>> = (0..n)
        .into_par_iter()
        .map(|c| filter::filter_column(guide, data, c, relative_error, params))
        .collect();
    let mut out = vec![0f32; data.len()];
    for (c, column) in columns.iter().enumerate() {
        for (t, value) in column.iter().enumerate() {
            out[(t * n + c) * 3..][..3].copy_from_slice(&value.to_array());
        }
    }
    Ok(out)
}

/// The guides of every shape of a raw bake of `scene`, in the bake's order: each shape found
/// by name, its position map rasterised at the bake's X×Y as the planner does.
pub fn bake_guides(
    scene: &Scene,
    header: &RawHeader,
    params: &DenoiseParams,
) -> Result<Vec<ShapeGuide>> {
    header
        .shapes
        .iter()
        .map(|info| {
            let Some(shape) = scene.shapes.iter().find(|s| s.name == info.name) else {
                bail!(
                    "the bake's shape {:?} is not in scene {:?}: denoise with the scene it was \
                     baked from",
                    info.name,
                    scene.name
                );
            };
            let grid = info.settings.grid;
            let map = rasterize(shape, grid.x, grid.y, &PositionMapParams::default())
                .with_context(|| format!("position map of shape {:?}", shape.name))?;
            ShapeGuide::new(scene, shape, &map, info.settings.directions(), params)
        })
        .collect()
}

/// Writes `input` (a raw bake of `scene`) denoised to the raw bake `output`, with the settings
/// hash [`denoised_settings_hash`]; stops before the next shape once `cancel` is set, without
/// writing `output`. Returns the seconds spent filtering.
pub fn denoise_raw_file(
    scene: &Scene,
    input: &Path,
    output: &Path,
    params: &DenoiseParams,
    cancel: &AtomicBool,
) -> Result<f64> {
    let reader = RawReader::open(input)?;
    ensure!(
        reader.header().scene_hash == scene.content_hash(),
        "{} was baked from another scene (scene hash {:016x}; scene {:?} has {:016x})",
        input.display(),
        reader.header().scene_hash,
        scene.name,
        scene.content_hash()
    );
    let guides = bake_guides(scene, reader.header(), params)
        .with_context(|| format!("denoising {}", input.display()))?;
    let mut header = reader.header().clone();
    header.settings_hash = denoised_settings_hash(header.settings_hash, params);
    let mut writer = RawWriter::open(output, &header, true)?;
    let mut seconds = 0.0;
    for (index, guide) in guides.iter().enumerate() {
        if cancel.load(Ordering::SeqCst) {
            bail!("interrupted: {} was not written", output.display());
        }
        let data = reader.read_shape(index)?;
        let start = std::time::Instant::now();
        let stats = reader.cell_stats(index)?;
        let errors = stats.as_ref().map(|s| s.relative_error.as_slice());
        let denoised = denoise_shape(guide, &data, errors, params)
            .with_context(|| format!("denoising shape {:?}", header.shapes[index].name))?;
        seconds += start.elapsed().as_secs_f64();
        writer.write_rows(index, 0, &denoised)?;
    }
    writer.finish()?;
    Ok(seconds)
}
