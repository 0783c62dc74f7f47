//! CPU CPCA properties on seeded inputs at several sizes: optimal error against an independent
//! f64 SVD (faer), exact reconstruction of exactly representable data, repeated singular
//! values, degenerate clusters, dynamic range, input errors, the k-means objective,
//! determinism across thread counts and κ balancing.

mod common;

use common::oracle::with_spectrum;
use common::Rng;
use faer::Mat;
use slfvk::cpca::cpu::{compress, error_stats, CpuReport};
use slfvk::cpca::{Compressed, CpcaParams, ShapeMatrix};

fn shape<'a>(rows: usize, columns: usize, data: &'a [f32]) -> ShapeMatrix<'a> {
    ShapeMatrix {
        name: "test",
        rows,
        columns,
        data,
    }
}

fn params(terms: usize, clusters: usize) -> CpcaParams {
    CpcaParams::new(terms, clusters)
}

fn run(rows: usize, columns: usize, data: &[f32], p: &CpcaParams) -> (Compressed, CpuReport) {
    let (c, report) = compress(&shape(rows, columns, data), p).expect("compress");
    assert!(c
        .surface
        .iter()
        .chain(&c.view)
        .chain(&c.mean)
        .all(|v| v.is_finite()));
    (c, report)
}

/// Optimal rank-k error of the row-mean-removed matrix, per channel, by faer's f64 SVD.
fn optimal_error(rows: usize, columns: usize, data: &[f32], k: usize) -> f64 {
    (0..3)
        .map(|c| {
            let mut g = Mat::<f64>::from_fn(rows, columns, |r, j| {
                f64::from(data[(r * columns + j) * 3 + c])
            });
            for r in 0..rows {
                let mean = (0..columns).map(|j| g[(r, j)]).sum::<f64>() / columns as f64;
                for j in 0..columns {
                    g[(r, j)] -= mean;
                }
            }
            let s = g.singular_values().expect("svd");
            s.iter().skip(k).map(|v| v * v).sum::<f64>()
        })
        .sum()
}

/// Σ G² (the residual's energy).
fn residual_energy(rows: usize, columns: usize, data: &[f32]) -> f64 {
    optimal_error(rows, columns, data, 0)
}

/// ‖u_t‖²‖v_t‖² per (cluster, channel, term); checks each cluster's terms decrease.
fn assert_decreasing_energy(c: &Compressed) {
    let k = c.terms;
    for q in 0..c.clusters {
        for ch in 0..3 {
            let energy: Vec<f64> = (0..k)
                .map(|t| {
                    let u: f64 = (0..c.rows)
                        .filter(|&r| c.cluster_of[r] as usize == q)
                        .map(|r| f64::from(c.surface[(r * k + t) * 3 + ch]).powi(2))
                        .sum();
                    let v: f64 = (0..c.columns)
                        .map(|j| f64::from(c.view[((q * c.columns + j) * k + t) * 3 + ch]).powi(2))
                        .sum();
                    u * v
                })
                .collect();
            for w in energy.windows(2) {
                assert!(w[1] <= w[0] * (1.0 + 1e-5) + 1e-30, "energies {energy:?}");
            }
        }
    }
}

/// Σ_l w_l a_{r,l} b_{l,j,c} + noise: a decaying spectrum with a per-row offset.
fn low_rank_plus_noise(
    rows: usize,
    columns: usize,
    rank: usize,
    noise: f64,
    seed: u64,
) -> Vec<f32> {
    let mut rng = Rng(seed);
    let a: Vec<f64> = (0..rows * rank).map(|_| rng.signed()).collect();
    let b: Vec<f64> = (0..rank * columns * 3).map(|_| rng.signed()).collect();
    let mut data = Vec::with_capacity(rows * columns * 3);
    for r in 0..rows {
        let offset = 2.0 + rng.signed();
        for j in 0..columns {
            for c in 0..3 {
                let mut v = offset;
                for l in 0..rank {
                    v += 0.6f64.powi(l as i32) * a[r * rank + l] * b[(l * columns + j) * 3 + c];
                }
                data.push((v + noise * rng.signed()) as f32);
            }
        }
    }
    data
}

#[test]
fn pure_pca_error_is_optimal() {
    for &(rows, columns) in &[(400, 30), (30, 400), (120, 100)] {
        let data = low_rank_plus_noise(rows, columns, 10, 0.01, rows as u64 * 7 + columns as u64);
        let k = 4;
        let (c, _) = run(rows, columns, &data, &params(k, 1));
        let err = error_stats(&shape(rows, columns, &data), &c).eq24_error;
        let opt = optimal_error(rows, columns, &data, k);
        let rel = (err - opt) / opt;
        assert!(
            rel.abs() <= 1e-3,
            "{rows}×{columns}: error {err} vs optimal {opt} ({rel:e})"
        );
        assert_decreasing_energy(&c);
    }
}

/// η groups of linear rank r: x = Σ_l a_l B_{g,l}, a_0 ∈ [4, 5] so that groups separate.
fn exact_clusters(rows: usize, columns: usize, groups: usize, rank: usize, seed: u64) -> Vec<f32> {
    let mut rng = Rng(seed);
    let basis: Vec<f64> = (0..groups * rank * columns * 3)
        .map(|_| rng.signed())
        .collect();
    let mut data = Vec::with_capacity(rows * columns * 3);
    for r in 0..rows {
        let g = r % groups;
        let a: Vec<f64> = (0..rank)
            .map(|l| {
                if l == 0 {
                    4.5 + 0.5 * rng.signed()
                } else {
                    rng.signed()
                }
            })
            .collect();
        for i in 0..columns * 3 {
            let v: f64 = (0..rank)
                .map(|l| a[l] * basis[(g * rank + l) * columns * 3 + i])
                .sum();
            data.push(v as f32);
        }
    }
    data
}

#[test]
fn exact_clusters_reconstruct_exactly() {
    for &(rows, columns, groups, rank) in &[(240, 40, 4, 2), (320, 24, 8, 3), (90, 150, 3, 1)] {
        let data = exact_clusters(rows, columns, groups, rank, rows as u64);
        let (c, report) = run(rows, columns, &data, &params(rank, groups));
        assert_eq!(c.clusters, groups);
        let stats = error_stats(&shape(rows, columns, &data), &c);
        assert!(
            stats.relative_rmse < 1e-5,
            "{rows}×{columns} (η {groups}, r {rank}): {stats:?} {report:?}"
        );
    }
}

#[test]
fn repeated_and_close_singular_values() {
    let cases: [&[f64]; 4] = [
        &[5.0, 5.0, 5.0, 1.0],
        &[5.0, 5.0 * (1.0 + 1e-7), 5.0 * (1.0 - 1e-7), 1.0, 0.5],
        &[5.0, 4.99, 4.98, 1.0, 0.5],
        &[3.0, 3.0, 3.0, 3.0, 3.0, 3.0],
    ];
    for (i, sigma) in cases.iter().enumerate() {
        for &(rows, columns) in &[(60, 40), (40, 60)] {
            for k in [2, 3] {
                let data = with_spectrum(rows, columns, sigma, 0.0, 11 + i as u64);
                let p = params(k, 1);
                let (c, report) = run(rows, columns, &data, &p);
                let err = error_stats(&shape(rows, columns, &data), &c).eq24_error;
                let opt = optimal_error(rows, columns, &data, k);
                assert!(
                    (err - opt).abs() <= 1e-3 * opt,
                    "σ {sigma:?} {rows}×{columns} k {k}: {err} vs {opt}"
                );
                assert_decreasing_energy(&c);
                // The block iteration's stop is on the captured energy, which converges fast
                // whether the values are equal, 1e-7-close or 0.2% apart: the iteration stops
                // well before the cap (3 channels × `max_power_iterations`).
                let cap = 3 * p.max_power_iterations;
                let used = report.power_iterations;
                assert!(
                    used < cap / 10,
                    "σ {sigma:?} {rows}×{columns} k {k}: {used} power iterations"
                );
            }
        }
    }
}

#[test]
fn degenerate_clusters() {
    let exact = |rows: usize, columns: usize, data: &[f32], p: &CpcaParams| {
        let (c, _) = run(rows, columns, data, p);
        let stats = error_stats(&shape(rows, columns, data), &c);
        assert!(
            stats.relative_rmse < 1e-6,
            "{rows}×{columns} {p:?}: {stats:?}"
        );
        c
    };
    // One point.
    let one = low_rank_plus_noise(1, 20, 3, 0.1, 1);
    exact(1, 20, &one, &params(3, 1));
    // Fewer points than terms.
    let few = low_rank_plus_noise(3, 20, 3, 0.1, 2);
    exact(3, 20, &few, &params(5, 1));
    // Constant rows (diffuse): all-zero residual, zero terms.
    let diffuse: Vec<f32> = (0..30 * 16 * 3)
        .map(|i| ((i / (16 * 3)) % 7) as f32 * 0.25)
        .collect();
    let c = exact(30, 16, &diffuse, &params(4, 3));
    assert_eq!(
        (c.terms, c.clusters),
        (0, 1),
        "constant rows are stored as the mean alone"
    );
    assert!(c.surface.is_empty() && c.view.is_empty());
    // Duplicate points: 3 distinct rows, 5 clusters requested.
    let distinct = low_rank_plus_noise(3, 12, 3, 0.1, 3);
    let dup: Vec<f32> = (0..50)
        .flat_map(|r| distinct[(r % 3) * 36..(r % 3 + 1) * 36].to_vec())
        .collect();
    let c = exact(50, 12, &dup, &params(2, 5));
    assert_eq!(c.clusters, 3);
    // More clusters than rows.
    let tiny = low_rank_plus_noise(4, 10, 3, 0.1, 4);
    let c = exact(4, 10, &tiny, &params(2, 10));
    assert_eq!(c.clusters, 4);
    // A one-point outlier cluster among others.
    let mut outlier = exact_clusters(60, 10, 2, 1, 5);
    outlier[..30].iter_mut().for_each(|v| *v *= 100.0);
    exact(60, 10, &outlier, &params(1, 3));
}

#[test]
fn dynamic_range_in_one_cluster() {
    for &(rows, columns) in &[(200, 40), (40, 200)] {
        let mut data = low_rank_plus_noise(rows, columns, 6, 1e-3, 9);
        let mut rng = Rng(99);
        for r in 0..rows {
            let scale = 10f64.powf(6.0 * rng.signed());
            for v in &mut data[r * columns * 3..(r + 1) * columns * 3] {
                *v = (f64::from(*v) * scale) as f32;
            }
        }
        let k = 3;
        let (c, _) = run(rows, columns, &data, &params(k, 1));
        let err = error_stats(&shape(rows, columns, &data), &c).eq24_error;
        let opt = optimal_error(rows, columns, &data, k);
        let energy = residual_energy(rows, columns, &data);
        assert!(
            (err - opt).abs() <= 1e-3 * opt + 64.0 * f64::EPSILON * energy,
            "{rows}×{columns}: {err} vs {opt} (energy {energy})"
        );
    }
}

#[test]
fn invalid_input_is_an_error() {
    let mut data = low_rank_plus_noise(10, 4, 2, 0.1, 1);
    let p = params(2, 2);
    data[(7 * 4 + 2) * 3 + 1] = f32::NAN;
    let e = compress(&shape(10, 4, &data), &p).unwrap_err().to_string();
    assert!(e.contains("\"test\"") && e.contains("row 7"), "{e}");
    data[(7 * 4 + 2) * 3 + 1] = f32::INFINITY;
    let e = compress(&shape(10, 4, &data), &p).unwrap_err().to_string();
    assert!(e.contains("row 7"), "{e}");
    data[(7 * 4 + 2) * 3 + 1] = 0.0;
    let e = compress(&shape(10, 4, &data), &params(0, 2))
        .unwrap_err()
        .to_string();
    assert!(e.contains("terms"), "{e}");
    let e = compress(&shape(10, 4, &data), &params(2, 0))
        .unwrap_err()
        .to_string();
    assert!(e.contains("cluster"), "{e}");
}

#[test]
fn objective_never_increases_and_threads_agree() {
    // Overlapping groups, so that Lloyd needs several steps; and one big cluster (faer may split).
    for &(rows, columns, eta) in &[(600, 20, 12), (512, 256, 1)] {
        let mut data = exact_clusters(rows, columns, 12, 2, 17);
        let mut rng = Rng(5);
        data.iter_mut()
            .for_each(|v| *v += (3.0 * rng.signed()) as f32);
        let p = params(3, eta);
        let in_pool = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool")
                .install(|| run(rows, columns, &data, &p))
        };
        let (c1, r1) = in_pool(1);
        let (c2, r2) = in_pool(2);
        assert_eq!(c1, c2, "{rows}×{columns}: 1 vs 2 threads");
        assert_eq!(r1.objective_history, r2.objective_history);
        if eta > 1 {
            assert!(r1.iterations >= 3, "{r1:?}");
        }
        for w in r1.objective_history.windows(2) {
            assert!(w[1] <= w[0], "{:?}", r1.objective_history);
        }
    }
}

#[test]
fn kappa_balances_terms() {
    let (rows, columns) = (300, 30);
    let data = exact_clusters(rows, columns, 5, 3, 23);
    let (c, _) = run(rows, columns, &data, &params(4, 5));
    let k = c.terms;
    let mut balanced = 0;
    for q in 0..c.clusters {
        for t in 0..k {
            for ch in 0..3 {
                let max_u = (0..rows)
                    .filter(|&r| c.cluster_of[r] as usize == q)
                    .map(|r| c.surface[(r * k + t) * 3 + ch].abs())
                    .fold(0f32, f32::max);
                let max_v = (0..columns)
                    .map(|j| c.view[((q * columns + j) * k + t) * 3 + ch].abs())
                    .fold(0f32, f32::max);
                if max_u > 0.0 || max_v > 0.0 {
                    balanced += 1;
                    assert!(
                        (max_u - max_v).abs() <= 1e-6 * max_u.max(max_v),
                        "{max_u} vs {max_v}"
                    );
                }
            }
        }
    }
    assert!(balanced > 0);
}

#[test]
fn a_diffuse_shape_is_its_mean_alone() {
    // One direction per point (the planner's Lambertian shapes): the residual is exactly 0.
    let (rows, columns) = (50, 1);
    let mut rng = Rng(8);
    let data: Vec<f32> = (0..rows * 3).map(|_| (2.0 + rng.signed()) as f32).collect();
    let (c, report) = run(rows, columns, &data, &params(1, 1));
    assert_eq!((c.terms, c.clusters, report.iterations), (0, 1, 0));
    assert_eq!(c.mean, data, "the mean of one direction is that direction");
    assert_eq!(c.cluster_of, vec![0; rows]);
    assert!(c.surface.is_empty() && c.view.is_empty());
    // The mean map alone: as large as the raw data, never larger.
    assert_eq!(c.memory_bytes(4), data.len() * 4);
    assert_eq!(
        error_stats(&shape(rows, columns, &data), &c).eq24_error,
        0.0
    );
    // A row that varies is compressed as usual.
    let mut glossy = vec![1.0f32; 4 * 2 * 3];
    glossy[5] = 3.0;
    let (c, _) = run(4, 2, &glossy, &params(1, 1));
    assert_eq!(c.terms, 1);
}

/// More terms than the residual's rank add nothing: the extra terms must reconstruct zero,
/// not noise (identical rows with half their columns dark are rank 1 after the mean; rows
/// with half their columns zero and the rest random are rank ≤ n/2).
#[test]
fn terms_beyond_the_rank_add_nothing() {
    let (rows, columns) = (64, 32);
    let identical: Vec<f32> = (0..rows * columns * 3)
        .map(|i| if (i / 3) % columns < 16 { 17.0 } else { 0.0 })
        .collect();
    let mut rng = Rng(11);
    let half_zero: Vec<f32> = (0..rows * columns * 3)
        .map(|i| {
            if (i / 3) % columns < 16 {
                (rng.signed() + 1.0) as f32
            } else {
                0.0
            }
        })
        .collect();
    for (name, data, ranks) in [
        ("identical rows", &identical, [1, 2, 8, 32]),
        ("half-zero rows", &half_zero, [8, 16, 17, 32]),
    ] {
        for k in ranks {
            let (c, _) = run(rows, columns, data, &params(k, 1));
            let stats = error_stats(&shape(rows, columns, data), &c);
            let optimal = optimal_error(rows, columns, data, k);
            let energy = residual_energy(rows, columns, data);
            assert!(
                stats.eq24_error <= optimal + 1e-3 * energy.max(1e-30),
                "{name}, k = {k}: Eq. 2.4 error {} above the optimal {optimal} (energy {energy})",
                stats.eq24_error
            );
        }
    }
}
