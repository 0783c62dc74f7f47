//! The Vulkan compute CPCA against the CPU specification on the same input (lavapipe in CI):
//! the same cluster ids except on exact ties, reconstructions within 1e-4 relative, and a
//! non-increasing k-means objective on the GPU; on poorly separated data with close singular
//! values, the same Eq. 2.4 error and the same truncated errors (same method: the block power
//! iteration of k + max(k, 4) vectors with Rayleigh–Ritz; `cpca_backends` compares real bakes).

mod common;

use slfvk::cpca::{self, CpcaParams, ShapeMatrix};
use slfvk::math::{hash_words, unit_f32};

/// How [`clustered`] builds its rows.
#[derive(Clone, Copy)]
struct Mix {
    /// Amplitude of each cluster's own directional pattern (separates the clusters).
    pattern: f32,
    /// Per-row weights of the rank patterns: signed in [−1, 1] (rows of one cluster then
    /// differ mostly by magnitude, so k-means mixes the clusters) or positive in [½, 1].
    signed_weights: bool,
    /// Scale of the rank patterns (term t gets `scale / (t + 1)`).
    scale: f32,
    noise: f32,
}

/// Well separated: a strong per-cluster pattern, weights of distinct sizes (clear eigen-gaps),
/// 1e-5 noise. Poorly separated or nearly degenerate data is where f32 GPU and f64 CPU may
/// legitimately part: see [`poorly_separated`] and [`MIXED`] (errors compared, not factors).
const SEPARATED: Mix = Mix {
    pattern: 8.0,
    signed_weights: false,
    scale: 1.0,
    noise: 1e-5,
};

/// No cluster pattern and signed weights: the case where the GPU's first power iteration
/// (without Rayleigh–Ritz) measured a 19% higher Eq. 2.4 error than the CPU.
const MIXED: Mix = Mix {
    pattern: 0.0,
    signed_weights: true,
    scale: 2.0,
    noise: 1e-3,
};

/// m rows of n RGB directions in `clusters` groups (row r in group r mod clusters), each
/// varying within by `rank` patterns as `mix` says; deterministic.
fn clustered(m: usize, n: usize, clusters: usize, rank: usize, seed: u64, mix: Mix) -> Vec<f32> {
    let u = |i: u64| unit_f32(hash_words(&[seed, i])) * 2.0 - 1.0;
    let mut data = vec![0.0f32; m * n * 3];
    for r in 0..m {
        let c = r % clusters;
        for j in 0..n {
            for ch in 0..3 {
                let mut v =
                    1.0 + c as f32 + mix.pattern * u(((c * 4096 + j) * 3 + ch) as u64 + 3_000_000);
                for t in 0..rank {
                    let basis = u(((c * 64 + t) * 4096 + j * 3 + ch) as u64 + 1_000_000);
                    let w = u((r * 64 + t) as u64 + 2_000_000);
                    let weight = if mix.signed_weights {
                        w
                    } else {
                        0.5 + 0.5 * w.abs()
                    };
                    v += basis * weight * (mix.scale / (t + 1) as f32);
                }
                data[(r * n + j) * 3 + ch] = v + mix.noise * u((r * n + j) as u64 * 3 + ch as u64);
            }
        }
    }
    data
}

#[test]
fn gpu_compression_equals_the_cpu_specification() {
    let Some(gpu) = common::gpu("gpu_compression_equals_the_cpu_specification") else {
        return;
    };
    for (m, n, k, clusters, rank) in [(192, 24, 3, 6, 2), (48, 80, 4, 3, 3), (64, 64, 3, 1, 2)] {
        let data = clustered(m, n, clusters, rank, m as u64, SEPARATED);
        let matrix = ShapeMatrix {
            name: "synthetic",
            rows: m,
            columns: n,
            data: &data,
        };
        let params = CpcaParams::new(k, clusters);
        let (cpu, _) = cpca::cpu::compress(&matrix, &params).unwrap();
        let (gpu_result, report) = cpca::gpu::compress(&gpu.device, &matrix, &params).unwrap();
        assert_eq!(cpu.clusters, gpu_result.clusters, "{m}×{n}");
        let same = cpu
            .cluster_of
            .iter()
            .zip(&gpu_result.cluster_of)
            .filter(|(a, b)| a == b)
            .count();
        assert_eq!(same, m, "{m}×{n}: cluster ids differ on {} rows", m - same);
        let (mut diff, mut norm) = (0f64, 0f64);
        for r in 0..m {
            for j in 0..n {
                let (a, b) = (cpu.reconstruct(r, j, k), gpu_result.reconstruct(r, j, k));
                for c in 0..3 {
                    diff += f64::from(a[c] - b[c]).powi(2);
                    norm += f64::from(data[(r * n + j) * 3 + c]).powi(2);
                }
            }
        }
        let relative = (diff / norm).sqrt();
        assert!(
            relative <= 1e-4,
            "{m}×{n}: GPU and CPU reconstructions differ by {relative:.2e} relative"
        );
        let history = &report.objective_history;
        assert!(
            history.windows(2).all(|w| w[1] <= w[0] * (1.0 + 1e-6)),
            "{m}×{n}: objective rose: {history:?}"
        );
    }
    gpu.finish();
}

/// Poorly separated data: `clusters` groups whose own directional patterns (amplitude 0.3) are
/// weak against the variation within them, each of `rank` > k patterns with nearly equal
/// weights (1 / (1 + 0.05 t): close singular values, so the k-th and (k+1)-th terms are hard
/// to tell apart), plus 1e-3 noise; deterministic.
fn poorly_separated(m: usize, n: usize, clusters: usize, rank: usize, seed: u64) -> Vec<f32> {
    let u = |i: u64| unit_f32(hash_words(&[seed, i])) * 2.0 - 1.0;
    let mut data = vec![0.0f32; m * n * 3];
    for r in 0..m {
        let c = r % clusters;
        for j in 0..n {
            for ch in 0..3 {
                let mut v = 1.0 + 0.3 * u(((c * 4096 + j) * 3 + ch) as u64 + 3_000_000);
                for t in 0..rank {
                    let basis = u(((c * 64 + t) * 4096 + j * 3 + ch) as u64 + 1_000_000);
                    let weight = u((r * 64 + t) as u64 + 2_000_000);
                    v += basis * weight / (1.0 + 0.05 * t as f32);
                }
                data[(r * n + j) * 3 + ch] = v + 1e-3 * u((r * n + j) as u64 * 3 + ch as u64);
            }
        }
    }
    data
}

#[test]
fn gpu_error_matches_the_cpu_on_poorly_separated_data() {
    let Some(gpu) = common::gpu("gpu_error_matches_the_cpu_on_poorly_separated_data") else {
        return;
    };
    for (m, n, k, clusters, rank) in [(240, 32, 4, 4, 8), (48, 96, 4, 2, 8)] {
        let data = poorly_separated(m, n, clusters, rank, 7 + m as u64);
        let matrix = ShapeMatrix {
            name: "poorly separated",
            rows: m,
            columns: n,
            data: &data,
        };
        let params = CpcaParams::new(k, clusters);
        let (cpu, _) = cpca::cpu::compress(&matrix, &params).unwrap();
        let (gpu_result, _) = cpca::gpu::compress(&gpu.device, &matrix, &params).unwrap();
        let same = cpu
            .cluster_of
            .iter()
            .zip(&gpu_result.cluster_of)
            .filter(|(a, b)| a == b)
            .count();
        assert_eq!(same, m, "{m}×{n}: cluster ids differ on {} rows", m - same);
        let cpu_error = cpca::cpu::error_stats(&matrix, &cpu).eq24_error;
        let gpu_error = cpca::cpu::error_stats(&matrix, &gpu_result).eq24_error;
        let relative = (gpu_error - cpu_error) / cpu_error;
        eprintln!("{m}×{n}: Eq. 2.4 CPU {cpu_error:.6e}, GPU {gpu_error:.6e}, GPU − CPU {relative:.3e} relative");
        // Measured ≈ 3e-7 (f32 Gram, basis and stored factors); the brief's bound is 1e-3.
        assert!(
            relative.abs() <= 1e-5,
            "{m}×{n}: GPU Eq. 2.4 error {gpu_error:.6e} vs CPU {cpu_error:.6e} ({relative:.3e} relative)"
        );
        // Rayleigh–Ritz orders the terms by energy and makes each prefix the best within the
        // span found, so the truncations to t < k terms agree too: measured ≤ 3e-9 with it,
        // up to 1.2e-6 without (the power iteration's order and mixes of close terms).
        for t in 1..k {
            let (cpu_t, gpu_t) = (
                truncated_error(&matrix, &cpu, t),
                truncated_error(&matrix, &gpu_result, t),
            );
            let relative = (gpu_t - cpu_t) / cpu_t;
            eprintln!("{m}×{n}, {t} of {k} terms: CPU {cpu_t:.6e}, GPU {gpu_t:.6e}, {relative:.3e} relative");
            assert!(
                relative.abs() <= 1e-7,
                "{m}×{n}, {t} of {k} terms: GPU error {gpu_t:.6e} vs CPU {cpu_t:.6e} ({relative:.3e} relative)"
            );
        }
    }
    gpu.finish();
}

/// Σ (F − F̂)² with only the first `terms` terms, in f64.
fn truncated_error(matrix: &ShapeMatrix, out: &cpca::Compressed, terms: usize) -> f64 {
    let mut err = 0.0;
    for r in 0..matrix.rows {
        for (j, f) in matrix.row(r).chunks_exact(3).enumerate() {
            let fhat = out.reconstruct(r, j, terms);
            err += (0..3)
                .map(|c| f64::from(f[c] - fhat[c]).powi(2))
                .sum::<f64>();
        }
    }
    err
}

#[test]
fn gpu_error_matches_the_cpu_where_clusters_mix() {
    let Some(gpu) = common::gpu("gpu_error_matches_the_cpu_where_clusters_mix") else {
        return;
    };
    let (m, n, k, clusters) = (192, 24, 3, 6);
    let data = clustered(m, n, clusters, 2, m as u64, MIXED);
    let matrix = ShapeMatrix {
        name: "mixed",
        rows: m,
        columns: n,
        data: &data,
    };
    let params = CpcaParams::new(k, clusters);
    let (cpu, _) = cpca::cpu::compress(&matrix, &params).unwrap();
    let (gpu_result, _) = cpca::gpu::compress(&gpu.device, &matrix, &params).unwrap();
    assert_eq!(cpu.cluster_of, gpu_result.cluster_of);
    let (a, b) = (
        cpca::cpu::error_stats(&matrix, &cpu).eq24_error,
        cpca::cpu::error_stats(&matrix, &gpu_result).eq24_error,
    );
    assert!((b - a).abs() <= 1e-5 * a, "Eq. 2.4 error: GPU {b}, CPU {a}");
    gpu.finish();
}
