//! The pilot: a short bake of a sample of each shape's cells that measures what the whole bake
//! will cost and how noisy it will be, so a plan can predict its time and error
//! ([`super::predict`]) and a budget can choose its settings ([`super::budget`]).
//!
//! # What it measures
//!
//! Per shape it estimates [`PILOT_CELLS`] cells (fewer in a scene of more than 16 shapes:
//! [`cells_per_shape`]) spread over the shape: covered texels at an even
//! stride from a seeded offset, and for a direction grid a few seeded columns per texel. Each
//! cell takes [`PILOT_BATCHES`] independent batches, built exactly as adaptive sampling builds
//! them (`super::adaptive`: independent scrambles, at least 32 paths per batch), from seeds
//! salted so the pilot never repeats the bake's own numbers. From the spread of the batch
//! means it keeps, per cell, the variance of one estimate's luminance and the cell's
//! brightness; per shape, the seconds one path costs (each cell is timed on its worker thread,
//! scaled so the cells' times fill the pilot's wall time on every thread: what the bake will
//! see on a machine as busy), the seconds its position map took per texel, and the fraction of
//! texels the shape's UV atlas covers; and, from a small image of the scene's camera, the share
//! of the first view's image energy on each shape ([`super::view`]).
//!
//! An estimate's variance then predicts any other number of paths P as v·(P⁰/P)^γ, whatever
//! grid, super-sampling or spp produced the P, so one pilot predicts every plan of the scene
//! (the budget compares presets with it). γ is 1 for independent paths; the paths of one
//! estimate are one stratified (Sobol) sequence, which converges faster, so the pilot measures
//! γ per shape: on [`GAMMA_CELLS`] of its cells it repeats the estimates at [`GAMMA_FACTOR`]×
//! the spp (without it, the glossy spheres of the built-in scene were predicted 1.7× noisier
//! at 40 spp than they baked). The predictions' benchmark (`slfvk bench predict`) measures how
//! far off the rest leaves them.
//!
//! The pilot costs [`PILOT_CELLS`] × [`PILOT_BATCHES`] batches per shape and the γ estimates:
//! about 100 000 paths per shape, two or three seconds for a scene of ten shapes on two cores.
#![forbid(unsafe_code)]

use super::adaptive::{batch_of, estimates_per_batch, luminance, scene_brightness, Adaptive};
use super::adaptive::{DEFAULT_MIN_BATCH_PATHS, FLOOR_FRACTION};
use super::plan::BakePlan;
use super::position_map::PositionMap;
use super::run::ShapeJob;
use super::view::view_shares;
use crate::math::hash_words;
use crate::scene::Scene;
use anyhow::{bail, Result};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Cells the pilot estimates per shape at most …
pub const PILOT_CELLS: usize = 256;
/// … and over the whole scene at most (a scene of 5000 small shapes gets one cell each: the
/// pilot must stay a short look, not cost more than the bake it predicts).
pub const PILOT_SCENE_CELLS: usize = 4096;

/// Cells per shape for a plan of `shapes` shapes: [`PILOT_SCENE_CELLS`] shared out, between 1
/// and [`PILOT_CELLS`].
pub fn cells_per_shape(shapes: usize) -> usize {
    (PILOT_SCENE_CELLS / shapes.max(1)).clamp(1, PILOT_CELLS)
}
/// Direction cells per texel on a shape with a direction grid (so 64 texels of it).
const COLUMNS_PER_TEXEL: usize = 4;
/// Independent batches per pilot cell (as many as adaptive sampling's minimum).
pub const PILOT_BATCHES: u32 = 8;
/// Cells per shape whose estimates the pilot repeats at [`GAMMA_FACTOR`]× the spp.
pub const GAMMA_CELLS: usize = 64;
/// The spp factor of the γ estimates.
pub const GAMMA_FACTOR: u32 = 4;
/// Shapes whose first cell is estimated untimed before the pilot's clock starts.
const WARM_SHAPES: usize = 16;
/// Salt of the pilot's seeds, so it never traces the bake's own paths.
const PILOT_SALT: u64 = 0x9110_7000_5eed;

/// One pilot cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PilotCell {
    /// max(mean luminance, the floor): what its error is relative to (as adaptive sampling's).
    pub scale: f64,
    /// Variance of the luminance of one estimate of the cell (batch variance × estimates per
    /// batch: the estimates are independent scrambles) …
    pub estimate_variance: f64,
    /// … of this many paths (spp × its sub-directions above the surface).
    pub estimate_paths: f64,
    /// Fraction of its sub-directions the surface sends light into (0: a cell below an opaque
    /// surface, which costs nothing and is zero).
    pub above: f64,
}

/// What the pilot measured on one shape.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapePilot {
    pub name: String,
    /// Fraction of the X×Y texels the shape's UV atlas covers (at the pilot plan's X×Y).
    pub covered: f64,
    pub cells: Vec<PilotCell>,
    /// Seconds its position map took per texel (the bake makes one too, at its own X×Y).
    pub map_seconds_per_texel: f64,
    /// Seconds one path costs one worker thread, as the pilot's busy machine ran it.
    pub seconds_per_path: f64,
    /// Paths the pilot traced on the shape.
    pub paths: u64,
    /// How fast one estimate's variance falls with its paths, as paths^-γ: 1 for independent
    /// paths, more for the stratified (Sobol) paths of one estimate. Measured on
    /// [`GAMMA_CELLS`] cells with estimates of [`GAMMA_FACTOR`]× the paths, clamped to 1..=2.
    pub gamma: f64,
    /// Share of the first view's image energy on the shape ([`super::view`]).
    pub view_share: f64,
}

/// What the pilot measured on a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Pilot {
    pub shapes: Vec<ShapePilot>,
    /// Worker threads the bake will use (rayon's pool where the pilot ran).
    pub threads: usize,
    /// Cores the pilot's threads got (CPU time over wall time: fewer than `threads` while
    /// other programs ran); the predicted time divides the paths' cost by these.
    pub cores: f64,
    /// Wall-clock seconds of the pilot itself.
    pub seconds: f64,
    /// The brightness floor relative errors are measured against (adaptive sampling's).
    pub floor: f64,
}

impl PilotCell {
    /// The variance of one estimate of `paths` paths, for a shape whose estimates' variance
    /// falls as paths^-`gamma` ([`ShapePilot::gamma`]) over the range the pilot measured it
    /// (up to [`GAMMA_FACTOR`]× its paths) and as paths^-1, Monte Carlo's rate, beyond: a
    /// stratified sequence's advantage does not keep growing at its measured rate (with γ
    /// extrapolated, a 30 s budget on CompareMetallic baked 2× the predicted error).
    pub fn variance_at(&self, paths: f64, gamma: f64) -> f64 {
        if paths <= 0.0 || self.estimate_paths <= 0.0 {
            return 0.0;
        }
        let ratio = paths / self.estimate_paths;
        let measured = ratio.min(f64::from(GAMMA_FACTOR));
        let beyond = (ratio / measured).max(1.0);
        self.estimate_variance / (measured.powf(gamma) * beyond)
    }
}

impl Pilot {
    /// The measurements of shape `name`.
    pub fn shape(&self, name: &str) -> Option<&ShapePilot> {
        self.shapes.iter().find(|s| s.name == name)
    }

    /// Paths the pilot traced.
    pub fn paths(&self) -> u64 {
        self.shapes.iter().map(|s| s.paths).sum()
    }
}

/// One sampled cell to estimate: shape (index into the plan), texel, column.
#[derive(Clone, Copy)]
struct Pick {
    shape: usize,
    texel: usize,
    column: usize,
}

/// What estimating one pick gave: the cell, its paths and CPU seconds.
struct Measured {
    cell: PilotCell,
    paths: u64,
    seconds: f64,
}

/// Runs the pilot of `plan` on `scene` (on rayon's current pool). Stops with an error when
/// `cancel` becomes true.
pub fn run_pilot(scene: &Scene, plan: &BakePlan, cancel: &AtomicBool) -> Result<Pilot> {
    let started = Instant::now();
    let integrator = plan.integrator(scene)?;
    let floor = f64::from(FLOOR_FRACTION * scene_brightness(scene));
    let rule = batch_rule(floor as f32);
    let (maps, map_seconds) = timed_maps(scene, plan)?;
    let view = view_shares(scene, plan, &integrator)?;
    let jobs: Vec<ShapeJob> = plan
        .shapes
        .iter()
        .zip(&maps)
        .enumerate()
        .map(|(index, (shape_plan, map))| ShapeJob {
            integrator: &integrator,
            plan: shape_plan,
            map,
            shape_index: index as u64,
            seed: plan.seed,
            adaptive: None,
        })
        .collect();
    let picks: Vec<Pick> = jobs
        .iter()
        .enumerate()
        .flat_map(|(shape, job)| {
            sample_cells(job, PILOT_SALT, cells_per_shape(plan.shapes.len()))
                .into_iter()
                .map(move |(texel, column)| Pick {
                    shape,
                    texel,
                    column,
                })
        })
        .collect();
    // One cell of each of the first shapes before the clock starts: a process-wide BSDF table is built on
    // first use (≈ 0.1 s); timed, it made the paths of a small scene look 4× dearer than it
    // baked (Box.gltf: 2.5 s predicted, 0.5 s baked).
    for (shape, job) in jobs.iter().enumerate().take(WARM_SHAPES) {
        if let Some(pick) = picks.iter().find(|p| p.shape == shape) {
            measure(job, pick, &rule);
        }
    }
    let (cpu_before, wall_before) = (process_cpu_seconds(), Instant::now());
    let measured: Vec<Option<Measured>> = picks
        .par_iter()
        .map(|pick| {
            (!cancel.load(Ordering::Relaxed)).then(|| measure(&jobs[pick.shape], pick, &rule))
        })
        .collect();
    if cancel.load(Ordering::SeqCst) {
        bail!("interrupted during the pilot: nothing was baked");
    }
    let threads = rayon::current_num_threads();
    let wall = wall_before.elapsed().as_secs_f64();
    let cpu = cpu_before.zip(process_cpu_seconds()).map(|(b, a)| a - b);
    let gammas = measure_gammas(plan, &jobs, &picks, &measured, &rule);
    let mut shapes: Vec<ShapePilot> = jobs
        .iter()
        .enumerate()
        .map(|(shape, job)| shape_pilot(job, shape, &picks, &measured, map_seconds[shape]))
        .collect();
    for ((s, g), v) in shapes.iter_mut().zip(gammas).zip(view) {
        (s.gamma, s.view_share) = (g, v);
    }
    let cores = fit_times(&mut shapes, &measured, cpu, wall, threads);
    Ok(Pilot {
        shapes,
        threads,
        cores,
        seconds: started.elapsed().as_secs_f64(),
        floor,
    })
}

/// Every shape's position map, and the seconds each took.
fn timed_maps(scene: &Scene, plan: &BakePlan) -> Result<(Vec<PositionMap>, Vec<f64>)> {
    let mut seconds = Vec::with_capacity(plan.shapes.len());
    let maps = (plan.shapes.iter())
        .map(|p| {
            let started = Instant::now();
            let map = p.position_map(scene);
            seconds.push(started.elapsed().as_secs_f64());
            map
        })
        .collect::<Result<Vec<_>>>()?;
    Ok((maps, seconds))
}

/// Scales the shapes' seconds per path so that the cells' own times (which include waiting for
/// a core while other programs ran) fill the pilot's `wall` time on every thread: what the
/// bake will see on a machine as busy as it was during the pilot. Returns the cores the pilot
/// had: its `cpu` seconds over the `wall` time (at most the threads).
fn fit_times(
    shapes: &mut [ShapePilot],
    measured: &[Option<Measured>],
    cpu: Option<f64>,
    wall: f64,
    threads: usize,
) -> f64 {
    let timed: f64 = measured.iter().flatten().map(|m| m.seconds).sum();
    if timed > 0.0 {
        let scale = wall * threads as f64 / timed;
        shapes.iter_mut().for_each(|s| s.seconds_per_path *= scale);
    }
    match cpu {
        Some(cpu) if wall > 0.0 => (cpu / wall).clamp(0.5, threads as f64),
        _ => threads as f64,
    }
}

/// CPU seconds this process has used (user + system, from `/proc/self/stat`; `None` where
/// that file does not exist or cannot be read).
fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which may hold spaces) in parentheses.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / CLOCK_TICKS_PER_SECOND)
}

/// Linux's `USER_HZ`, the unit of `/proc/self/stat`'s times (100 on every Linux ABI).
const CLOCK_TICKS_PER_SECOND: f64 = 100.0;

/// The batches of a pilot cell: adaptive sampling's (at least 32 paths each) with the floor.
pub(crate) fn batch_rule(floor: f32) -> Adaptive {
    Adaptive {
        target: 0.0,
        floor,
        min_batches: PILOT_BATCHES,
        max_batches: PILOT_BATCHES,
        min_batch_paths: DEFAULT_MIN_BATCH_PATHS,
    }
}

/// The cells a pilot (or a check of a bake) estimates on `job`'s shape, chosen by `salt`:
/// up to `cells`, at covered texels at an even stride from a seeded offset, with a
/// direction grid [`COLUMNS_PER_TEXEL`] seeded columns each. As (texel, column).
pub(crate) fn sample_cells(job: &ShapeJob, salt: u64, cells: usize) -> Vec<(usize, usize)> {
    let covered: Vec<usize> = (job.map.samples.iter().enumerate())
        .filter_map(|(texel, sample)| sample.map(|_| texel))
        .collect();
    let columns = job.plan.settings.grid.columns() as usize;
    let per_texel = if columns == 1 { 1 } else { COLUMNS_PER_TEXEL };
    let texels = cells.div_ceil(per_texel).min(covered.len());
    if texels == 0 {
        return Vec::new();
    }
    let salt = hash_words(&[job.seed, job.shape_index, salt]);
    let stride = covered.len() as f64 / texels as f64;
    let offset = (salt % 1024) as f64 / 1024.0 * stride;
    (0..texels)
        .flat_map(|i| {
            let texel = covered[((offset + i as f64 * stride) as usize).min(covered.len() - 1)];
            (0..per_texel).map(move |c| {
                let column = if columns == 1 {
                    0
                } else {
                    (hash_words(&[salt, texel as u64, c as u64]) % columns as u64) as usize
                };
                (texel, column)
            })
        })
        .collect()
}

/// What one estimate and one batch of the cell (`texel`, `column`) of `job` trace under
/// `rule`: (paths per estimate, paths per batch); `None` for an empty texel or a cell below
/// an opaque surface.
pub(crate) fn cell_paths(
    job: &ShapeJob,
    (texel, column): (usize, usize),
    rule: &Adaptive,
) -> Option<(u64, u64)> {
    let hit = job.hit(texel)?;
    let per_estimate = job.paths_per_estimate(&hit, &job.cell_directions(&hit, column));
    (per_estimate > 0).then(|| {
        (
            per_estimate,
            u64::from(estimates_per_batch(rule, per_estimate)) * per_estimate,
        )
    })
}

/// What [`salted_batches`] measured on one cell.
pub(crate) struct Batches {
    /// Each batch's luminance.
    pub lums: Vec<f64>,
    /// Paths one estimate traces (spp per sub-direction above the surface) …
    pub per_estimate: u64,
    /// … and estimates one batch averages.
    pub per_batch: u64,
    /// Fraction of the cell's sub-directions above the surface.
    pub above: f64,
}

/// `count` independent batches of the cell (`texel`, `column`) of `job` (each the mean of
/// enough estimates for `rule`'s minimum paths), from seeds salted by `salt`; `None` for an
/// empty texel or a cell below an opaque surface.
pub(crate) fn salted_batches(
    job: &ShapeJob,
    (texel, column): (usize, usize),
    count: u32,
    rule: &Adaptive,
    salt: u64,
) -> Option<Batches> {
    let hit = job.hit(texel)?;
    let directions = job.cell_directions(&hit, column);
    let per_estimate = job.paths_per_estimate(&hit, &directions);
    if per_estimate == 0 {
        return None;
    }
    let per_batch = estimates_per_batch(rule, per_estimate);
    let seed = hash_words(&[job.cell_seed(texel, column), salt]);
    let lums = (0..count)
        .map(|k| {
            let batch = batch_of(seed, k, per_batch, |s| job.estimate(&hit, &directions, s));
            f64::from(luminance(batch))
        })
        .collect();
    let spp = u64::from(job.plan.settings.sampling.spp);
    Some(Batches {
        lums,
        per_estimate,
        per_batch: u64::from(per_batch),
        above: per_estimate as f64 / (spp * directions.len() as u64).max(1) as f64,
    })
}

/// Estimates one pick: [`PILOT_BATCHES`] batches, timed.
fn measure(job: &ShapeJob, pick: &Pick, rule: &Adaptive) -> Measured {
    let started = Instant::now();
    let cell = (pick.texel, pick.column);
    let Some(b) = salted_batches(job, cell, rule.min_batches, rule, PILOT_SALT) else {
        return Measured {
            cell: PilotCell {
                scale: rule.floor.into(),
                estimate_variance: 0.0,
                estimate_paths: 0.0,
                above: 0.0,
            },
            paths: 0,
            seconds: started.elapsed().as_secs_f64(),
        };
    };
    let (mean, variance) = mean_and_variance(&b.lums);
    Measured {
        cell: PilotCell {
            scale: mean.max(f64::from(rule.floor)),
            estimate_variance: variance * b.per_batch as f64,
            estimate_paths: b.per_estimate as f64,
            above: b.above,
        },
        paths: b.per_batch * b.per_estimate * u64::from(rule.min_batches),
        seconds: started.elapsed().as_secs_f64(),
    }
}

/// Mean and sample variance (over n − 1; 0 for fewer than two values).
pub(crate) fn mean_and_variance(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    if values.is_empty() {
        return (0.0, 0.0);
    }
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, 0.0);
    }
    let variance = values.iter().map(|y| (y - mean) * (y - mean)).sum::<f64>() / (n - 1.0);
    (mean, variance)
}

/// The measurements of shape `shape` from the picks' results.
fn shape_pilot(
    job: &ShapeJob,
    shape: usize,
    picks: &[Pick],
    measured: &[Option<Measured>],
    map_seconds: f64,
) -> ShapePilot {
    let mine = picks
        .iter()
        .zip(measured)
        .filter(|(pick, _)| pick.shape == shape)
        .filter_map(|(_, m)| m.as_ref());
    let (mut cells, mut paths, mut seconds) = (Vec::new(), 0u64, 0.0f64);
    for m in mine {
        cells.push(m.cell);
        paths += m.paths;
        seconds += m.seconds;
    }
    let texels = job.map.samples.len().max(1);
    let covered = job.map.samples.iter().filter(|s| s.is_some()).count();
    ShapePilot {
        name: job.plan.name.clone(),
        covered: covered as f64 / texels as f64,
        cells,
        map_seconds_per_texel: map_seconds / texels as f64,
        seconds_per_path: if paths > 0 {
            seconds / paths as f64
        } else {
            0.0
        },
        paths,
        gamma: 1.0,
        view_share: 0.0,
    }
}

/// Per shape, γ of [`ShapePilot::gamma`]: on its first [`GAMMA_CELLS`] picks, 8 single
/// estimates at [`GAMMA_FACTOR`]× the spp against the variance the batches measured.
fn measure_gammas(
    plan: &BakePlan,
    jobs: &[ShapeJob],
    picks: &[Pick],
    measured: &[Option<Measured>],
    rule: &Adaptive,
) -> Vec<f64> {
    let more: Vec<_> = (plan.shapes.iter())
        .map(|p| {
            let mut p = p.clone();
            p.settings.sampling.spp = p.settings.sampling.spp.saturating_mul(GAMMA_FACTOR);
            p
        })
        .collect();
    let single = Adaptive {
        min_batch_paths: 1,
        ..*rule
    };
    let mut seen = vec![0usize; jobs.len()];
    let chosen: Vec<(usize, f64)> = (picks.iter().zip(measured).enumerate())
        .filter_map(|(i, (pick, m))| {
            let m = m.as_ref()?;
            let limit = GAMMA_CELLS.min(cells_per_shape(jobs.len()).div_ceil(4));
            (m.cell.estimate_variance > 0.0 && seen[pick.shape] < limit).then(|| {
                seen[pick.shape] += 1;
                (i, m.cell.estimate_variance)
            })
        })
        .collect();
    let pairs: Vec<Option<(usize, f64, f64)>> = chosen
        .par_iter()
        .map(|&(i, base)| {
            let pick = picks[i];
            let job = ShapeJob {
                plan: &more[pick.shape],
                ..jobs[pick.shape]
            };
            let cell = (pick.texel, pick.column);
            let b = salted_batches(&job, cell, PILOT_BATCHES, &single, PILOT_SALT + 1)?;
            Some((pick.shape, base, mean_and_variance(&b.lums).1))
        })
        .collect();
    let mut sums = vec![(0.0f64, 0.0f64); jobs.len()];
    for (shape, base, more) in pairs.into_iter().flatten() {
        sums[shape].0 += base;
        sums[shape].1 += more;
    }
    sums.into_iter()
        .map(|(base, more)| {
            if base > 0.0 && more > 0.0 {
                ((base / more).ln() / f64::from(GAMMA_FACTOR).ln()).clamp(1.0, 2.0)
            } else {
                1.0
            }
        })
        .collect()
}
