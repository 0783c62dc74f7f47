//! Step 1: the mean map μ[r][c] = (1/n) Σ_j F[r][j][c] (f64 sums, stored as f32) and the
//! residual G = F − μ, computed as (F − f32(μ)) in f64 and rounded once, so that
//! μ + G reproduces F to one f32 rounding with the μ that is stored.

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
            let mut sums = [0f64; 3];
            for direction in row.chunks_exact(3) {
                for c in 0..3 {
                    sums[c] += f64::from(direction[c]);
                }
            }
            for c in 0..3 {
                mu[c] = (sums[c] / matrix.columns as f64) as f32;
            }
            for (gd, fd) in g.chunks_exact_mut(3).zip(row.chunks_exact(3)) {
                for c in 0..3 {
                    gd[c] = (f64::from(fd[c]) - f64::from(mu[c])) as f32;
                }
            }
            *norm2 = norm2_f32(g);
        });
    Residual {
        mean,
        values,
        norms2,
    }
}
