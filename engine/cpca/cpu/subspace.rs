//! The pieces of subspace iteration that the CPU and the GPU PCA share (the GPU runs them on
//! the host, on its read-back f32 Gram matrix and basis): orthonormalisation, the
//! **Rayleigh–Ritz step** on faer matrices, and the **convergence rule** on the captured
//! energy.
//!
//! **Rayleigh–Ritz.** Given X (s × p, orthonormal columns) and A X, the p × p matrix
//! H = Xᵀ (A X), symmetrised as ½(H + Hᵀ), is diagonalised as H = Q Θ Qᵀ with the Ritz
//! values θ descending (ties to the lower index); X Q are the Ritz vectors, the best basis of
//! span(X) for A, with (XQ)ᵀ A (XQ) = Θ.
//!
//! **Convergence.** E = Σ θ_t over the kept terms is the energy the rank-k approximation
//! captures, so trace(A) − E is its error (seed Eq. 2.4 for one cluster and channel). The
//! iteration stops when E grew by at most `power_tolerance`·(trace(A) − E) + noise in one
//! step, where the noise is the rounding of A's trace (s·ε₆₄·trace for the CPU's f64 Gram
//! matrix, √s·ε₃₂·trace for the GPU's f32 one), or after a step cap. Nearly equal eigenvalues
//! converge slowly as vectors but fast in E, which is what the error depends on.

use super::sums::dot;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};

/// y ← (I − B Bᵀ) y, modified Gram–Schmidt.
fn project_out(basis: &[Vec<f64>], y: &mut [f64]) {
    for b in basis {
        let p = dot(b, y);
        for (yi, &bi) in y.iter_mut().zip(b) {
            *yi -= p * bi;
        }
    }
}

/// Normalises `y` in place; false when it is 0.
fn normalise(y: &mut [f64]) -> bool {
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
pub(crate) fn orthonormalise(columns: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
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

/// The columns of `x` as vectors.
pub(crate) fn columns_of(x: MatRef<'_, f64>) -> Vec<Vec<f64>> {
    (0..x.ncols())
        .map(|t| x.col(t).iter().copied().collect())
        .collect()
}

/// The vectors `columns` (each s long) as the columns of an s × p matrix.
pub(crate) fn matrix_of(columns: &[Vec<f64>], s: usize) -> Mat<f64> {
    Mat::from_fn(s, columns.len(), |i, t| columns[t][i])
}

/// `lhs` · `rhs`.
pub(crate) fn product(lhs: MatRef<'_, f64>, rhs: MatRef<'_, f64>, par: Par) -> Mat<f64> {
    let mut out = Mat::<f64>::zeros(lhs.nrows(), rhs.ncols());
    matmul(out.as_mut(), Accum::Replace, lhs, rhs, 1.0, par);
    out
}

/// The outcome of one Rayleigh–Ritz step on span(X).
pub(crate) struct Ritz {
    /// The Ritz values θ, descending.
    pub values: Vec<f64>,
    /// Q (p × p), its columns in the order of `values`: X Q are the Ritz vectors.
    pub rotation: Mat<f64>,
}

impl Ritz {
    /// The Rayleigh–Ritz step (module docs) on span(`x`) (s × p, orthonormal columns) given
    /// `ax` = A·X.
    pub fn new(x: MatRef<'_, f64>, ax: MatRef<'_, f64>, par: Par) -> Ritz {
        let p = x.ncols();
        let h = product(x.transpose(), ax, par);
        let h: Vec<f64> = (0..p * p)
            .map(|i| {
                let (r, c) = (i / p, i % p);
                0.5 * (h[(r, c)] + h[(c, r)])
            })
            .collect();
        let (values, q) = jacobi_eigen(h, p);
        let mut order: Vec<usize> = (0..p).collect();
        order.sort_by(|&a, &b| values[b].total_cmp(&values[a]).then(a.cmp(&b)));
        Ritz {
            values: order.iter().map(|&e| values[e]).collect(),
            rotation: Mat::from_fn(p, p, |r, c| q[r * p + order[c]]),
        }
    }
}

/// Eigenvalues and eigenvectors (columns of the row-major k × k result) of the symmetric
/// row-major `a` by cyclic Jacobi rotations, until the off-diagonal part is below
/// ε·‖A‖_F (at most 64 sweeps).
pub(crate) fn jacobi_eigen(mut a: Vec<f64>, k: usize) -> (Vec<f64>, Vec<f64>) {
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

/// The convergence rule of the power iteration (module docs), one per cluster and channel:
/// fed the captured energy after every step, it says when to stop.
pub(crate) struct Convergence {
    /// `power_tolerance`: the error's relative change below which E has converged.
    tolerance: f64,
    /// trace(A): the error of the empty approximation.
    trace: f64,
    /// Changes of E below this are rounding noise of A.
    noise: f64,
    /// Steps at most.
    max_steps: usize,
    /// Steps seen so far.
    steps: usize,
    /// E after the previous step.
    previous: Option<f64>,
}

impl Convergence {
    /// The rule for the f64 Gram matrix `a` of dimension s (the CPU's): noise s·ε₆₄·trace.
    pub fn f64_gram(tolerance: f64, trace: f64, s: usize, max_steps: usize) -> Self {
        Self::with_noise(tolerance, trace, s as f64 * f64::EPSILON * trace, max_steps)
    }

    /// The rule for an f32 Gram matrix of dimension s (the GPU's): noise √s·ε₃₂·trace.
    pub fn f32_gram(tolerance: f64, trace: f64, s: usize, max_steps: usize) -> Self {
        let noise = (s as f64).sqrt() * f64::from(f32::EPSILON) * trace;
        Self::with_noise(tolerance, trace, noise, max_steps)
    }

    fn with_noise(tolerance: f64, trace: f64, noise: f64, max_steps: usize) -> Self {
        Self {
            tolerance,
            trace,
            noise,
            max_steps: max_steps.max(1),
            steps: 0,
            previous: None,
        }
    }

    /// Records one step that captured `energy`; true when the iteration should stop: E has
    /// converged or the step cap is reached.
    pub fn stop(&mut self, energy: f64) -> bool {
        self.steps += 1;
        let converged = self.previous.is_some_and(|e| {
            energy - e <= self.tolerance * (self.trace - energy).max(0.0) + self.noise
        });
        self.previous = Some(energy);
        converged || self.steps >= self.max_steps
    }

    /// Steps recorded so far.
    pub fn steps(&self) -> usize {
        self.steps
    }
}

#[cfg(test)]
mod measure;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{hash_words, unit_f32};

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
