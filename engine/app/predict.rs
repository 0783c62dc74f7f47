//! `slfvk bench predict`: the plans' predictions against what their bakes achieve, on several
//! scenes and three ways of sampling (the preset's fixed spp, a budget, an error target).

use super::args::{EnvArgs, PlanArgs};
use super::planned::{planned, TargetArgs};
use crate::bake::plan::{CausticsChoice, Quality};
use crate::bench::predict::{check_case, csv_rows, table, Case, CaseResult, CSV_HEADER};
use crate::files::write_bytes_atomically;
use crate::pipeline::DEFAULT_SEED;
use crate::slf::settings::SettingsOverrides;
use anyhow::{bail, Context, Result};
use clap::Args;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

/// `slfvk bench predict` arguments.
#[derive(Args, Clone, Debug)]
pub struct PredictArgs {
    /// glTF 2.0 scenes; `builtin` is the built-in scene (the only one when none is given).
    pub scenes: Vec<String>,
    #[command(flatten)]
    pub env: EnvArgs,
    /// Output folder (created): the bakes, results.csv and report.md.
    #[arg(long)]
    pub out: PathBuf,
    /// The preset of the `fixed` and `adaptive` cases, and the finest a budget may choose.
    #[arg(long, value_enum, default_value = "draft")]
    pub quality: Quality,
    /// The `budget` case's time.
    #[arg(long, default_value = "20s", value_name = "TIME")]
    pub budget: String,
    /// The `adaptive` case's target error per cell.
    #[arg(long, default_value = "4", value_name = "PCT")]
    pub target_error: String,
    /// Cases to run, comma-separated: fixed, budget, adaptive.
    #[arg(long, value_delimiter = ',', default_value = "fixed,budget,adaptive")]
    pub cases: Vec<String>,
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
}

/// `slfvk bench predict`: plans, pilots, bakes and checks every case, then writes the CSV and
/// the report and prints the table.
pub fn bench_predict_command(args: &PredictArgs, cancel: &AtomicBool) -> Result<String> {
    for case in &args.cases {
        if !["fixed", "budget", "adaptive"].contains(&case.as_str()) {
            bail!("--cases {case:?}: expected fixed, budget or adaptive");
        }
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let scenes = if args.scenes.is_empty() {
        vec!["builtin".to_string()]
    } else {
        args.scenes.clone()
    };
    let mut results: Vec<CaseResult> = Vec::new();
    for (i, name) in scenes.iter().enumerate() {
        results.extend(check_scene(args, i, name, cancel)?);
    }
    let mut csv = format!("{CSV_HEADER}\n");
    results
        .iter()
        .flat_map(csv_rows)
        .for_each(|row| csv += &format!("{row}\n"));
    write_bytes_atomically(&args.out.join("results.csv"), csv.as_bytes())?;
    let report = format!(
        "Predicted against achieved (`slfvk bench predict`, quality {}, budget {}, target \
         {}%):\n\n{}",
        args.quality.name(),
        args.budget,
        args.target_error.trim_end_matches('%'),
        table(&results)
    );
    write_bytes_atomically(&args.out.join("report.md"), report.as_bytes())?;
    Ok(format!(
        "{report}\nwrote {}/results.csv and report.md\n",
        args.out.display()
    ))
}

/// Every case of the scene argument `name` (the `index`th).
fn check_scene(
    args: &PredictArgs,
    index: usize,
    name: &str,
    cancel: &AtomicBool,
) -> Result<Vec<CaseResult>> {
    let plan_args = PlanArgs {
        scene: (name != "builtin").then(|| PathBuf::from(name)),
        env: args.env.clone(),
        quality: args.quality,
        overrides: SettingsOverrides::default(),
        seed: args.seed,
        caustics: CausticsChoice::Auto,
    };
    let scene = plan_args.load()?;
    let label = scene_label(name);
    let mut results = Vec::new();
    for case in &args.cases {
        let target = TargetArgs {
            target_error: (case == "adaptive").then(|| args.target_error.clone()),
            budget: (case == "budget").then(|| args.budget.clone()),
        };
        let planned = planned(&scene, &plan_args, &target, cancel)?;
        let check = Case {
            scene_label: label.clone(),
            label: case.clone(),
            scene: &scene,
            plan: &planned.plan,
            prediction: &planned.prediction,
            budget: planned.budget,
            output: args.out.join(format!("{index}-{label}-{case}.slfraw")),
        };
        let result = check_case(&check, cancel)?;
        let row = table(std::slice::from_ref(&result));
        eprintln!("{}", row.lines().last().unwrap_or(""));
        results.push(result);
    }
    Ok(results)
}

/// A short label for a scene argument: its file stem, `builtin` for the built-in scene.
fn scene_label(name: &str) -> String {
    if name == "builtin" {
        return name.to_string();
    }
    PathBuf::from(name)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| name.to_string())
}
