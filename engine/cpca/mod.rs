//! Clustered PCA (seed §2.2, Appendix A; DESIGN §2): one shape's radiance matrix F (m points ×
//! n directions × RGB) becomes a mean map, one cluster id per point, a surface map U and one
//! view map V per cluster, so that F ≈ μ + U_i V_iᵀ per channel.
//!
//! [`cpu`] is the specification; [`gpu`] runs the same algorithm in Vulkan compute from the
//! same initialisation. The algorithm, which both follow:
//!
//! 1. **Mean** `μ[r][c] = (1/n) Σ_j F[r][j][c]`, accumulated in f64. Residual G = F − μ.
//! 2. **Initial centres** ([`kmeans_plus_plus`] through [`cpu::initial_centres`], shared by
//!    both backends, on the CPU with f64 distances of the f32 residual):
//!    k-means++ over the rows of G as vectors of 3n values (RGB jointly): the first centre is
//!    row ⌊u₀·m⌋, each next one is drawn with probability ∝ D² (squared distance to the
//!    nearest chosen centre) using u_i = `unit(hash_words(&[seed, i]))`; when every D² is 0
//!    (fewer distinct rows than η) seeding stops and η becomes the number of centres found.
//! 3. **Lloyd iterations**: assign every row to its nearest centre (squared Euclidean distance,
//!    ties to the lowest cluster index), then set each centre to the mean of its rows (f64
//!    sums). An empty cluster is re-seeded with the row farthest from its own centre (ties to
//!    the lowest row index; rows at distance 0 never), which moves there. Stop when no
//!    assignment changes, when the objective Σ min-distance² (recorded after each assignment
//!    and re-seeding) decreased by less than `tolerance` (relative), or after `max_iterations`
//!    (at least one assignment runs). The objective never increases.
//! 4. **Per cluster i and channel c**, the rank-k approximation of G_i^c (m_i × n) by the seed's
//!    modified power iteration: on A = G Gᵀ when m_i < n, else on A = Gᵀ G (accumulated in
//!    f64 on the CPU, f32 on the GPU). Both iterate on a block of k_i + max(k_i, 4)
//!    vectors at once (subspace iteration, with a **Rayleigh–Ritz** step after every
//!    product; [`gpu`] forms the products A·X on the device and runs the small steps on the
//!    host with the CPU's code), with one Rayleigh–Ritz step and one
//!    convergence rule (the CPU's `subspace.rs`): the small matrix XᵀAX is diagonalised
//!    (faer's self-adjoint eigensolver) and X rotated by its eigenvectors, eigenvalues
//!    descending, so nearly equal values still give the best subspace found and the terms
//!    come out in decreasing energy; the iteration stops when the captured energy Σθ_t has
//!    converged relative to the error (`power_tolerance`), so the converged subspaces
//!    agree. The other side is one product: V = Gᵀ U (m_i < n) or U = G V, so UVᵀ is an
//!    orthogonal projection of G. k_i = min(k, m_i, n); missing terms are zero. ([`cpu`]'s
//!    `pca.rs` gives the start vectors, `subspace.rs` the exact stopping rule.)
//! 5. **κ balancing** (Appendix A): each term's (u, v) is rescaled by κ, 1/κ so that
//!    max|u| = max|v| (zero terms stay zero), so U and V quantise alike.
//!
//! A shape whose every row is constant over its directions (diffuse) is stored as its mean
//! alone ([`mean_only`], terms 0), by both backends.
//!
//! Layouts (all f32, row-major, RGB innermost): `mean` m×3; `cluster_of` m; `surface`
//! m×k×3 (point, term, channel); `view` η×n×k×3 (cluster, direction, term, channel). The
//! reconstruction of point r, direction j, channel c is
//! `mean[r][c] + Σ_t surface[r][t][c] · view[cluster_of[r]][j][t][c]`.
#![forbid(unsafe_code)]

use crate::math::{hash_words, unit_f32};
use anyhow::{bail, Result};

/// Settings of one compression.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CpcaParams {
    /// PCA terms k per cluster and channel.
    pub terms: usize,
    /// Clusters η (reduced to the number of distinct rows when there are fewer).
    pub clusters: usize,
    /// Lloyd iterations at most. Default 30.
    pub max_iterations: usize,
    /// Relative objective decrease below which Lloyd stops. Default 1e-6.
    pub tolerance: f64,
    /// Block power iterations at most, per cluster and channel (both backends; the GPU
    /// warns when a cluster reaches it). Default 500.
    pub max_power_iterations: usize,
    /// Convergence tolerance of the block power iteration (both backends): the captured
    /// energy grew by at most this fraction of the remaining error in one step (plus the
    /// rounding floor of the Gram matrix: f64 on the CPU, f32 on the GPU). Default 1e-6: the
    /// error is then within about 1e-6/(1 − ρ) of converged for a convergence rate ρ
    /// (measured on the CPU: 3e-7 relative above the 1e-9 result on the bench matrix, with
    /// 40% fewer iterations).
    pub power_tolerance: f64,
    /// Seed of the k-means++ draws.
    pub seed: u64,
}

impl CpcaParams {
    /// `terms` and `clusters` with the documented defaults for the rest.
    pub fn new(terms: usize, clusters: usize) -> Self {
        Self {
            terms,
            clusters,
            max_iterations: 30,
            tolerance: 1e-6,
            max_power_iterations: 500,
            power_tolerance: 1e-6,
            seed: 0x00C9_CA00,
        }
    }
}

/// One shape's radiance matrix, borrowed: `data` is m rows × n columns × RGB (the `.slfraw`
/// row layout).
#[derive(Clone, Copy, Debug)]
pub struct ShapeMatrix<'a> {
    pub name: &'a str,
    pub rows: usize,
    pub columns: usize,
    pub data: &'a [f32],
}

impl ShapeMatrix<'_> {
    /// Checks the size and that every value is finite, naming the shape and row otherwise.
    pub fn validate(&self) -> Result<()> {
        let expected = self
            .rows
            .checked_mul(self.columns)
            .and_then(|v| v.checked_mul(3));
        if expected != Some(self.data.len()) {
            bail!(
                "shape {:?}: {} values for {} rows × {} columns × RGB",
                self.name,
                self.data.len(),
                self.rows,
                self.columns
            );
        }
        if self.rows == 0 || self.columns == 0 {
            bail!(
                "shape {:?}: empty matrix ({} × {})",
                self.name,
                self.rows,
                self.columns
            );
        }
        if let Some(i) = self.data.iter().position(|v| !v.is_finite()) {
            let row = i / (3 * self.columns);
            let column = (i / 3) % self.columns;
            bail!(
                "shape {:?}: row {row} (direction {column}, channel {}) is {} — the bake must not contain NaN or Inf",
                self.name,
                i % 3,
                self.data[i]
            );
        }
        Ok(())
    }

    /// Row `r`: n × RGB values.
    pub fn row(&self, r: usize) -> &[f32] {
        &self.data[r * self.columns * 3..(r + 1) * self.columns * 3]
    }
}

pub use crate::slf::Compressed;

/// The compression of a shape whose every row is constant over its directions (a diffuse
/// shape: n = 1 always, or a view-independent bake): its residual G = F − μ is exactly zero,
/// so the mean map alone reconstructs F exactly and U, V and the cluster map would only cost
/// memory. Terms 0, one cluster, every point in it (a mean-only `.slf` shape). `None` when
/// some row varies over its directions; both backends call this first.
pub fn mean_only(matrix: &ShapeMatrix) -> Option<Compressed> {
    use rayon::prelude::*;
    let width = matrix.columns * 3;
    let constant = matrix.data.par_chunks(width).all(|row| {
        let first = &row[..3];
        row.chunks_exact(3).all(|direction| direction == first)
    });
    constant.then(|| Compressed {
        rows: matrix.rows,
        columns: matrix.columns,
        terms: 0,
        clusters: 1,
        mean: matrix
            .data
            .chunks_exact(width)
            .flat_map(|row| row[..3].iter().copied())
            .collect(),
        cluster_of: vec![0; matrix.rows],
        surface: Vec::new(),
        view: Vec::new(),
    })
}

/// The k-means++ initial centres (row indices of distinct rows), as the module docs specify.
/// `distance2(a, b)` is the squared distance between rows a and b of the residual.
pub fn kmeans_plus_plus(
    rows: usize,
    clusters: usize,
    seed: u64,
    distance2: impl Fn(usize, usize) -> f64,
) -> Vec<usize> {
    kmeans_plus_plus_batched(rows, clusters, seed, |centre, nearest| {
        for (r, d) in nearest.iter_mut().enumerate() {
            *d = d.min(distance2(r, centre));
        }
    })
}

/// [`kmeans_plus_plus`] with the distance update batched, so that a backend can run it in
/// parallel and skip rows the triangle inequality rules out: `lower(centre, nearest)` must set
/// every `nearest[r]` to min(`nearest[r]`, D²(r, `centre`)); `nearest` starts at +∞. The draws
/// are the same, so both entry points choose the same centres for the same distances.
pub fn kmeans_plus_plus_batched(
    rows: usize,
    clusters: usize,
    seed: u64,
    mut lower: impl FnMut(usize, &mut [f64]),
) -> Vec<usize> {
    if rows == 0 || clusters == 0 {
        return Vec::new();
    }
    let first = ((unit_f32(hash_words(&[seed, 0])) as f64 * rows as f64) as usize).min(rows - 1);
    let mut centres = vec![first];
    let mut nearest = vec![f64::INFINITY; rows];
    lower(first, &mut nearest);
    while centres.len() < clusters {
        let total: f64 = nearest.iter().sum();
        if total <= 0.0 {
            break;
        }
        let target = f64::from(unit_f32(hash_words(&[seed, centres.len() as u64]))) * total;
        let mut acc = 0.0;
        let mut chosen = rows - 1;
        for (r, &d) in nearest.iter().enumerate() {
            acc += d;
            if acc > target && d > 0.0 {
                chosen = r;
                break;
            }
        }
        if nearest[chosen] <= 0.0 {
            // Rounding put the draw past the end: take the last row with weight.
            match nearest.iter().rposition(|&d| d > 0.0) {
                Some(r) => chosen = r,
                None => break,
            }
        }
        centres.push(chosen);
        lower(chosen, &mut nearest);
    }
    centres
}

pub mod cpu;
pub mod gpu;
