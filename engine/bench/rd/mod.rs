//! `slfvk bench rd`: rate–distortion curves of the direction maps and of the map precision
//! (issue 17, items 3 and 4): error against bytes on the GPU, at known texture fetches per
//! pixel, for the planner's maps and for the seed's lat-long map.
//!
//! The scene is planned twice at one quality: with the planner's maps (`planner`: reflected
//! on curved opaque shapes, hemisphere on flat ones) and with `--map latlong` on every
//! view-dependent shape (`latlong`, the seed's reference). Each plan keeps the planner's X×Y,
//! Z×W, s and spp *for its map*: on the octahedral maps it trades X×Y for Z×W at about the same
//! number of cells, so the two bakes cost about the same and differ in grid as well as in map.
//! Both are baked (fixed sampling, the same seed) into the output folder, and each is
//! compressed on the CPU at every k × η of the ladder ([`TERMS`] × [`CLUSTERS`], clamped as
//! compression clamps) at f32 and f16, the measured glossy shapes overridden and every other
//! shape at its plan's. Every point is measured per glossy shape and for the glossy shapes
//! together (`measure`): bytes of the shape's textures on the GPU and fetches per pixel
//! (`cost`), Eq. 2.4 and the matrix error against the compression input, and the image
//! error against `bench chain`'s path-traced truth over the shape's light-field pixels (the
//! compressed file looked up at the pixel centres as the renderers do). The raw bake itself is
//! measured the same way (rows with k = η = 0): the error left before compression.
//!
//! The output folder gets `results.csv` (`rows`), `rd.png` (`plot`) and `rd.md`
//! (`report`: the Pareto fronts and the comparison at equal fetches and bytes); the plot and
//! the report are written *from the CSV as read back* ([`report_only`]), so `--report-only`
//! reproduces them byte for byte. The truth (`truth-*.bin`, the expensive part: 4096 paths per
//! pixel) and the two bakes (`planner.slfraw`, `latlong.slfraw`) stay in the folder for the
//! next run (`reuse_bake`); each point's `.slf` is written over the last one's and removed at
//! the end.
#![forbid(unsafe_code)]

mod cost;
mod measure;
mod plot;
pub mod report;
pub mod rows;

pub use cost::{fetches_per_pixel, gpu_bytes, shape_images};
pub use measure::GlossyShape;
pub use rows::{read_csv, write_csv, RdRow, ShapeGrid, ALL_GLOSSY, CSV_COLUMNS};

use crate::bake::plan::{plan, BakePlan, Quality};
use crate::bake::run::{bake_adaptive, BakeOptions};
use crate::bench::chain::{chain_truth, is_bake_of, measured_pixels, ChainParams};
use crate::files::write_bytes_atomically;
use crate::math::DirectionMap;
use crate::pipeline::DEFAULT_SEED;
use crate::scene::Scene;
use crate::slf::compressed::Precision;
use crate::slf::settings::SettingsOverrides;
use anyhow::{bail, Context, Result};
use measure::{measure_point, raw_rows, Point, PointContext};
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// The PCA terms of the ladder (issue 17 item 3).
pub const TERMS: [u32; 5] = [1, 2, 4, 6, 8];
/// The clusters of the ladder.
pub const CLUSTERS: [u32; 4] = [4, 16, 64, 256];
/// The precisions of the ladder, in their order in the CSV.
pub const PRECISIONS: [Precision; 2] = [Precision::F32, Precision::F16];
/// The most values [`RdParams::terms`] or [`RdParams::clusters`] may list.
pub const MAX_LADDER: usize = 32;

/// The two bakes: the planner's maps and the seed's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RdBake {
    /// The planner's map per shape.
    Planner,
    /// The lat-long map forced on every view-dependent shape.
    LatLong,
}

impl RdBake {
    pub const ALL: [RdBake; 2] = [RdBake::Planner, RdBake::LatLong];

    /// `planner` or `latlong`, as the CSV and `rd.md` name it.
    pub fn name(self) -> &'static str {
        match self {
            RdBake::Planner => report::CANDIDATE,
            RdBake::LatLong => report::REFERENCE,
        }
    }

    /// The map the plan forces (`None`: the planner chooses).
    fn forced_map(self) -> Option<DirectionMap> {
        match self {
            RdBake::Planner => None,
            RdBake::LatLong => Some(DirectionMap::LatLong),
        }
    }

    /// The bake's file in the output folder.
    fn file(self) -> String {
        format!("{}.slfraw", self.name())
    }
}

/// What to measure.
#[derive(Clone, Debug)]
pub struct RdParams {
    /// The quality both bakes are planned at: draft or preview (the others bake for hours,
    /// and paper keeps the seed's map everywhere). Default draft.
    pub quality: Quality,
    /// Settings over the planner's for both bakes (tests shrink the bakes); the map must be
    /// left unset (the bench sets it). Default none.
    pub overrides: SettingsOverrides,
    /// Seed of the plans, the bakes, the truth and the k-means. Default [`DEFAULT_SEED`].
    pub seed: u64,
    /// PCA terms k of the ladder. Default [`TERMS`].
    pub terms: Vec<u32>,
    /// Clusters η of the ladder. Default [`CLUSTERS`].
    pub clusters: Vec<u32>,
    /// The glossy shapes to measure, by name (`None`: every view-dependent shape).
    pub shapes: Option<Vec<String>>,
    /// Size of the truth's pixel-centre image. Default 128 × 128 (`bench chain`'s).
    pub width: u32,
    pub height: u32,
    /// Paths per pixel of the truth. Default 4096 (`bench chain`'s, so its cache is shared).
    pub truth_spp: u32,
    /// Output folder (created).
    pub out: PathBuf,
    /// Reuse `planner.slfraw` / `latlong.slfraw` of the output folder when their headers are
    /// of this scene and these settings. Default false.
    pub reuse_bake: bool,
    /// Progress on stderr. Default false.
    pub progress: bool,
}

impl RdParams {
    /// The defaults, writing into `out`.
    pub fn new(out: PathBuf) -> Self {
        Self {
            quality: Quality::Draft,
            overrides: SettingsOverrides::default(),
            seed: DEFAULT_SEED,
            terms: TERMS.to_vec(),
            clusters: CLUSTERS.to_vec(),
            shapes: None,
            width: 128,
            height: 128,
            truth_spp: 4096,
            out,
            reuse_bake: false,
            progress: false,
        }
    }

    /// Refuses what no run can use, naming the value.
    pub fn check(&self) -> Result<()> {
        if !matches!(self.quality, Quality::Draft | Quality::Preview) {
            bail!(
                "quality {}: bench rd bakes twice at draft or preview (final bakes for hours, \
                 paper keeps the seed's lat-long map on every shape)",
                self.quality.name()
            );
        }
        if let Some(map) = self.overrides.map {
            bail!("map {map}: bench rd chooses the maps itself (the planner's, then latlong)");
        }
        for (what, values) in [("k", &self.terms), ("η", &self.clusters)] {
            if values.is_empty() || values.len() > MAX_LADDER {
                bail!(
                    "{} values of {what}: the ladder takes 1 to {MAX_LADDER}",
                    values.len()
                );
            }
            if let Some(v) = values.iter().find(|&&v| v == 0) {
                bail!("{what} {v}: must be at least 1");
            }
            if let Some(v) = values
                .iter()
                .enumerate()
                .find_map(|(i, v)| values[..i].contains(v).then_some(v))
            {
                bail!("{what} {v} is listed twice");
            }
        }
        for (what, value) in [
            ("width", self.width),
            ("height", self.height),
            ("truth spp", self.truth_spp),
        ] {
            if value == 0 {
                bail!("{what} 0: must be at least 1");
            }
        }
        if let Some(shapes) = &self.shapes {
            if shapes.is_empty() {
                bail!("an empty list of shapes: name at least one glossy shape");
            }
        }
        Ok(())
    }
}

/// One bake of the run.
#[derive(Clone, Debug)]
pub struct BakeSummary {
    pub bake: RdBake,
    pub file: PathBuf,
    /// Whether the file in the output folder was reused.
    pub reused: bool,
    /// Seconds and paths of the bake (0 when reused).
    pub seconds: f64,
    pub paths: u64,
}

/// What a run measured.
#[derive(Clone, Debug)]
pub struct RdReport {
    pub truth_line: String,
    pub bakes: Vec<BakeSummary>,
    /// Every row of `results.csv`.
    pub rows: Vec<RdRow>,
    /// The text of `rd.md`.
    pub markdown: String,
    /// Seconds of compressing and measuring every point.
    pub points_seconds: f64,
    pub out: PathBuf,
}

/// Plans, bakes, compresses and measures (module docs); writes `results.csv`, `rd.png` and
/// `rd.md` into the output folder.
pub fn rd_benchmark(scene: &Scene, params: &RdParams, cancel: &AtomicBool) -> Result<RdReport> {
    params.check()?;
    let out = &params.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let plans = RdBake::ALL
        .into_iter()
        .map(|bake| Ok((bake, plan_of(scene, params, bake)?)))
        .collect::<Result<Vec<_>>>()?;
    let planner = &plans[0].1;
    let glossy = glossy_shapes(planner, params.shapes.as_deref())?;
    let chain = ChainParams {
        width: params.width,
        height: params.height,
        truth_spp: params.truth_spp,
        seed: params.seed,
        adaptive: None,
        out: out.clone(),
        progress: params.progress,
        denoise: None,
        reuse_bake: false,
    };
    let (truth, truth_line) = chain_truth(scene, planner, &chain)?;
    let measured = measured_pixels(scene, planner, &truth);
    if !measured
        .iter()
        .any(|m| glossy.iter().any(|g| g.shape == m.shape))
    {
        let names: Vec<&str> = glossy.iter().map(|g| g.name.as_str()).collect();
        bail!("the camera sees none of the glossy shapes {names:?}: nothing to measure");
    }
    let scene = Arc::new(scene.clone());
    let ctx = PointContext {
        scene: &scene,
        quality: params.quality.name(),
        truth: &truth,
        measured: &measured,
        glossy: &glossy,
        width: params.width,
        seed: params.seed,
        scratch: out.join("rd-point.slf"),
        cancel,
    };
    let started = Instant::now();
    let mut bakes = Vec::new();
    let mut rows = Vec::new();
    for (bake, plan) in &plans {
        let summary = bake_once(&scene, *bake, plan, params, cancel)?;
        rows.extend(raw_rows(&ctx, bake.name(), plan, &summary.file)?);
        rows.extend(ladder_rows(&ctx, params, *bake, &summary.file)?);
        bakes.push(summary);
    }
    let points_seconds =
        started.elapsed().as_secs_f64() - bakes.iter().map(|b| b.seconds).sum::<f64>();
    // Best effort: the scratch file is rewritten by every point and of no use after the run.
    let _ = std::fs::remove_file(&ctx.scratch);
    write_csv(&out.join("results.csv"), &rows)?;
    let markdown = report_only(out)?;
    Ok(RdReport {
        truth_line,
        bakes,
        rows,
        markdown,
        points_seconds,
        out: out.clone(),
    })
}

/// Writes `rd.png` and `rd.md` of `dir` from its `results.csv`; returns `rd.md`'s text.
pub fn report_only(dir: &Path) -> Result<String> {
    let rows = read_csv(&dir.join("results.csv"))?;
    if !rows.iter().any(RdRow::is_all_glossy) {
        bail!(
            "{}: no row of the glossy shapes together ({ALL_GLOSSY:?}): nothing to report",
            dir.join("results.csv").display()
        );
    }
    plot::write_plot(&dir.join("rd.png"), &rows)?;
    let markdown = report::markdown(&rows);
    write_bytes_atomically(&dir.join("rd.md"), markdown.as_bytes())?;
    Ok(markdown)
}

/// The plan of `bake`: the planner's at the quality with the overrides, its map forced as
/// `bake` says.
fn plan_of(scene: &Scene, params: &RdParams, bake: RdBake) -> Result<BakePlan> {
    let overrides = SettingsOverrides {
        map: bake.forced_map(),
        ..params.overrides
    };
    plan(scene, params.quality, &overrides, params.seed)
        .with_context(|| format!("planning the {} bake", bake.name()))
}

/// The view-dependent shapes of `plan`, or those of them named in `names` (an error naming a
/// name that is none of them, listing them).
fn glossy_shapes(plan: &BakePlan, names: Option<&[String]>) -> Result<Vec<GlossyShape>> {
    let all: Vec<GlossyShape> = plan
        .shapes
        .iter()
        .filter(|p| p.view_dependent)
        .map(|p| GlossyShape {
            shape: p.shape,
            name: p.name.clone(),
        })
        .collect();
    let listed = || all.iter().map(|g| g.name.as_str()).collect::<Vec<_>>();
    if all.is_empty() {
        bail!("the plan has no view-dependent shape: no direction map to measure");
    }
    let Some(names) = names else {
        return Ok(all);
    };
    names
        .iter()
        .map(|name| {
            all.iter()
                .find(|g| &g.name == name)
                .cloned()
                .with_context(|| {
                    format!(
                        "shape {name:?} is not a view-dependent shape of the plan; those are {:?}",
                        listed()
                    )
                })
        })
        .collect()
}

/// The bake of `plan` in the output folder: reused when asked and its header is of this
/// scene and plan, else baked afresh.
fn bake_once(
    scene: &Scene,
    bake: RdBake,
    plan: &BakePlan,
    params: &RdParams,
    cancel: &AtomicBool,
) -> Result<BakeSummary> {
    let file = params.out.join(bake.file());
    if params.reuse_bake && is_bake_of(&file, scene, plan, None) {
        return Ok(BakeSummary {
            bake,
            file,
            reused: true,
            seconds: 0.0,
            paths: 0,
        });
    }
    if params.progress {
        eprintln!("bench rd: baking {} ({})", bake.name(), file.display());
    }
    let options = BakeOptions {
        output: file.clone(),
        fresh: true,
        progress: params.progress,
        shard: None,
    };
    let report = bake_adaptive(scene, plan, &options, None, cancel)
        .with_context(|| format!("baking {}", bake.name()))?;
    if report.cancelled {
        bail!("interrupted during the {} bake", bake.name());
    }
    Ok(BakeSummary {
        bake,
        file,
        reused: false,
        seconds: report.elapsed.as_secs_f64(),
        paths: report.paths,
    })
}

/// Every point of the ladder on the bake `raw`.
fn ladder_rows(
    ctx: &PointContext,
    params: &RdParams,
    bake: RdBake,
    raw: &Path,
) -> Result<Vec<RdRow>> {
    let mut rows = Vec::new();
    for &terms in &params.terms {
        for &clusters in &params.clusters {
            for precision in PRECISIONS {
                if ctx.cancel.load(Ordering::SeqCst) {
                    bail!("interrupted: nothing written");
                }
                let point = Point {
                    bake: bake.name(),
                    raw,
                    terms,
                    clusters,
                    precision,
                };
                let measured = measure_point(ctx, &point)?;
                if params.progress {
                    if let Some(all) = measured.iter().find(|r| r.is_all_glossy()) {
                        eprintln!(
                            "bench rd: {} k {terms} η {clusters} {precision}: {:.3} MiB, \
                             glossy image relative RMSE {:.4}",
                            bake.name(),
                            all.mib(),
                            all.image_rel_rmse
                        );
                    }
                }
                rows.extend(measured);
            }
        }
    }
    Ok(rows)
}

impl fmt::Display for RdReport {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        writeln!(f, "ground truth {}", self.truth_line)?;
        for b in &self.bakes {
            if b.reused {
                writeln!(f, "{}: bake reused ({})", b.bake.name(), b.file.display())?;
            } else {
                writeln!(
                    f,
                    "{}: baked in {:.1} s, {} paths ({})",
                    b.bake.name(),
                    b.seconds,
                    b.paths,
                    b.file.display()
                )?;
            }
        }
        writeln!(
            f,
            "{} rows measured in {:.1} s (compression and lookups)",
            self.rows.len(),
            self.points_seconds
        )?;
        writeln!(f, "{}", self.markdown)?;
        write!(
            f,
            "wrote {}/results.csv, rd.png and rd.md",
            self.out.display()
        )
    }
}
