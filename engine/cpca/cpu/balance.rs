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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpca::cpu::kmeans::members_of;
    use crate::cpca::Compressed;
    use crate::math::{hash_words, unit_f32};

    #[test]
    fn balancing_keeps_the_reconstruction() {
        let (rows, columns, terms, clusters) = (40, 7, 3, 3);
        let value = |tag: u64, i: usize| {
            10f32.powf(4.0 * unit_f32(hash_words(&[tag, i as u64])) - 2.0) - 0.5
        };
        let cluster_of: Vec<u32> = (0..rows as u32).map(|r| r % clusters as u32).collect();
        let mut c = Compressed {
            rows,
            columns,
            terms,
            clusters,
            mean: vec![0.0; rows * 3],
            cluster_of: cluster_of.clone(),
            surface: (0..rows * terms * 3).map(|i| value(1, i)).collect(),
            view: (0..clusters * columns * terms * 3)
                .map(|i| value(2, i))
                .collect(),
        };
        // One zero term side: the term is dropped on both.
        for j in 0..columns {
            c.view[((columns + j) * terms + 2) * 3 + 1] = 0.0;
        }
        let before = c.clone();
        let members = members_of(&cluster_of, clusters);
        balance(
            &mut c.surface,
            &mut c.view,
            &cluster_of,
            &members,
            columns,
            terms,
        );
        for r in 0..rows {
            for j in 0..columns {
                let (a, b) = (before.reconstruct(r, j, terms), c.reconstruct(r, j, terms));
                let scale: f32 = (0..terms * 3)
                    .map(|i| before.surface[r * terms * 3 + i].abs())
                    .sum::<f32>()
                    * 1e2;
                for ch in 0..3 {
                    assert!(
                        (a[ch] - b[ch]).abs() <= 4.0 * f32::EPSILON * scale,
                        "{a:?} {b:?}"
                    );
                }
            }
        }
    }
}
