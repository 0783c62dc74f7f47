//! `slfvk bench …`: the arguments of every benchmark scenario and its command.
//!
//! All of them live here, beside the other commands' arguments, and none in `bench`: `app` is
//! the only module that parses a command line (clap), so `bench` stays a library whose
//! scenarios take a `*Params` value (usable from tests and hosts without clap), and
//! `bench paths` can share the planned commands' [`PlanArgs`]. Each command checks what only a
//! flag can get wrong (naming the flag), before any scene is loaded or anything baked, builds
//! the scenario's parameters and words its report. `bench fps --window` runs the viewer here,
//! since the viewer sits above the benchmarks.

use super::args::{EnvArgs, MsaaArgs, PlanArgs};
use super::commands::unless_interrupted;
use super::denoise::{DenoiseFlags, DenoiseSwitch};
use super::planned::{planned, TargetArgs};
use super::values::FrameTiming;
use crate::bake::plan::{fit_compression, Quality, MAX_MATRIX_BYTES};
use crate::bench::accuracy::reread::report_only;
use crate::bench::accuracy::sweep::{Setting, SWEEPS};
use crate::bench::accuracy::truth::TruthDesc;
use crate::bench::accuracy::{run_accuracy, AccuracyParams};
use crate::bench::chain::{chain_benchmark, ChainParams};
use crate::bench::cpca::{cpca_benchmark, CpcaBenchParams};
use crate::bench::cpca_gpu::gpu_cpca_benchmark;
use crate::bench::fps::{
    fps_of_slf, write_synthetic_slf, FpsParams, SyntheticMaps, DEFAULT_COPY_MIB, DEFAULT_IN_FLIGHT,
};
use crate::bench::highlight::{highlight_benchmark, FieldFiles, HighlightParams};
use crate::bench::paths::paths_benchmark;
use crate::bench::rays::{rays_benchmark, RaysBenchParams};
use crate::bench::rd::{rd_benchmark, report_only as rd_report_only, RdParams};
use crate::bench::stages::{stages_benchmark, StagesParams};
use crate::files::write_bytes_atomically;
use crate::gpu::Device;
use crate::pipeline::{choose_backend, Backend, BackendRequest, SlfKey, DEFAULT_SEED};
use crate::scene::Scene;
use crate::slf::compressed::{Precision, SlfReader};
use crate::viewer::{self, ViewerDesc, ViewerInput};
use anyhow::{bail, Context, Result};
use clap::builder::PossibleValuesParser;
use clap::Args;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// `slfvk bench rays` arguments.
#[derive(Args, Clone, Debug)]
pub struct RaysArgs {
    /// Triangles of the procedural scene.
    #[arg(long, default_value_t = RaysBenchParams::default().triangles_target)]
    pub triangles: usize,
    /// Incoherent rays per measurement.
    #[arg(long, default_value_t = RaysBenchParams::default().rays)]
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
    let params = RaysBenchParams {
        triangles_target: args.triangles,
        rays: args.rays,
        threads: args.threads,
    };
    Ok(format!("{}\n", rays_benchmark(&params)?))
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
    let scene = args.plan.load()?;
    let plan = args.plan.plan(&scene)?;
    let budget = std::time::Duration::from_secs_f64(args.seconds);
    Ok(format!("{}", paths_benchmark(&scene, &plan, budget)?))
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
    /// `cpu`: the CPU stages beside their anchors; `gpu`: the GPU backend's stages with their
    /// GPU times (on lavapipe they measure the CPU).
    #[arg(long, value_enum, default_value = "cpu")]
    pub backend: Backend,
}

/// `slfvk bench cpca`: the compression stages on a synthetic glossy SLF matrix, on the CPU
/// (beside their anchors) or the GPU backend (with GPU times).
pub fn bench_cpca_command(args: &CpcaBenchArgs) -> Result<String> {
    let mut params = CpcaBenchParams::default();
    params.rows = args.rows.unwrap_or(params.rows);
    params.columns = args.columns.unwrap_or(params.columns);
    params.cpca.terms = args.terms.unwrap_or(params.cpca.terms);
    params.cpca.clusters = args.clusters.unwrap_or(params.cpca.clusters);
    check_cpca_size(&params)?;
    let fit = fit_compression(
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
    let report = match args.backend {
        Backend::Cpu => cpca_benchmark(&params)?.to_string(),
        Backend::Gpu => {
            let device =
                Device::open_default().context("bench cpca --backend gpu needs a Vulkan device")?;
            gpu_cpca_benchmark(&params, &device)?.to_string()
        }
    };
    Ok(format!("{warnings}{report}\n"))
}

/// Refuses sizes no matrix can have, or one too large for memory, naming the flags.
fn check_cpca_size(params: &CpcaBenchParams) -> Result<()> {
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
    if bytes > MAX_MATRIX_BYTES {
        bail!(
            "--rows {} × --columns {}: the RGB f32 matrix would need {bytes} bytes, more than \
             {MAX_MATRIX_BYTES} (bake::plan::MAX_MATRIX_BYTES)",
            params.rows,
            params.columns,
        );
    }
    Ok(())
}

/// `slfvk bench fps` arguments.
#[derive(Args, Clone, Debug)]
pub struct FpsArgs {
    /// glTF 2.0 scene; the built-in scene when absent.
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub env: EnvArgs,
    /// The compressed light field of the scene.
    #[arg(long, required_unless_present = "synthetic")]
    pub slf: Option<PathBuf>,
    /// Time synthetic maps instead of a `.slf`: every shape of the scene gets maps of this
    /// size filled with noise (`paper`: the seed's X×Y 256², Z×W 64×32, k 8, η 256; `small`:
    /// 32², 16×8, k 8, η 16), written to a temporary `.slf` and removed after.
    #[arg(long, value_enum, conflicts_with = "slf")]
    pub synthetic: Option<SyntheticSize>,
    /// The synthetic maps' storage.
    #[arg(long, value_enum, default_value = "f16", requires = "synthetic")]
    pub precision: Precision,
    #[arg(long, default_value_t = 1920)]
    pub width: u32,
    #[arg(long, default_value_t = 1080)]
    pub height: u32,
    /// Measured frames per term count.
    #[arg(long, default_value_t = 60)]
    pub frames: u32,
    /// Unmeasured frames before them.
    #[arg(long, default_value_t = 5)]
    pub warmup: u32,
    /// Term counts, comma-separated.
    #[arg(long, default_value = "1,2,4,8", value_delimiter = ',')]
    pub terms: Vec<u32>,
    /// glTF camera index (default: the first camera, else one framing the scene).
    #[arg(long)]
    pub camera: Option<usize>,
    /// Also render the frames in a window (the viewer's swapchain, no vsync).
    #[arg(long)]
    pub window: bool,
    #[command(flatten)]
    pub msaa: MsaaArgs,
    /// Frames in flight of the throughput run (1–3; the viewer keeps 2).
    #[arg(long, default_value_t = DEFAULT_IN_FLIGHT,
          value_parser = clap::value_parser!(u32).range(1..=3))]
    pub in_flight: u32,
    /// MiB the device-bandwidth copy moves (0: skip the bandwidth figures).
    #[arg(long, default_value_t = DEFAULT_COPY_MIB)]
    pub copy_mib: u32,
    /// Write the figures as JSON to this file.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// A fresh directory for the synthetic maps, removed by the caller.
fn tempfile_dir() -> Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("slfvk-fps-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

/// The sizes of `bench fps --synthetic`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SyntheticSize {
    Paper,
    Small,
}

/// `slfvk bench fps`: the raster renderer's frame times offscreen (and in a window).
pub fn bench_fps_command(args: &FpsArgs) -> Result<String> {
    let params = FpsParams {
        width: args.width,
        height: args.height,
        frames: args.frames,
        warmup: args.warmup,
        terms: args.terms.clone(),
        msaa: args.msaa.msaa,
        in_flight: args.in_flight,
        copy_mib: args.copy_mib,
    };
    params.check()?;
    let scene = args.env.load(args.scene.as_deref())?;
    let synthetic = match args.synthetic {
        Some(size) => {
            let maps = match size {
                SyntheticSize::Paper => SyntheticMaps::PAPER,
                SyntheticSize::Small => SyntheticMaps::SMALL,
            };
            let dir = tempfile_dir()?;
            let path = dir.join(format!("synthetic-{}.slf", args.precision));
            write_synthetic_slf(&scene, &path, maps, args.precision)?;
            Some((dir, path, maps))
        }
        None => None,
    };
    let slf = match (&synthetic, &args.slf) {
        (Some((_, path, _)), _) => path.clone(),
        (None, Some(path)) => path.clone(),
        (None, None) => bail!("bench fps needs --slf FILE.slf or --synthetic paper|small"),
    };
    let measured = fps_of_slf(&scene, &slf, args.camera, &params).and_then(|mut report| {
        if args.window {
            report.window = Some(window_run(args, &scene, &slf)?);
        }
        Ok(report)
    });
    if let Some((dir, _, maps)) = &synthetic {
        std::fs::remove_dir_all(dir).ok();
        eprintln!(
            "synthetic {} maps: X×Y {}×{}, Z×W {}×{}, k {}, η {} for each of {} shapes",
            args.precision,
            maps.spatial[0],
            maps.spatial[1],
            maps.directions[0],
            maps.directions[1],
            maps.terms,
            maps.clusters,
            scene.shapes.len()
        );
    }
    let report = measured?;
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report.to_json())?;
        write_bytes_atomically(path, text.as_bytes())?;
    }
    Ok(report.to_string())
}

/// The viewer's window loop for `warmup + frames` frames without vsync, at the largest term
/// count; its report (frames, FPS), or why no window could be opened.
fn window_run(args: &FpsArgs, scene: &Scene, slf: &Path) -> Result<String> {
    if let Some(reason) = viewer::display_missing() {
        eprintln!("SKIP bench fps --window: {reason}; the offscreen figures stand alone");
        return Ok(format!("skipped: {reason}"));
    }
    let slf = SlfReader::open(slf)?;
    let max_terms = slf
        .shapes()
        .iter()
        .map(|(i, _)| i.settings.compression.k)
        .max()
        .unwrap_or(1);
    let stop = AtomicBool::new(false);
    let input = ViewerInput {
        scene,
        slf: slf.path(),
        raw: None,
        max_terms,
        stop: &stop,
    };
    let desc = ViewerDesc {
        width: args.width,
        height: args.height,
        frames: Some((args.warmup + args.frames) as usize),
        msaa: args.msaa.msaa,
        vsync: false,
        ..Default::default()
    };
    viewer::run(&input, &desc)
}

/// `slfvk bench accuracy` arguments.
#[derive(Args, Clone, Debug)]
pub struct AccuracyArgs {
    /// glTF 2.0 scene; the built-in scene when absent.
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub env: EnvArgs,
    /// Output folder (created).
    #[arg(long, required_unless_present = "report_only")]
    pub out: Option<PathBuf>,
    /// Measure nothing: write `report.md` and the plots of DIR again from its `results.csv`
    /// (and `report-context.txt`), so a committed table can be checked against its CSV.
    #[arg(long, value_name = "DIR", conflicts_with = "out")]
    pub report_only: Option<PathBuf>,
    /// Plan the study to fit this many minutes (estimated; the base point always runs).
    #[arg(long)]
    pub budget_minutes: Option<f64>,
    /// Reference image size (also the size of the grids' tiles).
    #[arg(long, default_value_t = 160)]
    pub width: u32,
    #[arg(long, default_value_t = 120)]
    pub height: u32,
    /// Paths per pixel and per probe of the ground truth.
    #[arg(long, default_value_t = 256)]
    pub spp: u32,
    /// Probes of the ground truth.
    #[arg(long, default_value_t = 1024)]
    pub probes: u32,
    /// What to run (comma-separated): the study's phases `ladder`, `adaptive`, `frame`
    /// and/or the one-at-a-time sweeps around the base; the three phases when absent.
    #[arg(long, value_delimiter = ',', value_parser = PossibleValuesParser::new(SWEEPS))]
    pub sweeps: Option<Vec<String>>,
    /// Compression backend: `auto` is Vulkan compute on a GPU and the CPU backend on a CPU
    /// device such as lavapipe (it prints which and why).
    #[arg(long, value_enum, default_value = "auto")]
    pub compress: BackendRequest,
    /// Frame timing.
    #[arg(long, value_enum, default_value = "auto")]
    pub frame: FrameTiming,
    /// Size of the timed frame.
    #[arg(long, default_value_t = 320)]
    pub frame_width: u32,
    #[arg(long, default_value_t = 240)]
    pub frame_height: u32,
    /// Base setting overrides (the rest is the draft plan).
    #[arg(long)]
    pub base_xy: Option<u32>,
    #[arg(long)]
    pub base_zw: Option<String>,
    #[arg(long)]
    pub base_spp: Option<u32>,
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Leave out the denoised twins of the ladder's rungs and the adaptive points.
    #[arg(long)]
    pub no_denoise: bool,
    /// Draw no progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `slfvk bench accuracy`: the sweep into `--out`, and its report; Ctrl-C keeps the points
/// done and exits as interrupted.
pub fn bench_accuracy_command(args: &AccuracyArgs, cancel: &AtomicBool) -> Result<String> {
    if let Some(dir) = &args.report_only {
        let md = report_only(dir)?;
        return Ok(format!(
            "wrote {}/report.md and the plots again from results.csv\n{md}",
            dir.display()
        ));
    }
    let Some(out) = &args.out else {
        bail!("bench accuracy needs --out DIR (or --report-only DIR)");
    };
    check_accuracy_args(args)?;
    let scene = args.env.load(args.scene.as_deref())?;
    let params = accuracy_params(args)?;
    let report = run_accuracy(&scene, &params, out, cancel)?;
    unless_interrupted(report.to_string(), report.cancelled)
}

/// Refuses a budget or a size no sweep can use.
fn check_accuracy_args(args: &AccuracyArgs) -> Result<()> {
    if let Some(minutes) = args.budget_minutes {
        if !(minutes > 0.0 && minutes.is_finite()) {
            bail!("--budget-minutes {minutes}: must be a positive number");
        }
    }
    for (flag, value) in [
        ("--width", args.width),
        ("--height", args.height),
        ("--spp", args.spp),
        ("--probes", args.probes),
        ("--frame-width", args.frame_width),
        ("--frame-height", args.frame_height),
    ] {
        if value == 0 {
            bail!("{flag} 0: must be at least 1");
        }
    }
    Ok(())
}

/// The sweep's parameters: the base setting, the truth, the backends (the GPU's device opened
/// once for both, the frame timing falling back to the CPU under `auto`).
fn accuracy_params(args: &AccuracyArgs) -> Result<AccuracyParams> {
    let compress = choose_backend(args.compress).context("bench accuracy --compress")?;
    eprintln!("{}", compress.line("bench accuracy: compress"));
    let compress_device = compress.device.clone();
    let (frame, device) = match (args.frame, compress_device) {
        (FrameTiming::Cpu, device) => (Backend::Cpu, device),
        (_, Some(device)) => (Backend::Gpu, Some(device)),
        (FrameTiming::Gpu, None) => {
            let device = Device::open_default().context("--frame gpu needs a Vulkan device")?;
            (Backend::Gpu, Some(device))
        }
        (FrameTiming::Auto, None) => match Device::open_default() {
            Ok(device) => (Backend::Gpu, Some(device)),
            Err(e) => {
                eprintln!("no Vulkan device ({e:#}): frames are timed on the CPU offline renderer");
                (Backend::Cpu, None)
            }
        },
    };
    Ok(AccuracyParams {
        base: base_setting(args)?,
        truth: TruthDesc {
            width: args.width,
            height: args.height,
            spp: args.spp,
            probes: args.probes,
            seed: args.seed,
            // The integrator's safety cap: Russian roulette ends the paths (issue 15 item 4).
            max_bounces: crate::trace::integrator::SAFETY_MAX_BOUNCES,
        },
        budget_seconds: args.budget_minutes.map(|m| m * 60.0),
        sweeps: args.sweeps.clone(),
        compress: compress.backend,
        frame,
        device,
        frame_size: [args.frame_width, args.frame_height],
        seed: args.seed,
        progress: !args.quiet,
        denoise: !args.no_denoise,
    })
}

/// The base setting of `args`: the draft plan's, with the `--base-*` overrides.
fn base_setting(args: &AccuracyArgs) -> Result<Setting> {
    let mut base = Setting::draft();
    if let Some(xy) = args.base_xy {
        base.xy = xy;
    }
    if let Some(spp) = args.base_spp {
        base.spp = spp;
    }
    if let Some(zw) = &args.base_zw {
        let parsed = zw
            .split_once('x')
            .and_then(|(z, w)| Some((z.parse().ok()?, w.parse().ok()?)));
        let Some((z, w)) = parsed else {
            bail!("--base-zw {zw:?} is not ZxW (e.g. 16x8)");
        };
        base.z = z;
        base.w = w;
    }
    Ok(base)
}

/// `slfvk bench stages` arguments.
#[derive(Args, Clone, Debug)]
pub struct StagesArgs {
    /// glTF 2.0 scene; the built-in scene when absent.
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub env: EnvArgs,
    /// Plan quality.
    #[arg(long, value_enum, default_value = "draft")]
    pub quality: Quality,
    /// Frame size of the three renders.
    #[arg(long, default_value_t = 320)]
    pub width: u32,
    #[arg(long, default_value_t = 240)]
    pub height: u32,
    /// Paths per pixel of the reference render.
    #[arg(long, default_value_t = 16)]
    pub spp: u32,
    /// Measured raster frames.
    #[arg(long, default_value_t = 10)]
    pub frames: u32,
    /// Working folder of the bake and the compressed files.
    #[arg(long)]
    pub dir: Option<PathBuf>,
    #[arg(long)]
    pub csv: Option<PathBuf>,
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// `slfvk bench stages`: the seed's Table 3.2 for this build.
pub fn bench_stages_command(args: &StagesArgs, cancel: &AtomicBool) -> Result<String> {
    // Checked before the bake, which would otherwise run first and take minutes.
    for (flag, value) in [
        ("--width", args.width),
        ("--height", args.height),
        ("--spp", args.spp),
        ("--frames", args.frames),
    ] {
        if value == 0 {
            bail!("{flag} 0: must be at least 1");
        }
    }
    let scene = args.env.load(args.scene.as_deref())?;
    let params = StagesParams {
        quality: args.quality,
        width: args.width,
        height: args.height,
        spp: args.spp,
        frames: args.frames,
        dir: args.dir.clone(),
        csv: args.csv.clone(),
        json: args.json.clone(),
    };
    Ok(stages_benchmark(&scene, &params, cancel)?.to_string())
}

/// `slfvk bench chain` arguments.
#[derive(Args, Clone, Debug)]
pub struct ChainArgs {
    #[command(flatten)]
    pub plan: PlanArgs,
    /// Output folder (created): the cached ground truth, the bake, the `.slf` and the PNGs.
    #[arg(long)]
    pub out: PathBuf,
    /// Size of the pixel-centre image.
    #[arg(long, default_value_t = 128)]
    pub width: u32,
    #[arg(long, default_value_t = 128)]
    pub height: u32,
    /// Paths per pixel of the ground truth.
    #[arg(long, default_value_t = 4096)]
    pub truth_spp: u32,
    /// `--target-error` (adaptive) or `--budget` (a time), as `slfvk bake`.
    #[command(flatten)]
    pub target: TargetArgs,
    /// Draw no progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// `on`: also measure the same bake denoised (raw and compressed), beside the figures
    /// as baked.
    #[arg(long, value_enum, default_value = "on")]
    pub denoise: DenoiseSwitch,
    #[command(flatten)]
    pub denoise_flags: DenoiseFlags,
    /// Measure the bake already in --out (chain.slfraw) when it is one of this scene and
    /// plan, instead of baking again.
    #[arg(long)]
    pub reuse_bake: bool,
}

/// `slfvk bench chain`: bake, compress and measure against the ground truth.
pub fn bench_chain_command(args: &ChainArgs, cancel: &AtomicBool) -> Result<String> {
    for (flag, value) in [
        ("--width", args.width),
        ("--height", args.height),
        ("--truth-spp", args.truth_spp),
    ] {
        if value == 0 {
            bail!("{flag} 0: must be at least 1");
        }
    }
    let scene = args.plan.load()?;
    let planned = planned(&scene, &args.plan, &args.target, cancel)?;
    let plan = &planned.plan;
    let params = ChainParams {
        width: args.width,
        height: args.height,
        truth_spp: args.truth_spp,
        seed: args.plan.seed,
        adaptive: plan.adaptive,
        out: args.out.clone(),
        progress: !args.quiet,
        denoise: (args.denoise == DenoiseSwitch::On).then(|| args.denoise_flags.params()),
        reuse_bake: args.reuse_bake,
    };
    let report = chain_benchmark(&scene, plan, &params, cancel)?;
    let lines: String = planned.lines.iter().map(|l| format!("{l}\n")).collect();
    Ok(format!(
        "{lines}predicted bake {:.1} s, {:.3} M paths, noise RMS over texels {:.2}%\n{report}\n",
        planned.prediction.seconds,
        planned.prediction.paths * 1e-6,
        100.0 * planned.prediction.rms_error
    ))
}

/// `slfvk bench highlight` arguments.
#[derive(Args, Clone, Debug)]
pub struct HighlightArgs {
    #[command(flatten)]
    pub plan: PlanArgs,
    /// The scene as a flag, for the positional SCENE.
    #[arg(long = "scene", value_name = "FILE", conflicts_with = "scene")]
    pub scene_file: Option<PathBuf>,
    /// Output folder (created): the bake, the `.slf`, highlight.json and probes.csv. Default
    /// a folder under the system temp dir named by the scene and plan hashes.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Measure the bake already in the output folder (highlight.slfraw) when it is one of this
    /// scene and plan, instead of baking again.
    #[arg(long, conflicts_with = "raw")]
    pub reuse_bake: bool,
    /// Points per glossy shape (each gets a probe in the light's mirror direction and 2 away
    /// from it).
    #[arg(long, default_value_t = HighlightParams::new(PathBuf::new()).points)]
    pub probes: usize,
    /// Paths per probe of the path-traced reference (rounded up to 8 whole batches).
    #[arg(long, default_value_t = HighlightParams::new(PathBuf::new()).reference_spp)]
    pub reference_spp: u32,
    /// Measure this raw bake of the scene instead of baking one.
    #[arg(long, value_name = "FILE.slfraw")]
    pub raw: Option<PathBuf>,
    /// The compressed file of the --raw bake (default: compressed into the output folder).
    #[arg(long, value_name = "FILE.slf", requires = "raw")]
    pub slf: Option<PathBuf>,
    /// Say nothing on stderr while working.
    #[arg(long)]
    pub quiet: bool,
}

/// `slfvk bench rd` arguments.
#[derive(Args, Clone, Debug)]
pub struct RdArgs {
    /// glTF 2.0 scene; the built-in scene when absent.
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub env: EnvArgs,
    /// Quality both bakes are planned at: draft or preview.
    #[arg(long, value_enum, default_value = "draft")]
    pub quality: Quality,
    /// Output folder (created): the cached ground truth, the two bakes, results.csv, rd.png,
    /// rd.md.
    #[arg(long, required_unless_present = "report_only")]
    pub out: Option<PathBuf>,
    /// Measure nothing: write rd.png and rd.md of DIR again from its results.csv.
    #[arg(long, value_name = "DIR", conflicts_with = "out")]
    pub report_only: Option<PathBuf>,
    /// Reuse the bakes in --out (planner.slfraw, latlong.slfraw) when they are of this scene
    /// and these settings, instead of baking again.
    #[arg(long)]
    pub reuse_bake: bool,
    /// The glossy shapes to measure, comma-separated (default: every view-dependent shape).
    #[arg(long, value_delimiter = ',', value_name = "NAME,…")]
    pub shapes: Option<Vec<String>>,
    /// PCA terms k of the ladder, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4,6,8")]
    pub terms: Vec<u32>,
    /// Clusters η of the ladder, comma-separated (clamped to the shape's points).
    #[arg(long, value_delimiter = ',', default_value = "4,16,64,256")]
    pub clusters: Vec<u32>,
    /// Size of the ground truth's pixel-centre image.
    #[arg(long, default_value_t = 128)]
    pub width: u32,
    #[arg(long, default_value_t = 128)]
    pub height: u32,
    /// Paths per pixel of the ground truth.
    #[arg(long, default_value_t = 4096)]
    pub truth_spp: u32,
    /// Seed of every random number.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Draw no progress.
    #[arg(long)]
    pub quiet: bool,
}

/// `slfvk bench highlight`: the energy of glossy highlights, raw and compressed, against a
/// path-traced reference at probes.
pub fn bench_highlight_command(args: &HighlightArgs, cancel: &AtomicBool) -> Result<String> {
    if args.probes == 0 {
        bail!("--probes 0: at least one point per glossy shape");
    }
    if args.reference_spp == 0 {
        bail!("--reference-spp 0: at least one path per probe");
    }
    let mut plan_args = args.plan.clone();
    if let Some(scene) = &args.scene_file {
        plan_args.scene = Some(scene.clone());
    }
    let scene = plan_args.load()?;
    let plan = plan_args.plan(&scene)?;
    let out = args.out.clone().unwrap_or_else(|| {
        let key = SlfKey::new(&scene, &plan);
        std::env::temp_dir().join(format!(
            "slfvk-highlight-{:016x}-{:016x}",
            key.scene_hash, key.settings_hash
        ))
    });
    let files = match &args.raw {
        Some(raw) => FieldFiles::Given {
            raw: raw.clone(),
            slf: args.slf.clone(),
        },
        None => FieldFiles::Bake {
            reuse: args.reuse_bake,
        },
    };
    let params = HighlightParams {
        points: args.probes,
        reference_spp: args.reference_spp,
        seed: plan_args.seed,
        out,
        files,
        progress: !args.quiet,
    };
    Ok(format!(
        "{}\n",
        highlight_benchmark(&scene, &plan, &params, cancel)?
    ))
}

/// `slfvk bench rd`: rate–distortion of the direction maps and the map precision.
pub fn bench_rd_command(args: &RdArgs, cancel: &AtomicBool) -> Result<String> {
    if let Some(dir) = &args.report_only {
        let md = rd_report_only(dir)?;
        return Ok(format!(
            "wrote {}/rd.md and rd.png again from results.csv\n{md}",
            dir.display()
        ));
    }
    let Some(out) = &args.out else {
        bail!("bench rd needs --out DIR (or --report-only DIR)");
    };
    let params = RdParams {
        quality: args.quality,
        seed: args.seed,
        terms: args.terms.clone(),
        clusters: args.clusters.clone(),
        shapes: args.shapes.clone(),
        width: args.width,
        height: args.height,
        truth_spp: args.truth_spp,
        reuse_bake: args.reuse_bake,
        progress: !args.quiet,
        ..RdParams::new(out.clone())
    };
    // Checked before the scene is loaded and anything baked, naming the flag's value.
    params.check().context("bench rd")?;
    let scene = args.env.load(args.scene.as_deref())?;
    Ok(format!("{}\n", rd_benchmark(&scene, &params, cancel)?))
}
