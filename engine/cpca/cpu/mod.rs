//! The CPU CPCA, the specification of the algorithm in [`super`]'s module docs, one file per
//! step: `mean` (μ, G = F − μ), [`kmeans`] (k-means++ and Lloyd), `pca` (Gram matrices,
//! power iteration, Rayleigh–Ritz), `balance` (κ), and `error` (seed Eq. 2.4, for every
//! backend).
//!
//! **Precision.** Input and outputs are f32; every sum that decides a result is f64: the means,
//! the row norms, the exact distances that decide the k-means assignment (the f32 matrix
//! product only screens candidates, with a rigorous error bound, see [`kmeans`]), the centres,
//! the Gram matrices (faer f64 products of an f64 copy of each cluster's channel: the Gram
//! squares the condition number, and in f32 its rounding ε₃₂·‖G‖² would exceed the optimal
//! error of well-approximated clusters), the power iteration, and U, V. Cost: a Gram in f64
//! runs at about half the f32 rate.
//!
//! **Determinism.** Results are identical for any rayon thread count: every reduction runs in
//! index order within one task (rows of a cluster in increasing order, terms in order), the
//! assignment is the exact f64 rule whatever the screening product's rounding, and faer's
//! products split only the output, not the inner sum.
//!
//! **Degenerate input.** `clusters` is clamped to the number of distinct rows (k-means++ stops
//! when every remaining row coincides with a centre); a cluster with fewer than k points (or
//! an exhausted residual: constant rows) gets its first min(k, m_i, n) terms and zeros after;
//! an empty cluster has zero terms.
#![forbid(unsafe_code)]

mod balance;
mod error;
pub mod kmeans;
mod mean;
pub(crate) mod pca;
mod sums;

pub use error::{error_stats, ErrorStats};

use super::{Compressed, CpcaParams, ShapeMatrix};
use anyhow::{bail, Result};
use std::time::Instant;

/// What one CPU compression did and how long it took.
#[derive(Clone, Debug, PartialEq)]
pub struct CpuReport {
    /// Seconds per stage, in order: "mean", "kmeans", "pca", "balance".
    pub stage_seconds: Vec<(&'static str, f64)>,
    /// Seconds of the k-means++ initialisation (part of "kmeans").
    pub kmeans_init_seconds: f64,
    /// Lloyd assignment steps run.
    pub iterations: usize,
    /// k-means objective Σ_r min_q ‖G_r − c_q‖² after each assignment step (non-increasing).
    pub objective_history: Vec<f64>,
    /// Clusters used (≤ requested).
    pub clusters: usize,
    /// Power iterations over all terms, clusters and channels.
    pub power_iterations: usize,
    /// Floating-point operations of the f32 screening products of the k-means assignments.
    pub distance_flops: f64,
    /// Exact f64 distances evaluated by the assignments (m per step when screening is sharp).
    pub exact_distances: usize,
    /// Floating-point operations of the f64 Gram products.
    pub gram_flops: f64,
}

impl CpuReport {
    /// Seconds of stage `name` (0 when absent).
    pub fn seconds(&self, name: &str) -> f64 {
        self.stage_seconds
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(0.0, |(_, s)| *s)
    }
}

/// Compresses one shape: validates it (NaN/Inf name the shape and row), then runs the steps of
/// [`super`]. Errors on `terms == 0` or `clusters == 0`.
pub fn compress(matrix: &ShapeMatrix, params: &CpcaParams) -> Result<(Compressed, CpuReport)> {
    matrix.validate()?;
    if params.terms == 0 {
        bail!(
            "shape {:?}: CPCA needs at least one term (terms = 0)",
            matrix.name
        );
    }
    if params.clusters == 0 {
        bail!(
            "shape {:?}: CPCA needs at least one cluster (clusters = 0)",
            matrix.name
        );
    }
    let width = matrix.columns * 3;
    let mut stage_seconds = Vec::with_capacity(4);

    let clock = Instant::now();
    let residual = mean::residual(matrix);
    stage_seconds.push(("mean", clock.elapsed().as_secs_f64()));

    let clock = Instant::now();
    let clustering = kmeans::cluster(&residual, width, params);
    let members = kmeans::members_of(&clustering.cluster_of, clustering.clusters);
    stage_seconds.push(("kmeans", clock.elapsed().as_secs_f64()));

    let clock = Instant::now();
    let factors = pca::factorise(&residual, matrix.columns, &members, params);
    stage_seconds.push(("pca", clock.elapsed().as_secs_f64()));

    let clock = Instant::now();
    let (mut surface, mut view) = (factors.surface, factors.view);
    balance::balance(
        &mut surface,
        &mut view,
        &clustering.cluster_of,
        &members,
        matrix.columns,
        params.terms,
    );
    stage_seconds.push(("balance", clock.elapsed().as_secs_f64()));

    let compressed = Compressed {
        rows: matrix.rows,
        columns: matrix.columns,
        terms: params.terms,
        clusters: clustering.clusters,
        mean: residual.mean,
        cluster_of: clustering.cluster_of,
        surface,
        view,
    };
    let report = CpuReport {
        stage_seconds,
        kmeans_init_seconds: clustering.init_seconds,
        iterations: clustering.iterations,
        objective_history: clustering.objective_history,
        clusters: clustering.clusters,
        power_iterations: factors.power_iterations,
        distance_flops: clustering.distance_flops,
        exact_distances: clustering.exact_distances,
        gram_flops: factors.gram_flops,
    };
    Ok((compressed, report))
}
