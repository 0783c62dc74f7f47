//! `slfvk plan`, `bake`, `merge`, `probe` and `export-scene`.

use super::args::{EnvArgs, PlanArgs};
use super::planned::{planned, Planned, TargetArgs};
use crate::bake::plan::BakePlan;
use crate::bake::record::{record_path, write_record, BakeRecord};
use crate::bake::run::{bake, raw_header, BakeOptions, BakeReport};
use crate::bake::shard::Shard;
use crate::pipeline::probe::{probe, ProbeSource};
use crate::pipeline::DEFAULT_SEED;
use crate::scene;
use crate::slf::merge::merge;
use crate::trace::probe::{read_probe_csv, write_probe_csv};
use anyhow::{bail, Context, Result};
use clap::Args;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// `slfvk plan` arguments.
#[derive(Args, Clone, Debug)]
pub struct PlanCommandArgs {
    #[command(flatten)]
    pub plan: PlanArgs,
    #[command(flatten)]
    pub target: TargetArgs,
}

/// `slfvk plan`: the plan and why, and what its pilot predicts.
pub fn plan_command(args: &PlanCommandArgs, cancel: &AtomicBool) -> Result<String> {
    let scene = args.plan.load()?;
    let planned = planned(&scene, &args.plan, &args.target, cancel)?;
    Ok(format!(
        "scene {:?}: {} shapes\n{}",
        scene.name,
        scene.shapes.len(),
        planned.describe()
    ))
}

/// `slfvk bake` arguments.
#[derive(Args, Clone, Debug)]
pub struct BakeArgs {
    #[command(flatten)]
    pub plan: PlanArgs,
    /// Output `.slfraw` file (a partial bake beside it is resumed).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Start over instead of resuming a partial bake.
    #[arg(long)]
    pub fresh: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Bake only shard I of N (I counts from 0) into a shard file; join the N shard files
    /// with `slfvk merge`. Every shard must get the same scene and flags.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    #[command(flatten)]
    pub target: TargetArgs,
}

/// `slfvk bake`: plans, then bakes with progress; Ctrl-C stops after the current tile and
/// keeps what is done for the next run to resume.
pub fn bake_command(args: &BakeArgs, cancel: Arc<AtomicBool>) -> Result<String> {
    let shard = args.shard.as_deref().map(str::parse::<Shard>).transpose()?;
    if shard.is_some() && args.target.budget.is_some() {
        bail!("--budget with --shard: each shard's pilot would time its own machine and plan differently; plan once with `slfvk plan --budget`, then pass its settings to every shard");
    }
    let scene = args.plan.load()?;
    let planned = with_threads(args.threads, || {
        planned(&scene, &args.plan, &args.target, &cancel)
    })??;
    let plan = &planned.plan;
    let options = BakeOptions {
        output: args.output.clone(),
        fresh: args.fresh,
        progress: true,
        shard,
    };
    let report = with_threads(args.threads, || bake(&scene, plan, &options, &cancel))??;
    let mut out: String = planned.lines.iter().map(|l| format!("{l}\n")).collect();
    out += &bake_lines(plan, &report);
    out += &predicted_line(&planned, &report);
    if report.cancelled || cancel.load(Ordering::SeqCst) {
        bail!("{out}interrupted: the finished rows are kept; run the same command to resume");
    }
    match shard {
        Some(shard) => out.push_str(&format!(
            "wrote shard {shard} to {} (join all {} with `slfvk merge`)\n",
            args.output.display(),
            shard.count
        )),
        None => {
            let mut record = BakeRecord::new(&raw_header(&scene, plan), &planned.prediction);
            record.budget_seconds = planned.budget;
            record.pilot_seconds = planned.pilot.seconds;
            record.pilot_paths = planned.pilot.paths();
            record.achieved_seconds = report.elapsed.as_secs_f64();
            record.achieved_paths = report.paths;
            record.rows_resumed = report.rows_resumed;
            write_record(&args.output, &record)?;
            out.push_str(&format!(
                "wrote {} (and its record {})\n",
                args.output.display(),
                record_path(&args.output).display()
            ));
        }
    }
    Ok(out)
}

/// The prediction beside what the bake did: time, paths, and for an adaptive bake the error.
fn predicted_line(planned: &Planned, report: &BakeReport) -> String {
    let p = &planned.prediction;
    let seconds = report.elapsed.as_secs_f64();
    let mut out = format!(
        "predicted {:.1} s, {:.3} M paths (pilot {:.2} s); achieved {seconds:.1} s ({:.2}× the \
         prediction), {:.3} M paths\n",
        p.seconds,
        p.paths * 1e-6,
        planned.pilot.seconds,
        seconds / p.seconds.max(1e-9),
        report.paths as f64 * 1e-6
    );
    if let Some(summary) = &report.adaptive {
        out += &format!(
            "error per cell: predicted median {:.2}%, 95th percentile {:.2}%; estimated by the \
             bake median {:.2}%, 95th percentile {:.2}%\n",
            100.0 * p.cell_error.median,
            100.0 * p.cell_error.p95,
            100.0 * summary.error_quantile(0.5),
            100.0 * summary.error_quantile(0.95)
        );
    } else {
        out += &format!(
            "error per cell: predicted median {:.2}%, 95th percentile {:.2}% (a fixed-spp bake \
             cannot estimate its own; `slfvk bench predict` measures it)\n",
            100.0 * p.cell_error.median,
            100.0 * p.cell_error.p95
        );
    }
    out
}

/// A bake's warnings, its seconds per shape and its throughput, one line each.
fn bake_lines(plan: &BakePlan, report: &BakeReport) -> String {
    let mut out = String::new();
    for (name, why) in &plan.excluded {
        out.push_str(&format!("warning: shape {name} is not baked: {why}\n"));
    }
    for w in &report.warnings {
        out.push_str(&format!("warning: {w}\n"));
    }
    for (name, seconds) in &report.shape_seconds {
        out.push_str(&format!("{name:<32} {seconds:>9.2} s\n"));
    }
    let rate = report.paths as f64 / report.elapsed.as_secs_f64().max(1e-9);
    out.push_str(&format!(
        "{} rows baked ({} resumed), {} paths in {:.2} s: {:.3} M paths/s\n",
        report.rows_computed,
        report.rows_resumed,
        report.paths,
        report.elapsed.as_secs_f64(),
        rate * 1e-6
    ));
    if let Some(summary) = &report.adaptive {
        out.push_str(&summary.line("a batch: at least 32 paths, whole estimates of the spp"));
        out.push('\n');
    }
    out
}

/// `slfvk merge` arguments.
#[derive(Args, Clone, Debug)]
pub struct MergeArgs {
    /// The shard files (`slfvk bake --shard I/N -o …`), all N of them, in any order.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// The whole `.slfraw` bake to write.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// `slfvk merge`: joins shard files into the bake one machine would have written.
pub fn merge_command(args: &MergeArgs, cancel: &AtomicBool) -> Result<String> {
    let report = merge(&args.parts, &args.output, cancel)?;
    Ok(format!(
        "merged {} shards: {} rows, {:.1} MiB into {}\n",
        report.shards,
        report.rows,
        report.bytes as f64 / f64::from(1 << 20),
        args.output.display()
    ))
}

/// `slfvk probe` arguments.
#[derive(Args, Clone, Debug)]
pub struct ProbeArgs {
    /// glTF 2.0 scene; the built-in scene when absent.
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub env: EnvArgs,
    /// CSV with header x,y,z,dx,dy,dz: surface points and outgoing directions.
    #[arg(long)]
    pub rays: PathBuf,
    /// Answer by path tracing (the ground truth).
    #[arg(long, conflicts_with_all = ["slf", "slfraw"])]
    pub reference: bool,
    /// Answer from a compressed `.slf` (reconstruction with interpolation).
    #[arg(long, conflicts_with = "slfraw")]
    pub slf: Option<PathBuf>,
    /// Answer from a raw bake `.slfraw` (interpolation of the uncompressed data).
    #[arg(long)]
    pub slfraw: Option<PathBuf>,
    /// Paths per probe.
    #[arg(long, default_value_t = 1024)]
    pub spp: u32,
    /// Output CSV (the input columns plus r,g,b).
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
}

/// `slfvk probe`: radiance at given points and directions, path-traced (`--reference`) or
/// looked up in a `.slf`/`.slfraw` file of the same scene.
pub fn probe_command(args: &ProbeArgs) -> Result<String> {
    if args.spp == 0 {
        bail!("--spp 0: at least one path per probe");
    }
    let scene = args.env.load(args.scene.as_deref())?;
    let rays = read_probe_csv(&args.rays)?;
    let source = match (&args.slf, &args.slfraw, args.reference) {
        (Some(path), _, _) => ProbeSource::Compressed(path),
        (_, Some(path), _) => ProbeSource::Raw(path),
        (None, None, true) => ProbeSource::Reference {
            spp: args.spp,
            seed: args.seed,
        },
        (None, None, false) => bail!("probe needs one of --reference, --slf FILE, --slfraw FILE"),
    };
    let radiance = probe(&scene, &rays, source)?;
    write_probe_csv(&args.output, &rays, &radiance)?;
    let how = match source {
        ProbeSource::Compressed(path) | ProbeSource::Raw(path) => {
            format!("from {}", path.display())
        }
        ProbeSource::Reference { spp, .. } => format!("{spp} paths each"),
    };
    let mut out = String::new();
    writeln!(
        out,
        "{} probes, {how} → {}",
        rays.len(),
        args.output.display()
    )?;
    Ok(out)
}

/// `slfvk export-scene` arguments.
#[derive(Args, Clone, Debug)]
pub struct ExportArgs {
    /// Scene to export; the built-in scene when absent.
    pub scene: Option<PathBuf>,
    /// Output .gltf or .glb.
    #[arg(short, long)]
    pub output: PathBuf,
}

/// `slfvk export-scene`: writes the (built-in) scene as glTF 2.0. glTF has no environment, so
/// none is loaded (and an unlit scene gets no notice about one).
pub fn export_command(args: &ExportArgs) -> Result<String> {
    let scene = match args.scene.as_deref() {
        Some(path) => scene::import::load(path)?,
        None => scene::builtin::builtin_scene(),
    };
    scene::export::export(&scene, &args.output)?;
    Ok(format!(
        "{} shapes → {}\n",
        scene.shapes.len(),
        args.output.display()
    ))
}

/// The report of a command that may stop early on Ctrl-C: as it is when it ran to the end,
/// else an error that still shows it, so the exit code says "interrupted" (130).
pub fn unless_interrupted(report: String, interrupted: bool) -> Result<String> {
    if interrupted {
        bail!("{report}interrupted (Ctrl-C): the outputs above cover the part that ran");
    }
    Ok(report)
}

/// Runs `f` on a rayon pool of `threads` (all cores when `None`).
fn with_threads<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T> {
    match threads {
        None => Ok(f()),
        Some(0) => bail!("--threads 0: at least one thread"),
        Some(n) => Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .context("creating the worker threads")?
            .install(f)),
    }
}
