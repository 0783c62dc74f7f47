//! The pieces of subspace iteration that the CPU and the GPU PCA share (the GPU runs them on
//! the host, on its read-back f32 Gram matrix and basis): orthonormalisation, the
//! **Rayleigh–Ritz step** on faer matrices, and the **convergence rule** on the captured
//! energy.
//!
//! **Rayleigh–Ritz.** Given X (s × p, orthonormal columns) and A X, the p × p matrix
//! H = Xᵀ (A X), symmetrised as ½(H + Hᵀ), is diagonalised as H = Q Θ Qᵀ with the Ritz
//! values θ descending; X Q are the Ritz vectors, the best basis of span(X) for A, with
//! (XQ)ᵀ A (XQ) = Θ.
//!
//! **Eigensolver: faer's**, `self_adjoint_evd` (Householder tridiagonalisation, then implicit
//! QR below faer's divide-and-conquer threshold of 128), run sequentially so that results do
//! not depend on the thread count. It replaced a hand-written cyclic Jacobi after a
//! measurement on the matrices this step sees, p = 2…32 (the `measure` test of this module,
//! which prints the table; its Jacobi is the one that was here):
//! - *Accuracy*: the same for what the PCA uses. In every class (rotated spectra,
//!   near-repeated eigenvalues 1e-9 and 1e-13 apart, a 1e+6…1e-6 range rotated or graded
//!   and nearly diagonal, the block iteration's own matrices after 1 and 20 steps) both
//!   reach a residual ‖HQ − QΘ‖/‖H‖ ≤ 1e-14 and an eigenvalue error ≤ 1e-14·‖H‖; the
//!   orthogonality ‖QᵀQ − I‖ is ≤ 1.6e-14 for faer and ≤ 4.1e-14 for Jacobi. Jacobi keeps
//!   the small eigenvalues of graded or converged (nearly diagonal) matrices to 7e-15
//!   relative where faer loses up to 5e-12 relative, but the error trace(A) − Σθ depends
//!   only on the error relative to ‖H‖: on the draft scene both give the same Eq. 2.4 error
//!   to 16 digits and the same reconstruction to 1.1e-13, on bench matrices to 11 digits.
//! - *Time*: faer is 3–46× faster on unconverged matrices for p ≥ 8 (70–190 µs against
//!   1.2–7 ms at p = 32, where Jacobi mostly runs all its 64 sweeps: its stop at ε·‖H‖_F
//!   lies below the rounding floor); Jacobi is faster only for p ≤ 4 and on nearly
//!   diagonal matrices up to p = 16. Over whole compressions (bench matrices, p = 16 and
//!   32) the step took 1.6–3× less time with faer, and the code is faer's, not ours.

use super::sums::dot;
use anyhow::{anyhow, Result};
use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self, ComputeEigenvectors};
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
    pub fn new(x: MatRef<'_, f64>, ax: MatRef<'_, f64>, par: Par) -> Result<Ritz> {
        let p = x.ncols();
        let h = product(x.transpose(), ax, par);
        let h = Mat::from_fn(p, p, |r, c| 0.5 * (h[(r, c)] + h[(c, r)]));
        let (values, rotation) = symmetric_eigen(h.as_ref())?;
        Ok(Ritz { values, rotation })
    }
}

/// The eigenvalues of the symmetric `h` (p × p, only its lower triangle is read), descending,
/// and its eigenvectors as the columns of an orthogonal matrix in the same order: faer's
/// self-adjoint eigensolver (module docs), sequential, so the result does not depend on the
/// thread count.
pub(crate) fn symmetric_eigen(h: MatRef<'_, f64>) -> Result<(Vec<f64>, Mat<f64>)> {
    let p = h.nrows();
    if p == 0 {
        // faer's decomposition underflows an index on an empty matrix; an empty basis (every
        // trial vector dropped by the orthonormalisation, e.g. a cluster of one constant row)
        // has no eigenpairs.
        return Ok((Vec::new(), Mat::zeros(0, 0)));
    }
    let mut values = Diag::<f64>::zeros(p);
    let mut vectors = Mat::<f64>::zeros(p, p);
    let scratch = evd::self_adjoint_evd_scratch::<f64>(
        p,
        ComputeEigenvectors::Yes,
        Par::Seq,
        Default::default(),
    );
    evd::self_adjoint_evd(
        h,
        values.as_mut(),
        Some(vectors.as_mut()),
        Par::Seq,
        MemStack::new(&mut MemBuffer::new(scratch)),
        Default::default(),
    )
    .map_err(|e| anyhow!("Rayleigh–Ritz: no eigendecomposition of a {p} × {p} matrix ({e:?})"))?;
    // faer's order is ascending.
    Ok((
        (0..p).rev().map(|i| values[i]).collect(),
        Mat::from_fn(p, p, |r, c| vectors[(r, p - 1 - c)]),
    ))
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
    /// The rule for an f64 Gram matrix of dimension s (the CPU's): noise s·ε₆₄·trace.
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
    fn symmetric_eigen_diagonalises_in_descending_order() {
        for p in [0, 1, 2, 5, 9, 32] {
            let h = Mat::<f64>::from_fn(p, p, |r, c| {
                let (lo, hi) = (r.min(c) as u64, r.max(c) as u64);
                f64::from(unit_f32(hash_words(&[p as u64, lo, hi]))) - 0.5
            });
            let (values, q) = symmetric_eigen(h.as_ref()).expect("eigendecomposition");
            assert!(values.windows(2).all(|w| w[0] >= w[1]), "{values:?}");
            let tolerance = 64.0 * f64::EPSILON * p as f64;
            let hq = product(h.as_ref(), q.as_ref(), Par::Seq);
            let qq = product(q.transpose(), q.as_ref(), Par::Seq);
            for e in 0..p {
                for i in 0..p {
                    assert!((hq[(i, e)] - values[e] * q[(i, e)]).abs() <= tolerance);
                    let expect = if i == e { 1.0 } else { 0.0 };
                    assert!((qq[(i, e)] - expect).abs() <= tolerance);
                }
            }
        }
    }
}
