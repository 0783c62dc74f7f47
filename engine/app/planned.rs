//! How `slfvk plan` and `bake` sample: the planned spp, `--target-error` (adaptive) or
//! `--budget` (a time), and the pilot that predicts what the plan costs and leaves
//! ([`crate::bake::pilot`], [`crate::bake::predict`], [`crate::bake::budget`]).

use super::args::PlanArgs;
use crate::bake::budget::{parse_budget, plan_for_budget};
use crate::bake::pilot::{run_pilot, Pilot};
use crate::bake::plan::{BakePlan, Quality};
use crate::bake::predict::{predict, Prediction};
use crate::scene::Scene;
use anyhow::{bail, Context, Result};
use clap::Args;
use std::sync::atomic::AtomicBool;

/// `--target-error` or `--budget`: how the bake's samples are chosen.
#[derive(Args, Clone, Debug)]
pub struct TargetArgs {
    /// Sample each direction cell adaptively, in batches of at least 32 paths (whole
    /// estimates of the planned spp), until its estimated relative standard error is at most
    /// PCT percent (`1` or `1%`) of its value (floored at 1% of the scene's brightest
    /// emitter), after at least 8 batches and at most 128; the `.slfraw` then stores each
    /// cell's batches and error (format version 2). Without it every cell takes spp paths per
    /// sub-direction, as planned.
    #[arg(long, value_name = "PCT", conflicts_with = "budget")]
    pub target_error: Option<String>,
    /// Bake in about this time (`90s`, `10m`, `2h`; the pilot's second or two included): the
    /// finest presets from --quality down to draft (glossy shapes first, then diffuse) whose
    /// predicted noise stays ≤ 5% RMS (each shape's weighed half by its texels, half by the
    /// first view's image energy on it), with spp per shape where noise is high, counts most
    /// and paths are cheap, glossy shapes at k 8. The plan says why.
    #[arg(long, value_name = "TIME")]
    pub budget: Option<String>,
}

/// A plan with its pilot and prediction, and the budget's reasons when a budget chose it.
pub struct Planned {
    pub plan: BakePlan,
    pub pilot: Pilot,
    pub prediction: Prediction,
    /// `--budget` in seconds.
    pub budget: Option<f64>,
    pub lines: Vec<String>,
}

impl Planned {
    /// The plan, the budget's reasons and the prediction's table, as `slfvk plan` prints them.
    pub fn describe(&self) -> String {
        let mut out = format!("{}", self.plan);
        for line in &self.lines {
            out += &format!("{line}\n");
        }
        out += &format!(
            "pilot: {} cells per shape, {} paths in {:.2} s on {:.1} of {} cores; predicted \
             noise per cell is its relative standard error (grid, compression and denoising \
             not included)\n",
            crate::bake::pilot::cells_per_shape(self.plan.shapes.len()),
            self.pilot.paths(),
            self.pilot.seconds,
            self.pilot.cores,
            self.pilot.threads
        );
        out + &self.prediction.table()
    }
}

/// The value of `--target-error`: a percentage, with or without a trailing `%`.
pub(super) fn parse_percent(text: &str) -> Result<f32> {
    let number = text.trim().trim_end_matches('%').trim();
    number
        .parse::<f32>()
        .with_context(|| format!("--target-error {text:?} is not a percentage such as 1 or 1%"))
}

/// The plan `args` and `target` ask for on `scene`, with its pilot and prediction (run on
/// rayon's current pool, whose threads the prediction assumes).
pub fn planned(
    scene: &Scene,
    args: &PlanArgs,
    target: &TargetArgs,
    cancel: &AtomicBool,
) -> Result<Planned> {
    let Some(budget) = target.budget.as_deref() else {
        let percent = target
            .target_error
            .as_deref()
            .map(parse_percent)
            .transpose()?;
        let plan = args.plan(scene)?.with_target_error(scene, percent)?;
        let pilot = run_pilot(scene, &plan, cancel)?;
        let prediction = predict(&plan, &pilot)?;
        return Ok(Planned {
            plan,
            pilot,
            prediction,
            budget: None,
            lines: Vec::new(),
        });
    };
    let seconds = parse_budget(budget)?;
    if args.overrides.spp.is_some() {
        bail!("--budget chooses the spp of every shape: drop --spp, or drop --budget");
    }
    let plan_at = |quality: Quality| {
        let mut plan_args = args.clone();
        plan_args.quality = quality;
        plan_args.plan(scene)
    };
    // The draft plan's position maps are the cheapest to make; the pilot's figures are per
    // path, so they predict every preset (`bake::pilot`).
    let pilot = run_pilot(scene, &plan_at(Quality::Draft)?, cancel)?;
    let left = seconds - pilot.seconds;
    if left <= 0.0 {
        bail!(
            "--budget {budget}: the pilot alone took {:.1} s; give the bake more time",
            pilot.seconds
        );
    }
    let choice = plan_for_budget(left, args.quality, plan_at, &pilot)?;
    Ok(Planned {
        plan: choice.plan,
        pilot,
        prediction: choice.prediction,
        budget: Some(seconds),
        lines: choice.lines,
    })
}

#[cfg(test)]
mod tests {
    use super::parse_percent;

    #[test]
    fn target_error_takes_a_percentage_with_or_without_the_sign() {
        assert_eq!(parse_percent("1%").unwrap(), 1.0);
        assert_eq!(parse_percent(" 2.5 % ").unwrap(), 2.5);
        assert_eq!(parse_percent("0.5").unwrap(), 0.5);
        let err = parse_percent("one%").unwrap_err().to_string();
        assert!(err.contains("--target-error \"one%\""), "{err}");
    }
}
