//! The CPU CPCA, the specification of the algorithm in [`super`]'s module docs, one file per
//! step: `mean` (μ, G = F − μ), [`kmeans`] (k-means++ and Lloyd), `pca` (Gram matrices,
//! block power iteration), `subspace` (orthonormalisation, the Rayleigh–Ritz step and the
//! convergence rule, shared with the GPU backend), `balance` (κ), and `error` (seed Eq. 2.4,
//! for every backend).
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
//! **Degenerate input.** A shape whose rows are all constant is its mean alone
//! ([`super::mean_only`]: terms 0, one cluster; only the "mean" stage is timed). `clusters` is clamped to the number of distinct rows (k-means++ stops
//! when every remaining row coincides with a centre); a cluster with fewer than k points (or
//! an exhausted residual: constant rows) gets its first min(k, m_i, n) terms and zeros after;
//! an empty cluster has zero terms.
#![forbid(unsafe_code)]

mod balance;
mod error;
pub mod kmeans;
mod mean;
pub(crate) mod pca;
pub(crate) mod subspace;
mod sums;

pub use error::{error_stats, ErrorStats};

use super::{Compressed, CpcaParams, ShapeMatrix};
use anyhow::{bail, Context, Result};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// What one CPU compression did and how long it took.
#[derive(Clone, Debug, PartialEq)]
pub struct CpuReport {
    /// Seconds per stage, in order: "mean", "kmeans", "pca", "balance" (only "mean" for a
    /// mean-only shape).
    pub stage_seconds: Vec<(&'static str, f64)>,
    /// CPU seconds (user + system, all threads of the process) per stage, in the same order;
    /// `None` where `/proc/self/stat` cannot be read. On a shared machine the wall time of a
    /// stage depends on the load; its CPU time much less.
    pub stage_cpu_seconds: Vec<Option<f64>>,
    /// Seconds of the k-means++ initialisation (part of "kmeans").
    pub kmeans_init_seconds: f64,
    /// CPU seconds of the k-means++ initialisation (`None` without `/proc`).
    pub kmeans_init_cpu_seconds: Option<f64>,
    /// Exact distances the k-means++ passes evaluated: the rows that neither of its bounds
    /// ruled out, summed over the η passes (at most m·η).
    pub kmeans_init_exact_distances: usize,
    /// Of those, the ones that lowered a row's D² (which no bound could have saved: the rest
    /// are what a tighter bound could skip).
    pub kmeans_init_lowered: usize,
    /// Lloyd assignment steps run (0 for a mean-only shape).
    pub iterations: usize,
    /// k-means objective Σ_r min_q ‖G_r − c_q‖² after each assignment step (non-increasing).
    pub objective_history: Vec<f64>,
    /// Clusters used (≤ requested).
    pub clusters: usize,
    /// Block power iterations (one product A·X each) over all clusters and channels.
    pub power_iterations: usize,
    /// Floating-point operations of the f32 screening products of the k-means assignments.
    pub distance_flops: f64,
    /// Exact f64 distances evaluated by the assignments (m per step when screening is sharp).
    pub exact_distances: usize,
    /// Floating-point operations of the f64 Gram products.
    pub gram_flops: f64,
    /// Thread-seconds of the PCA's steps per (cluster, channel) task, summed over the tasks:
    /// "copy" (the f64 copy of the channel), "gram", "iteration" (block iteration with
    /// Rayleigh–Ritz), "other side" (the product for U or V). Empty for a mean-only shape.
    pub pca_step_seconds: Vec<(&'static str, f64)>,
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

/// The k-means++ initial centres of `matrix` as rows of its residual (f32, 3n values each), as
/// [`compress`] computes them (module docs of [`super`], step 2): the initialisation every
/// backend shares. Expects a validated matrix.
pub fn initial_centres(matrix: &ShapeMatrix, clusters: usize, seed: u64) -> Vec<Vec<f32>> {
    let width = matrix.columns * 3;
    let residual = mean::residual(matrix);
    kmeans::initial_centres(&residual.values, width, clusters, seed)
        .into_iter()
        .map(|r| residual.values[r * width..(r + 1) * width].to_vec())
        .collect()
}

/// Compresses one shape: validates it (NaN/Inf name the shape and row), then runs the steps of
/// [`super`]. Errors on `terms == 0` or `clusters == 0`.
pub fn compress(matrix: &ShapeMatrix, params: &CpcaParams) -> Result<(Compressed, CpuReport)> {
    compress_until(matrix, params, &AtomicBool::new(false))
}

/// [`compress`], giving up with an error once `cancel` is set (Ctrl-C): read before every
/// Lloyd iteration and every cluster's PCA.
pub fn compress_until(
    matrix: &ShapeMatrix,
    params: &CpcaParams,
    cancel: &AtomicBool,
) -> Result<(Compressed, CpuReport)> {
    check(matrix, params)?;
    let mut clock = StageClock::default();
    if let Some(compressed) = super::mean_only(matrix) {
        clock.stage("mean");
        return Ok((compressed, CpuReport::mean_only(clock)));
    }
    let residual = mean::residual(matrix);
    clock.stage("mean");

    let mut clustering = kmeans::cluster(&residual, matrix.columns * 3, params, cancel);
    // Before anything reads the assignment: a stopped k-means may have left rows unassigned.
    interrupted(matrix, cancel, "k-means")?;
    let members = kmeans::members_of(&clustering.cluster_of, clustering.clusters);
    clock.stage("kmeans");

    let mut factors = pca::factorise(&residual, matrix.columns, &members, params, cancel)
        .with_context(|| format!("shape {:?}: PCA", matrix.name))?;
    clock.stage("pca");
    interrupted(matrix, cancel, "PCA")?;

    let (mut surface, mut view) = (
        std::mem::take(&mut factors.surface),
        std::mem::take(&mut factors.view),
    );
    let cluster_of = std::mem::take(&mut clustering.cluster_of);
    balance::balance(
        &mut surface,
        &mut view,
        &cluster_of,
        &members,
        matrix.columns,
        params.terms,
    );
    clock.stage("balance");

    let compressed = Compressed {
        rows: matrix.rows,
        columns: matrix.columns,
        terms: params.terms,
        clusters: clustering.clusters,
        mean: residual.mean,
        cluster_of,
        surface,
        view,
    };
    let report = CpuReport::new(clock, clustering, &factors);
    Ok((compressed, report))
}

/// Validates `matrix` (NaN/Inf name the shape and row) and the term and cluster counts.
fn check(matrix: &ShapeMatrix, params: &CpcaParams) -> Result<()> {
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
    Ok(())
}

impl CpuReport {
    /// The report of a mean-only shape: only the "mean" stage, one cluster, no iterations.
    fn mean_only(clock: StageClock) -> Self {
        Self {
            stage_seconds: clock.seconds,
            stage_cpu_seconds: clock.cpu_seconds,
            kmeans_init_seconds: 0.0,
            kmeans_init_cpu_seconds: Some(0.0),
            kmeans_init_exact_distances: 0,
            kmeans_init_lowered: 0,
            iterations: 0,
            objective_history: Vec::new(),
            clusters: 1,
            power_iterations: 0,
            distance_flops: 0.0,
            exact_distances: 0,
            gram_flops: 0.0,
            pca_step_seconds: Vec::new(),
        }
    }

    /// The report of a full compression from its stages' clock, its clustering and the PCA's
    /// counts.
    fn new(clock: StageClock, clustering: kmeans::Clustering, factors: &pca::Factors) -> Self {
        Self {
            stage_seconds: clock.seconds,
            stage_cpu_seconds: clock.cpu_seconds,
            kmeans_init_seconds: clustering.init_seconds,
            kmeans_init_cpu_seconds: clustering.init_cpu_seconds,
            kmeans_init_exact_distances: clustering.init_exact_distances,
            kmeans_init_lowered: clustering.init_lowered,
            iterations: clustering.iterations,
            objective_history: clustering.objective_history,
            clusters: clustering.clusters,
            power_iterations: factors.power_iterations,
            distance_flops: clustering.distance_flops,
            exact_distances: clustering.exact_distances,
            gram_flops: factors.gram_flops,
            pca_step_seconds: pca::STEPS
                .iter()
                .copied()
                .zip(factors.step_seconds)
                .collect(),
        }
    }
}

/// The error of a compression stopped by `cancel` during `stage` (whose result is then
/// incomplete and dropped).
fn interrupted(matrix: &ShapeMatrix, cancel: &AtomicBool, stage: &str) -> Result<()> {
    if cancel.load(Ordering::SeqCst) {
        bail!(
            "shape {:?}: compression interrupted during {stage}",
            matrix.name
        );
    }
    Ok(())
}

/// Wall and CPU seconds of consecutive stages.
struct StageClock {
    wall: Instant,
    cpu: Option<f64>,
    seconds: Vec<(&'static str, f64)>,
    cpu_seconds: Vec<Option<f64>>,
}

impl Default for StageClock {
    fn default() -> Self {
        Self {
            wall: Instant::now(),
            cpu: process_cpu_seconds(),
            seconds: Vec::with_capacity(4),
            cpu_seconds: Vec::with_capacity(4),
        }
    }
}

impl StageClock {
    /// Ends stage `name` (begun at the previous stage's end) and begins the next.
    fn stage(&mut self, name: &'static str) {
        let cpu = process_cpu_seconds();
        self.seconds.push((name, self.wall.elapsed().as_secs_f64()));
        self.cpu_seconds
            .push(cpu.zip(self.cpu).map(|(now, then)| now - then));
        self.wall = Instant::now();
        self.cpu = cpu;
    }
}

/// Clock ticks per second of `/proc` times (`USER_HZ`, which Linux fixes at 100).
const PROC_TICKS_PER_S: f64 = 100.0;

/// CPU seconds (user + system) of every thread of the process so far, from `/proc/self/stat`
/// (fields 14 and 15, counted after the parenthesised command name, which may hold spaces).
pub fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let after_name = &stat[stat.rfind(')')? + 1..];
    let mut fields = after_name.split_whitespace().skip(11);
    let user: u64 = fields.next()?.parse().ok()?;
    let system: u64 = fields.next()?.parse().ok()?;
    Some((user + system) as f64 / PROC_TICKS_PER_S)
}
