//! Step 4: per cluster i and channel c, the rank-k approximation of G = G_i^c (m_i × n).
//!
//! 1. Gram matrix in f64 (faer triangular product of the f64 copy of G, lower half mirrored):
//!    A = G Gᵀ (m_i × m_i) when
//!    m_i < n, else A = Gᵀ G (n × n); s = min(m_i, n), k_i = min(k, s).
//! 2. **Block power (subspace) iteration** for all terms at once: a block X of p = k_i +
//!    max(k_i, 4) columns (at most s) from the deterministic start X₀[j][t] = u(hash(t, j)) − ½,
//!    orthonormalised. Each step: Y = A X (one faer product), the **Rayleigh–Ritz** step
//!    H = Xᵀ Y = Q Θ Qᵀ (cyclic Jacobi, Ritz values θ descending), then X ← orth(Y Q) by
//!    Gram–Schmidt twice, in the Ritz order (a column that vanishes is dropped: A's range is
//!    exhausted). The extra columns make the k-th term converge like (λ_{p+1}/λ_k)^{2j}
//!    instead of (λ_{k+1}/λ_k)^{2j}.
//! 3. **Convergence**: E = Σ_{t<k_i} θ_t is the energy the rank-k_i approximation captures,
//!    so trace(A) − E is its error (seed Eq. 2.4 for this cluster and channel). Stop when E
//!    grew by at most `power_tolerance`·(trace(A) − E) + s·ε·trace(A) in one step (the
//!    error has converged to that relative tolerance, or E changes within the rounding of
//!    A), or after `max_power_iterations` steps. Nearly equal eigenvalues converge slowly as
//!    vectors but fast in E, which is what the error depends on; the result is then the
//!    best rank-k_i subspace of span(X) with the terms in decreasing energy. The basis
//!    returned is X Q restricted to the top k_i Ritz values that are positive (A = 0: none).
//! 4. The other side by one product in f64: for A = Gᵀ G, V = B and U = G V; for A = G Gᵀ,
//!    U = B and V = Gᵀ U. So U Vᵀ = G B Bᵀ (or B Bᵀ G), an orthogonal projection of G: the
//!    error ‖G − U Vᵀ‖² = ‖G‖² − Σ λ_t is never worse than truncating G's exact SVD to a
//!    subspace that B approximates.

use super::super::CpcaParams;
use super::mean::Residual;
use super::sums::dot;
use crate::math::{hash_words, unit_f32};
use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, Mat, Par};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// U (m × k × 3) and V (η × n × k × 3) before balancing.
pub(super) struct Factors {
    pub surface: Vec<f32>,
    pub view: Vec<f32>,
    /// Block power iterations (one product A·X each) over all clusters and channels.
    pub power_iterations: usize,
    /// Floating-point operations of the Gram products counted as full products: Σ 2·m_i·n·s
    /// (the lower triangle alone is about half).
    pub gram_flops: f64,
}

/// One cluster and channel: u (m_i × k_i, column-major), v (n × k_i, column-major).
struct Task {
    u: Mat<f64>,
    v: Mat<f64>,
    iterations: usize,
}

/// Every cluster's and channel's rank-k factors; a task started after `cancel` is set is
/// skipped (zero terms; the caller then drops the result).
pub(super) fn factorise(
    residual: &Residual,
    columns: usize,
    members: &[Vec<usize>],
    params: &CpcaParams,
    cancel: &AtomicBool,
) -> Factors {
    let k = params.terms;
    let rows = residual.norms2.len();
    let eta = members.len();
    let tasks: Vec<(usize, usize)> = (0..eta).flat_map(|q| (0..3).map(move |c| (q, c))).collect();
    // Few large tasks: let faer split each product; many: one task per thread.
    let inner = if tasks.len() >= 2 * rayon::current_num_threads() {
        Par::Seq
    } else {
        Par::rayon(0)
    };
    let results: Vec<Task> = tasks
        .par_iter()
        .map(|&(q, c)| {
            if cancel.load(Ordering::Relaxed) {
                return Task {
                    u: Mat::zeros(0, 0),
                    v: Mat::zeros(0, 0),
                    iterations: 0,
                };
            }
            factorise_one(residual, columns, &members[q], c, params, inner)
        })
        .collect();

    let mut surface = vec![0f32; rows * k * 3];
    let mut view = vec![0f32; eta * columns * k * 3];
    let mut power_iterations = 0;
    let mut gram_flops = 0f64;
    for (&(q, c), task) in tasks.iter().zip(&results) {
        power_iterations += task.iterations;
        let mi = members[q].len();
        gram_flops += 2.0 * (mi * columns * mi.min(columns)) as f64;
        for t in 0..task.u.ncols() {
            for (a, &r) in members[q].iter().enumerate() {
                surface[(r * k + t) * 3 + c] = task.u[(a, t)] as f32;
            }
            for j in 0..columns {
                view[((q * columns + j) * k + t) * 3 + c] = task.v[(j, t)] as f32;
            }
        }
    }
    Factors {
        surface,
        view,
        power_iterations,
        gram_flops,
    }
}

fn factorise_one(
    residual: &Residual,
    columns: usize,
    members: &[usize],
    channel: usize,
    params: &CpcaParams,
    par: Par,
) -> Task {
    let mi = members.len();
    if mi == 0 {
        return Task {
            u: Mat::zeros(0, 0),
            v: Mat::zeros(columns, 0),
            iterations: 0,
        };
    }
    let width = columns * 3;
    // Gᵀ (n × m_i, column-major): each column is one member row's channel, so the copy reads
    // every row once, in order (G itself, column-major, would touch every row per column).
    let gt = Mat::<f64>::from_fn(columns, mi, |j, a| {
        f64::from(residual.values[members[a] * width + j * 3 + channel])
    });
    let g = gt.transpose();
    let wide = mi < columns;
    let s = mi.min(columns);
    // The lower triangle by faer's triangular product (half the work), mirrored.
    let mut gram = Mat::<f64>::zeros(s, s);
    let (lhs, rhs) = if wide {
        (g, gt.as_ref())
    } else {
        (gt.as_ref(), g)
    };
    triangular::matmul(
        gram.as_mut(),
        BlockStructure::TriangularLower,
        Accum::Replace,
        lhs,
        BlockStructure::Rectangular,
        rhs,
        BlockStructure::Rectangular,
        1.0,
        par,
    );
    for j in 0..s {
        for i in 0..j {
            gram[(i, j)] = gram[(j, i)];
        }
    }
    let (b, iterations) = subspace_iteration(&gram, params.terms.min(s), params, par);
    let other = if wide {
        let mut v = Mat::<f64>::zeros(columns, b.ncols());
        matmul(
            v.as_mut(),
            Accum::Replace,
            gt.as_ref(),
            b.as_ref(),
            1.0,
            par,
        );
        v
    } else {
        let mut u = Mat::<f64>::zeros(mi, b.ncols());
        matmul(u.as_mut(), Accum::Replace, g, b.as_ref(), 1.0, par);
        u
    };
    let (u, v) = if wide { (b, other) } else { (other, b) };
    Task { u, v, iterations }
}

/// y = A x for the symmetric `a` (column axpys).
fn apply(a: &Mat<f64>, x: &[f64], y: &mut [f64]) {
    y.fill(0.0);
    for (j, &xj) in x.iter().enumerate() {
        if xj != 0.0 {
            for (yi, &aij) in y.iter_mut().zip(a.col_as_slice(j)) {
                *yi += aij * xj;
            }
        }
    }
}

/// y ← (I − B Bᵀ) y, modified Gram–Schmidt.
pub(crate) fn project_out(basis: &[Vec<f64>], y: &mut [f64]) {
    for b in basis {
        let p = dot(b, y);
        for (yi, &bi) in y.iter_mut().zip(b) {
            *yi -= p * bi;
        }
    }
}

/// Normalises `y` in place; false when it is 0.
pub(crate) fn normalise(y: &mut [f64]) -> bool {
    let norm = dot(y, y).sqrt();
    if norm <= f64::MIN_POSITIVE || !norm.is_finite() {
        return false;
    }
    y.iter_mut().for_each(|v| *v /= norm);
    true
}

/// What is left of a column after projecting out the kept ones, relative to its length
/// before, below which it lies in their span up to rounding and is dropped: its remainder is
/// rounding noise, which Gram–Schmidt cannot make orthogonal (normalising it would re-admit
/// a kept direction and double its term).
const SPAN_TOLERANCE: f64 = 1e-10;

/// Orthonormalises `columns` in order by Gram–Schmidt against the columns kept so far, twice
/// ("twice is enough"); a column that vanishes or lies in the span of the kept ones (the
/// block has become rank-deficient: the residual is exhausted) is dropped.
pub(super) fn orthonormalise(columns: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    let mut kept: Vec<Vec<f64>> = Vec::with_capacity(columns.len());
    for mut x in columns {
        let before = dot(&x, &x).sqrt();
        project_out(&kept, &mut x);
        project_out(&kept, &mut x);
        if dot(&x, &x).sqrt() > SPAN_TOLERANCE * before && normalise(&mut x) {
            kept.push(x);
        }
    }
    kept
}

/// The columns of `x` (s × p, column-major) as vectors.
fn columns_of(x: &Mat<f64>) -> Vec<Vec<f64>> {
    (0..x.ncols()).map(|t| x.col_as_slice(t).to_vec()).collect()
}

/// The Rayleigh–Ritz step on span(X) (orthonormal columns) given A·X: the Ritz values
/// descending and Q (p × p, its columns in that order) with (XQ)ᵀ A (XQ) = diag(values).
fn ritz(x: &Mat<f64>, ax: &Mat<f64>, par: Par) -> (Vec<f64>, Mat<f64>) {
    let p = x.ncols();
    let mut h = Mat::<f64>::zeros(p, p);
    matmul(
        h.as_mut(),
        Accum::Replace,
        x.transpose(),
        ax.as_ref(),
        1.0,
        par,
    );
    let h: Vec<f64> = (0..p * p)
        .map(|i| {
            let (r, c) = (i / p, i % p);
            0.5 * (h[(r, c)] + h[(c, r)])
        })
        .collect();
    let (values, q) = jacobi_eigen(h, p);
    let mut order: Vec<usize> = (0..p).collect();
    order.sort_by(|&a, &b| values[b].total_cmp(&values[a]).then(a.cmp(&b)));
    let q = Mat::<f64>::from_fn(p, p, |r, c| q[r * p + order[c]]);
    (order.iter().map(|&e| values[e]).collect(), q)
}

/// `x` · `q`.
fn times(x: &Mat<f64>, q: &Mat<f64>, par: Par) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(x.nrows(), q.ncols());
    matmul(
        out.as_mut(),
        Accum::Replace,
        x.as_ref(),
        q.as_ref(),
        1.0,
        par,
    );
    out
}

/// Extra block columns beyond the k terms: the captured energy of term t converges like
/// (λ_{p+1}/λ_t)^{2j} after j iterations with a block of p columns, so a few more columns
/// than terms speed up the last terms far more than they cost.
fn block_columns(terms: usize, dim: usize) -> usize {
    (terms + terms.max(4)).min(dim)
}

/// The best rank-`terms` subspace of the symmetric positive semi-definite `a` (s × s) by
/// block power (subspace) iteration with Rayleigh–Ritz after every step (module docs): the
/// Ritz vectors of the top `terms` Ritz values, descending (s × k_i, k_i ≤ `terms`; fewer
/// when A's range is exhausted, none when A = 0), and the iterations run.
fn subspace_iteration(
    a: &Mat<f64>,
    terms: usize,
    params: &CpcaParams,
    par: Par,
) -> (Mat<f64>, usize) {
    let s = a.nrows();
    let trace: f64 = (0..s).map(|i| a[(i, i)]).sum();
    if terms == 0 || trace <= 0.0 {
        return (Mat::zeros(s, 0), 0);
    }
    let p = block_columns(terms, s);
    let start: Vec<Vec<f64>> = (0..p)
        .map(|t| {
            (0..s)
                .map(|j| f64::from(unit_f32(hash_words(&[0xC9CA_5EED, t as u64, j as u64]))) - 0.5)
                .collect()
        })
        .collect();
    let mut basis = orthonormalise(start);
    // Changes of the captured energy below the rounding of the Gram matrix's trace are noise.
    let rounding = s as f64 * f64::EPSILON * trace;
    let mut previous: Option<f64> = None;
    let mut iterations = 0;
    loop {
        iterations += 1;
        let x = Mat::<f64>::from_fn(s, basis.len(), |i, t| basis[t][i]);
        let mut ax = Mat::<f64>::zeros(s, x.ncols());
        matmul(
            ax.as_mut(),
            Accum::Replace,
            a.as_ref(),
            x.as_ref(),
            1.0,
            par,
        );
        let (values, q) = ritz(&x, &ax, par);
        let kept = terms.min(values.len());
        let energy: f64 = values[..kept].iter().sum();
        let converged = previous.is_some_and(|e| {
            energy - e <= params.power_tolerance * (trace - energy).max(0.0) + rounding
        });
        if converged || iterations >= params.max_power_iterations.max(1) {
            let k = values[..kept].iter().take_while(|&&v| v > 0.0).count();
            let q = q.subcols(0, k).to_owned();
            return (times(&x, &q, par), iterations);
        }
        previous = Some(energy);
        // The next block: A·X in the Ritz order (A·X·Q), so that Gram–Schmidt keeps the
        // leading Ritz directions first.
        let next = orthonormalise(columns_of(&times(&ax, &q, par)));
        if next.is_empty() {
            return (Mat::zeros(s, 0), iterations);
        }
        basis = next;
    }
}

/// B Q where Bᵀ A B = Q Λ Qᵀ with Λ descending: s × k_i, column-major (also the GPU
/// backend's, on its read-back f32 Gram matrix and basis).
pub(crate) fn rayleigh_ritz(a: &Mat<f64>, basis: &[Vec<f64>]) -> Mat<f64> {
    let s = a.nrows();
    let k = basis.len();
    let mut ab = vec![0f64; s];
    let mut h = vec![0f64; k * k];
    for (j, bj) in basis.iter().enumerate() {
        apply(a, bj, &mut ab);
        for (i, bi) in basis.iter().enumerate() {
            h[i * k + j] = dot(bi, &ab);
        }
    }
    // Symmetrise the rounding.
    for i in 0..k {
        for j in 0..i {
            let m = 0.5 * (h[i * k + j] + h[j * k + i]);
            h[i * k + j] = m;
            h[j * k + i] = m;
        }
    }
    let (values, q) = jacobi_eigen(h, k);
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&x, &y| values[y].total_cmp(&values[x]).then(x.cmp(&y)));
    Mat::from_fn(s, k, |row, col| {
        let e = order[col];
        basis
            .iter()
            .enumerate()
            .map(|(p, b)| b[row] * q[p * k + e])
            .sum()
    })
}

/// Eigenvalues and eigenvectors (columns of the row-major k × k result) of the symmetric
/// row-major `a` by cyclic Jacobi rotations, until the off-diagonal part is below
/// ε·‖A‖_F (at most 64 sweeps).
pub(super) fn jacobi_eigen(mut a: Vec<f64>, k: usize) -> (Vec<f64>, Vec<f64>) {
    let mut v = vec![0f64; k * k];
    for i in 0..k {
        v[i * k + i] = 1.0;
    }
    let norm: f64 = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    for _ in 0..64 {
        let off: f64 = (0..k)
            .flat_map(|i| (0..k).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * k + j] * a[i * k + j])
            .sum::<f64>()
            .sqrt();
        if off <= f64::EPSILON * norm {
            break;
        }
        for p in 0..k {
            for q in p + 1..k {
                let apq = a[p * k + q];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[q * k + q] - a[p * k + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for i in 0..k {
                    let (aip, aiq) = (a[i * k + p], a[i * k + q]);
                    a[i * k + p] = c * aip - s * aiq;
                    a[i * k + q] = s * aip + c * aiq;
                    let (vip, viq) = (v[i * k + p], v[i * k + q]);
                    v[i * k + p] = c * vip - s * viq;
                    v[i * k + q] = s * vip + c * viq;
                }
                for i in 0..k {
                    let (api, aqi) = (a[p * k + i], a[q * k + i]);
                    a[p * k + i] = c * api - s * aqi;
                    a[q * k + i] = s * api + c * aqi;
                }
            }
        }
    }
    ((0..k).map(|i| a[i * k + i]).collect(), v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobi_diagonalises() {
        for k in [1, 2, 5, 9] {
            let a0: Vec<f64> = (0..k * k)
                .map(|i| {
                    let (r, c) = (i / k, i % k);
                    let (lo, hi) = (r.min(c) as u64, r.max(c) as u64);
                    f64::from(unit_f32(hash_words(&[k as u64, lo, hi]))) - 0.5
                })
                .collect();
            let (values, v) = jacobi_eigen(a0.clone(), k);
            for e in 0..k {
                for i in 0..k {
                    let av: f64 = (0..k).map(|j| a0[i * k + j] * v[j * k + e]).sum();
                    assert!(
                        (av - values[e] * v[i * k + e]).abs() <= 64.0 * f64::EPSILON * k as f64
                    );
                }
                for f in 0..k {
                    let d: f64 = (0..k).map(|i| v[i * k + e] * v[i * k + f]).sum();
                    let expect = if e == f { 1.0 } else { 0.0 };
                    assert!((d - expect).abs() <= 64.0 * f64::EPSILON * k as f64);
                }
            }
        }
    }
}
