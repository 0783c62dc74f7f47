//! An independent oracle for the CPCA tests: a dense f64 one-sided (Hestenes) Jacobi SVD,
//! written here so that the implementation, whose products and eigensolver are faer's, is
//! not judged by faer. One-sided Jacobi rotates pairs of vectors until every pair is
//! orthogonal; it computes each singular value to high *relative* accuracy (also the tiny
//! ones of a matrix whose rows span 1e±6), which a Gram matrix's eigenvalues would not.
//!
//! Also the residual G = F − μ (the exact f64 row mean per channel, as the CPCA removes it)
//! and the optimal rank-k errors that follow from the singular values (Eckart–Young).

/// Singular values, descending, and the right singular vectors of the nonzero ones.
pub struct Svd {
    /// σ, descending; min(m, n) of them.
    pub sigma: Vec<f64>,
    /// Right singular vectors (each n long, unit) in the order of `sigma`, for σ > 0.
    pub right: Vec<Vec<f64>>,
}

impl Svd {
    /// Σ_{t ≥ k} σ_t²: the least squared error of a rank-k approximation.
    pub fn tail(&self, k: usize) -> f64 {
        self.sigma.iter().skip(k).map(|s| s * s).sum()
    }
}

fn dot(x: &[f64], y: &[f64]) -> f64 {
    x.iter().zip(y).map(|(a, b)| a * b).sum()
}

/// Rotates the pairs of `w` (and the same pairs of `companion`, when given) until every pair
/// is orthogonal to 1e-15 relative (cyclic sweeps, at most 80).
fn orthogonalise(w: &mut [Vec<f64>], mut companion: Option<&mut [Vec<f64>]>) {
    let count = w.len();
    for _sweep in 0..80 {
        let mut rotated = false;
        for p in 0..count {
            for q in p + 1..count {
                let alpha = dot(&w[p], &w[p]);
                let beta = dot(&w[q], &w[q]);
                let gamma = dot(&w[p], &w[q]);
                if alpha == 0.0 || beta == 0.0 || gamma.abs() <= 1e-15 * (alpha * beta).sqrt() {
                    continue;
                }
                rotated = true;
                let zeta = (beta - alpha) / (2.0 * gamma);
                let t = zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt());
                let t = if zeta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (1.0 + t * t).sqrt();
                let s = c * t;
                rotate(w, p, q, c, s);
                if let Some(j) = companion.as_deref_mut() {
                    rotate(j, p, q, c, s);
                }
            }
        }
        if !rotated {
            return;
        }
    }
}

/// (w_p, w_q) ← (c·w_p − s·w_q, s·w_p + c·w_q).
fn rotate(w: &mut [Vec<f64>], p: usize, q: usize, c: f64, s: f64) {
    let (head, tail) = w.split_at_mut(q);
    for (x, y) in head[p].iter_mut().zip(tail[0].iter_mut()) {
        let (a, b) = (*x, *y);
        *x = c * a - s * b;
        *y = s * a + c * b;
    }
}

/// The SVD of the m × n matrix `g` (row-major, f64).
pub fn svd(rows: usize, columns: usize, g: &[f64]) -> Svd {
    assert_eq!(g.len(), rows * columns);
    let mut pairs: Vec<(f64, Vec<f64>)> = if rows >= columns {
        // Columns of G; the accumulated rotation J has G J = U Σ, so J's columns are V.
        let mut w: Vec<Vec<f64>> = (0..columns)
            .map(|j| (0..rows).map(|r| g[r * columns + j]).collect())
            .collect();
        let mut v: Vec<Vec<f64>> = (0..columns)
            .map(|j| (0..columns).map(|i| f64::from(u8::from(i == j))).collect())
            .collect();
        orthogonalise(&mut w, Some(&mut v));
        w.iter().map(|x| dot(x, x).sqrt()).zip(v).collect()
    } else {
        // Rows of G, i.e. columns of Gᵀ = V Σ Uᵀ: once orthogonal they are V Σ.
        let mut w: Vec<Vec<f64>> = g.chunks_exact(columns).map(<[f64]>::to_vec).collect();
        orthogonalise(&mut w, None);
        w.into_iter()
            .map(|x| {
                let norm = dot(&x, &x).sqrt();
                let unit = x.iter().map(|v| if norm > 0.0 { v / norm } else { 0.0 });
                (norm, unit.collect())
            })
            .collect()
    };
    pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
    Svd {
        sigma: pairs.iter().map(|p| p.0).collect(),
        right: pairs
            .into_iter()
            .filter(|p| p.0 > 0.0)
            .map(|p| p.1)
            .collect(),
    }
}

/// The singular values of A Bᵀ for A (m × r) and B (n × r), both row-major, without forming
/// the m × n product (for large low-rank test matrices): Jacobi on A's columns gives
/// A W = Q Σ_A (W orthogonal, Q orthonormal columns), so A Bᵀ = Q (Σ_A Wᵀ Bᵀ) has the
/// singular values of the r × n matrix M = Σ_A Wᵀ Bᵀ, which Jacobi computes in turn.
pub fn svd_of_product(rows: usize, columns: usize, rank: usize, a: &[f64], b: &[f64]) -> Svd {
    assert_eq!((a.len(), b.len()), (rows * rank, columns * rank));
    let mut w: Vec<Vec<f64>> = (0..rank)
        .map(|t| (0..rows).map(|r| a[r * rank + t]).collect())
        .collect();
    let mut rotation: Vec<Vec<f64>> = (0..rank)
        .map(|t| (0..rank).map(|i| f64::from(u8::from(i == t))).collect())
        .collect();
    orthogonalise(&mut w, Some(&mut rotation));
    // Row t of M: σ_A,t · (B W)ᵀ row t = σ_A,t Σ_i W[i][t] B[j][i] over j.
    let m: Vec<f64> = (0..rank)
        .flat_map(|t| {
            let sigma = dot(&w[t], &w[t]).sqrt();
            let wt = &rotation[t];
            (0..columns)
                .map(move |j| sigma * (0..rank).map(|i| wt[i] * b[j * rank + i]).sum::<f64>())
        })
        .collect();
    svd(rank, columns, &m)
}

/// Channel `c` of the residual G = F − μ of the rows `rows` of `data` (m × n × RGB), μ the
/// exact f64 mean of each row's channel: |rows| × n, row-major.
pub fn residual(data: &[f32], columns: usize, rows: &[usize], c: usize) -> Vec<f64> {
    rows.iter()
        .flat_map(|&r| {
            let row = &data[r * columns * 3..(r + 1) * columns * 3];
            let mean =
                (0..columns).map(|j| f64::from(row[j * 3 + c])).sum::<f64>() / columns as f64;
            (0..columns).map(move |j| f64::from(row[j * 3 + c]) - mean)
        })
        .collect()
}

/// The optimal rank-k error of rows `rows` of `data`, summed over the three channels.
pub fn optimal_error(data: &[f32], columns: usize, rows: &[usize], k: usize) -> f64 {
    (0..3)
        .map(|c| svd(rows.len(), columns, &residual(data, columns, rows, c)).tail(k))
        .sum()
}

/// `count` orthonormal vectors of length `len` from the random values `draw` gives, orthogonal
/// to the constant vector when `centred` (so that a row mean removes nothing of them), by
/// Gram–Schmidt twice: the test matrices of known spectrum U diag(σ) Vᵀ are built from them.
pub fn orthonormal(
    draw: &mut dyn FnMut() -> f64,
    len: usize,
    count: usize,
    centred: bool,
) -> Vec<Vec<f64>> {
    let mut basis: Vec<Vec<f64>> = Vec::new();
    if centred {
        basis.push(vec![1.0 / (len as f64).sqrt(); len]);
    }
    while basis.len() < count + usize::from(centred) {
        let mut x: Vec<f64> = (0..len).map(|_| draw()).collect();
        for _ in 0..2 {
            for b in &basis {
                let p = dot(b, &x);
                x.iter_mut().zip(b).for_each(|(x, b)| *x -= p * b);
            }
        }
        let n = dot(&x, &x).sqrt();
        basis.push(x.iter().map(|v| v / n).collect());
    }
    if centred {
        basis.remove(0);
    }
    basis
}

/// RGB rows × columns with 1 + Σ_t σ_t u_t v_tᵀ per channel (u, v orthonormal from
/// [`orthonormal`], v centred so the row mean takes the 1 and G = U diag(σ) Vᵀ), plus
/// `noise`·U(−1, 1) per value when `noise` > 0; seeded by `seed` (splitmix).
pub fn with_spectrum(
    rows: usize,
    columns: usize,
    sigma: &[f64],
    noise: f64,
    seed: u64,
) -> Vec<f32> {
    let mut rng = super::Rng(seed);
    let mut data = vec![0f32; rows * columns * 3];
    for c in 0..3 {
        let u = orthonormal(&mut || rng.signed(), rows, sigma.len(), false);
        let v = orthonormal(&mut || rng.signed(), columns, sigma.len(), true);
        for r in 0..rows {
            for j in 0..columns {
                let g: f64 = (0..sigma.len()).map(|t| sigma[t] * u[t][r] * v[t][j]).sum();
                let n = if noise > 0.0 {
                    noise * rng.signed()
                } else {
                    0.0
                };
                data[(r * columns + j) * 3 + c] = (1.0 + g + n) as f32;
            }
        }
    }
    data
}
