//! Adaptive sampling per direction cell (`slfvk bake --target-error PCT`, issue 15 item 1).
//!
//! # Design
//!
//! - A *cell* is one (point, direction) entry of F. Its paths come in *estimates*: one whole
//!   non-adaptive estimate of the cell (spp paths per sub-direction above the surface,
//!   box-filtered), estimate `k` drawing its numbers from its own independent Owen scramble,
//!   seeded by [`batch_seed`]`(cell seed, k)` (estimate 0 is the cell's own seed, so it is
//!   exactly the non-adaptive estimate). A *batch* is the mean of
//!   [`estimates_per_batch`] consecutive estimates, enough for at least
//!   [`Adaptive::min_batch_paths`] paths (32: two estimates for a draft wall's 16 spp, eight
//!   for a draft glossy cell's 4). Batches are thus independent randomised-QMC replicates: the
//!   spread of their means is an honest error estimate. (Batches cut from one
//!   scrambled Sobol sequence are stratified against each other, and their spread overstated
//!   the error: measured, 86% of furnace cells within 1σ instead of ~65%.)
//! - A cell's sample sequence is fixed: sample `i` of batch `k` always uses the same numbers,
//!   whatever the other batches did, so more batches only extend the sequence.
//! - Stop rule: after at least [`Adaptive::min_batches`] batches, stop as soon as the standard
//!   error of the mean of the batch means (luminance, sample variance over n − 1) is at most
//!   `target × max(mean, floor)`; else stop at [`Adaptive::max_batches`]. Batches, not single
//!   paths, carry the variance estimate so that a heavy-tailed path distribution shows up as
//!   a spread of batch means instead of hiding inside one path; the minimum catches rare paths.
//! - The floor is [`FLOOR_FRACTION`] of the scene's brightness ([`scene_brightness`]: the
//!   brightest emissive material or environment), so a cell far darker than anything in the
//!   scene stops once its error is small against what the eye can see; a black cell (every
//!   batch zero) has zero spread and stops at the minimum.
//! - Determinism for any thread count, for resume and for shards follows because only a
//!   cell's own samples decide where it stops: nothing is shared between cells.
//!
//! Without `--target-error` none of this runs and the bake is byte-identical to before.
//! Batches must hold enough paths for their means to be near normal (Russian roulette's heavy
//! tail skews small batches). Measured on a furnace (1600 cells, `tests/bake_adaptive.rs`),
//! the fraction of cells within their estimated 1σ, against 65% for a t with 7 degrees of
//! freedom: batches of one 4-path estimate 37%; of ≥ 16 paths 61% (16-spp cells) and 56.5%
//! (4-spp cells, four estimates per batch); of ≥ 32 paths 64.7% and 62.3%. Hence the default
//! of 32 paths per batch, which the test checks for both kinds of cell. It doubles the cost of
//! a cell that stops at the minimum batches (8 × 32 paths); a cell that the target stops costs
//! about the same, since its error is set by its paths, not by how they are grouped.
//!
//! Each cell's batches and estimated error are stored in the `.slfraw` (format version 2,
//! `slf::raw`'s "Statistics"; the header records the stop rule, [`Adaptive::record`]), and
//! the bake prints their summary ([`AdaptiveSummary`]).
#![forbid(unsafe_code)]

use anyhow::{ensure, Result};
use glam::Vec3;

use crate::math::hash_words;
use crate::scene::{Environment, Scene};
use crate::slf::raw::RawAdaptive;

/// Fraction of the scene's brightness below which a cell's relative error is measured against
/// the floor instead of its own value (1%: ten times darker than the faintest wall one sees).
pub const FLOOR_FRACTION: f32 = 0.01;
/// Batches every cell takes before it may stop (enough for the spread of batch means to mean
/// something: with 8, the t-distribution's 1σ coverage is 65% instead of the normal's 68%).
pub const DEFAULT_MIN_BATCHES: u32 = 8;
/// Batches at most, as a multiple of the minimum (the per-cell cap).
pub const DEFAULT_CAP_FACTOR: u32 = 16;
/// Fewest paths one batch holds: batch means of fewer are too skewed (Russian roulette's
/// heavy tail) for their spread to be an honest error (measured, see the module docs).
pub const DEFAULT_MIN_BATCH_PATHS: u32 = 32;

/// The adaptive settings of a bake.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Adaptive {
    /// Relative standard error a cell stops at (0.01 = 1%).
    pub target: f32,
    /// Absolute radiance under which the target is taken relative to this floor.
    pub floor: f32,
    /// Batches before the stop rule is checked.
    pub min_batches: u32,
    /// Batches at most (the per-cell cap).
    pub max_batches: u32,
    /// Fewest paths one batch holds: a cell whose estimate traces fewer (spp × its
    /// sub-directions above the surface) puts several independent estimates in each batch.
    pub min_batch_paths: u32,
}

impl Adaptive {
    /// The settings for `--target-error PCT` (a percentage) on `scene`; refuses a percentage
    /// that is not a finite number in (0, 100].
    pub fn for_scene(scene: &Scene, percent: f32) -> Result<Adaptive> {
        ensure!(
            percent.is_finite() && percent > 0.0 && percent <= 100.0,
            "--target-error {percent} is not a percentage in (0, 100]"
        );
        Ok(Adaptive {
            target: percent / 100.0,
            floor: FLOOR_FRACTION * scene_brightness(scene),
            min_batches: DEFAULT_MIN_BATCHES,
            max_batches: DEFAULT_MIN_BATCHES * DEFAULT_CAP_FACTOR,
            min_batch_paths: DEFAULT_MIN_BATCH_PATHS,
        })
    }

    /// Words for the settings hash: a resumed bake must have the same stop rule.
    pub fn hash_words(&self) -> [u64; 5] {
        [
            u64::from(self.target.to_bits()),
            u64::from(self.floor.to_bits()),
            u64::from(self.min_batches),
            u64::from(self.max_batches),
            u64::from(self.min_batch_paths),
        ]
    }

    /// The stop rule as the `.slfraw` header records it (format version 2).
    pub fn record(&self) -> RawAdaptive {
        RawAdaptive {
            target: self.target,
            floor: self.floor,
            min_batches: self.min_batches,
            max_batches: self.max_batches,
            min_batch_paths: self.min_batch_paths,
        }
    }
}

impl std::fmt::Display for Adaptive {
    /// The plan's line: `adaptive sampling: target error 2.00% per cell, …`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "adaptive sampling: target error {:.2}% per cell (relative to its value, floored at \
             {:.4}: {}% of the scene's brightest emitter), {}..={} batches of at least {} paths",
            100.0 * self.target,
            self.floor,
            100.0 * FLOOR_FRACTION,
            self.min_batches,
            self.max_batches,
            self.min_batch_paths
        )
    }
}

/// The sampler seed of estimate `k` of the cell seeded `cell`: the cell's seed for estimate 0
/// (the non-adaptive estimate), a hash of both after. With one estimate per batch (the cell
/// traces at least [`Adaptive::min_batch_paths`] paths per estimate) estimate k is batch k.
pub fn batch_seed(cell: u64, k: u32) -> u64 {
    estimate_seed(cell, u64::from(k))
}

/// [`batch_seed`] for any estimate index.
fn estimate_seed(cell: u64, index: u64) -> u64 {
    if index == 0 {
        cell
    } else {
        hash_words(&[cell, index])
    }
}

/// Independent estimates one batch averages so that it holds at least
/// [`Adaptive::min_batch_paths`] paths, when one estimate of the cell traces
/// `paths_per_estimate` (spp × its sub-directions above the surface): ⌈min / paths⌉, ≥ 1.
pub fn estimates_per_batch(settings: &Adaptive, paths_per_estimate: u64) -> u32 {
    let estimates = u64::from(settings.min_batch_paths).div_ceil(paths_per_estimate.max(1));
    u32::try_from(estimates.max(1)).unwrap_or(u32::MAX)
}

/// Batch `k` of the cell seeded `cell` when a batch averages `per_batch` estimates: the mean
/// of `estimate(seed)` over the seeds of estimates `k·per_batch .. (k + 1)·per_batch`. The
/// cell's estimates are one fixed sequence however they are grouped, and batch 0 starts with
/// the non-adaptive estimate.
pub fn batch_of(cell: u64, k: u32, per_batch: u32, mut estimate: impl FnMut(u64) -> Vec3) -> Vec3 {
    let first = u64::from(k) * u64::from(per_batch);
    let sum: Vec3 = (0..u64::from(per_batch))
        .map(|r| estimate(estimate_seed(cell, first + r)))
        .sum();
    sum / per_batch.max(1) as f32
}

/// The brightest radiance the scene emits: its brightest emissive material's largest channel,
/// or the environment's (a map's mean texel), whichever is larger; 0 for a scene lit only by
/// punctual lights (whose floor is then 0: only black cells stop early).
pub fn scene_brightness(scene: &Scene) -> f32 {
    let emitted = scene
        .materials
        .iter()
        .map(|m| m.emissive.max_element())
        .fold(0.0f32, f32::max);
    let environment = match &scene.environment {
        None => 0.0,
        Some(Environment::Uniform(l)) => l.max_element(),
        Some(Environment::Map(map)) => {
            let sum: f64 = map.texels.iter().map(|t| f64::from(t.max_element())).sum();
            (sum / map.texels.len().max(1) as f64) as f32
        }
    };
    emitted.max(environment)
}

/// One cell's adaptive estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CellEstimate {
    /// The mean over all batches taken.
    pub radiance: Vec3,
    /// Batches taken.
    pub batches: u32,
    /// Estimated standard error of `radiance`'s luminance, relative to max(luminance, floor).
    pub relative_error: f32,
}

/// Luminance (Rec. 709), what the stop rule watches.
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// Estimates one cell: calls `batch(k)` for k = 0, 1, … (each a box-filtered estimate of the
/// cell from its batch `k`) until the stop rule of the [module docs](self) holds.
pub fn estimate_cell(settings: &Adaptive, mut batch: impl FnMut(u32) -> Vec3) -> CellEstimate {
    let (mut sum, mut lum_sum, mut lum_sq) = (Vec3::ZERO, 0.0f64, 0.0f64);
    let mut n = 0u32;
    loop {
        let b = batch(n);
        n += 1;
        sum += b;
        let y = f64::from(luminance(b));
        lum_sum += y;
        lum_sq += y * y;
        let error = standard_error(n, lum_sum, lum_sq);
        let scale = (lum_sum / f64::from(n)).max(f64::from(settings.floor));
        let done = n >= settings.min_batches && error <= f64::from(settings.target) * scale;
        if done || n >= settings.max_batches.max(1) {
            let relative_error = if scale > 0.0 { error / scale } else { 0.0 };
            return CellEstimate {
                radiance: sum / n as f32,
                batches: n,
                relative_error: relative_error as f32,
            };
        }
    }
}

/// Standard error of the mean of `n` values with sum `sum` and sum of squares `sq` (sample
/// variance over n − 1; 0 for a single value, which the minimum batches never stop at).
fn standard_error(n: u32, sum: f64, sq: f64) -> f64 {
    if n < 2 {
        return 0.0;
    }
    let n = f64::from(n);
    let mean = sum / n;
    let variance = ((sq - n * mean * mean) / (n - 1.0)).max(0.0);
    (variance / n).sqrt()
}

/// Bins per decade of the error histogram (quantiles within 10^(1/256) ≈ 0.9% above the
/// cell's: a median printed as 2.01% for cells that stopped at a 2% target).
const BINS_PER_DECADE: f64 = 256.0;
/// The histogram spans 10^-6 .. 10^2 (relative errors outside are clamped to the ends).
const LOWEST_DECADE: f64 = -6.0;
const DECADES: usize = 8;
const BINS: usize = DECADES * BINS_PER_DECADE as usize + 1;

/// What the adaptive part of a bake did: samples and estimated errors over its cells. The
/// errors are kept as a log histogram (bin 0 holds exact zeros and errors below 10⁻⁶;
/// allocated with the first cell, so a non-adaptive row's empty summary costs nothing), so the
/// summary of a billion cells stays a few kilobytes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AdaptiveSummary {
    /// Cells estimated (cells with no direction above the surface are not counted).
    pub cells: u64,
    /// Batches over all cells, and the most one cell took.
    pub batches: u64,
    pub max_batches: u32,
    /// Cells that stopped at the cap rather than at the target.
    pub capped: u64,
    /// Paths traced over all cells.
    pub paths: u64,
    histogram: Vec<u64>,
}

/// The histogram bin of relative error `e`.
fn bin_of(e: f32) -> usize {
    if e.is_nan() || e <= 0.0 {
        return 0;
    }
    let position = (f64::from(e).log10() - LOWEST_DECADE) * BINS_PER_DECADE;
    (position.ceil().max(0.0) as usize).min(BINS - 1)
}

/// The upper edge of bin `bin` (0 for bin 0).
fn bin_value(bin: usize) -> f32 {
    if bin == 0 {
        return 0.0;
    }
    10f64.powf(LOWEST_DECADE + bin as f64 / BINS_PER_DECADE) as f32
}

impl AdaptiveSummary {
    /// Adds one cell that took `estimate` (`paths` paths), under `settings`.
    pub fn add(&mut self, settings: &Adaptive, estimate: &CellEstimate, paths: u64) {
        let capped =
            estimate.batches >= settings.max_batches && estimate.relative_error > settings.target;
        self.add_cell(estimate.batches, estimate.relative_error, capped);
        self.paths += paths;
    }

    /// Adds one cell's statistics as a `.slfraw` stores them (no path count): `batches`
    /// taken, its estimated relative error, and whether it stopped at the cap. A stored
    /// error is rounded to f16, so a cell at the cap whose error is within 0.05% of the target
    /// may be counted differently than the bake counted it.
    pub fn add_cell(&mut self, batches: u32, relative_error: f32, capped: bool) {
        self.cells += 1;
        self.batches += u64::from(batches);
        self.max_batches = self.max_batches.max(batches);
        self.capped += u64::from(capped);
        self.histogram.resize(BINS, 0);
        self.histogram[bin_of(relative_error)] += 1;
    }

    /// Joins another summary (of other cells) into this one.
    pub fn merge(&mut self, other: &AdaptiveSummary) {
        self.cells += other.cells;
        self.batches += other.batches;
        self.max_batches = self.max_batches.max(other.max_batches);
        self.capped += other.capped;
        self.paths += other.paths;
        if !other.histogram.is_empty() {
            self.histogram.resize(BINS, 0);
        }
        for (mine, theirs) in self.histogram.iter_mut().zip(&other.histogram) {
            *mine += theirs;
        }
    }

    /// Mean batches per cell (0 without cells).
    pub fn mean_batches(&self) -> f64 {
        self.batches as f64 / self.cells.max(1) as f64
    }

    /// The `q`-quantile (0..=1) of the estimated relative errors: the upper edge of the
    /// histogram bin holding the cell of rank ⌈q·cells⌉ (0 if there are no cells).
    pub fn error_quantile(&self, q: f64) -> f32 {
        let rank = ((q.clamp(0.0, 1.0) * self.cells as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (bin, &count) in self.histogram.iter().enumerate() {
            seen += count;
            if seen >= rank {
                return bin_value(bin);
            }
        }
        0.0
    }

    /// One line: mean and max batches per cell (`batch_note` says what a batch is), capped
    /// cells, median and 95th percentile estimated error.
    pub fn line(&self, batch_note: &str) -> String {
        format!(
            "adaptive: {} cells, batches per cell mean {:.1}, max {} ({batch_note}), {}",
            self.cells,
            self.mean_batches(),
            self.max_batches,
            self.capped_and_errors()
        )
    }

    /// "N capped; estimated error median …%, 95th percentile …%": the end of every summary line.
    pub fn capped_and_errors(&self) -> String {
        format!(
            "{} capped; estimated error median {:.2}%, 95th percentile {:.2}%",
            self.capped,
            100.0 * self.error_quantile(0.5),
            100.0 * self.error_quantile(0.95)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(target: f32, floor: f32) -> Adaptive {
        Adaptive {
            target,
            floor,
            min_batches: 8,
            max_batches: 128,
            min_batch_paths: 1,
        }
    }

    #[test]
    fn black_cells_stop_at_the_minimum_batches() {
        let got = estimate_cell(&settings(0.01, 0.0), |_| Vec3::ZERO);
        assert_eq!(got.batches, 8);
        assert_eq!(got.radiance, Vec3::ZERO);
        assert_eq!(got.relative_error, 0.0);
    }

    #[test]
    fn noiseless_cells_stop_at_the_minimum_and_noisy_ones_go_on() {
        let flat = estimate_cell(&settings(0.01, 0.0), |_| Vec3::ONE);
        assert_eq!((flat.batches, flat.radiance), (8, Vec3::ONE));
        // Batch means alternating 0.5 and 1.5: relative sd 0.5, SE 0.5/√n ≤ 0.1 needs n ≥ 25.
        let noisy = estimate_cell(&settings(0.1, 0.0), |k| {
            Vec3::splat(if k.is_multiple_of(2) { 0.5 } else { 1.5 })
        });
        assert!((25..=27).contains(&noisy.batches), "{noisy:?}");
        assert!(noisy.relative_error <= 0.1, "{noisy:?}");
    }

    #[test]
    fn the_floor_stops_dark_noisy_cells_and_the_cap_holds() {
        let dark = |k: u32| Vec3::splat(if k.is_multiple_of(2) { 0.0 } else { 0.002 });
        // Relative to itself (mean 0.001) it never reaches 1%: capped.
        let capped = estimate_cell(&settings(0.01, 0.0), dark);
        assert_eq!(capped.batches, 128);
        // Against a floor of 1 its error (~1e-4) is far below 1% at once.
        assert_eq!(estimate_cell(&settings(0.01, 1.0), dark).batches, 8);
    }

    #[test]
    fn batches_group_one_fixed_sequence_of_estimates_into_enough_paths() {
        let s = Adaptive {
            min_batch_paths: 32,
            ..settings(0.01, 0.0)
        };
        assert_eq!(estimates_per_batch(&s, 16), 2);
        assert_eq!(estimates_per_batch(&s, 4), 8);
        assert_eq!(estimates_per_batch(&s, 5), 7);
        assert_eq!(estimates_per_batch(&s, 64), 1);
        assert_eq!(estimates_per_batch(&s, 0), 32);
        // An estimate's value is its seed: the grouping must take estimates k·n .. (k+1)·n.
        let value = |seed: u64| Vec3::splat((seed % 1000) as f32);
        let cell = 12345;
        assert_eq!(batch_of(cell, 0, 1, value), value(cell));
        assert_eq!(batch_of(cell, 3, 1, value), value(batch_seed(cell, 3)));
        let pair = (value(batch_seed(cell, 2)) + value(batch_seed(cell, 3))) / 2.0;
        assert_eq!(batch_of(cell, 1, 2, value), pair);
    }

    #[test]
    fn a_percentage_outside_0_to_100_is_refused() {
        let scene = Scene::default();
        for bad in [0.0, -1.0, 101.0, f32::NAN] {
            let err = Adaptive::for_scene(&scene, bad).unwrap_err().to_string();
            assert!(err.contains("--target-error"), "{err}");
        }
        assert_eq!(Adaptive::for_scene(&scene, 1.0).unwrap().target, 0.01);
    }

    #[test]
    fn the_summary_reports_quantiles_of_the_cells_errors() {
        let s = settings(0.01, 0.0);
        let mut summary = AdaptiveSummary::default();
        for i in 0..=100 {
            let e = CellEstimate {
                radiance: Vec3::ONE,
                batches: 8 + i,
                relative_error: i as f32 / 1000.0,
            };
            summary.add(&s, &e, 1);
        }
        // Bin edges are 10^(1/32) ≈ 7.5% apart: the quantile is the edge at or just above.
        let median = summary.error_quantile(0.5);
        assert!((0.05..0.05 * 1.075).contains(&median), "{median}");
        let p95 = summary.error_quantile(0.95);
        assert!((0.095..0.095 * 1.075).contains(&p95), "{p95}");
        assert_eq!((summary.cells, summary.max_batches), (101, 108));
        let mut twice = summary.clone();
        twice.merge(&summary);
        assert_eq!((twice.cells, twice.error_quantile(0.5)), (202, median));
        assert_eq!(AdaptiveSummary::default().error_quantile(0.5), 0.0);
    }
}
