//! Step 4: per cluster i and channel c, the rank-k approximation of G = G_i^c (m_i × n).
//!
//! 1. Gram matrix in f64 (faer triangular product of the f64 copy of G, lower half mirrored):
//!    A = G Gᵀ (m_i × m_i) when
//!    m_i < n, else A = Gᵀ G (n × n); s = min(m_i, n), k_i = min(k, s).
//! 2. **Block power (subspace) iteration** for all terms at once: a block X of p = k_i +
//!    max(k_i, 4) columns (at most s) from the deterministic start X₀[j][t] = u(hash(t, j)) − ½,
//!    orthonormalised. Each step: Y = A X (one faer product), the **Rayleigh–Ritz** step
//!    H = Xᵀ Y = Q Θ Qᵀ (Ritz values θ descending, [`super::subspace`]), then X ← orth(Y Q)
//!    by Gram–Schmidt twice, in the Ritz order (a column that vanishes is dropped: A's range
//!    is exhausted). The extra columns make the k-th term converge like (λ_{p+1}/λ_k)^{2j}
//!    instead of (λ_{k+1}/λ_k)^{2j}.
//! 3. **Convergence** by the rule of [`super::subspace`] on the captured energy
//!    E = Σ_{t<k_i} θ_t, with the noise floor s·ε·trace(A) of the f64 Gram matrix, or after
//!    `max_power_iterations` steps; the result is then the best rank-k_i subspace of span(X)
//!    with the terms in decreasing energy. The basis returned is X Q restricted to the top
//!    k_i Ritz values that are positive (A = 0: none).
//! 4. The other side by one product in f64: for A = Gᵀ G, V = B and U = G V; for A = G Gᵀ,
//!    U = B and V = Gᵀ U. So U Vᵀ = G B Bᵀ (or B Bᵀ G), an orthogonal projection of G: the
//!    error ‖G − U Vᵀ‖² = ‖G‖² − Σ λ_t is never worse than truncating G's exact SVD to a
//!    subspace that B approximates.

use super::super::CpcaParams;
use super::mean::Residual;
use super::subspace::{columns_of, matrix_of, orthonormalise, product, Convergence, Ritz};
use crate::math::{hash_words, unit_f32};
use anyhow::{Context, Result};
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// U (m × k × 3) and V (η × n × k × 3) before balancing.
pub(super) struct Factors {
    pub surface: Vec<f32>,
    pub view: Vec<f32>,
    /// Block power iterations (one product A·X each) over all clusters and channels.
    pub power_iterations: usize,
    /// Floating-point operations of the Gram products counted as full products: Σ 2·m_i·n·s
    /// (the lower triangle alone is about half).
    pub gram_flops: f64,
    /// Thread-seconds of each step of [`STEPS`], summed over the tasks (with several tasks in
    /// parallel they add up to more than the stage's wall time).
    pub step_seconds: [f64; 4],
}

/// The steps of one task that [`Factors::step_seconds`] times.
pub(super) const STEPS: [&str; 4] = ["copy", "gram", "iteration", "other side"];

/// One cluster and channel: u (m_i × k_i, column-major), v (n × k_i, column-major).
struct Task {
    u: Mat<f64>,
    v: Mat<f64>,
    iterations: usize,
    seconds: [f64; 4],
}

impl Task {
    /// No terms (an empty cluster, or a task skipped after `cancel`).
    fn empty(columns: usize) -> Task {
        Task {
            u: Mat::zeros(0, 0),
            v: Mat::zeros(columns, 0),
            iterations: 0,
            seconds: [0.0; 4],
        }
    }
}

/// Every cluster's and channel's rank-k factors; a task started after `cancel` is set is
/// skipped (zero terms; the caller then drops the result). Errors name the cluster and
/// channel whose Rayleigh–Ritz step failed.
pub(super) fn factorise(
    residual: &Residual,
    columns: usize,
    members: &[Vec<usize>],
    params: &CpcaParams,
    cancel: &AtomicBool,
) -> Result<Factors> {
    let tasks: Vec<(usize, usize)> = (0..members.len())
        .flat_map(|q| (0..3).map(move |c| (q, c)))
        .collect();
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
                return Ok(Task::empty(columns));
            }
            factorise_one(residual, columns, &members[q], c, params, inner)
                .with_context(|| format!("cluster {q}, channel {c}"))
        })
        .collect::<Result<_>>()?;
    Ok(assemble(
        &tasks,
        &results,
        residual.norms2.len(),
        columns,
        members,
        params.terms,
    ))
}

/// The factors of every (cluster, channel) task written into the layouts of U and V.
fn assemble(
    tasks: &[(usize, usize)],
    results: &[Task],
    rows: usize,
    columns: usize,
    members: &[Vec<usize>],
    k: usize,
) -> Factors {
    let mut surface = vec![0f32; rows * k * 3];
    let mut view = vec![0f32; members.len() * columns * k * 3];
    let mut power_iterations = 0;
    let mut gram_flops = 0f64;
    let mut step_seconds = [0f64; 4];
    for (&(q, c), task) in tasks.iter().zip(results) {
        power_iterations += task.iterations;
        for (total, s) in step_seconds.iter_mut().zip(task.seconds) {
            *total += s;
        }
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
        step_seconds,
    }
}

/// One cluster's and channel's factors: the Gram matrix of the smaller side, its best
/// rank-k subspace B, the other side by one product (module docs, steps 1–4).
fn factorise_one(
    residual: &Residual,
    columns: usize,
    members: &[usize],
    channel: usize,
    params: &CpcaParams,
    par: Par,
) -> Result<Task> {
    if members.is_empty() {
        return Ok(Task::empty(columns));
    }
    let mut clock = StepClock::default();
    let gt = transposed_channel(residual, columns, members, channel);
    clock.step(0);
    let wide = members.len() < columns;
    let gram = gram(gt.as_ref(), wide, par);
    clock.step(1);
    let (b, iterations) = subspace_iteration(&gram, params.terms.min(gram.nrows()), params, par)?;
    clock.step(2);
    // The other side: V = Gᵀ U when A = G Gᵀ, else U = G V.
    let (u, v) = if wide {
        let v = product(gt.as_ref(), b.as_ref(), par);
        (b, v)
    } else {
        (product(gt.transpose(), b.as_ref(), par), b)
    };
    clock.step(3);
    Ok(Task {
        u,
        v,
        iterations,
        seconds: clock.seconds,
    })
}

/// Seconds of consecutive steps of one task.
struct StepClock {
    since: Instant,
    seconds: [f64; 4],
}

impl Default for StepClock {
    fn default() -> Self {
        Self {
            since: Instant::now(),
            seconds: [0.0; 4],
        }
    }
}

impl StepClock {
    /// Ends step `index` (begun at the previous step's end).
    fn step(&mut self, index: usize) {
        self.seconds[index] += self.since.elapsed().as_secs_f64();
        self.since = Instant::now();
    }
}

/// Gᵀ (n × m_i, column-major) of one cluster's channel in f64: each column is one member
/// row's channel, so the copy reads every row once, in order (G itself, column-major, would
/// touch every row per column).
fn transposed_channel(
    residual: &Residual,
    columns: usize,
    members: &[usize],
    channel: usize,
) -> Mat<f64> {
    let width = columns * 3;
    Mat::<f64>::from_fn(columns, members.len(), |j, a| {
        f64::from(residual.values[members[a] * width + j * 3 + channel])
    })
}

/// A = G Gᵀ (`wide`: m_i < n) or Gᵀ G from `gt` = Gᵀ: the lower triangle by faer's
/// triangular product (half the work), mirrored.
fn gram(gt: MatRef<'_, f64>, wide: bool, par: Par) -> Mat<f64> {
    let g = gt.transpose();
    let s = gt.nrows().min(gt.ncols());
    let mut gram = Mat::<f64>::zeros(s, s);
    let (lhs, rhs) = if wide { (g, gt) } else { (gt, g) };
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
    gram
}

/// Extra block columns beyond the k terms: the captured energy of term t converges like
/// (λ_{p+1}/λ_t)^{2j} after j iterations with a block of p columns, so a few more columns
/// than terms speed up the last terms far more than they cost.
pub(crate) fn block_columns(terms: usize, dim: usize) -> usize {
    (terms + terms.max(4)).min(dim)
}

/// The deterministic start block X₀[j][t] = u(hash(t, j)) − ½ (s × p), orthonormalised.
pub(crate) fn start_block(s: usize, p: usize) -> Vec<Vec<f64>> {
    let start = (0..p)
        .map(|t| {
            (0..s)
                .map(|j| f64::from(unit_f32(hash_words(&[0xC9CA_5EED, t as u64, j as u64]))) - 0.5)
                .collect()
        })
        .collect();
    orthonormalise(start)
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
) -> Result<(Mat<f64>, usize)> {
    let s = a.nrows();
    let trace: f64 = (0..s).map(|i| a[(i, i)]).sum();
    if terms == 0 || trace <= 0.0 {
        return Ok((Mat::zeros(s, 0), 0));
    }
    let mut basis = start_block(s, block_columns(terms, s));
    let mut convergence = Convergence::f64_gram(
        params.power_tolerance,
        trace,
        s,
        params.max_power_iterations,
    );
    loop {
        let x = matrix_of(&basis, s);
        let ax = product(a.as_ref(), x.as_ref(), par);
        let ritz = Ritz::new(x.as_ref(), ax.as_ref(), par)?;
        let kept = terms.min(ritz.values.len());
        if convergence.stop(ritz.values[..kept].iter().sum()) {
            let k = ritz.values[..kept].iter().take_while(|&&v| v > 0.0).count();
            let q = ritz.rotation.subcols(0, k);
            return Ok((product(x.as_ref(), q, par), convergence.steps()));
        }
        // The next block: A·X in the Ritz order (A·X·Q), so that Gram–Schmidt keeps the
        // leading Ritz directions first.
        let next = orthonormalise(columns_of(
            product(ax.as_ref(), ritz.rotation.as_ref(), par).as_ref(),
        ));
        if next.is_empty() {
            return Ok((Mat::zeros(s, 0), convergence.steps()));
        }
        basis = next;
    }
}
