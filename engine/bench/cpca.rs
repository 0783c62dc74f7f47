//! `slfvk bench cpca`: the CPU CPCA ([`crate::cpca::cpu`]) on a synthetic, seeded matrix that
//! looks like a glossy surface light field, at the size of the seed's Table 3.1 sphere by
//! default (65536 points × 2048 directions × RGB, k = 8, η = 256).
//!
//! The matrix ([`synthetic_slf`]): each point belongs to one of `groups` materials (a hash of
//! its index); its radiance is an albedo (constant over directions: the mean map takes it), a
//! rank-`rank` smooth directional part from its material's basis (cosines of the direction
//! grid's angles with material-specific frequencies and phases, RGB-tinted), an HDR highlight
//! (a Gaussian lobe of peak 40 around the material's mirror direction, scaled per point) and
//! uniform noise. Every value is a pure function of (seed, point, direction), so two runs
//! measure the same work. Timings are printed, never asserted.
//!
//! Each stage is printed beside its anchor: the mean beside reading F once at 27 GB/s; a
//! Lloyd step beside the faer Lloyd baseline of issue 4 (0.34 s per step for 65536 × 2048
//! single-channel rows and η = 256, so ≈ 1.0 s for RGB rows), scaled by m·3n·η; k-means++
//! beside issue 18's target of 2 s. The PCA's anchor is **measured in the same run**, after
//! the compression (so under the same load): faer block power iteration for the top k of the
//! whole m × n matrix of each channel ([`block_power_anchor`]: [`ANCHOR_STEPS`] steps of
//! X ← orth(Aᵀ(A X)), f32, faer's QR), the work issue 4 measured at ≈ 1.0 s per channel for
//! 65536 × 2048 on this machine (it measures slower here: faer's products with k columns
//! re-read A; that fixed figure, scaled by m·n·k, is printed beside it); the aim is the PCA
//! within 2× of it. Each stage's CPU time (all threads, from
//! `/proc`, 10 ms resolution) is printed beside its wall time, since the machine is shared:
//! with t threads, wall ≈ CPU/t on a quiet machine.

use std::fmt;
use std::time::Instant;

use anyhow::Result;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

use crate::cpca::cpu::{compress, error_stats, process_cpu_seconds, CpuReport, ErrorStats};
use crate::cpca::{CpcaParams, ShapeMatrix};
use crate::math::{hash_words, unit_f32};

/// What to measure.
#[derive(Clone, Debug)]
pub struct CpcaBenchParams {
    /// Points m. Default 65 536.
    pub rows: usize,
    /// Directions n (a 64-wide lat-long grid when n = 2048). Default 2048.
    pub columns: usize,
    /// Materials of the synthetic matrix. Default 256.
    pub groups: usize,
    /// Rank of each material's smooth directional part. Default 4.
    pub rank: usize,
    /// Amplitude of the uniform noise. Default 0.01.
    pub noise: f32,
    /// Compression settings. Default `CpcaParams::new(8, 256)`.
    pub cpca: CpcaParams,
    /// Seed of the synthetic matrix. Default 1.
    pub seed: u64,
    /// Threads; `None` (the default) uses rayon's global pool.
    pub threads: Option<usize>,
}

impl Default for CpcaBenchParams {
    fn default() -> Self {
        Self {
            rows: 65_536,
            columns: 2048,
            groups: 256,
            rank: 4,
            noise: 0.01,
            cpca: CpcaParams::new(8, 256),
            seed: 1,
            threads: None,
        }
    }
}

impl CpcaBenchParams {
    /// The synthetic matrix of these parameters ([`synthetic_slf`]) and the seconds it took.
    pub(crate) fn matrix(&self) -> (Vec<f32>, f64) {
        let clock = Instant::now();
        let data = synthetic_slf(
            self.rows,
            self.columns,
            self.groups,
            self.rank,
            self.noise,
            self.seed,
        );
        (data, clock.elapsed().as_secs_f64())
    }

    /// `data` (from [`CpcaBenchParams::matrix`]) as the matrix of the benchmark's one shape.
    pub(crate) fn shape<'a>(&self, data: &'a [f32]) -> ShapeMatrix<'a> {
        ShapeMatrix {
            name: "bench",
            rows: self.rows,
            columns: self.columns,
            data,
        }
    }
}

/// What one benchmark run measured.
#[derive(Clone, Debug)]
pub struct CpcaBenchReport {
    pub params: CpcaBenchParams,
    pub threads: usize,
    /// Seconds to generate the matrix.
    pub generate_seconds: f64,
    pub cpu: CpuReport,
    pub error: ErrorStats,
    /// Seconds of [`error_stats`].
    pub error_seconds: f64,
    /// Raw f32 bytes / seed Eq. 2.5 bytes in f32.
    pub compression_ratio: f64,
    /// The PCA's anchor measured in this run ([`block_power_anchor`] on all three channels).
    pub pca_anchor: Timed,
}

/// Wall and CPU seconds of one measured piece of work.
#[derive(Clone, Copy, Debug, Default)]
pub struct Timed {
    pub seconds: f64,
    /// `None` without `/proc`.
    pub cpu_seconds: Option<f64>,
}

/// Steps of the PCA anchor's block power iteration.
pub const ANCHOR_STEPS: usize = 10;

/// The PCA's anchor (module docs): per channel of `data` (m × n × RGB), [`ANCHOR_STEPS`]
/// steps of faer block power iteration X ← orth(Aᵀ(A X)) for the top `terms` directions of
/// the whole channel A (m × n, f32; copying the channel out of the RGB rows is not timed).
pub fn block_power_anchor(data: &[f32], rows: usize, columns: usize, terms: usize) -> Timed {
    let mut total = Timed {
        seconds: 0.0,
        cpu_seconds: Some(0.0),
    };
    let terms = terms.min(columns).min(rows).max(1);
    let mut channel = vec![0f32; rows * columns];
    for c in 0..3 {
        channel
            .par_chunks_mut(columns)
            .zip(data.par_chunks(columns * 3))
            .for_each(|(out, row)| {
                for (o, v) in out.iter_mut().zip(row.chunks_exact(3)) {
                    *o = v[c];
                }
            });
        let a = MatRef::from_row_major_slice(&channel, rows, columns);
        let clock = Instant::now();
        let cpu = process_cpu_seconds();
        let mut x = Mat::<f32>::from_fn(columns, terms, |j, t| {
            unit(&[0xA4C4_0B10, j as u64, t as u64]) - 0.5
        });
        let mut y = Mat::<f32>::zeros(rows, terms);
        for _ in 0..ANCHOR_STEPS {
            matmul(
                y.as_mut(),
                Accum::Replace,
                a,
                x.as_ref(),
                1.0,
                Par::rayon(0),
            );
            let mut z = Mat::<f32>::zeros(columns, terms);
            matmul(
                z.as_mut(),
                Accum::Replace,
                a.transpose(),
                y.as_ref(),
                1.0,
                Par::rayon(0),
            );
            x = z.qr().compute_thin_Q();
        }
        std::hint::black_box(&x);
        total.seconds += clock.elapsed().as_secs_f64();
        total.cpu_seconds = total
            .cpu_seconds
            .zip(process_cpu_seconds().zip(cpu))
            .map(|(sum, (now, then))| sum + now - then);
    }
    total
}

/// A glossy-SLF-like matrix (module docs), m × n × RGB row-major.
pub fn synthetic_slf(
    rows: usize,
    columns: usize,
    groups: usize,
    rank: usize,
    noise: f32,
    seed: u64,
) -> Vec<f32> {
    let materials = Materials::new(columns, groups.max(1), rank, seed);
    let width = columns * 3;
    let mut data = vec![0f32; rows * width];
    data.par_chunks_mut(width)
        .enumerate()
        .for_each(|(r, row)| materials.fill_row(r as u64, row, noise));
    data
}

/// Uniform in [0, 1) from hashed words.
fn unit(words: &[u64]) -> f32 {
    unit_f32(hash_words(words))
}

/// The synthetic matrix's materials: each one's directional basis and highlight over the
/// direction grid.
struct Materials {
    columns: usize,
    groups: usize,
    rank: usize,
    seed: u64,
    /// `basis[g][l][j][c]`: material g's l-th directional function at direction j, channel c.
    basis: Vec<f32>,
    /// `highlight[g][j][c]`: material g's HDR lobe.
    highlight: Vec<f32>,
}

impl Materials {
    fn new(columns: usize, groups: usize, rank: usize, seed: u64) -> Self {
        let grid = Grid::new(columns);
        let basis = (0..groups * rank * columns * 3)
            .into_par_iter()
            .map(|i| {
                let (c, j, l, g) = (
                    i % 3,
                    (i / 3) % columns,
                    (i / (3 * columns)) % rank,
                    i / (3 * columns * rank),
                );
                let (phi, theta) = grid.angle(j);
                let w = [g as u64, l as u64];
                let fx = 1.0 + (unit(&[seed, 1, w[0], w[1]]) * 3.0).floor();
                let fy = 1.0 + (unit(&[seed, 2, w[0], w[1]]) * 3.0).floor();
                let phase = std::f32::consts::TAU * unit(&[seed, 3, w[0], w[1]]);
                let tint = 0.5 + unit(&[seed, 4, w[0], w[1], c as u64]);
                0.3 * tint * (fx * phi + phase).cos() * (fy * theta).cos()
            })
            .collect();
        let highlight = (0..groups * columns * 3)
            .into_par_iter()
            .map(|i| {
                let (c, j, g) = (i % 3, (i / 3) % columns, i / (3 * columns));
                let centre = (unit(&[seed, 5, g as u64]) * columns as f32) as usize % columns;
                let (p0, t0) = grid.angle(centre);
                let (p, t) = grid.angle(j);
                let d2 = (p - p0).powi(2) + (t - t0).powi(2);
                let tint = 0.7 + 0.3 * unit(&[seed, 6, g as u64, c as u64]);
                40.0 * tint * (-d2 / 0.02).exp()
            })
            .collect();
        Self {
            columns,
            groups,
            rank,
            seed,
            basis,
            highlight,
        }
    }

    /// Row `r`: its material's albedo, smooth part and highlight, scaled per point, plus noise.
    fn fill_row(&self, r: u64, row: &mut [f32], noise: f32) {
        let (seed, rank, width) = (self.seed, self.rank, self.columns * 3);
        let g = (hash_words(&[seed, 7, r]) % self.groups as u64) as usize;
        let albedo: [f32; 3] = std::array::from_fn(|c| 0.1 + 0.8 * unit(&[seed, 8, r, c as u64]));
        let a: Vec<f32> = (0..rank)
            .map(|l| 0.5 + unit(&[seed, 9, r, l as u64]))
            .collect();
        let gloss = unit(&[seed, 10, r]);
        let mut state = hash_words(&[seed, 11, r]) | 1;
        let b = &self.basis[g * rank * width..(g + 1) * rank * width];
        let h = &self.highlight[g * width..(g + 1) * width];
        for (i, v) in row.iter_mut().enumerate() {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let n = (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5;
            let smooth: f32 = (0..rank).map(|l| a[l] * b[l * width + i]).sum();
            *v = albedo[i % 3] * (1.0 + smooth) + gloss * h[i] + noise * n;
        }
    }
}

/// The lat-long direction grid of the synthetic matrix: `width` azimuths per row.
#[derive(Clone, Copy)]
struct Grid {
    columns: usize,
    width: usize,
}

impl Grid {
    fn new(columns: usize) -> Self {
        let width = (columns as f64).sqrt().ceil().max(1.0) as usize * 2;
        Self {
            columns,
            width: width.min(columns).max(1),
        }
    }

    /// (azimuth, polar angle) of direction `j`.
    fn angle(self, j: usize) -> (f32, f32) {
        let (x, y) = (j % self.width, j / self.width);
        (
            std::f32::consts::TAU * x as f32 / self.width as f32,
            std::f32::consts::PI * (y as f32 + 0.5) / self.columns.div_ceil(self.width) as f32,
        )
    }
}

/// Generates the matrix, compresses it and measures the error.
pub fn cpca_benchmark(params: &CpcaBenchParams) -> Result<CpcaBenchReport> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(params.threads.unwrap_or(0))
        .build()?;
    pool.install(|| {
        let (data, generate_seconds) = params.matrix();
        let matrix = params.shape(&data);
        let (compressed, cpu) = compress(&matrix, &params.cpca)?;
        let compression_ratio = (data.len() * 4) as f64 / compressed.memory_bytes(4) as f64;
        let clock = Instant::now();
        let error = error_stats(&matrix, &compressed);
        let error_seconds = clock.elapsed().as_secs_f64();
        drop(compressed);
        let pca_anchor = block_power_anchor(&data, params.rows, params.columns, params.cpca.terms);
        Ok(CpcaBenchReport {
            pca_anchor,
            params: params.clone(),
            threads: rayon::current_num_threads(),
            generate_seconds,
            compression_ratio,
            cpu,
            error,
            error_seconds,
        })
    })
}

impl fmt::Display for CpcaBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = &self.params;
        writeln!(
            f,
            "bench cpca: CPU CPCA, {} × {} × RGB, k = {}, η = {} ({} threads)",
            p.rows, p.columns, p.cpca.terms, p.cpca.clusters, self.threads
        )?;
        writeln!(
            f,
            "  matrix         synthetic glossy SLF: {} materials of rank {}, HDR highlight, noise {} ({:.2} s to generate)",
            p.groups, p.rank, p.noise, self.generate_seconds
        )?;
        let anchors = Anchors::new(p);
        let cpu = &self.cpu;
        for ((name, seconds), cpu_s) in cpu.stage_seconds.iter().zip(&cpu.stage_cpu_seconds) {
            write!(
                f,
                "  {name:<14} {seconds:>8.3} s  {:>7} CPU-s",
                cpu_figure(*cpu_s)
            )?;
            self.write_anchor(f, name, *seconds, &anchors)?;
            writeln!(f)?;
        }
        self.write_summary(f)
    }
}

impl CpcaBenchReport {
    /// The figures beside stage `name` (which took `seconds`): its anchor and its rates.
    fn write_anchor(
        &self,
        f: &mut fmt::Formatter<'_>,
        name: &str,
        seconds: f64,
        anchors: &Anchors,
    ) -> fmt::Result {
        let (p, cpu) = (&self.params, &self.cpu);
        match name {
            "mean" => write!(
                f,
                "  (anchor: reading F once {:.3} s at 27 GB/s)",
                anchors.read_once
            ),
            "kmeans" => {
                let lloyd = (cpu.seconds("kmeans") - cpu.kmeans_init_seconds).max(0.0);
                write!(
                    f,
                    "  (k-means++ {:.3} s {} CPU-s, anchor 2 s, {:.1} exact distances per row over its {} passes, {:.1} of them lowering D²; \
                     {} Lloyd steps, {:.3} s each, anchor {:.3} s; \
                     screening product {:.1} GFLOP/s over Lloyd; {:.2} exact distances per row and step)",
                    cpu.kmeans_init_seconds,
                    cpu_figure(cpu.kmeans_init_cpu_seconds),
                    cpu.kmeans_init_exact_distances as f64 / p.rows.max(1) as f64,
                    cpu.clusters,
                    cpu.kmeans_init_lowered as f64 / p.rows.max(1) as f64,
                    cpu.iterations,
                    lloyd / cpu.iterations.max(1) as f64,
                    anchors.lloyd_step,
                    cpu.distance_flops / lloyd.max(1e-12) / 1e9,
                    cpu.exact_distances as f64 / (p.rows * cpu.iterations.max(1)) as f64
                )
            }
            "pca" => {
                let anchor = &self.pca_anchor;
                write!(
                    f,
                    "  (anchor, this run: faer block power, top {} of each whole channel, {ANCHOR_STEPS} steps, \
                     {:.3} s {} CPU-s, PCA / anchor {:.2}; issue 4's fixed anchor {:.3} s; f64 Gram {:.1} GFLOP/s over the stage; \
                     {} block power iterations, {:.1} per cluster and channel; thread-seconds",
                    p.cpca.terms,
                    anchor.seconds,
                    cpu_figure(anchor.cpu_seconds),
                    seconds / anchor.seconds.max(1e-12),
                    anchors.pca_fixed,
                    cpu.gram_flops / seconds.max(1e-12) / 1e9,
                    cpu.power_iterations,
                    cpu.power_iterations as f64 / (3 * cpu.clusters).max(1) as f64
                )?;
                for (step, s) in &cpu.pca_step_seconds {
                    write!(f, " {step} {s:.2}")?;
                }
                write!(f, ")")
            }
            _ => Ok(()),
        }
    }

    /// The total time and load, the clusters, the objective, the error and the ratio.
    fn write_summary(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let cpu = &self.cpu;
        let total = cpu.stage_seconds.iter().map(|(_, s)| s).sum::<f64>();
        let total_cpu: Option<f64> = cpu.stage_cpu_seconds.iter().copied().sum();
        writeln!(
            f,
            "  total          {total:>8.3} s  {:>7} CPU-s  ({:.2} of {} threads busy on average)",
            cpu_figure(total_cpu),
            total_cpu.unwrap_or(f64::NAN) / total.max(1e-12),
            self.threads
        )?;
        writeln!(f, "  clusters used  {:>8}", cpu.clusters)?;
        writeln!(
            f,
            "  objective      {:.6e} → {:.6e}",
            cpu.objective_history.first().copied().unwrap_or(0.0),
            cpu.objective_history.last().copied().unwrap_or(0.0)
        )?;
        writeln!(
            f,
            "  error          Eq. 2.4 {:.6e}, relative RMSE {:.3e}, PSNR {:.2} dB ({:.2} s)",
            self.error.eq24_error, self.error.relative_rmse, self.error.psnr_db, self.error_seconds
        )?;
        writeln!(
            f,
            "  compression    {:.1}:1 (f32, seed Eq. 2.5)",
            self.compression_ratio
        )
    }
}

/// The fixed anchors (module docs), scaled to the size of one run.
struct Anchors {
    read_once: f64,
    lloyd_step: f64,
    /// Issue 4's fixed PCA anchor (1.0 s per channel for 65536 × 2048, k = 8), scaled by
    /// m·n·k: printed beside the one measured in the run, which is slower here (faer's skinny
    /// products re-read A).
    pca_fixed: f64,
}

impl Anchors {
    fn new(p: &CpcaBenchParams) -> Anchors {
        let (m, n) = (p.rows as f64, p.columns as f64);
        let full = 65_536.0 * 2048.0;
        Anchors {
            read_once: m * n * 3.0 * 4.0 / 27e9,
            lloyd_step: 0.34 * (m * 3.0 * n * p.cpca.clusters as f64) / (full * 256.0),
            pca_fixed: 3.0 * (m * n / full) * (p.cpca.terms as f64 / 8.0),
        }
    }
}

/// CPU seconds for the table ("n/a" without `/proc`).
fn cpu_figure(seconds: Option<f64>) -> String {
    seconds.map_or_else(|| "n/a".to_string(), |s| format!("{s:.2}"))
}
