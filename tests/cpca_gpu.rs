//! The GPU CPCA backend on lavapipe under the validation layer: known answers (η clusters of
//! rank r reconstruct exactly), optimal rank-k error against an f64 Jacobi eigensolver
//! written here, degenerate clusters, monotone objective, determinism, pieces, input errors.

mod common;

use common::Rng;
use slfvk::cpca::gpu::{compress, compress_with_limits, GpuLimits};
use slfvk::cpca::{Compressed, CpcaParams, ShapeMatrix};

fn matrix<'a>(rows: usize, columns: usize, data: &'a [f32]) -> ShapeMatrix<'a> {
    ShapeMatrix {
        name: "test",
        rows,
        columns,
        data,
    }
}

/// `clusters` groups of `per_cluster` rows; group c's residual rows are Σ_t a_t w_{c,t} with
/// `rank` direction patterns w centred over the directions (so the row mean removes only the
/// per-row offset) and a_0 ∈ [4, 6] keeping the groups apart.
fn clustered(clusters: usize, rank: usize, per_cluster: usize, n: usize, seed: u64) -> Vec<f32> {
    let mut rng = Rng(seed);
    let patterns: Vec<Vec<f64>> = (0..clusters * rank)
        .map(|_| {
            let w: Vec<f64> = (0..n * 3).map(|_| rng.signed()).collect();
            let mut centred = w.clone();
            for c in 0..3 {
                let mean = (0..n).map(|j| w[j * 3 + c]).sum::<f64>() / n as f64;
                for j in 0..n {
                    centred[j * 3 + c] -= mean;
                }
            }
            centred
        })
        .collect();
    let mut data = Vec::new();
    for row in 0..clusters * per_cluster {
        let c = row % clusters;
        let offset: Vec<f64> = (0..3).map(|_| 2.0 + rng.unit()).collect();
        let a: Vec<f64> = (0..rank)
            .map(|t| {
                if t == 0 {
                    5.0 + rng.signed()
                } else {
                    rng.signed()
                }
            })
            .collect();
        for i in 0..n * 3 {
            let v: f64 = (0..rank).map(|t| a[t] * patterns[c * rank + t][i]).sum();
            data.push((offset[i % 3] + v) as f32);
        }
    }
    data
}

/// Σ (F − F̂)² and Σ (F − μ)² per channel, in f64 (μ the exact row mean).
fn errors(m: &ShapeMatrix, out: &Compressed) -> ([f64; 3], [f64; 3]) {
    let mut err = [0.0; 3];
    let mut energy = [0.0; 3];
    for r in 0..m.rows {
        let row = m.row(r);
        let mut mean = [0.0f64; 3];
        for (i, &v) in row.iter().enumerate() {
            mean[i % 3] += f64::from(v) / m.columns as f64;
        }
        for j in 0..m.columns {
            let rec = out.reconstruct(r, j, out.terms);
            for c in 0..3 {
                let f = f64::from(row[j * 3 + c]);
                err[c] += (f - f64::from(rec[c])).powi(2);
                energy[c] += (f - mean[c]).powi(2);
            }
        }
    }
    (err, energy)
}

fn assert_finite(out: &Compressed) {
    for v in out.mean.iter().chain(&out.surface).chain(&out.view) {
        assert!(v.is_finite(), "non-finite output {v}");
    }
}

/// Eigenvalues of a symmetric matrix (dim × dim, f64) by cyclic Jacobi rotations.
fn jacobi_eigenvalues(mut a: Vec<f64>, dim: usize) -> Vec<f64> {
    for _sweep in 0..100 {
        let off: f64 = (0..dim)
            .flat_map(|i| (0..dim).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * dim + j].powi(2))
            .sum();
        if off < 1e-30 {
            break;
        }
        for p in 0..dim {
            for q in p + 1..dim {
                let apq = a[p * dim + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * dim + q] - a[p * dim + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..dim {
                    let akp = a[k * dim + p];
                    let akq = a[k * dim + q];
                    a[k * dim + p] = c * akp - s * akq;
                    a[k * dim + q] = s * akp + c * akq;
                }
                for k in 0..dim {
                    let apk = a[p * dim + k];
                    let aqk = a[q * dim + k];
                    a[p * dim + k] = c * apk - s * aqk;
                    a[q * dim + k] = s * apk + c * aqk;
                }
            }
        }
    }
    let mut values: Vec<f64> = (0..dim).map(|i| a[i * dim + i]).collect();
    values.sort_by(|x, y| y.total_cmp(x));
    values
}

/// The optimal rank-k squared error (Eckart–Young) of each channel's residual, in f64.
fn optimal_errors(m: &ShapeMatrix, k: usize) -> [f64; 3] {
    let (rows, n) = (m.rows, m.columns);
    std::array::from_fn(|c| {
        let g: Vec<f64> = (0..rows)
            .flat_map(|r| {
                let row = m.row(r);
                let mean = (0..n).map(|j| f64::from(row[j * 3 + c])).sum::<f64>() / n as f64;
                (0..n).map(move |j| f64::from(row[j * 3 + c]) - mean)
            })
            .collect();
        let dim = rows.min(n);
        let mut gram = vec![0.0; dim * dim];
        for i in 0..dim {
            for j in 0..dim {
                gram[i * dim + j] = if rows < n {
                    (0..n).map(|l| g[i * n + l] * g[j * n + l]).sum()
                } else {
                    (0..rows).map(|l| g[l * n + i] * g[l * n + j]).sum()
                };
            }
        }
        jacobi_eigenvalues(gram, dim)
            .iter()
            .skip(k)
            .sum::<f64>()
            .max(0.0)
    })
}

#[test]
fn well_separated_low_rank_clusters_reconstruct_exactly() {
    let Some(gpu) = common::gpu("well_separated_low_rank_clusters_reconstruct_exactly") else {
        return;
    };
    for (clusters, rank, per_cluster, n) in [(3, 2, 40, 16), (2, 3, 6, 24)] {
        let data = clustered(clusters, rank, per_cluster, n, 11);
        let m = matrix(clusters * per_cluster, n, &data);
        let (out, report) = compress(&gpu.device, &m, &CpcaParams::new(rank, clusters)).unwrap();
        assert_eq!(out.clusters, clusters);
        let (err, energy) = errors(&m, &out);
        for c in 0..3 {
            let relative = (err[c] / energy[c]).sqrt();
            assert!(
                relative < 1e-4,
                "η={clusters} r={rank}: channel {c} relative error {relative:e} ({report:?})"
            );
        }
    }
    gpu.finish();
}

#[test]
fn one_cluster_rank_k_error_is_optimal_for_tall_wide_and_square() {
    let Some(gpu) = common::gpu("one_cluster_rank_k_error_is_optimal_for_tall_wide_and_square")
    else {
        return;
    };
    let k = 4;
    for (rows, n) in [(200, 24), (24, 200), (64, 64)] {
        // A decaying spectrum (0.6^t) plus noise: distinct eigenvalues, a non-zero optimum.
        let mut rng = Rng(rows as u64 * 1000 + n as u64);
        let x: Vec<f64> = (0..rows * 8).map(|_| rng.signed()).collect();
        let y: Vec<f64> = (0..8 * n * 3).map(|_| rng.signed()).collect();
        let data: Vec<f32> = (0..rows * n * 3)
            .map(|i| {
                let (r, jc) = (i / (n * 3), i % (n * 3));
                let low: f64 = (0..8)
                    .map(|t| 0.6f64.powi(t as i32) * x[r * 8 + t] * y[t * n * 3 + jc])
                    .sum();
                (low + 0.01 * rng.signed()) as f32
            })
            .collect();
        let m = matrix(rows, n, &data);
        let (out, _) = compress(&gpu.device, &m, &CpcaParams::new(k, 1)).unwrap();
        let (err, _) = errors(&m, &out);
        let optimum = optimal_errors(&m, k);
        for c in 0..3 {
            let ratio = (err[c] / optimum[c]).sqrt();
            assert!(
                ratio < 1.0 + 1e-3,
                "{rows}×{n} channel {c}: error {:e}, optimum {:e} (ratio {ratio})",
                err[c].sqrt(),
                optimum[c].sqrt()
            );
        }
        // Terms in decreasing energy: Σ_r u² · Σ_j v² per term, channel 0.
        let energy: Vec<f64> = (0..k)
            .map(|t| {
                let u: f64 = (0..rows)
                    .map(|r| f64::from(out.surface[(r * k + t) * 3]).powi(2))
                    .sum();
                let v: f64 = (0..n)
                    .map(|j| f64::from(out.view[(j * k + t) * 3]).powi(2))
                    .sum();
                u * v
            })
            .collect();
        assert!(
            energy.windows(2).all(|w| w[0] >= w[1] * (1.0 - 1e-4)),
            "{energy:?}"
        );
    }
    gpu.finish();
}

#[test]
fn degenerate_clusters_give_finite_output() {
    let Some(gpu) = common::gpu("degenerate_clusters_give_finite_output") else {
        return;
    };
    let mut rng = Rng(5);
    // One point; fewer points than terms.
    for (rows, n, k) in [(1, 8, 2), (3, 16, 5)] {
        let data: Vec<f32> = (0..rows * n * 3).map(|_| rng.signed() as f32).collect();
        let m = matrix(rows, n, &data);
        let (out, _) = compress(&gpu.device, &m, &CpcaParams::new(k, 1)).unwrap();
        assert_finite(&out);
        let (err, energy) = errors(&m, &out);
        assert!(
            err.iter()
                .zip(&energy)
                .all(|(e, g)| e.sqrt() <= 1e-4 * g.sqrt()),
            "{err:?}"
        );
    }
    // An all-zero residual: every row constant over its directions; η collapses to 1.
    let data: Vec<f32> = (0..10 * 6 * 3).map(|i| (i / 18) as f32).collect();
    let m = matrix(10, 6, &data);
    let (out, _) = compress(&gpu.device, &m, &CpcaParams::new(3, 4)).unwrap();
    assert_eq!(out.clusters, 1);
    assert_finite(&out);
    assert!(out.surface.iter().chain(&out.view).all(|&v| v == 0.0));
    assert_eq!(errors(&m, &out).0, [0.0; 3]);
    // Duplicate points: two distinct rows, ten copies each; η = 4 asked, 2 found.
    let a: Vec<f32> = (0..8 * 3).map(|_| rng.signed() as f32).collect();
    let b: Vec<f32> = (0..8 * 3).map(|_| rng.signed() as f32).collect();
    let data: Vec<f32> = (0..20)
        .flat_map(|r| if r % 2 == 0 { a.clone() } else { b.clone() })
        .collect();
    let m = matrix(20, 8, &data);
    let (out, _) = compress(&gpu.device, &m, &CpcaParams::new(2, 4)).unwrap();
    assert_eq!(out.clusters, 2);
    assert_finite(&out);
    assert_ne!(out.cluster_of[0], out.cluster_of[1]);
    gpu.finish();
}

#[test]
fn objective_never_increases_and_runs_are_identical() {
    let Some(gpu) = common::gpu("objective_never_increases_and_runs_are_identical") else {
        return;
    };
    // Overlapping clusters so Lloyd takes several iterations.
    let mut data = clustered(6, 2, 20, 12, 3);
    let mut rng = Rng(9);
    for v in &mut data {
        *v += (3.0 * rng.signed()) as f32;
    }
    let m = matrix(120, 12, &data);
    let params = CpcaParams::new(2, 5);
    let (first, report) = compress(&gpu.device, &m, &params).unwrap();
    let (second, again) = compress(&gpu.device, &m, &params).unwrap();
    assert!(report.iterations >= 2, "{report:?}");
    for w in report.objective_history.windows(2) {
        assert!(
            w[1] <= w[0],
            "objective rose: {:?}",
            report.objective_history
        );
    }
    assert_eq!(first, second);
    assert_eq!(report.objective_history, again.objective_history);
    gpu.finish();
}

#[test]
fn pieces_give_the_single_piece_result() {
    let Some(gpu) = common::gpu("pieces_give_the_single_piece_result") else {
        return;
    };
    // n = 12: clusters of ~33 rows take GᵀG over several chunks; n = 40: GGᵀ over pieces.
    for n in [12, 40] {
        let data = clustered(3, 2, 33, n, 21);
        let m = matrix(99, n, &data);
        let params = CpcaParams::new(2, 3);
        let (whole, _) = compress(&gpu.device, &m, &params).unwrap();
        let limits = GpuLimits {
            max_rows_per_piece: 16,
        };
        let (pieces, _) = compress_with_limits(&gpu.device, &m, &params, &limits).unwrap();
        assert_eq!(whole, pieces, "n = {n}");
    }
    gpu.finish();
}

#[test]
fn bad_parameters_and_input_are_errors() {
    let Some(gpu) = common::gpu("bad_parameters_and_input_are_errors") else {
        return;
    };
    let data = vec![1.0f32; 4 * 2 * 3];
    let m = matrix(4, 2, &data);
    let e = compress(&gpu.device, &m, &CpcaParams::new(0, 1)).unwrap_err();
    assert!(format!("{e:#}").contains("terms = 0"), "{e:#}");
    let e = compress(&gpu.device, &m, &CpcaParams::new(1, 0)).unwrap_err();
    assert!(format!("{e:#}").contains("clusters = 0"), "{e:#}");
    let mut bad = data.clone();
    bad[5] = f32::NAN;
    assert!(compress(&gpu.device, &matrix(4, 2, &bad), &CpcaParams::new(1, 1)).is_err());
    gpu.finish();
}

/// More terms than the residual's rank add nothing (identical rows, half their columns dark:
/// rank 1 after the mean), as on the CPU (`cpca_cpu::terms_beyond_the_rank_add_nothing`).
#[test]
fn terms_beyond_the_rank_add_nothing() {
    let Some(gpu) = common::gpu("terms_beyond_the_rank_add_nothing") else {
        return;
    };
    let (rows, n) = (64, 32);
    let data: Vec<f32> = (0..rows * n * 3)
        .map(|i| if (i / 3) % n < 16 { 17.0 } else { 0.0 })
        .collect();
    let m = matrix(rows, n, &data);
    for k in [1, 2, 8] {
        let (out, _) = compress(&gpu.device, &m, &CpcaParams::new(k, 1)).unwrap();
        assert_finite(&out);
        let (err, energy) = errors(&m, &out);
        assert!(
            err.iter()
                .zip(&energy)
                .all(|(e, g)| e.sqrt() <= 1e-4 * g.sqrt()),
            "k = {k}: errors {err:?} of energies {energy:?}"
        );
    }
    gpu.finish();
}
