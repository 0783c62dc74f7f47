//! Step 5: κ balancing (seed Appendix A). Each term (u, v) of cluster i, channel c becomes
//! (κu, v/κ) with κ = √(max|v| / max|u|), so that max|u| = max|v| = √(max|u|·max|v|) and
//! U and V quantise alike; u vᵀ is unchanged up to f32 rounding. κ is computed in f64 from the
//! f32 maps. A term with u = 0 or v = 0 contributes nothing and is set to 0 on both sides.

use rayon::prelude::*;

pub(super) fn balance(
    surface: &mut [f32],
    view: &mut [f32],
    cluster_of: &[u32],
    members: &[Vec<usize>],
    columns: usize,
    terms: usize,
) {
    let per_cluster = terms * 3;
    // κ[q][t·3 + c]; 0 zeroes the term.
    let kappa: Vec<Vec<f64>> = members
        .par_iter()
        .enumerate()
        .map(|(q, rows)| {
            let v = &view[q * columns * per_cluster..(q + 1) * columns * per_cluster];
            (0..per_cluster)
                .map(|tc| {
                    let max_u = rows
                        .iter()
                        .map(|&r| f64::from(surface[r * per_cluster + tc].abs()))
                        .fold(0.0, f64::max);
                    let max_v = (0..columns)
                        .map(|j| f64::from(v[j * per_cluster + tc].abs()))
                        .fold(0.0, f64::max);
                    if max_u > 0.0 && max_v > 0.0 {
                        (max_v / max_u).sqrt()
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    surface
        .par_chunks_mut(per_cluster)
        .zip(cluster_of.par_iter())
        .for_each(|(u, &q)| {
            for (x, &k) in u.iter_mut().zip(&kappa[q as usize]) {
                *x = (f64::from(*x) * k) as f32;
            }
        });
    view.par_chunks_mut(columns * per_cluster)
        .zip(kappa.par_iter())
        .for_each(|(v, kq)| {
            for direction in v.chunks_exact_mut(per_cluster) {
                for (x, &k) in direction.iter_mut().zip(kq) {
                    *x = if k > 0.0 {
                        (f64::from(*x) / k) as f32
                    } else {
                        0.0
                    };
                }
            }
        });
}
