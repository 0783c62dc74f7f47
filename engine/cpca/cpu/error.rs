//! Error of a compression against its input, computed from [`Compressed::reconstruct`] (what
//! a renderer evaluates), with f64 sums: per row in order, then rows in order. Used for every
//! backend.

use super::super::{Compressed, ShapeMatrix};
use rayon::prelude::*;

/// Seed Eq. 2.4 error and derived figures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorStats {
    /// Σ_{r,j,c} (F − F̂)² (seed Eq. 2.4).
    pub eq24_error: f64,
    /// √(Σ (F − F̂)² / Σ F²); 0 when F = 0 and F̂ = F.
    pub relative_rmse: f64,
    /// 10·log₁₀(peak² / MSE) with peak = max |F| and MSE = Eq. 2.4 / (3mn); +∞ when exact.
    pub psnr_db: f64,
}

/// The error of `compressed` against `matrix`. Panics when their sizes differ (a caller bug).
pub fn error_stats(matrix: &ShapeMatrix, compressed: &Compressed) -> ErrorStats {
    assert_eq!(
        (matrix.rows, matrix.columns),
        (compressed.rows, compressed.columns),
        "error_stats: compressed {:?} does not match its matrix",
        matrix.name
    );
    let per_row: Vec<(f64, f64, f64)> = (0..matrix.rows)
        .into_par_iter()
        .map(|r| {
            let row = matrix.row(r);
            let (mut err, mut energy, mut peak) = (0f64, 0f64, 0f64);
            for (j, f) in row.chunks_exact(3).enumerate() {
                let fhat = compressed.reconstruct(r, j, compressed.terms);
                for c in 0..3 {
                    let x = f64::from(f[c]);
                    let d = x - f64::from(fhat[c]);
                    err += d * d;
                    energy += x * x;
                    peak = peak.max(x.abs());
                }
            }
            (err, energy, peak)
        })
        .collect();
    let (err, energy, peak) = per_row
        .iter()
        .fold((0.0, 0.0, 0.0), |(e, s, p), &(re, rs, rp)| {
            (e + re, s + rs, f64::max(p, rp))
        });
    let relative_rmse = if energy > 0.0 {
        (err / energy).sqrt()
    } else if err > 0.0 {
        f64::INFINITY
    } else {
        0.0
    };
    let mse = err / matrix.data.len() as f64;
    let psnr_db = if mse > 0.0 {
        10.0 * (peak * peak / mse).log10()
    } else {
        f64::INFINITY
    };
    ErrorStats {
        eq24_error: err,
        relative_rmse,
        psnr_db,
    }
}
