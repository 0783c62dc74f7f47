//! The plan of a budget, remembered (`slfvk run --budget`, the viewer's default).
//!
//! A budget's plan depends on the pilot's timing ([`crate::bake::budget`]), which differs a
//! little on every run: planned afresh each time, the spp it chooses would drift by a sample
//! now and then, the plan's settings hash with it, and a second `slfvk run` would miss the
//! `.slf` the first one built and bake again. So the first run remembers its choice in the
//! cache, `<scene>-<scene hash>-budget-<seconds>s-<preset>-<seed>.plan.json` (the presets of
//! the diffuse and the glossy shapes and the spp per shape), and later runs with the same scene, budget, finest preset and seed rebuild
//! the same plan from it without a pilot. The file is this machine's answer: delete it (or
//! the cache) to plan again, e.g. on a faster machine. A damaged file or one whose shapes are
//! not the scene's is planned afresh and rewritten.
#![forbid(unsafe_code)]

use super::cache::scene_stem;
use crate::bake::budget::{budget_compression, mixed_plan, plan_for_budget, Presets};
use crate::bake::pilot::run_pilot;
use crate::bake::plan::{plan, BakePlan, Quality};
use crate::files::write_bytes_atomically;
use crate::scene::Scene;
use crate::slf::settings::SettingsOverrides;
use anyhow::{Context, Result};
use serde_json::{json, Value};
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// The most spp a remembered plan may give a shape (the budget's own cap).
const MAX_REMEMBERED_SPP: u32 = 1 << 16;

/// A budget's plan and where it came from.
#[derive(Clone, Debug)]
pub struct BudgetedPlan {
    pub plan: BakePlan,
    /// What the budget said (the presets tried and why), or that the plan was remembered.
    pub lines: Vec<String>,
}

/// The plan of `scene` for a bake of `seconds` (presets from `finest` down to draft), from
/// the remembered choice in `cache` when there is one, else by a pilot (then remembered).
pub fn budgeted_plan(
    scene: &Scene,
    scene_path: Option<&Path>,
    seconds: f64,
    finest: Quality,
    seed: u64,
    cache: &Path,
    cancel: &AtomicBool,
) -> Result<BudgetedPlan> {
    let plan_at = |quality: Quality| plan(scene, quality, &SettingsOverrides::default(), seed);
    let file = cache.join(format!(
        "{}-{:016x}-budget-{seconds:.0}s-{}-{seed}.plan.json",
        scene_stem(scene_path),
        scene.content_hash(),
        finest.name()
    ));
    if let Some(plan) = remembered(&file, &plan_at) {
        return Ok(BudgetedPlan {
            plan,
            lines: vec![format!(
                "budget {seconds:.0} s: the plan remembered in {}",
                file.display()
            )],
        });
    }
    let pilot = run_pilot(scene, &plan_at(Quality::Draft)?, cancel)?;
    let left = (seconds - pilot.seconds).max(1.0);
    let choice = plan_for_budget(left, finest, plan_at, &pilot)?;
    std::fs::create_dir_all(cache).with_context(|| format!("creating {}", cache.display()))?;
    remember(&file, choice.presets, &choice.plan)?;
    let mut lines = choice.lines;
    lines.push(format!(
        "predicted bake {:.1} s, RMS noise {:.2}% (weighed by texels and the first view) \
         (remembered in {})",
        choice.prediction.seconds,
        100.0 * choice.noise,
        file.display()
    ));
    Ok(BudgetedPlan {
        plan: choice.plan,
        lines,
    })
}

/// Writes the presets and spp per shape of `plan` to `file`.
fn remember(file: &Path, presets: Presets, plan: &BakePlan) -> Result<()> {
    let spp: serde_json::Map<String, Value> = (plan.shapes.iter())
        .map(|s| (s.name.clone(), json!(s.settings.sampling.spp)))
        .collect();
    let text = json!({"diffuse": presets.diffuse.name(), "glossy": presets.glossy.name(),
                      "spp": spp})
    .to_string();
    write_bytes_atomically(file, text.as_bytes())
}

/// The preset named `name` (as `--quality` spells it).
fn preset(name: Option<&str>) -> Option<Quality> {
    clap::ValueEnum::from_str(name?, false).ok()
}

/// The plan remembered in `file`, when it is readable and names exactly the plan's shapes.
fn remembered(file: &Path, plan_at: &dyn Fn(Quality) -> Result<BakePlan>) -> Option<BakePlan> {
    let value: Value = serde_json::from_str(&std::fs::read_to_string(file).ok()?).ok()?;
    let presets = Presets {
        diffuse: preset(value["diffuse"].as_str())?,
        glossy: preset(value["glossy"].as_str())?,
    };
    let spp = value["spp"].as_object()?;
    let mut plan = mixed_plan(presets, plan_at).ok()?;
    if spp.len() != plan.shapes.len() {
        return None;
    }
    for shape in &mut plan.shapes {
        let n = u32::try_from(spp.get(&shape.name)?.as_u64()?).ok()?;
        if n == 0 || n > MAX_REMEMBERED_SPP {
            return None;
        }
        shape.settings.sampling.spp = n;
        shape.reasons.push(format!("budget: spp {n} (remembered)"));
    }
    budget_compression(&mut plan);
    Some(plan)
}
