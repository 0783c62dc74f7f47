//! Step 1: the mean map μ[r][c] = (1/n) Σ_j F[r][j][c] (f64 sums, stored as f32) and the
//! residual G = F − μ, computed as (F − f32(μ)) in f64 and rounded once, so that
//! μ + G reproduces F to one f32 rounding with the μ that is stored. One pass over F, in
//! parallel over rows, every loop over a row vectorisable (24-value steps: 8 directions × RGB).

use super::super::ShapeMatrix;
use super::sums::norm2_f32;
use rayon::prelude::*;

/// The mean map and the residual of one shape.
pub(super) struct Residual {
    /// m × 3 (RGB), f32 as stored in [`super::super::Compressed::mean`].
    pub mean: Vec<f32>,
    /// m × n × 3, the layout of the input rows.
    pub values: Vec<f32>,
    /// ‖G_r‖² over all 3n values of row r, in f64.
    pub norms2: Vec<f64>,
}

/// Values per vector step: 8 directions × RGB, so that lane i always holds channel i mod 3.
const STEP: usize = 24;

pub(super) fn residual(matrix: &ShapeMatrix) -> Residual {
    let width = matrix.columns * 3;
    let mut mean = vec![0f32; matrix.rows * 3];
    let mut values = vec![0f32; matrix.rows * width];
    let mut norms2 = vec![0f64; matrix.rows];
    values
        .par_chunks_mut(width)
        .zip(mean.par_chunks_mut(3))
        .zip(norms2.par_iter_mut())
        .enumerate()
        .for_each(|(r, ((g, mu), norm2))| {
            let row = matrix.row(r);
            let sums = channel_sums(row);
            for c in 0..3 {
                mu[c] = (sums[c] / matrix.columns as f64) as f32;
            }
            let pattern: [f64; STEP] = std::array::from_fn(|i| f64::from(mu[i % 3]));
            let body = width / STEP * STEP;
            for (gs, fs) in g[..body]
                .chunks_exact_mut(STEP)
                .zip(row[..body].chunks_exact(STEP))
            {
                for i in 0..STEP {
                    gs[i] = (f64::from(fs[i]) - pattern[i]) as f32;
                }
            }
            for (i, (gv, &fv)) in g[body..].iter_mut().zip(&row[body..]).enumerate() {
                *gv = (f64::from(fv) - pattern[i % 3]) as f32;
            }
            *norm2 = norm2_f32(g);
        });
    Residual {
        mean,
        values,
        norms2,
    }
}

/// Σ_j F[j][c] per channel of one row (n × RGB), in f64: [`STEP`] interleaved partial sums
/// (lane i gets channel i mod 3), added in a fixed order, then the tail: vectorisable, and
/// the order depends only on the length.
fn channel_sums(row: &[f32]) -> [f64; 3] {
    let body = row.len() / STEP * STEP;
    let mut lanes = [0f64; STEP];
    for chunk in row[..body].chunks_exact(STEP) {
        for i in 0..STEP {
            lanes[i] += f64::from(chunk[i]);
        }
    }
    let mut sums = [0f64; 3];
    for (i, lane) in lanes.iter().enumerate() {
        sums[i % 3] += lane;
    }
    for (i, &v) in row[body..].iter().enumerate() {
        sums[i % 3] += f64::from(v);
    }
    sums
}
