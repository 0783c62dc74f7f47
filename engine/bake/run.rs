//! The bake driver: for each planned shape, its position map, then the radiance matrix F
//! row by row (one row = one point, all Z·W directions, RGB), streamed to the `.slfraw` file
//! in tiles as they are produced, in parallel over the rows of a tile (rayon).
//!
//! Every radiance estimate's random numbers are seeded by (plan seed, shape, point, direction)
//! and tiles are written in order, so the file is bit-identical for any thread count, and a
//! bake interrupted (Ctrl-C, a kill) resumes from the rows already on disk.
//!
//! A shard (`BakeOptions::shard`) bakes only the rows `shard::assign` gives it, into a shard
//! file (`slf::raw`'s `SLFPART`) that `slf::merge` joins with the others; the rows it computes
//! are bit-identical to the same rows of a whole bake, since nothing depends on which rows are
//! computed together.
//!
//! Direction (u, v) of a point averages `spp` paths in each of its s×s sub-directions (a box
//! filter, seed §2.1); with [`bake_adaptive`] it takes such estimates in batches (of at least
//! [`Adaptive::min_batch_paths`] paths) until its estimated error reaches a target ([`super::adaptive`]). Directions
//! below the geometric surface of an opaque shape carry zero radiance (DESIGN §1). A 1×1 grid
//! holds the radiance along the shading normal.

use super::adaptive::{batch_of, estimate_cell, estimates_per_batch, Adaptive, AdaptiveSummary};
use super::plan::{BakePlan, ShapePlan};
use super::position_map::PositionMap;
use super::shard::{assign, Shard, TILE_ROWS};
use crate::math::{hash_words, DirectionGrid, DirectionMap};
use crate::scene::Scene;
use crate::slf::raw::{CellStats, RawHeader, RawShapeInfo, RawWriter};
use crate::trace::caustics::{clamped_sum, CellSample};
use crate::trace::integrator::Integrator;
use crate::trace::sampler::Sampler;
use crate::trace::tracer::SurfaceHit;
use anyhow::{bail, Result};
use glam::Vec3;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How to run a bake.
#[derive(Clone, Debug)]
pub struct BakeOptions {
    pub output: PathBuf,
    /// Discard a partial bake of the same output instead of resuming it.
    pub fresh: bool,
    /// Draw progress bars on stderr.
    pub progress: bool,
    /// Bake only this shard's rows, into a shard file (`None`: the whole bake).
    pub shard: Option<Shard>,
}

/// What a bake did.
#[derive(Clone, Debug, Default)]
pub struct BakeReport {
    /// Whether it stopped early (cancelled); the partial file is kept for resuming.
    pub cancelled: bool,
    /// Rows computed in this run, and rows found already done.
    pub rows_computed: usize,
    pub rows_resumed: usize,
    /// Paths traced in this run (none below an opaque surface or in an empty texel).
    pub paths: u64,
    pub elapsed: Duration,
    /// Per shape: name and seconds spent in this run.
    pub shape_seconds: Vec<(String, f64)>,
    /// Position-map warnings (each names its shape).
    pub warnings: Vec<String>,
    /// With `--target-error`: the samples and estimated errors of the cells computed in this
    /// run (resumed rows not counted).
    pub adaptive: Option<AdaptiveSummary>,
}

/// The `.slfraw` header a plan produces (adaptive when the plan is).
pub fn raw_header(scene: &Scene, plan: &BakePlan) -> RawHeader {
    raw_header_with(scene, plan, plan.adaptive.as_ref())
}

/// Marks a direction map's id in the settings hash.
const MAP_TAG: u64 = 0x4d41_5000_0000_0000;

/// The `.slfraw` header of a bake of `plan`, adaptive under `adaptive`: its stop rule is part
/// of the settings hash (a non-adaptive bake's hash is unchanged), so a partial bake is resumed
/// only under the same rule.
pub fn raw_header_with(scene: &Scene, plan: &BakePlan, adaptive: Option<&Adaptive>) -> RawHeader {
    let shapes: Vec<RawShapeInfo> = plan
        .shapes
        .iter()
        .map(|p| RawShapeInfo {
            name: p.name.clone(),
            settings: p.settings,
        })
        .collect();
    // What the radiance depends on: each shape's grid (its map unless lat-long, so a lat-long
    // bake keeps its key) and sampling, the seed, the bounces, the caustic remedy (none when
    // off, so a bake without one keeps its key).
    let settings: Vec<u64> = shapes
        .iter()
        .flat_map(|info| {
            let (g, s) = (info.settings.grid, info.settings.sampling);
            let map = (g.map != DirectionMap::LatLong).then_some(MAP_TAG | u64::from(g.map.id()));
            [g.x, g.y, g.z, g.w, s.s, s.spp]
                .map(u64::from)
                .into_iter()
                .chain(map)
        })
        .chain([plan.seed, u64::from(plan.max_bounces)])
        .chain(plan.caustics.hash_words())
        .chain(adaptive.into_iter().flat_map(Adaptive::hash_words))
        .collect();
    RawHeader {
        scene_hash: scene.content_hash(),
        settings_hash: hash_words(&settings),
        seed: plan.seed,
        quality: plan.quality.name().to_string(),
        shapes,
        adaptive: adaptive.map(Adaptive::record),
    }
}

/// Bakes `plan` into `options.output`, resuming a partial file of the same scene and plan,
/// adaptively when the plan says so ([`BakePlan::adaptive`]). Stops between tiles when
/// `cancel` becomes true.
pub fn bake(
    scene: &Scene,
    plan: &BakePlan,
    options: &BakeOptions,
    cancel: &AtomicBool,
) -> Result<BakeReport> {
    bake_adaptive(scene, plan, options, plan.adaptive, cancel)
}

/// [`bake`] under the stop rule `adaptive` instead of the plan's: each cell sampled
/// adaptively ([`super::adaptive`]) when given, with its planned spp when `None`.
pub fn bake_adaptive(
    scene: &Scene,
    plan: &BakePlan,
    options: &BakeOptions,
    adaptive: Option<Adaptive>,
    cancel: &AtomicBool,
) -> Result<BakeReport> {
    let started = Instant::now();
    check_bakeable(scene, plan)?;
    let header = raw_header_with(scene, plan, adaptive.as_ref());
    let (writer, held) = open_output(scene, plan, &header, options)?;
    let integrator = plan.integrator(scene)?;
    let total_rows: usize = held.iter().map(|ranges| stored_rows(ranges)).sum();
    let done_rows: usize = (0..header.shapes.len()).map(|i| writer.rows_done(i)).sum();
    let mut run = Run {
        writer,
        bars: Progress::new(options.progress, total_rows, done_rows),
        report: BakeReport {
            rows_resumed: done_rows,
            adaptive: adaptive.map(|_| AdaptiveSummary::default()),
            ..Default::default()
        },
        cancel,
    };
    for (index, shape_plan) in plan.shapes.iter().enumerate() {
        let shape_started = Instant::now();
        let ranges = &held[index];
        if run.writer.rows_done(index) >= stored_rows(ranges) {
            continue;
        }
        let map = shape_plan.position_map(scene)?;
        run.report.warnings.extend(
            map.warnings
                .iter()
                .map(|w| format!("{}: {w}", shape_plan.name)),
        );
        let job = ShapeJob {
            integrator: &integrator,
            plan: shape_plan,
            map: &map,
            shape_index: index as u64,
            seed: plan.seed,
            adaptive,
        };
        run.bake_shape(&job, index, ranges)?;
        run.report.shape_seconds.push((
            shape_plan.name.clone(),
            shape_started.elapsed().as_secs_f64(),
        ));
        if run.report.cancelled {
            break;
        }
    }
    run.finish(started)
}

/// Refuses a plan with no shape to bake, naming why each shape was left out.
fn check_bakeable(scene: &Scene, plan: &BakePlan) -> Result<()> {
    if !plan.shapes.is_empty() {
        return Ok(());
    }
    let why = plan
        .excluded
        .iter()
        .map(|(name, why)| format!("{name}: {why}"))
        .collect::<Vec<_>>();
    bail!(
        "nothing to bake in scene {:?}: no shape can be baked{}",
        scene.name,
        if why.is_empty() {
            String::new()
        } else {
            format!(" ({})", why.join("; "))
        }
    );
}

/// The writer of the bake (or of its shard), and per shape the rows this run holds: a
/// shard's ranges, else all of them (row counts fit in u32, checked by the raw header).
fn open_output(
    scene: &Scene,
    plan: &BakePlan,
    header: &RawHeader,
    options: &BakeOptions,
) -> Result<(RawWriter, Vec<Vec<Range<u32>>>)> {
    match options.shard {
        Some(shard) => {
            let part = assign(scene, plan, shard)?;
            let held = part.ranges.clone();
            let writer = RawWriter::open_part(&options.output, header, part, options.fresh)?;
            Ok((writer, held))
        }
        None => {
            let writer = RawWriter::open(&options.output, header, options.fresh)?;
            let held = header
                .shapes
                .iter()
                .map(|info| std::iter::once(0..info.rows() as u32).collect())
                .collect();
            Ok((writer, held))
        }
    }
}

/// Rows a file holding `ranges` of a shape stores.
fn stored_rows(ranges: &[Range<u32>]) -> usize {
    ranges.iter().map(|r| r.len()).sum()
}

/// A bake under way: where rows go, the progress shown and what the report will say.
struct Run<'a> {
    writer: RawWriter,
    bars: Progress,
    report: BakeReport,
    cancel: &'a AtomicBool,
}

impl Run<'_> {
    /// Computes the rows of shape `index` (held in `ranges`) not yet on disk, tile by tile,
    /// each tile's rows in parallel; stops between tiles when cancelled.
    fn bake_shape(&mut self, job: &ShapeJob, index: usize, ranges: &[Range<u32>]) -> Result<()> {
        let rows = stored_rows(ranges);
        let mut next = self.writer.rows_done(index);
        let bar = self.bars.shape(&job.plan.name, rows, next);
        while next < rows {
            if self.cancel.load(Ordering::SeqCst) {
                self.report.cancelled = true;
                break;
            }
            let texels = tile_texels(ranges, next, TILE_ROWS);
            let end = next + texels.len();
            let rows: Vec<RowOut> = texels
                .into_par_iter()
                .map(|row| job.row_with_stats(row))
                .collect();
            let mut tile = Vec::with_capacity(rows.iter().map(|r| r.values.len()).sum());
            let mut stats = CellStats::default();
            for row in rows {
                tile.extend_from_slice(&row.values);
                stats.extend(&row.stats);
                self.report.paths += row.paths;
                if let Some(total) = &mut self.report.adaptive {
                    total.merge(&row.summary);
                }
            }
            if job.adaptive.is_some() {
                self.writer
                    .write_rows_with_stats(index, next, &tile, &stats)?;
            } else {
                self.writer.write_rows(index, next, &tile)?;
            }
            self.report.rows_computed += end - next;
            self.bars.advance(&bar, (end - next) as u64);
            next = end;
        }
        bar.finish_and_clear();
        Ok(())
    }

    /// Clears the progress and, unless cancelled, commits the file.
    fn finish(self, started: Instant) -> Result<BakeReport> {
        self.bars.finish();
        if !self.report.cancelled {
            self.writer.finish()?;
        }
        Ok(BakeReport {
            elapsed: started.elapsed(),
            ..self.report
        })
    }
}

/// The texels (shape rows) of stored rows `next..` of a file holding `ranges`, at most `max`
/// of them and never past the end of the range `next` falls in.
fn tile_texels(ranges: &[Range<u32>], next: usize, max: usize) -> Range<usize> {
    let mut skipped = 0;
    for range in ranges {
        let len = range.len();
        if next < skipped + len {
            let start = range.start as usize + (next - skipped);
            return start..(start + max).min(range.end as usize);
        }
        skipped += len;
    }
    next..next
}

/// One row of F as the bake computed it.
pub(crate) struct RowOut {
    /// Z·W directions × RGB.
    pub values: Vec<f32>,
    /// What the adaptive sampling of its cells did (empty when not adaptive).
    pub summary: AdaptiveSummary,
    /// Per cell: batches and estimated relative error (empty when not adaptive).
    pub stats: CellStats,
    /// Paths traced (directions below an opaque surface and empty texels trace none).
    pub paths: u64,
}

/// One shape's bake: the plan, its points, the integrator.
pub(crate) struct ShapeJob<'a, 's> {
    pub integrator: &'a Integrator<'s>,
    pub plan: &'a ShapePlan,
    pub map: &'a PositionMap,
    /// Index of the shape in the plan (part of every seed).
    pub shape_index: u64,
    pub seed: u64,
    /// Sample each cell adaptively (`None`: `spp` paths per sub-direction, as planned).
    pub adaptive: Option<Adaptive>,
}

impl ShapeJob<'_, '_> {
    fn grid(&self) -> DirectionGrid {
        self.plan.settings.directions()
    }

    /// Paths one row is planned for (cells × sub-directions × spp), counting those below an
    /// opaque surface, which the bake skips ([`RowOut::paths`] counts the traced ones).
    pub fn paths_per_row(&self) -> u64 {
        let grid = self.grid();
        grid.len() as u64 * u64::from(grid.s * grid.s * self.plan.settings.sampling.spp)
    }

    /// Row `row` of F: the point of texel `row` (x = row mod X, y = row div X), Z·W
    /// directions × RGB.
    pub fn row(&self, row: usize) -> Vec<f32> {
        self.row_with_stats(row).values
    }

    /// [`ShapeJob::row`], with what the adaptive sampling of its cells did.
    pub fn row_with_stats(&self, row: usize) -> RowOut {
        let mut out = RowOut {
            values: Vec::new(),
            summary: AdaptiveSummary::default(),
            stats: CellStats::default(),
            paths: 0,
        };
        let radiance = self.point(row, &mut out);
        out.values = radiance.into_iter().flat_map(|c| c.to_array()).collect();
        out
    }

    /// Radiance of texel `texel` in every direction of the grid; with adaptive sampling its
    /// cells' statistics go to `out`.
    fn point(&self, texel: usize, out: &mut RowOut) -> Vec<Vec3> {
        let grid = self.grid();
        let Some(hit) = self.hit(texel) else {
            if self.adaptive.is_some() {
                (0..grid.len()).for_each(|_| out.stats.push(0, 0.0));
            }
            return vec![Vec3::ZERO; grid.len()];
        };
        (0..grid.len())
            .map(|column| {
                let directions = self.cell_directions(&hit, column);
                self.cell(&hit, &directions, self.cell_seed(texel, column), out)
            })
            .collect()
    }

    /// The surface point of texel `texel` (`None`: an empty texel).
    pub(crate) fn hit(&self, texel: usize) -> Option<SurfaceHit> {
        let sample = self.map.samples[texel]?;
        let tracer = &self.integrator.tracer;
        let hit = tracer.surface(self.plan.shape as u32, sample.triangle, sample.barycentric);
        Some(SurfaceHit {
            position: sample.position,
            ..hit
        })
    }

    /// The sub-directions cell `column` box-filters (s×s of them, on the shape's map placed by
    /// the shading normal; the shading normal alone for a 1×1 grid).
    pub(crate) fn cell_directions(&self, hit: &SurfaceHit, column: usize) -> Vec<Vec3> {
        let grid = self.grid();
        if grid.len() == 1 {
            return vec![hit.shading_normal];
        }
        let (u, v) = (column as u32 % grid.z, column as u32 / grid.z);
        (0..grid.s * grid.s)
            .map(|i| grid.sub_direction(u, v, i % grid.s, i / grid.s, grid.s, hit.shading_normal))
            .collect()
    }

    /// The seed of the cell (`texel`, `column`): of the plan, the shape and the cell alone.
    pub(crate) fn cell_seed(&self, texel: usize, column: usize) -> u64 {
        hash_words(&[self.seed, self.shape_index, texel as u64, column as u64])
    }

    /// Paths one estimate of a cell over `directions` traces: spp per sub-direction the
    /// surface at `hit` sends light into.
    pub(crate) fn paths_per_estimate(&self, hit: &SurfaceHit, directions: &[Vec3]) -> u64 {
        let above = directions
            .iter()
            .filter(|&&dir| self.sends_into(hit, dir))
            .count() as u64;
        u64::from(self.plan.settings.sampling.spp) * above
    }

    /// One cell's radiance: [`ShapeJob::estimate`], or with adaptive sampling its batches
    /// (each the mean of one or more `estimate`s, each of its own scramble: [`batch_of`])
    /// until the stop rule holds,
    /// recorded in `out` (cells with no direction above an opaque surface are zero without a
    /// sample, and record 0 batches).
    fn cell(&self, hit: &SurfaceHit, directions: &[Vec3], seed: u64, out: &mut RowOut) -> Vec3 {
        let Some(adaptive) = &self.adaptive else {
            out.paths += self.paths_per_estimate(hit, directions);
            return self.estimate(hit, directions, seed);
        };
        let paths_per_estimate = self.paths_per_estimate(hit, directions);
        if paths_per_estimate == 0 {
            out.stats.push(0, 0.0);
            return Vec3::ZERO;
        }
        let per_batch = estimates_per_batch(adaptive, paths_per_estimate);
        let estimate = estimate_cell(adaptive, |k| {
            batch_of(seed, k, per_batch, |s| self.estimate(hit, directions, s))
        });
        let paths = u64::from(estimate.batches) * u64::from(per_batch) * paths_per_estimate;
        out.summary.add(adaptive, &estimate, paths);
        out.paths += paths;
        // The cap is at most MAX_STORED_BATCHES (checked by the raw header).
        let batches = u16::try_from(estimate.batches).unwrap_or(u16::MAX);
        out.stats.push(batches, estimate.relative_error);
        estimate.radiance
    }

    /// Box-filtered radiance over `directions` (the sub-directions of one cell), `spp` paths
    /// each, from one Sobol sequence; below-surface directions of opaque shapes count zero.
    pub(crate) fn estimate(&self, hit: &SurfaceHit, directions: &[Vec3], seed: u64) -> Vec3 {
        let count = directions.len() as f32 * self.plan.settings.sampling.spp as f32;
        if let Some(factor) = self.integrator.caustics.clamp {
            // The caustic clamp (`trace::caustics`): the same paths, each sample's indirect
            // part clamped at `factor` × the cell's trimmed mean.
            let mut samples = Vec::new();
            self.each_path(hit, directions, seed, |dir, sampler| {
                let (total, indirect) = self.integrator.radiance_split_from(hit, dir, sampler);
                samples.push(CellSample { total, indirect });
            });
            return clamped_sum(&samples, factor).0 / count;
        }
        let mut sum = Vec3::ZERO;
        self.each_path(hit, directions, seed, |dir, sampler| {
            sum += self.integrator.radiance_from(hit, dir, sampler);
        });
        sum / count
    }

    /// Calls `path(direction, sampler)` for each path of a cell estimate: `spp` per
    /// sub-direction the surface can send light into, in order, from one Sobol sequence.
    fn each_path(
        &self,
        hit: &SurfaceHit,
        directions: &[Vec3],
        seed: u64,
        mut path: impl FnMut(Vec3, &mut Sampler),
    ) {
        let mut sampler = Sampler::new(seed);
        let spp = self.plan.settings.sampling.spp;
        for (d, &dir) in directions.iter().enumerate() {
            if !self.sends_into(hit, dir) {
                continue;
            }
            for i in 0..spp {
                sampler.start(d as u32 * spp + i);
                path(dir, &mut sampler);
            }
        }
    }

    /// Whether the surface at `hit` sends light into `dir`: above its geometric surface, or
    /// either side of a transmissive shape.
    fn sends_into(&self, hit: &SurfaceHit, dir: Vec3) -> bool {
        self.plan.transmissive || dir.dot(hit.geometric_normal) > 0.0
    }
}

/// Progress bars with ETA: one overall, one for the current shape.
struct Progress {
    multi: Option<MultiProgress>,
    overall: ProgressBar,
}

impl Progress {
    fn new(enabled: bool, total: usize, done: usize) -> Self {
        if !enabled {
            return Self {
                multi: None,
                overall: ProgressBar::hidden(),
            };
        }
        let multi = MultiProgress::new();
        let overall = multi.add(ProgressBar::new(total as u64));
        overall.set_style(style(
            "bake {bar:30} {pos}/{len} rows  {elapsed} elapsed, ETA {eta}",
        ));
        overall.set_position(done as u64);
        overall.reset_eta();
        Self {
            multi: Some(multi),
            overall,
        }
    }

    fn shape(&self, name: &str, rows: usize, done: usize) -> ProgressBar {
        let Some(multi) = &self.multi else {
            return ProgressBar::hidden();
        };
        let bar = multi.add(ProgressBar::new(rows as u64));
        bar.set_style(style("{prefix:>24} {bar:30} {pos}/{len} rows  ETA {eta}"));
        bar.set_prefix(name.chars().take(24).collect::<String>());
        bar.set_position(done as u64);
        bar.reset_eta();
        bar
    }

    fn advance(&self, bar: &ProgressBar, rows: u64) {
        bar.inc(rows);
        self.overall.inc(rows);
    }

    fn finish(&self) {
        self.overall.finish_and_clear();
    }
}

fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar())
}
