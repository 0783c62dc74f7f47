//! The CPCA's hard cases on both backends, each judged by an independent oracle (the f64
//! one-sided Jacobi SVD of `common::oracle`, not faer, which the implementation uses):
//! repeated and near-repeated singular values; a 1e±6 dynamic range judged per row group;
//! a flat noise tail against the SVD's optimum; clustered data that no k terms represent,
//! against the per-cluster optimum at the assignment the backend chose; NaN and ±Inf
//! rejected naming the shape and row; and, on the CPU, a 4096 × 512 matrix.
//!
//! The GPU runs the same cases at lavapipe sizes (≤ 256 × 64) with f32 tolerances. Every
//! case prints its figures (`--nocapture`), so a failure's margin is in the log.

mod common;

use common::oracle::{optimal_error, orthonormal, residual, svd, svd_of_product, with_spectrum};
use common::Rng;
use slfvk::cpca::{Compressed, CpcaParams, ShapeMatrix};

fn shape(rows: usize, columns: usize, data: &[f32]) -> ShapeMatrix<'_> {
    ShapeMatrix {
        name: "hard",
        rows,
        columns,
        data,
    }
}

/// A backend's compression: the result, or the error's message.
type Run<'a> = Box<dyn Fn(&ShapeMatrix, &CpcaParams) -> Result<Compressed, String> + 'a>;

/// A backend under test, its tolerances, and how to call it.
struct Backend<'a> {
    name: &'static str,
    /// Allowed relative excess of the error over the oracle's optimum.
    relative: f64,
    /// Allowed excess as a fraction of the residual's energy (the precision floor).
    floor: f64,
    run: Run<'a>,
}

fn cpu() -> Backend<'static> {
    Backend {
        name: "cpu",
        relative: 1e-4,
        floor: 1e-10,
        run: Box::new(|m, p| {
            slfvk::cpca::cpu::compress(m, p)
                .map(|(c, _)| c)
                .map_err(|e| format!("{e:#}"))
        }),
    }
}

fn gpu(test: &common::GpuTest) -> Backend<'_> {
    Backend {
        name: "gpu",
        relative: 1e-2,
        // Far below f32's worst case (ε₃₂·‖G‖² for an f32 Gram), but what the GPU reaches on
        // these matrices (its largest excess in energy terms is ≈ 1e-11), so that the
        // dynamic-range groups, whose optimum is ≈ 2e-7 of their energy, are judged to 1%.
        floor: 1e-9,
        run: Box::new(move |m, p| {
            slfvk::cpca::gpu::compress(&test.device, m, p)
                .map(|(c, _)| c)
                .map_err(|e| format!("{e:#}"))
        }),
    }
}

impl Backend<'_> {
    fn compress(&self, m: &ShapeMatrix, p: &CpcaParams) -> Compressed {
        let c = (self.run)(m, p).unwrap_or_else(|e| panic!("{}: {e}", self.name));
        assert!(
            c.mean
                .iter()
                .chain(&c.surface)
                .chain(&c.view)
                .all(|v| v.is_finite()),
            "{}: non-finite output",
            self.name
        );
        c
    }

    /// Asserts optimum − slack ≤ error ≤ optimum·(1 + relative) + slack (no backend beats
    /// Eckart–Young), slack = floor·energy + 4(√(e·R) + R), e = max(error, optimum), with
    /// R = Σ (2⁻²⁴F)² over the rows judged: rounding moves each value of F̂ (and, for the
    /// factored oracle, of F) by at most about 2⁻²⁴|F|, which changes a squared error e by at
    /// most 2√(e·R) + R (Cauchy–Schwarz), once for F̂ and once for F.
    fn assert_near(&self, what: &str, error: f64, optimum: f64, energy: f64, rounding: f64) {
        let e = error.max(optimum);
        let slack = self.floor * energy + 4.0 * ((e * rounding).sqrt() + rounding);
        println!(
            "{} {what}: error {error:.9e}, optimum {optimum:.9e}, excess {:.2e} of the optimum \
             (allowed {:.0e} + slack {:.1e}), energy {energy:.3e}",
            self.name,
            (error - optimum) / optimum.max(f64::MIN_POSITIVE),
            self.relative,
            slack / optimum.max(f64::MIN_POSITIVE)
        );
        assert!(
            error <= optimum * (1.0 + self.relative) + slack,
            "{} {what}: error {error:e} above the optimum {optimum:e} by more than {} relative + {slack:e}",
            self.name,
            self.relative
        );
        assert!(
            error >= optimum - slack,
            "{} {what}: error {error:e} below the optimum {optimum:e} by more than {slack:e}: the oracle is wrong",
            self.name
        );
    }
}

/// R = Σ (2⁻²⁴ F)² over the rows `rows`: the f32 rounding scale of [`Backend::assert_near`].
fn rounding(data: &[f32], columns: usize, rows: &[usize]) -> f64 {
    let unit = 2f64.powi(-24);
    rows.iter()
        .flat_map(|&r| &data[r * columns * 3..(r + 1) * columns * 3])
        .map(|&f| (unit * f64::from(f)).powi(2))
        .sum()
}

/// Σ (F − F̂)² over the rows `rows`, in f64.
fn rows_error(m: &ShapeMatrix, c: &Compressed, rows: &[usize]) -> f64 {
    rows.iter()
        .map(|&r| {
            let row = m.row(r);
            (0..m.columns)
                .map(|j| {
                    let f = c.reconstruct(r, j, c.terms);
                    (0..3)
                        .map(|ch| (f64::from(row[j * 3 + ch]) - f64::from(f[ch])).powi(2))
                        .sum::<f64>()
                })
                .sum::<f64>()
        })
        .sum()
}

/// Σ G² over the rows `rows` (the residual's energy, all channels).
fn energy(data: &[f32], columns: usize, rows: &[usize]) -> f64 {
    (0..3)
        .map(|c| {
            residual(data, columns, rows, c)
                .iter()
                .map(|v| v * v)
                .sum::<f64>()
        })
        .sum()
}

fn all_rows(rows: usize) -> Vec<usize> {
    (0..rows).collect()
}

// ---- the cases, each for one backend at the given sizes ----

fn repeated_and_near_repeated(backend: &Backend, sizes: &[(usize, usize)]) {
    let spectra: [&[f64]; 5] = [
        &[5.0, 5.0, 5.0, 1.0],
        &[5.0, 5.0 * (1.0 + 1e-7), 5.0 * (1.0 - 1e-7), 1.0, 0.5],
        &[5.0, 5.0 * (1.0 + 1e-12), 2.0, 2.0 * (1.0 + 1e-9), 2.0, 0.5],
        &[3.0; 6],
        &[4.0, 4.0, 4.0, 4.0 * (1.0 - 1e-5), 1.0, 1.0],
    ];
    for (i, sigma) in spectra.iter().enumerate() {
        for &(rows, columns) in sizes {
            let data = with_spectrum(rows, columns, sigma, 0.0, 31 + i as u64);
            let m = shape(rows, columns, &data);
            let all = all_rows(rows);
            for k in [1, 2, 3, 4] {
                let c = backend.compress(&m, &CpcaParams::new(k, 1));
                backend.assert_near(
                    &format!("σ {sigma:?} {rows}×{columns} k {k}"),
                    rows_error(&m, &c, &all),
                    optimal_error(&data, columns, &all, k),
                    energy(&data, columns, &all),
                    rounding(&data, columns, &all),
                );
            }
        }
    }
}

/// Rows in three groups of scale 1e6, 1 and 1e-6 (row r in group r mod 3) sharing `rank`
/// centred direction patterns, each with its own offset and noise of 1e-3 of its scale:
/// one cluster, k = `rank`. Each group's error is judged against that group's error at the
/// optimal rank-k subspace of the whole matrix (the oracle's top right singular vectors),
/// relative to the group's own energy, so the 1e-6 rows are not hidden by the 1e6 ones.
fn dynamic_range_per_group(backend: &Backend, sizes: &[(usize, usize)]) {
    let rank = 3;
    for &(rows, columns) in sizes {
        let mut rng = Rng(77 + rows as u64);
        let patterns = orthonormal(&mut || rng.signed(), columns * 3, rank, false);
        // Centre every pattern per channel (orthonormality is not needed, only the span).
        let patterns: Vec<Vec<f64>> = patterns
            .into_iter()
            .map(|w| {
                let mut w = w;
                for c in 0..3 {
                    let mean = (0..columns).map(|j| w[j * 3 + c]).sum::<f64>() / columns as f64;
                    (0..columns).for_each(|j| w[j * 3 + c] -= mean);
                }
                w
            })
            .collect();
        let scales = [1e6, 1.0, 1e-6];
        let mut data = vec![0f32; rows * columns * 3];
        for r in 0..rows {
            let scale = scales[r % 3];
            let offset: Vec<f64> = (0..3).map(|_| 2.0 + rng.signed()).collect();
            let a: Vec<f64> = (0..rank)
                .map(|t| 0.7f64.powi(t as i32) * (1.0 + rng.unit()))
                .collect();
            for i in 0..columns * 3 {
                let v: f64 =
                    (0..rank).map(|t| a[t] * patterns[t][i]).sum::<f64>() * (columns as f64).sqrt();
                let noise = 1e-3 * rng.signed();
                data[r * columns * 3 + i] = (scale * (offset[i % 3] + v + noise)) as f32;
            }
        }
        let m = shape(rows, columns, &data);
        let c = backend.compress(&m, &CpcaParams::new(rank, 1));
        let all = all_rows(rows);
        // The oracle: per channel the top-k right singular vectors of the whole residual,
        // then each group's distance to their span.
        let mut optimum = [0f64; 3];
        for ch in 0..3 {
            let g = residual(&data, columns, &all, ch);
            let basis = svd(rows, columns, &g).right;
            let basis = &basis[..rank.min(basis.len())];
            for r in 0..rows {
                let x = &g[r * columns..(r + 1) * columns];
                let captured: f64 = basis
                    .iter()
                    .map(|v| v.iter().zip(x).map(|(a, b)| a * b).sum::<f64>().powi(2))
                    .sum();
                let own: f64 = x.iter().map(|v| v * v).sum();
                optimum[r % 3] += (own - captured).max(0.0);
            }
        }
        for (group, scale) in scales.iter().enumerate() {
            let members: Vec<usize> = (group..rows).step_by(3).collect();
            backend.assert_near(
                &format!("dynamic range {rows}×{columns}, the rows of scale {scale:e}"),
                rows_error(&m, &c, &members),
                optimum[group],
                energy(&data, columns, &members),
                rounding(&data, columns, &members),
            );
        }
    }
}

/// A strong rank-3 part under a flat noise tail that holds most of the discarded energy:
/// the rank-k error against Σ_{t ≥ k} σ_t² of the oracle, k below, at and above the rank
/// (k above cuts into the noise, where consecutive σ are close).
fn flat_noise_tail(backend: &Backend, sizes: &[(usize, usize)]) {
    for &(rows, columns) in sizes {
        let data = with_spectrum(rows, columns, &[8.0, 6.0, 5.0], 0.05, 5 + rows as u64);
        let m = shape(rows, columns, &data);
        let all = all_rows(rows);
        let energy = energy(&data, columns, &all);
        for k in [2, 3, 8] {
            let c = backend.compress(&m, &CpcaParams::new(k, 1));
            let optimum = optimal_error(&data, columns, &all, k);
            backend.assert_near(
                &format!("flat tail {rows}×{columns} k {k}"),
                rows_error(&m, &c, &all),
                optimum,
                energy,
                rounding(&data, columns, &all),
            );
        }
    }
}

/// `clusters` groups of rows (row r in group r mod clusters), each a rank-`rank` pattern set
/// of its own plus noise 0.05 and a group offset that keeps the groups apart; k < rank, so
/// no cluster is represented exactly. The error is judged against the sum over the clusters
/// the backend chose of their optimal rank-k errors (the oracle on each cluster's rows).
fn clustered_against_per_cluster_optimum(
    backend: &Backend,
    clusters: usize,
    rank: usize,
    k: usize,
    rows: usize,
    columns: usize,
) {
    let mut rng = Rng(123 + rows as u64);
    let width = columns * 3;
    let patterns: Vec<Vec<f64>> = (0..clusters * (rank + 1))
        .map(|_| (0..width).map(|_| rng.signed()).collect())
        .collect();
    let mut data = vec![0f32; rows * width];
    for r in 0..rows {
        let q = r % clusters;
        let a: Vec<f64> = (0..rank)
            .map(|t| 0.6f64.powi(t as i32) * rng.signed())
            .collect();
        let offset = 1.5 + rng.unit();
        for i in 0..width {
            let v: f64 = 4.0 * patterns[q * (rank + 1) + rank][i]
                + (0..rank)
                    .map(|t| a[t] * patterns[q * (rank + 1) + t][i])
                    .sum::<f64>();
            data[r * width + i] = (offset + v + 0.05 * rng.signed()) as f32;
        }
    }
    let m = shape(rows, columns, &data);
    let c = backend.compress(&m, &CpcaParams::new(k, clusters));
    assert_eq!(c.clusters, clusters, "{}: clusters used", backend.name);
    let mut members = vec![Vec::new(); c.clusters];
    for (r, &q) in c.cluster_of.iter().enumerate() {
        members[q as usize].push(r);
    }
    let optimum: f64 = members
        .iter()
        .map(|rows_q| optimal_error(&data, columns, rows_q, k))
        .sum();
    let all = all_rows(rows);
    backend.assert_near(
        &format!("{clusters} clusters of rank {rank} + noise, {rows}×{columns}, k {k}"),
        rows_error(&m, &c, &all),
        optimum,
        energy(&data, columns, &all),
        rounding(&data, columns, &all),
    );
}

/// NaN, +Inf and −Inf at row 7 are errors that name the shape and the row.
fn non_finite_rejected(backend: &Backend) {
    let (rows, columns) = (12, 5);
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut data = with_spectrum(rows, columns, &[2.0, 1.0], 0.01, 3);
        data[(7 * columns + 3) * 3 + 2] = bad;
        let e = (backend.run)(&shape(rows, columns, &data), &CpcaParams::new(2, 2))
            .err()
            .unwrap_or_else(|| panic!("{}: {bad} accepted", backend.name));
        println!("{}: {bad}: {e}", backend.name);
        assert!(
            e.contains("\"hard\"") && e.contains("row 7"),
            "{}: {bad}: the error names neither the shape nor the row: {e}",
            backend.name
        );
    }
}

// ---- CPU ----

#[test]
fn oracle_recovers_a_constructed_spectrum() {
    // The oracle itself, on a spectrum known by construction (no rounding: f64 input).
    let sigma = [9.0, 9.0, 4.0, 4.0 * (1.0 + 1e-9), 1e-6, 1e-6];
    let mut rng = Rng(1);
    for &(rows, columns) in &[(40, 12), (12, 40)] {
        let u = orthonormal(&mut || rng.signed(), rows, sigma.len(), false);
        let v = orthonormal(&mut || rng.signed(), columns, sigma.len(), false);
        let g: Vec<f64> = (0..rows * columns)
            .map(|i| {
                (0..sigma.len())
                    .map(|t| sigma[t] * u[t][i / columns] * v[t][i % columns])
                    .sum()
            })
            .collect();
        let got = svd(rows, columns, &g).sigma;
        let mut expected = sigma.to_vec();
        expected.sort_by(|a, b| b.total_cmp(a));
        for (t, s) in expected.iter().enumerate() {
            assert!(
                (got[t] - s).abs() <= 1e-13 * 9.0,
                "{rows}×{columns}: σ{t} {} vs {s}",
                got[t]
            );
        }
        assert!(got[sigma.len()..].iter().all(|s| s.abs() <= 1e-13 * 9.0));
        // The factored form gives the same values.
        let (a, b): (Vec<f64>, Vec<f64>) = (
            (0..rows * sigma.len())
                .map(|i| sigma[i % 6] * u[i % 6][i / 6])
                .collect(),
            (0..columns * sigma.len())
                .map(|i| v[i % 6][i / 6])
                .collect(),
        );
        let factored = svd_of_product(rows, columns, sigma.len(), &a, &b).sigma;
        for (t, s) in expected.iter().enumerate() {
            assert!(
                (factored[t] - s).abs() <= 1e-13 * 9.0,
                "factored σ{t} {} vs {s}",
                factored[t]
            );
        }
    }
}

#[test]
fn cpu_repeated_and_near_repeated_singular_values() {
    repeated_and_near_repeated(&cpu(), &[(96, 64), (64, 96)]);
}

#[test]
fn cpu_dynamic_range_judged_per_row_group() {
    dynamic_range_per_group(&cpu(), &[(240, 40), (45, 200)]);
}

#[test]
fn cpu_flat_noise_tail_against_the_svd() {
    flat_noise_tail(&cpu(), &[(512, 96), (96, 384)]);
}

#[test]
fn cpu_clustered_data_against_the_per_cluster_optimum() {
    let cpu = cpu();
    clustered_against_per_cluster_optimum(&cpu, 4, 6, 3, 512, 48);
    clustered_against_per_cluster_optimum(&cpu, 6, 4, 2, 120, 96);
}

#[test]
fn cpu_rejects_nan_and_inf_naming_shape_and_row() {
    non_finite_rejected(&cpu());
}

/// 4096 × 512 × RGB, one cluster, k = 8 cutting a block of three equal σ and a pair 1e-8
/// apart, the rest of a rank-20 spectrum discarded: the error against the oracle's
/// Σ_{t ≥ 8} σ_t² (the factored Jacobi SVD: the matrix is formed only in f32) plus the f32
/// rounding of the input, which the oracle does not see (its energy is bounded below).
#[test]
fn cpu_4096_by_512_low_rank_with_repeated_sigma() {
    let (rows, columns, k) = (4096, 512, 8);
    let sigma: Vec<f64> = [
        40.0,
        30.0,
        30.0,
        20.0,
        20.0 * (1.0 + 1e-8),
        15.0,
        10.0,
        10.0,
        10.0,
        8.0,
        6.0,
        6.0,
        5.0,
        4.0,
        3.0,
        2.0,
        2.0,
        1.0,
        0.5,
        0.25,
    ]
    .to_vec();
    let r = sigma.len();
    let mut rng = Rng(4096);
    let mut data = vec![0f32; rows * columns * 3];
    let mut optimum = 0.0;
    for c in 0..3 {
        let u = orthonormal(&mut || rng.signed(), rows, r, false);
        let v = orthonormal(&mut || rng.signed(), columns, r, true);
        let a: Vec<f64> = (0..rows * r)
            .map(|i| sigma[i % r] * u[i % r][i / r])
            .collect();
        let b: Vec<f64> = (0..columns * r).map(|i| v[i % r][i / r]).collect();
        optimum += svd_of_product(rows, columns, r, &a, &b).tail(k);
        for row in 0..rows {
            for j in 0..columns {
                let g: f64 = (0..r).map(|t| a[row * r + t] * b[j * r + t]).sum();
                data[(row * columns + j) * 3 + c] = (1.0 + g) as f32;
            }
        }
    }
    let m = shape(rows, columns, &data);
    let started = std::time::Instant::now();
    let cpu = cpu();
    let c = cpu.compress(&m, &CpcaParams::new(k, 1));
    println!(
        "cpu 4096×512: compressed in {:.2} s",
        started.elapsed().as_secs_f64()
    );
    let all = all_rows(rows);
    // The oracle's matrix is the exact one, before F is rounded to f32: that rounding, ≤ R,
    // lies within the slack.
    cpu.assert_near(
        "4096×512 k 8",
        rows_error(&m, &c, &all),
        optimum,
        energy(&data, columns, &all),
        rounding(&data, columns, &all),
    );
}

// ---- GPU (lavapipe sizes) ----

#[test]
fn gpu_repeated_and_near_repeated_singular_values() {
    let Some(test) = common::gpu("gpu_repeated_and_near_repeated_singular_values") else {
        return;
    };
    repeated_and_near_repeated(&gpu(&test), &[(64, 40), (40, 64)]);
    test.finish();
}

#[test]
fn gpu_dynamic_range_judged_per_row_group() {
    let Some(test) = common::gpu("gpu_dynamic_range_judged_per_row_group") else {
        return;
    };
    dynamic_range_per_group(&gpu(&test), &[(120, 32), (36, 96)]);
    test.finish();
}

#[test]
fn gpu_flat_noise_tail_against_the_svd() {
    let Some(test) = common::gpu("gpu_flat_noise_tail_against_the_svd") else {
        return;
    };
    flat_noise_tail(&gpu(&test), &[(256, 64), (64, 200)]);
    test.finish();
}

#[test]
fn gpu_clustered_data_against_the_per_cluster_optimum() {
    let Some(test) = common::gpu("gpu_clustered_data_against_the_per_cluster_optimum") else {
        return;
    };
    clustered_against_per_cluster_optimum(&gpu(&test), 4, 5, 2, 256, 32);
    test.finish();
}

#[test]
fn gpu_rejects_nan_and_inf_naming_shape_and_row() {
    let Some(test) = common::gpu("gpu_rejects_nan_and_inf_naming_shape_and_row") else {
        return;
    };
    non_finite_rejected(&gpu(&test));
    test.finish();
}
