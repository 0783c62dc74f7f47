//! The limits every planned value is checked against ("Limits" in the planner's docs), and the
//! fit of the compression settings to a matrix that `slfvk compress` applies too.
#![forbid(unsafe_code)]

use anyhow::{bail, Result};

use crate::bake::position_map::{MAX_AXIS, MAX_TEXELS};
use crate::slf::settings::{Compression, Grid, Sampling, ShapeSettings};

/// The most directions Z·W of one shape.
pub const MAX_DIRECTIONS: u64 = 1 << 20;
/// The largest super-sampling factor s (s×s sub-directions per direction).
pub const MAX_S: u32 = 64;
/// The most paths per direction cell, s²·spp: sample indices of one cell's Sobol sequence
/// are `u32` (`sub-direction · spp + sample`), kept far from overflow.
pub const MAX_SUB_SAMPLES: u64 = 1 << 24;
/// The largest radiance matrix of one shape, X·Y·Z·W·3 f32 (32 GiB): compression holds a
/// shape's matrix in memory.
pub const MAX_MATRIX_BYTES: u64 = 1 << 35;

/// Rejects settings no bake can use, naming the shape, the value and the limit; clamps k and
/// η to what the matrix can use and returns why.
pub(super) fn validate(name: &str, settings: &mut ShapeSettings) -> Result<Vec<String>> {
    for (field, v) in settings.fields() {
        if v == 0 {
            bail!("shape {name:?}: {field} = 0 (every setting must be at least 1)");
        }
    }
    check_grid(name, &settings.grid)?;
    check_sampling(name, &settings.sampling)?;
    let grid = settings.grid;
    let (points, directions) = (grid.rows(), grid.columns());
    let bytes = points * directions * 12;
    if bytes > MAX_MATRIX_BYTES {
        bail!(
            "shape {name:?}: the radiance matrix of X×Y×Z×W = {}×{}×{}×{} RGB f32 would need {}, \
             more than the {} a shape may hold in memory to compress",
            grid.x,
            grid.y,
            grid.z,
            grid.w,
            gib(bytes),
            gib(MAX_MATRIX_BYTES)
        );
    }
    let Compression { k, clusters } = settings.compression;
    let fit = fit_compression(name, points, directions, k, clusters)?;
    settings.compression = fit.compression;
    Ok(fit.notes)
}

/// X and Y within the position map's limits, Z·W within [`MAX_DIRECTIONS`].
fn check_grid(name: &str, grid: &Grid) -> Result<()> {
    for (field, v) in [("x", grid.x), ("y", grid.y)] {
        if v > MAX_AXIS {
            bail!("shape {name:?}: {field} = {v} exceeds {MAX_AXIS} texels per axis");
        }
    }
    if grid.rows() > MAX_TEXELS {
        bail!(
            "shape {name:?}: X×Y = {}×{} exceeds {MAX_TEXELS} points",
            grid.x,
            grid.y
        );
    }
    if grid.columns() > MAX_DIRECTIONS {
        bail!(
            "shape {name:?}: Z×W = {}×{} exceeds {MAX_DIRECTIONS} directions",
            grid.z,
            grid.w
        );
    }
    Ok(())
}

/// s within [`MAX_S`], s²·spp within [`MAX_SUB_SAMPLES`].
fn check_sampling(name: &str, sampling: &Sampling) -> Result<()> {
    let Sampling { s, spp } = *sampling;
    if s > MAX_S {
        bail!("shape {name:?}: s = {s} exceeds {MAX_S}");
    }
    let sub_samples = u64::from(s) * u64::from(s) * u64::from(spp);
    if sub_samples > MAX_SUB_SAMPLES {
        bail!(
            "shape {name:?}: s²·spp = {s}²·{spp} = {sub_samples} paths per direction exceeds \
             {MAX_SUB_SAMPLES}"
        );
    }
    Ok(())
}

/// A byte count in GiB, for messages.
fn gib(bytes: u64) -> String {
    format!("{:.1} GiB", bytes as f64 / f64::from(1u32 << 30))
}

/// Compression settings that fit a matrix, and why they differ from those asked for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CompressionFit {
    /// The terms k and clusters η that fit.
    pub compression: Compression,
    /// One note per clamped value, naming the value asked for and the bound.
    pub notes: Vec<String>,
}

/// Clamps `terms` to the rank bound min(points, directions) and `clusters` to the points of
/// shape `shape`'s `points × directions` matrix: terms beyond the rank reconstruct nothing
/// (they would be zero maps) and a cluster needs a point, so the clamp loses nothing. Then
/// refuses settings whose view maps (η · directions · k RGB f32, seed Eq. 2.5) would exceed
/// [`MAX_MATRIX_BYTES`], naming k, η and the size. Zero is left to the caller's own check.
pub fn fit_compression(
    shape: &str,
    points: u64,
    directions: u64,
    terms: u32,
    clusters: u32,
) -> Result<CompressionFit> {
    let rank = points.min(directions);
    let mut notes = Vec::new();
    let terms = if u64::from(terms) > rank {
        notes.push(format!(
            "k {terms} clamped to {rank}: the rank bound min(X·Y = {points}, Z·W = {directions})"
        ));
        rank as u32
    } else {
        terms
    };
    let clusters = if u64::from(clusters) > points {
        notes.push(format!(
            "η {clusters} clamped to {points}: a cluster needs a point (X·Y = {points})"
        ));
        points as u32
    } else {
        clusters
    };
    let view_bytes = u128::from(clusters) * u128::from(directions) * u128::from(terms) * 12;
    let view_bytes = u64::try_from(view_bytes).unwrap_or(u64::MAX);
    if view_bytes > MAX_MATRIX_BYTES {
        bail!(
            "shape {shape:?}: η = {clusters} view maps of {directions} directions × k = {terms} \
             terms would need {}, more than {}",
            gib(view_bytes),
            gib(MAX_MATRIX_BYTES)
        );
    }
    Ok(CompressionFit {
        compression: Compression { k: terms, clusters },
        notes,
    })
}
