//! One function per subcommand.

use crate::bake::plan::{plan, BakePlan, Quality};
use crate::bake::run::{bake, BakeOptions};
use crate::bake::shard::Shard;
use crate::scene::{self, Scene};
use crate::slf::merge::merge;
use crate::slf::settings::SettingsOverrides;
use crate::trace::integrator::{Integrator, PathParams};
use crate::trace::probe::{locate, probe_reference, read_probe_csv, write_probe_csv};
use crate::trace::tracer::Tracer;
use anyhow::{bail, Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The seed of every random number unless `--seed` says otherwise.
pub const DEFAULT_SEED: u64 = 0x5EED_51F0;

/// Loads `path`, or the built-in scene when `None`.
pub fn load_scene(path: Option<&Path>) -> Result<Scene> {
    match path {
        Some(p) => scene::import::load(p),
        None => Ok(scene::builtin::builtin_scene()),
    }
}

/// Options every planned command shares.
#[derive(Args, Clone, Debug)]
pub struct PlanArgs {
    /// glTF 2.0 scene (.gltf or .glb); the built-in scene when absent.
    pub scene: Option<PathBuf>,
    /// Quality preset: draft | preview | final | paper (paper = the seed's Table 3.1).
    #[arg(long, default_value = "preview")]
    pub quality: String,
    /// `--spp`, `--x` … `--clusters`: settings for every shape, over the planner's and
    /// `extras.slf`'s.
    #[command(flatten)]
    pub overrides: SettingsOverrides,
    /// Seed of every random number.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
}

impl PlanArgs {
    fn plan(&self, scene: &Scene) -> Result<BakePlan> {
        plan(
            scene,
            Quality::parse(&self.quality)?,
            &self.overrides,
            self.seed,
        )
    }
}

/// `slfvk plan`: the plan and why.
pub fn plan_command(args: &PlanArgs) -> Result<String> {
    let scene = load_scene(args.scene.as_deref())?;
    let plan = args.plan(&scene)?;
    Ok(format!(
        "scene {:?}: {} shapes\n{plan}",
        scene.name,
        scene.shapes.len()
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
}

/// `slfvk bake`: plans, then bakes with progress; Ctrl-C stops after the current tile and
/// keeps what is done for the next run to resume.
pub fn bake_command(args: &BakeArgs, cancel: Arc<AtomicBool>) -> Result<String> {
    let shard = args.shard.as_deref().map(str::parse::<Shard>).transpose()?;
    let scene = load_scene(args.plan.scene.as_deref())?;
    let plan = args.plan.plan(&scene)?;
    let options = BakeOptions {
        output: args.output.clone(),
        fresh: args.fresh,
        progress: true,
        shard,
    };
    let report = with_threads(args.threads, || bake(&scene, &plan, &options, &cancel))??;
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
    if report.cancelled || cancel.load(Ordering::SeqCst) {
        bail!("{out}interrupted: the finished rows are kept; run the same command to resume");
    }
    match shard {
        Some(shard) => out.push_str(&format!(
            "wrote shard {shard} to {} (join all {} with `slfvk merge`)\n",
            args.output.display(),
            shard.count
        )),
        None => out.push_str(&format!("wrote {}\n", args.output.display())),
    }
    Ok(out)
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
    let scene = load_scene(args.scene.as_deref())?;
    let rays = read_probe_csv(&args.rays)?;
    let tracer = Tracer::new(&scene);
    let hits = locate(&tracer, &rays)?;
    let (radiance, how) = match (&args.slf, &args.slfraw, args.reference) {
        (Some(path), _, _) => (
            super::compress::probe_file(&scene, path, true, &rays, &hits)?,
            format!("from {}", path.display()),
        ),
        (_, Some(path), _) => (
            super::compress::probe_file(&scene, path, false, &rays, &hits)?,
            format!("from {}", path.display()),
        ),
        (None, None, true) => {
            let integrator = Integrator::new(tracer, PathParams::default());
            if integrator.lights.is_empty() {
                bail!(
                    "scene {:?} has no light: every probe would be black",
                    scene.name
                );
            }
            (
                probe_reference(&integrator, &rays, &hits, args.spp, args.seed),
                format!("{} paths each", args.spp),
            )
        }
        (None, None, false) => bail!("probe needs one of --reference, --slf FILE, --slfraw FILE"),
    };
    write_probe_csv(&args.output, &rays, &radiance)?;
    Ok(format!(
        "{} probes, {how} → {}\n",
        rays.len(),
        args.output.display()
    ))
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

/// `slfvk export-scene`: writes the (built-in) scene as glTF 2.0.
pub fn export_command(args: &ExportArgs) -> Result<String> {
    let scene = load_scene(args.scene.as_deref())?;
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

/// `slfvk bench rays` arguments.
#[derive(Args, Clone, Debug)]
pub struct RaysArgs {
    /// Triangles of the procedural scene.
    #[arg(long, default_value_t = crate::bench::rays::RaysBenchParams::default().triangles_target)]
    pub triangles: usize,
    /// Incoherent rays per measurement.
    #[arg(long, default_value_t = crate::bench::rays::RaysBenchParams::default().rays)]
    pub rays: usize,
    /// Threads of the multi-threaded measurement (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// The most triangles or rays `bench rays` builds (each costs tens of bytes up front).
const MAX_BENCH_RAYS_ITEMS: usize = 1 << 26;

/// `slfvk bench rays`: BVH build time and Mrays/s for incoherent rays.
pub fn bench_rays_command(args: &RaysArgs) -> Result<String> {
    for (flag, value) in [("--triangles", args.triangles), ("--rays", args.rays)] {
        if !(1..=MAX_BENCH_RAYS_ITEMS).contains(&value) {
            bail!("{flag} {value}: must be between 1 and {MAX_BENCH_RAYS_ITEMS}");
        }
    }
    if args.threads == Some(0) {
        bail!("--threads 0: at least one thread");
    }
    let params = crate::bench::rays::RaysBenchParams {
        triangles_target: args.triangles,
        rays: args.rays,
        threads: args.threads,
    };
    Ok(format!(
        "{}\n",
        crate::bench::rays::rays_benchmark(&params)?
    ))
}

/// `slfvk bench paths` arguments.
#[derive(Args, Clone, Debug)]
pub struct PathsArgs {
    #[command(flatten)]
    pub plan: PlanArgs,
    /// Wall-clock seconds of baking per shape.
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
}

/// `slfvk bench paths`: paths per second per shape at the plan's settings, and the bake time
/// they imply.
pub fn bench_paths_command(args: &PathsArgs) -> Result<String> {
    if !(args.seconds > 0.0 && args.seconds.is_finite()) {
        bail!("--seconds {}: must be a positive number", args.seconds);
    }
    let scene = load_scene(args.plan.scene.as_deref())?;
    let plan = args.plan.plan(&scene)?;
    let budget = std::time::Duration::from_secs_f64(args.seconds);
    Ok(format!(
        "{}",
        crate::bench::paths::paths_benchmark(&scene, &plan, budget)?
    ))
}

/// `slfvk bench cpca` arguments.
#[derive(Args, Clone, Debug)]
pub struct CpcaBenchArgs {
    /// Points m of the synthetic glossy matrix (default: the seed's sphere, 65536).
    #[arg(long)]
    pub rows: Option<usize>,
    /// Directions n (default 2048).
    #[arg(long)]
    pub columns: Option<usize>,
    /// PCA terms k (default 8).
    #[arg(long)]
    pub terms: Option<usize>,
    /// Clusters η (default 256).
    #[arg(long)]
    pub clusters: Option<usize>,
}

/// `slfvk bench cpca`: the CPU compression stages on a synthetic glossy SLF matrix.
pub fn bench_cpca_command(args: &CpcaBenchArgs) -> Result<String> {
    let mut params = crate::bench::cpca::CpcaBenchParams::default();
    params.rows = args.rows.unwrap_or(params.rows);
    params.columns = args.columns.unwrap_or(params.columns);
    params.cpca.terms = args.terms.unwrap_or(params.cpca.terms);
    params.cpca.clusters = args.clusters.unwrap_or(params.cpca.clusters);
    let flags = [
        ("--rows", params.rows),
        ("--columns", params.columns),
        ("--terms", params.cpca.terms),
        ("--clusters", params.cpca.clusters),
    ];
    for (flag, value) in flags {
        if value == 0 || value > u32::MAX as usize {
            bail!("{flag} {value}: must be between 1 and {}", u32::MAX);
        }
    }
    let bytes = (params.rows as u64)
        .saturating_mul(params.columns as u64)
        .saturating_mul(12);
    if bytes > crate::bake::plan::MAX_MATRIX_BYTES {
        bail!(
            "--rows {} × --columns {}: the RGB f32 matrix would need {bytes} bytes, more than \
             {} (bake::plan::MAX_MATRIX_BYTES)",
            params.rows,
            params.columns,
            crate::bake::plan::MAX_MATRIX_BYTES
        );
    }
    let fit = crate::bake::plan::fit_compression(
        "bench",
        params.rows as u64,
        params.columns as u64,
        params.cpca.terms as u32,
        params.cpca.clusters as u32,
    )?;
    params.cpca.terms = fit.compression.k as usize;
    params.cpca.clusters = fit.compression.clusters as usize;
    let warnings: String = fit
        .notes
        .iter()
        .map(|n| format!("warning: {n}\n"))
        .collect();
    Ok(format!(
        "{warnings}{}\n",
        crate::bench::cpca::cpca_benchmark(&params)?
    ))
}
