//! The study that spans from draft to converged ([`super::ladder`]): its three phases, each
//! given a share of the budget left after the ground truth, run in order:
//!
//! 1. **ladder** (50%): the rungs from the base setting toward the floor rung, each measured
//!    as baked and, with `denoise`, denoised before compression (the same bake). The ladder
//!    stops at the first rung whose estimate does not fit its share; the rungs from there to
//!    the floor rung are *extrapolated*: their time from their path count at the bake
//!    throughput the measured rungs achieved, their error from the power law fitted on the
//!    measured rungs ([`super::ladder::fit_power_law`]), flagged in the CSV and the report.
//! 2. **adaptive** (35%): `--target-error`-style bakes at 16%, 8%, 4% and 2% on the finest
//!    grid (of the measured rungs', the base's, and two coarser) whose least adaptive cost
//!    fits a quarter of the share, with the base's samples per estimate; each also denoised.
//!    Before them, fixed bakes on the same grid at 1, 4, 16 and 64 times the base's samples
//!    ([`FIXED_SCALES`], `adaptive_pct` 0): fixed against adaptive at equal grid. An adaptive
//!    bake's cost is estimated from the minimum batches, then from the paths the previous
//!    target took (×(previous / next target)², the error of a mean falling as 1/√paths).
//! 3. **frame** (15%): k ∈ {1, 3, 9} × η ∈ {1, 4, 64} on the bake of the finest rung measured
//!    so far (compression and a timed frame each): error against frame time.
//!
//! A phase left out by `--sweeps` gives its share to the others, and the time a phase leaves
//! unused passes on to the phases after it; what the last phase leaves goes back to the
//! ladder, which goes on with its next rungs against the whole budget. The first point always
//! runs.
#![forbid(unsafe_code)]

use super::ladder::{fit_power_law, ladder, LadderCaps, PowerLaw};
use super::measure::{
    compress_units, measure_point, plan_for, plan_min_paths, plan_paths, PointContext, PointResult,
};
use super::sweep::{Setting, SweepPoint};
use super::{Budget, CostModel};
use crate::bake::adaptive::DEFAULT_CAP_FACTOR;
use crate::scene::Scene;
use anyhow::Result;
use std::sync::atomic::Ordering;
use std::time::Instant;

/// The phases of the study, in order, and their shares of the budget.
pub const PHASES: [(&str, f64); 3] = [("ladder", 0.5), ("adaptive", 0.35), ("frame", 0.15)];
/// Targets of the adaptive phase, in percent.
pub const TARGETS: [u32; 4] = [16, 8, 4, 2];
/// The fixed points the adaptive phase compares against on its grid: the base's samples
/// (glossy and diffuse) times these; ×64 is a glossy draft cell's 256 paths, the stop rule's
/// minimum.
pub const FIXED_SCALES: [u32; 4] = [1, 4, 16, 64];

/// The ladder of `base` on `scene` (costs by path count) toward the floor of a truth of
/// `truth_spp` paths.
pub fn ladder_of(scene: &Scene, base: Setting, truth_spp: u32, seed: u64) -> Result<Vec<Setting>> {
    let plan = plan_for(scene, &base, seed)?;
    let diffuse_spp = plan
        .shapes
        .iter()
        .find(|p| !p.view_dependent)
        .map_or(truth_spp, |p| p.settings.sampling.spp);
    let caps = LadderCaps::new(truth_spp, diffuse_spp);
    let cost = |s: &Setting| plan_for(scene, s, seed).map_or(f64::NAN, |p| plan_paths(&p) as f64);
    Ok(ladder(base, &caps, &cost))
}

/// What the study measured and predicted.
#[derive(Default)]
pub struct StudyRun {
    pub results: Vec<PointResult>,
    pub extrapolated: Vec<PointResult>,
    pub skipped: Vec<(Setting, String)>,
    pub cancelled: bool,
    pub law: Option<PowerLaw>,
}

/// Measures points against the budget, fitting the cost model on the first; bakes are
/// estimated at the throughput the bakes so far achieved (the truth's before the first).
pub struct Runner<'a> {
    pub ctx: &'a PointContext<'a>,
    pub budget: &'a Budget,
    pub throughput: f64,
    pub model: CostModel,
    pub run: StudyRun,
    pub bar: indicatif::ProgressBar,
}

/// What [`Runner::try_point`] did.
#[derive(PartialEq)]
pub enum Outcome {
    Measured,
    /// Its estimate did not fit before the deadline (listed in `skipped`).
    Skipped,
    Cancelled,
}

impl Runner<'_> {
    /// The estimated seconds of `setting` given what was measured so far.
    pub fn estimate(&self, setting: &Setting) -> Result<f64> {
        let plan = plan_for(self.ctx.scene, setting, self.ctx.seed)?;
        let key = setting.bake_key();
        let baked = self.run.results.iter().any(|r| r.setting.bake_key() == key);
        let throughput = bake_throughput(&self.run.results).unwrap_or(self.throughput);
        let bake = if baked {
            0.0
        } else {
            self.predicted_paths(setting, &plan) / throughput.max(1.0)
        };
        let other = compress_units(&plan) * self.model.seconds_per_unit + self.model.fixed;
        Ok(bake + if setting.denoise { 2.0 * other } else { other })
    }

    /// Paths of a bake of `setting`: the plan's, or for an adaptive one the paths of the
    /// nearest coarser target measured on its grid scaled by the square of the targets' ratio
    /// (at least the minimum batches, at most their cap).
    fn predicted_paths(&self, setting: &Setting, plan: &crate::bake::plan::BakePlan) -> f64 {
        let least = plan_min_paths(plan) as f64;
        if setting.adaptive_pct == 0 {
            return least;
        }
        let grid = |s: &Setting| Setting {
            adaptive_pct: 0,
            denoise: false,
            ..*s
        };
        let previous = self.run.results.iter().rev().find(|r| {
            r.setting.adaptive_pct > setting.adaptive_pct && grid(&r.setting) == grid(setting)
        });
        let scaled = previous.map_or(least, |r| {
            let ratio = f64::from(r.setting.adaptive_pct) / f64::from(setting.adaptive_pct);
            r.bake_paths as f64 * ratio * ratio
        });
        scaled.clamp(least, least * f64::from(DEFAULT_CAP_FACTOR))
    }

    /// Measures `point` when its estimate fits before `deadline` (seconds since the start;
    /// the very first point always runs).
    pub fn try_point(&mut self, point: SweepPoint, deadline: f64) -> Result<Outcome> {
        if self.ctx.cancel.load(Ordering::SeqCst) {
            self.run.cancelled = true;
            return Ok(Outcome::Cancelled);
        }
        let estimate = self.estimate(&point.setting)?;
        let elapsed = self.budget.elapsed();
        let first = self.run.results.is_empty();
        if !first && elapsed + estimate > deadline {
            let left = deadline - elapsed;
            let why = format!(
                "skipped ({}): estimated {estimate:.1} s with {left:.1} s of its share left",
                point.sweep
            );
            // A point tried again (the ladder's second pass) is listed once, with its last reason.
            self.run.skipped.retain(|(s, _)| *s != point.setting);
            self.run.skipped.push((point.setting, why));
            return Ok(Outcome::Skipped);
        }
        self.bar
            .set_message(format!("{} ({})", point.setting, point.sweep));
        let started = Instant::now();
        let index = self.run.results.len();
        let Some(result) = measure_point(self.ctx, point.sweep, &point.setting, index)? else {
            self.run.cancelled = true;
            return Ok(Outcome::Cancelled);
        };
        if first {
            let plan = plan_for(self.ctx.scene, &point.setting, self.ctx.seed)?;
            self.model = CostModel::fitted(&result, &plan, started.elapsed().as_secs_f64());
        }
        self.run.results.push(result);
        super::outputs::write_csv(&self.ctx.dir.join("results.csv"), &self.run.results, &[])?;
        self.bar.inc(1);
        Ok(Outcome::Measured)
    }

    /// `setting` measured, then its denoised twin when `denoise`; `false` once the ladder
    /// must stop (the raw point did not fit, or Ctrl-C).
    fn point_and_twin(
        &mut self,
        sweep: &'static str,
        setting: Setting,
        denoise: bool,
        deadline: f64,
    ) -> Result<bool> {
        if self.try_point(SweepPoint { setting, sweep }, deadline)? != Outcome::Measured {
            return Ok(false);
        }
        if denoise {
            let twin = Setting {
                denoise: true,
                ..setting
            };
            let point = SweepPoint {
                setting: twin,
                sweep,
            };
            if self.try_point(point, deadline)? == Outcome::Cancelled {
                return Ok(false);
            }
        }
        Ok(true)
    }
}

/// The phases named in `only` (all when `None`), in order, each with its share of the budget.
pub fn chosen_phases(only: Option<&[String]>) -> Vec<(&'static str, f64)> {
    PHASES
        .iter()
        .copied()
        .filter(|(name, _)| only.is_none_or(|o| o.iter().any(|n| n == name)))
        .collect()
}

/// The deadline (seconds since the start) of a phase of `share` that starts at `now` with
/// `left` seconds of the budget and `shares_left` the shares of it and the phases after it:
/// what an earlier phase did not use passes on to the later ones.
pub fn phase_deadline(now: f64, left: f64, share: f64, shares_left: f64) -> f64 {
    now + left.max(0.0) * share / shares_left.max(f64::MIN_POSITIVE)
}

/// Runs the ladder phase: rungs until one does not fit `deadline`, then the rest predicted.
/// Called again with a later deadline it goes on from the first rung not measured (and
/// predicts the rest again).
pub fn run_ladder(
    runner: &mut Runner,
    rungs: &[Setting],
    denoise: bool,
    deadline: f64,
) -> Result<()> {
    let mut measured = 0;
    for &rung in rungs {
        let done = runner.run.results.iter().any(|r| r.setting == rung);
        if !done && !runner.point_and_twin("ladder", rung, denoise, deadline)? {
            break;
        }
        measured += 1;
    }
    runner.run.extrapolated.clear();
    if runner.run.cancelled || measured == rungs.len() {
        return Ok(());
    }
    let points: Vec<(f64, f64)> = ladder_rows(&runner.run.results)
        .map(|r| (r.total_seconds(), r.image_rel_rmse))
        .collect();
    let floor = runner.ctx.truth.image_floor(runner.ctx.scene);
    runner.run.law = fit_power_law(&points, floor);
    let Some(law) = runner.run.law else {
        return Ok(());
    };
    let throughput = bake_throughput(&runner.run.results).unwrap_or(runner.throughput);
    for rung in &rungs[measured..] {
        runner
            .run
            .extrapolated
            .push(predicted(runner, rung, &law, throughput)?);
    }
    Ok(())
}

/// The measured rungs as baked (not denoised).
pub fn ladder_rows(results: &[PointResult]) -> impl Iterator<Item = &PointResult> {
    results
        .iter()
        .filter(|r| r.sweep == "ladder" && !r.setting.denoise && !r.extrapolated)
}

/// Paths per second of the bakes that ran (not reused), over all of them.
fn bake_throughput(results: &[PointResult]) -> Option<f64> {
    let ran = results
        .iter()
        .filter(|r| !r.bake_reused && r.bake_seconds > 0.0);
    let (paths, seconds) = ran.fold((0.0, 0.0), |(p, s), r| {
        (p + r.bake_paths as f64, s + r.bake_seconds)
    });
    (seconds > 0.0).then(|| paths / seconds)
}

/// The predicted row of `rung`: time from its paths and the cost model, error from `law`.
fn predicted(
    runner: &Runner,
    rung: &Setting,
    law: &PowerLaw,
    throughput: f64,
) -> Result<PointResult> {
    let plan = plan_for(runner.ctx.scene, rung, runner.ctx.seed)?;
    let paths = plan_paths(&plan);
    let bake_seconds = paths as f64 / throughput.max(1.0);
    let compress_seconds = compress_units(&plan) * runner.model.seconds_per_unit;
    let total = bake_seconds + compress_seconds;
    Ok(PointResult {
        sweep: "ladder",
        setting: *rung,
        bake_paths: paths,
        bake_seconds,
        bake_reused: false,
        compress_seconds,
        frame_ms: f64::NAN,
        frame_backend: "predicted".into(),
        memory_bytes: 0,
        matrix_rel_rmse: f64::NAN,
        image_rel_rmse: law.error_at(total),
        image_psnr_db: f64::NAN,
        probe_rel_rmse: f64::NAN,
        probe_psnr_db: f64::NAN,
        extrapolated: true,
        image: Vec::new(),
    })
}

/// The grid the adaptive phase samples: the finest of the measured rungs' grids and two
/// coarser than the base (X×Y and Z×W halved once and twice) whose least adaptive cost (at
/// 16%, the base's samples per estimate) fits a quarter of `seconds`; the coarsest when
/// none does. (The stop rule's minimum is 8 batches of 32 paths per cell, 64× a draft glossy
/// cell's 4: on the draft grid itself the first target costs minutes here.)
fn adaptive_grid(runner: &Runner, base: &Setting, seconds: f64) -> Result<Setting> {
    let start = Setting {
        adaptive_pct: TARGETS[0],
        denoise: false,
        diffuse_scale: 1,
        ..*base
    };
    let halved = |s: Setting| Setting {
        xy: (s.xy / 2).max(8),
        z: (s.z / 2).max(4),
        w: (s.w / 2).max(2),
        ..s
    };
    let mut candidates = vec![halved(halved(start)), halved(start), start];
    for r in ladder_rows(&runner.run.results).skip(1) {
        candidates.push(Setting {
            xy: r.setting.xy,
            z: r.setting.z,
            w: r.setting.w,
            k: r.setting.k,
            clusters: r.setting.clusters,
            ..start
        });
    }
    let mut chosen = candidates[0];
    for candidate in candidates {
        if runner.estimate(&candidate)? <= 0.25 * seconds {
            chosen = candidate;
        }
    }
    Ok(chosen)
}

/// Runs the adaptive phase from `start` to `deadline` (seconds since the start).
pub fn run_adaptive(
    runner: &mut Runner,
    base: &Setting,
    denoise: bool,
    deadline: f64,
) -> Result<()> {
    let grid = adaptive_grid(runner, base, deadline - runner.budget.elapsed())?;
    for scale in FIXED_SCALES {
        let fixed = Setting {
            adaptive_pct: 0,
            spp: grid.spp * scale,
            diffuse_scale: scale,
            ..grid
        };
        if !runner.point_and_twin("adaptive", fixed, denoise, deadline)? {
            break;
        }
    }
    for target in TARGETS {
        let setting = Setting {
            adaptive_pct: target,
            ..grid
        };
        if !runner.point_and_twin("adaptive", setting, denoise, deadline)? {
            break;
        }
    }
    Ok(())
}

/// Runs the k × η grid on the finest measured rung's bake (the base when no rung ran).
pub fn run_k_eta(runner: &mut Runner, base: &Setting, deadline: f64) -> Result<()> {
    let centre = ladder_rows(&runner.run.results)
        .last()
        .map_or(*base, |r| r.setting);
    for k in [1, 3, 9] {
        for clusters in [1, 4, 64] {
            let setting = Setting {
                k,
                clusters,
                ..centre
            };
            if runner.run.results.iter().any(|r| r.setting == setting) {
                continue;
            }
            let point = SweepPoint {
                setting,
                sweep: "frame",
            };
            if runner.try_point(point, deadline)? == Outcome::Cancelled {
                return Ok(());
            }
        }
    }
    Ok(())
}
