//! Bakes by budget (`slfvk bake --budget 90s|10m|2h`): the preset and the per-shape samples
//! that leave the least predicted noise within a time, from the pilot's measurements
//! ([`super::pilot`], [`super::predict`]).
//!
//! # How it chooses
//!
//! 1. **Samples per shape.** Under fixed sampling a shape's predicted time grows as its spp and
//!    its mean squared error falls as 1/spp, so at spp = 1 each shape i has a cost cᵢ (seconds)
//!    and an error eᵢ² (mean square over its cells). Minimising Σ wᵢ·eᵢ²/sppᵢ under
//!    Σ cᵢ·sppᵢ = B gives sppᵢ = B·√(wᵢeᵢ²/cᵢ) / Σₖ √(wₖeₖ²cₖ) (Lagrange): more samples where
//!    noise is high, counts most and paths are cheap. Each is rounded down (at least 1), so
//!    the plan fits the budget whenever its 1-spp plan does ([`lagrange_spp`]). The weight wᵢ
//!    ([`noise_weights`]) is half the shape's share of the covered texels (every surface a
//!    user may turn to counts by its size) and half its share of the first view's image
//!    energy ([`super::view`]: what the first frame's error counts). Weighed by texels alone,
//!    the built-in scene's glossy spheres, a quarter of the first view's energy on 1% of
//!    its texels, got one or two paths per sub-direction at 60 s.
//! 2. **The presets.** Samples cannot remove what a coarse grid blurs (a highlight narrower
//!    than a direction cell, a shadow edge or texture detail finer than a texel), and noise
//!    above a few percent is visible as grain. So the budget takes the finest presets, from
//!    `--quality` down to draft, whose allocation leaves at most [`VISIBLE_NOISE`] RMS noise
//!    under the same weights; when none does, the pair that leaves the least. Diffuse and glossy shapes may get
//!    different presets ([`candidates`], [`mixed_plan`]): a glossy cell costs hundreds of a
//!    wall texel's paths, so a 60 s budget that can afford only draft spheres still affords
//!    final walls. The plan's lines say why.
//!
//! Adaptive sampling is not used by a budget: its minimum (8 batches of 32 paths per cell) is
//! more than a budgeted glossy cell gets at preview (36 paths); `--target-error` is the way to
//! ask for an error instead of a time. k and η stay the preset's.
#![forbid(unsafe_code)]

use super::pilot::Pilot;
use super::plan::{BakePlan, Quality, MAX_SUB_SAMPLES};
use super::predict::{predict, Prediction};
use anyhow::{ensure, Context, Result};

/// The weighted RMS noise ([`noise_weights`]) above which a budget takes a coarser preset. 5%, by measurement
/// (BENCHMARKS.md, "First run"): on the built-in scene at 60 s, 3% took the draft spheres
/// (final walls, 1.8% noise) and left the whole image 0.24 relative RMSE against the
/// path-traced truth; 5% took preview spheres (4.0% noise, which the denoiser and the
/// compression average away) and left 0.14. A coarse grid's blur costs more than noise does.
pub const VISIBLE_NOISE: f64 = 0.05;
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
    pub presets: Presets,
    pub plan: BakePlan,
    pub prediction: Prediction,
    /// The predicted RMS noise under the budget's weights ([`noise_weights`]).
    pub noise: f64,
    pub seconds: f64,
    pub lines: Vec<String>,
}

/// The presets of a budget's plan: one for the view-independent (diffuse) shapes, one for the
/// view-dependent (glossy) ones.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Presets {
    pub diffuse: Quality,
    pub glossy: Quality,
}

impl std::fmt::Display for Presets {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.diffuse == self.glossy {
            write!(f, "{}", self.diffuse.name())
        } else {
            write!(
                f,
                "{} (diffuse shapes) + {} (glossy shapes)",
                self.diffuse.name(),
                self.glossy.name()
            )
        }
    }
}

/// The presets a budget may choose, in the order it tries them: from `finest` down to draft
/// (the paper preset is the seed's fixed table, never a budget's choice), the glossy shapes'
/// preset first (a glossy grid costs most and samples cannot sharpen it), then the diffuse
/// shapes' at that preset or finer.
pub fn candidates(finest: Quality) -> Vec<Presets> {
    let ladder = [Quality::Final, Quality::Preview, Quality::Draft];
    let start = ladder.iter().position(|&q| q == finest).unwrap_or(0);
    let ladder = &ladder[start..];
    let mut out = Vec::new();
    for (g, &glossy) in ladder.iter().enumerate() {
        for &diffuse in &ladder[..=g] {
            out.push(Presets { diffuse, glossy });
        }
    }
    out
}

/// The plan of `presets`: `plan_at(diffuse)` with its view-dependent shapes planned as
/// `plan_at(glossy)` plans them (both plans have the same shapes in the same order).
pub fn mixed_plan(
    presets: Presets,
    plan_at: &dyn Fn(Quality) -> Result<BakePlan>,
) -> Result<BakePlan> {
    let mut plan = plan_at(presets.diffuse)?;
    if presets.glossy == presets.diffuse {
        return Ok(plan);
    }
    let glossy = plan_at(presets.glossy)?;
    for (shape, other) in plan.shapes.iter_mut().zip(glossy.shapes) {
        if shape.view_dependent {
            *shape = other;
        }
    }
    Ok(plan)
}

/// PCA terms of a budget plan's glossy shapes (the final preset's and the seed's).
pub const BUDGET_TERMS: u32 = 8;
/// Most clusters of a budget plan's glossy shapes (the final preset's) …
pub const BUDGET_CLUSTERS: u32 = 128;
/// … with at least this many points each.
const POINTS_PER_CLUSTER: u64 = 16;

/// A budget plan's compression: its glossy shapes get [`BUDGET_TERMS`] terms and up to
/// [`BUDGET_CLUSTERS`] clusters of at least 16 points (never fewer than their preset's). k and η
/// cost no bake time, and a coarse preset's small maps cost little memory at k 8: measured on
/// the built-in scene at a 60 s budget (draft spheres), k 8 and η 64 leave the glossy pixels
/// 0.53 relative RMSE against the path-traced truth where the draft's k 4 and η 16 left 0.84
/// (BENCHMARKS.md, "First run"). A larger `--k`/`--clusters` (or preset value) is kept.
pub fn budget_compression(plan: &mut BakePlan) {
    for shape in plan.shapes.iter_mut().filter(|s| s.view_dependent) {
        let c = &mut shape.settings.compression;
        let rows = shape.settings.grid.rows();
        let clusters = (rows / POINTS_PER_CLUSTER).clamp(1, u64::from(BUDGET_CLUSTERS)) as u32;
        let (k, eta) = (c.k.max(BUDGET_TERMS), c.clusters.max(clusters));
        if (k, eta) != (c.k, c.clusters) {
            shape.reasons.push(format!(
                "budget: k={k}, η={eta} (they cost no bake time; at least 16 points per cluster)"
            ));
        }
        (c.k, c.clusters) = (k, eta);
    }
}

/// One preset pair tried: its allocated plan, prediction and the time of its 1-spp plan.
struct Tried {
    presets: Presets,
    plan: BakePlan,
    prediction: Prediction,
    /// The predicted RMS noise under the budget's weights.
    noise: f64,
    floor_seconds: f64,
}

/// The plan for a bake of `seconds`: `plan_at(q)` plans preset `q` (with the command line's
/// overrides), `pilot` measured the scene.
pub fn plan_for_budget(
    seconds: f64,
    finest: Quality,
    plan_at: impl Fn(Quality) -> Result<BakePlan>,
    pilot: &Pilot,
) -> Result<BudgetChoice> {
    let mut tried: Vec<Tried> = Vec::new();
    for presets in candidates(finest) {
        let (mut plan, floor_seconds) = allocate(mixed_plan(presets, &plan_at)?, seconds, pilot)?;
        budget_compression(&mut plan);
        let prediction = predict(&plan, pilot)?;
        let noise = weighted_noise(&prediction, &noise_weights(&prediction, pilot));
        let done = floor_seconds <= seconds && noise <= VISIBLE_NOISE;
        tried.push(Tried {
            presets,
            plan,
            prediction,
            noise,
            floor_seconds,
        });
        if done {
            break;
        }
    }
    let fitting = tried.iter().filter(|t| t.floor_seconds <= seconds);
    let best_fit = fitting
        .clone()
        .find(|t| t.noise <= VISIBLE_NOISE)
        .or_else(|| fitting.min_by(|a, b| a.noise.total_cmp(&b.noise)));
    let chosen = best_fit
        .or(tried.last())
        .context("no preset to choose from")?;
    let lines = why(seconds, &tried, chosen.presets);
    Ok(BudgetChoice {
        presets: chosen.presets,
        plan: chosen.plan.clone(),
        prediction: chosen.prediction.clone(),
        noise: chosen.noise,
        seconds,
        lines,
    })
}

/// The lines that say why: each preset pair tried with its predicted error and time.
fn why(seconds: f64, tried: &[Tried], chosen: Presets) -> Vec<String> {
    let mut lines = vec![format!(
        "budget {seconds:.0} s: the finest presets (glossy shapes first, then diffuse) whose \
         samples fit and leave ≤ {:.0}% RMS noise (each shape's weighed half by its texels, \
         half by the first view's image energy on it); spp per shape where noise is high, \
         counts most and paths are cheap (Lagrange)",
        100.0 * VISIBLE_NOISE
    )];
    for t in tried {
        let verdict = if t.floor_seconds > seconds {
            format!("its 1-spp plan alone takes {:.0} s", t.floor_seconds)
        } else {
            format!(
                "{:.2}% RMS in {:.0} s",
                100.0 * t.noise,
                t.prediction.seconds
            )
        };
        let mark = if t.presets == chosen {
            "chosen"
        } else {
            "tried"
        };
        lines.push(format!("  {mark} {}: {verdict}", t.presets));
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

/// `plan` with its spp per shape allocated to `seconds` (module docs, step 1), and the
/// predicted seconds of its 1-spp plan (the least it can cost).
fn allocate(plan: BakePlan, seconds: f64, pilot: &Pilot) -> Result<(BakePlan, f64)> {
    let unit = with_spp(plan.clone(), |_| 1);
    let at_one = predict(&unit, pilot)?;
    let weights = noise_weights(&at_one, pilot);
    let terms: Vec<(f64, f64)> = (at_one.shapes.iter().zip(&weights))
        .map(|(s, w)| (w * s.error.rms.powi(2), s.seconds))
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
    for ((shape, p), w) in plan.shapes.iter_mut().zip(&at_one.shapes).zip(&weights) {
        shape.reasons.push(format!(
            "budget: spp {} (at 1 spp: {:.2}% RMS noise, {:.2} s; weight {:.1}% of the noise)",
            shape.settings.sampling.spp,
            100.0 * p.error.rms,
            p.seconds,
            100.0 * w
        ));
    }
    Ok((plan, at_one.seconds))
}

/// How much each shape's noise counts (summing to 1): half its share of the covered texels,
/// half its share of the first view's image energy (`ShapePilot::view_share`); texels alone
/// when the first view sees nothing lit.
pub fn noise_weights(prediction: &Prediction, pilot: &Pilot) -> Vec<f64> {
    let texels: f64 = prediction.shapes.iter().map(|s| s.texels).sum();
    let view: Vec<f64> = (prediction.shapes.iter())
        .map(|s| pilot.shape(&s.name).map_or(0.0, |p| p.view_share))
        .collect();
    let seen: f64 = view.iter().sum();
    (prediction.shapes.iter().zip(&view))
        .map(|(s, v)| {
            let t = if texels > 0.0 { s.texels / texels } else { 0.0 };
            if seen > 0.0 {
                0.5 * t + 0.5 * v / seen
            } else {
                t
            }
        })
        .collect()
}

/// The RMS of the shapes' noise under `weights`.
pub fn weighted_noise(prediction: &Prediction, weights: &[f64]) -> f64 {
    let total: f64 = weights.iter().sum();
    let square: f64 = (prediction.shapes.iter().zip(weights))
        .map(|(s, w)| w * s.error.rms.powi(2))
        .sum();
    if total > 0.0 {
        (square / total).sqrt()
    } else {
        0.0
    }
}

/// The spp per shape that minimises Σ wᵢeᵢ²/sppᵢ under Σ cᵢ·sppᵢ = `seconds` and sppᵢ ≥ 1,
/// given per shape (wᵢeᵢ², cᵢ) at 1 spp: sppᵢ = B'·√(wᵢeᵢ²/cᵢ) / Σₖ √(wₖeₖ²cₖ) over the shapes
/// not held at 1, B' the budget they leave (a shape whose share would fall below 1 spp is held
/// at 1 and the rest shared again, until none falls below). A shape that costs nothing or has
/// no noise gets 1.
pub fn lagrange_spp(terms: &[(f64, f64)], seconds: f64) -> Vec<f64> {
    let mut held: Vec<bool> = terms.iter().map(|&(we, c)| we <= 0.0 || c <= 0.0).collect();
    loop {
        let fixed: f64 = (terms.iter().zip(&held))
            .filter(|(_, &h)| h)
            .map(|(t, _)| t.1.max(0.0))
            .sum();
        let left = (seconds - fixed).max(0.0);
        let denominator: f64 = (terms.iter().zip(&held))
            .filter(|(_, &h)| !h)
            .map(|((we, c), _)| (we * c).sqrt())
            .sum();
        let spp: Vec<f64> = (terms.iter().zip(&held))
            .map(|(&(we, c), &h)| {
                if h || denominator <= 0.0 {
                    1.0
                } else {
                    left * (we / c).sqrt() / denominator
                }
            })
            .collect();
        let mut changed = false;
        for (h, &n) in held.iter_mut().zip(&spp) {
            if !*h && n < 1.0 {
                *h = true;
                changed = true;
            }
        }
        if !changed {
            return spp.into_iter().map(|n| n.max(1.0)).collect();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_allocation_spends_the_budget_where_it_lowers_the_error_most() {
        // Shape 0 noisy and cheap, shape 1 quiet and dear, shape 2 noiseless (held at 1).
        let terms = [(4.0, 0.5), (1.0, 2.0), (0.0, 1.0)];
        let spp = lagrange_spp(&terms, 100.0);
        let cost = |spp: &[f64]| terms.iter().zip(spp).map(|(t, n)| t.1 * n).sum::<f64>();
        let error = |spp: &[f64]| terms.iter().zip(spp).map(|(t, n)| t.0 / n).sum::<f64>();
        assert!((cost(&spp) - 100.0).abs() < 1e-9, "{spp:?}");
        assert!(spp[0] > spp[1], "{spp:?}");
        assert_eq!(spp[2], 1.0);
        // Moving a little budget from one shape to the other only raises the error.
        for shift in [-1.0, 1.0] {
            let moved = [
                spp[0] + shift / terms[0].1,
                spp[1] - shift / terms[1].1,
                1.0,
            ];
            assert!((cost(&moved) - 100.0).abs() < 1e-9);
            assert!(error(&moved) > error(&spp), "{moved:?} vs {spp:?}");
        }
        // A dear shape whose share would fall below 1 spp is held at 1 and paid first.
        // (Unheld, its share would be 55·√(1/50)/(1 + √50) ≈ 0.96.)
        let tight = lagrange_spp(&[(1.0, 1.0), (1.0, 50.0)], 55.0);
        assert_eq!(tight[1], 1.0);
        assert!((tight[0] - 5.0).abs() < 1e-9, "{tight:?}");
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
    fn candidates_run_from_the_finest_presets_down_to_draft_glossy_first() {
        use Quality::{Draft as D, Final as F, Preview as P};
        let pairs: Vec<(Quality, Quality)> = (candidates(F).iter())
            .map(|p| (p.glossy, p.diffuse))
            .collect();
        assert_eq!(pairs, [(F, F), (P, F), (P, P), (D, F), (D, P), (D, D)]);
        let draft = Presets {
            diffuse: D,
            glossy: D,
        };
        assert_eq!(candidates(D), [draft]);
        assert_eq!(candidates(Quality::Paper).len(), 6);
    }
}
