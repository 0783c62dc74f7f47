//! Bakes by budget (`slfvk bake --budget 90s|10m|2h`): the preset and the per-shape samples
//! that leave the least predicted noise within a time, from the pilot's measurements
//! ([`super::pilot`], [`super::predict`]).
//!
//! # How it chooses
//!
//! 1. **Samples per shape.** Under fixed sampling a shape's predicted time grows as its spp and
//!    its mean squared error falls as 1/spp, so at spp = 1 each shape i has a cost cᵢ (seconds)
//!    and an error eᵢ² (mean square over its cells). Minimising Σ wᵢ·eᵢ²/sppᵢ under
//!    Σ cᵢ·sppᵢ = B, with wᵢ the shape's covered texels (a surface point counts once, as in
//!    the prediction's RMS), gives sppᵢ = B·√(wᵢeᵢ²/cᵢ) / Σₖ √(wₖeₖ²cₖ) (Lagrange): more samples
//!    where noise is high and paths are cheap. Each is rounded down (at least 1), so the plan
//!    fits the budget whenever its 1-spp plan does ([`lagrange_spp`]).
//! 2. **The preset.** Samples cannot remove what a coarse grid blurs (a highlight narrower
//!    than a direction cell, texture detail finer than a texel), and noise above a few percent
//!    is visible as grain. So the budget takes the finest preset, from `--quality` down to
//!    draft, whose allocation leaves at most [`VISIBLE_NOISE`] RMS over texels; when none
//!    does, the one that leaves the least. The plan's lines say why.
//!
//! Adaptive sampling is not used by a budget: its minimum (8 batches of 32 paths per cell) is
//! more than a budgeted glossy cell gets at preview (36 paths); `--target-error` is the way to
//! ask for an error instead of a time. k and η stay the preset's.
#![forbid(unsafe_code)]

use super::pilot::Pilot;
use super::plan::{BakePlan, Quality, MAX_SUB_SAMPLES};
use super::predict::{predict, Prediction};
use anyhow::{ensure, Context, Result};

/// The RMS noise over texels above which a budget takes a coarser preset (3%: about where
/// grain shows on a flat wall before denoising).
pub const VISIBLE_NOISE: f64 = 0.03;
/// The most samples per sub-direction a budget gives one shape.
const MAX_BUDGET_SPP: u64 = 1 << 16;

/// Parses a budget such as `90s`, `10m`, `2h` or `1.5h` (a bare number is seconds) into
/// seconds; refuses zero, negative and non-finite values.
pub fn parse_budget(text: &str) -> Result<f64> {
    let t = text.trim();
    let (number, unit) = match t.char_indices().find(|(_, c)| c.is_ascii_alphabetic()) {
        Some((i, _)) => (&t[..i], &t[i..]),
        None => (t, "s"),
    };
    let scale = match unit {
        "s" => 1.0,
        "m" | "min" => 60.0,
        "h" => 3600.0,
        _ => anyhow::bail!("--budget {text:?}: the unit must be s, m or h (e.g. 90s, 10m, 2h)"),
    };
    let value: f64 = number
        .trim()
        .parse()
        .with_context(|| format!("--budget {text:?} is not a time such as 90s, 10m or 2h"))?;
    let seconds = value * scale;
    ensure!(
        seconds.is_finite() && seconds > 0.0,
        "--budget {text:?}: the time must be positive"
    );
    Ok(seconds)
}

/// What a budget chose: the plan, its prediction and why.
#[derive(Clone, Debug)]
pub struct BudgetChoice {
    pub plan: BakePlan,
    pub prediction: Prediction,
    pub seconds: f64,
    pub lines: Vec<String>,
}

/// The presets a budget may choose, finest first, from `finest` down to draft (the paper
/// preset is the seed's fixed table, never a budget's choice).
fn candidates(finest: Quality) -> Vec<Quality> {
    let ladder = [Quality::Final, Quality::Preview, Quality::Draft];
    let start = ladder.iter().position(|&q| q == finest).unwrap_or(0);
    ladder[start..].to_vec()
}

/// The plan for a bake of `seconds`: `plan_at(q)` plans preset `q` (with the command line's
/// overrides), `pilot` measured the scene.
pub fn plan_for_budget(
    seconds: f64,
    finest: Quality,
    plan_at: impl Fn(Quality) -> Result<BakePlan>,
    pilot: &Pilot,
) -> Result<BudgetChoice> {
    let mut tried: Vec<(Quality, BakePlan, Prediction, f64)> = Vec::new();
    for quality in candidates(finest) {
        let plan = allocate(plan_at(quality)?, seconds, pilot)?;
        let prediction = predict(&plan, pilot)?;
        let floor = predict(&with_spp(plan.clone(), |_| 1), pilot)?.seconds;
        let fits = floor <= seconds;
        tried.push((quality, plan, prediction, floor));
        if fits && tried.last().is_some_and(|t| t.2.rms_error <= VISIBLE_NOISE) {
            break;
        }
    }
    let fitting = tried.iter().filter(|t| t.3 <= seconds);
    let best_fit = fitting
        .clone()
        .find(|t| t.2.rms_error <= VISIBLE_NOISE)
        .or_else(|| fitting.min_by(|a, b| a.2.rms_error.total_cmp(&b.2.rms_error)));
    let chosen = best_fit
        .or(tried.last())
        .context("no preset to choose from")?;
    let lines = why(seconds, &tried, chosen.0);
    Ok(BudgetChoice {
        plan: chosen.1.clone(),
        prediction: chosen.2.clone(),
        seconds,
        lines,
    })
}

/// The lines that say why: each preset tried with its predicted error and time.
fn why(
    seconds: f64,
    tried: &[(Quality, BakePlan, Prediction, f64)],
    chosen: Quality,
) -> Vec<String> {
    let mut lines = vec![format!(
        "budget {seconds:.0} s: the finest preset whose samples fit and leave ≤ {:.0}% RMS noise \
         over texels; spp per shape where noise is high and paths are cheap (Lagrange)",
        100.0 * VISIBLE_NOISE
    )];
    for (quality, _, prediction, floor) in tried {
        let verdict = if *floor > seconds {
            format!("its 1-spp plan alone takes {floor:.0} s")
        } else {
            format!(
                "{:.2}% RMS in {:.0} s",
                100.0 * prediction.rms_error,
                prediction.seconds
            )
        };
        let mark = if *quality == chosen {
            "chosen"
        } else {
            "tried"
        };
        lines.push(format!("  {mark} {}: {verdict}", quality.name()));
    }
    lines
}

/// `plan` with spp set per shape by `spp(shape index)` and the reason recorded.
fn with_spp(mut plan: BakePlan, spp: impl Fn(usize) -> u32) -> BakePlan {
    for (i, shape) in plan.shapes.iter_mut().enumerate() {
        shape.settings.sampling.spp = spp(i);
    }
    plan
}

/// `plan` with its spp per shape allocated to `seconds` (module docs, step 1).
fn allocate(plan: BakePlan, seconds: f64, pilot: &Pilot) -> Result<BakePlan> {
    let unit = with_spp(plan.clone(), |_| 1);
    let at_one = predict(&unit, pilot)?;
    let terms: Vec<(f64, f64)> = at_one
        .shapes
        .iter()
        .map(|s| (s.texels * s.error.rms.powi(2), s.seconds))
        .collect();
    let ideal = lagrange_spp(&terms, seconds);
    let spp: Vec<u32> = ideal
        .iter()
        .zip(&unit.shapes)
        .map(|(&ideal, shape)| {
            let s = u64::from(shape.settings.sampling.s.max(1));
            let cap = (MAX_SUB_SAMPLES / (s * s)).clamp(1, MAX_BUDGET_SPP);
            (ideal.floor() as u64).clamp(1, cap) as u32
        })
        .collect();
    let mut plan = with_spp(plan, |i| spp[i]);
    for (shape, p) in plan.shapes.iter_mut().zip(&at_one.shapes) {
        shape.reasons.push(format!(
            "budget: spp {} (at 1 spp: {:.2}% RMS noise, {:.2} s)",
            shape.settings.sampling.spp,
            100.0 * p.error.rms,
            p.seconds
        ));
    }
    Ok(plan)
}

/// The spp per shape that minimises Σ wᵢeᵢ²/sppᵢ under Σ cᵢ·sppᵢ = `seconds`, given per
/// shape (wᵢeᵢ², cᵢ) at 1 spp: sppᵢ = B·√(wᵢeᵢ²/cᵢ) / Σₖ √(wₖeₖ²cₖ). A shape that costs
/// nothing or has no noise gets 1.
pub fn lagrange_spp(terms: &[(f64, f64)], seconds: f64) -> Vec<f64> {
    let denominator: f64 = terms.iter().map(|(we, c)| (we * c).sqrt()).sum();
    terms
        .iter()
        .map(|&(we, c)| {
            if denominator > 0.0 && c > 0.0 && we > 0.0 {
                seconds * (we / c).sqrt() / denominator
            } else {
                1.0
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_allocation_spends_the_budget_where_it_lowers_the_error_most() {
        // Shape 0 noisy and cheap, shape 1 quiet and dear, shape 2 noiseless.
        let terms = [(4.0, 0.5), (1.0, 2.0), (0.0, 1.0)];
        let spp = lagrange_spp(&terms, 100.0);
        let cost = |spp: &[f64]| {
            terms[..2]
                .iter()
                .zip(spp)
                .map(|(t, n)| t.1 * n)
                .sum::<f64>()
        };
        let error = |spp: &[f64]| {
            terms[..2]
                .iter()
                .zip(spp)
                .map(|(t, n)| t.0 / n)
                .sum::<f64>()
        };
        assert!((cost(&spp) - 100.0).abs() < 1e-9, "{spp:?}");
        assert!(spp[0] > spp[1], "{spp:?}");
        assert_eq!(spp[2], 1.0);
        // Moving a little budget from one shape to the other only raises the error.
        for shift in [-1.0, 1.0] {
            let moved = [spp[0] + shift / terms[0].1, spp[1] - shift / terms[1].1];
            assert!((cost(&moved) - 100.0).abs() < 1e-9);
            assert!(error(&moved) > error(&spp[..2]), "{moved:?} vs {spp:?}");
        }
    }

    #[test]
    fn budgets_parse_with_units_and_refuse_nonsense() {
        assert_eq!(parse_budget("90s").unwrap(), 90.0);
        assert_eq!(parse_budget("10m").unwrap(), 600.0);
        assert_eq!(parse_budget("2h").unwrap(), 7200.0);
        assert_eq!(parse_budget("1.5h").unwrap(), 5400.0);
        assert_eq!(parse_budget("45").unwrap(), 45.0);
        for bad in ["0s", "-3m", "tenm", "10d", "", "infs"] {
            let e = parse_budget(bad).unwrap_err().to_string();
            assert!(e.contains("--budget"), "{bad}: {e}");
        }
    }

    #[test]
    fn candidates_run_from_the_finest_preset_down_to_draft() {
        assert_eq!(
            candidates(Quality::Final),
            [Quality::Final, Quality::Preview, Quality::Draft]
        );
        assert_eq!(candidates(Quality::Draft), [Quality::Draft]);
    }
}
