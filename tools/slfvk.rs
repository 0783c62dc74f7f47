//! The `slfvk` command line: parses arguments and calls one library function per subcommand.
#![forbid(unsafe_code)]

use clap::{Parser, Subcommand};
use slfvk::app;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// slfvk: surface light fields. A CPU path tracer bakes a glTF scene's global illumination,
/// Vulkan compute compresses it with clustered PCA, a Vulkan renderer shows it.
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the bake plan: per shape X, Y, Z, W, s, k, η, spp and why; the texel density
    /// (texels per metre) X×Y comes from; the effects enabled and the path-tracer strategies
    /// they leave out.
    Plan(app::PlanCommandArgs),
    /// Bake the surface light field into a .slfraw file (resumes an interrupted bake).
    Bake(app::BakeArgs),
    /// Join the shard files of a bake cut over machines (`bake --shard I/N`) into one .slfraw,
    /// byte-identical to a bake on one machine; refuses shards of different scenes or settings.
    Merge(app::MergeArgs),
    /// Compress a bake with clustered PCA (Vulkan compute or the CPU reference) into a .slf.
    Compress(app::CompressArgs),
    /// Write a raw bake again denoised (texture space, per direction cell, never across UV
    /// charts) into a .slfraw that `render --slfraw` draws; the input keeps the unbiased bake.
    Denoise(app::DenoiseArgs),
    /// Print the contents of a .slfraw or .slf file.
    Info(app::InfoArgs),
    /// Radiance at surface points and directions from a CSV (x,y,z,dx,dy,dz): path-traced
    /// (--reference) or looked up in a .slf / .slfraw.
    Probe(app::ProbeArgs),
    /// Render an image to .exr or .png: ray-cast from a light field (--slf file.slf, or
    /// --slfraw file.slfraw uncompressed; other shapes path-traced) or path-traced
    /// (--reference, the ground truth).
    Render(app::RenderArgs),
    /// View a scene borderless fullscreen on the primary monitor (--windowed[=WxH] for a
    /// window; F11 toggles) on X11 or Wayland, baking and compressing it first when no
    /// up-to-date .slf exists beside it or in the cache; headless PNG frames, saying why,
    /// when no display can be reached. The title shows FPS, frame time, terms, mode and
    /// exposure.
    Run(app::RunArgs),
    /// Write a scene (the built-in one by default) as glTF 2.0.
    ExportScene(app::ExportArgs),
    /// Benchmarks that print figures (timings are never asserted in tests).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// List the Vulkan devices, their drivers and API versions, and the one slfvk would use
    /// (SLFVK_DEVICE=<name substring> overrides the choice).
    Devices,
    /// Run small GPU jobs with known answers (3D images, sampling, buffers, rasterisation) on
    /// the chosen device and compare every value; fails on any mismatch or validation message
    /// (SLFVK_VALIDATION=required|sync|0 controls the validation layer).
    Selfcheck,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// BVH build time and Mrays/s (closest hit, occlusion) for incoherent rays on a
    /// procedural ~100k-triangle scene, on one thread and on all.
    Rays(app::RaysArgs),
    /// Bake throughput: paths per second per shape at a plan's settings, the bake time it
    /// implies, and the ratio to the seed's figure.
    Paths(app::PathsArgs),
    /// CPU compression stages (mean, k-means, PCA, balancing) on a synthetic glossy matrix,
    /// default the seed's sphere (65536 × 2048, k = 8, η = 256).
    Cpca(app::CpcaBenchArgs),
    /// Raster renderer FPS offscreen on a camera orbit, per term count (default 1920×1080,
    /// terms 1,2,4,8): frame-time mean/median/p1/p99 and GPU time per pass.
    Fps(app::FpsArgs),
    /// Accuracy versus time: a ladder of settings from draft toward the ground truth's noise
    /// floor (≈2× bake time per rung, extrapolated past the budget), adaptive vs fixed and raw
    /// vs denoised, k × η against frame time (or, with --sweeps, one knob at a time around a
    /// base); writes results.csv, plots, image grids and report.md into --out
    /// (--budget-minutes); --report-only DIR writes the report again from DIR/results.csv.
    Accuracy(app::AccuracyArgs),
    /// The seed's Table 3.2 for this build: per shape bake and compression time (CPU and
    /// GPU backends); per frame CPU offline render time, GPU FPS, reference render time.
    Stages(app::StagesArgs),
    /// The whole chain's picture against a path-traced ground truth: bake at a quality (fixed
    /// or adaptive), CPU compression, pixel-centre lookups through the scene camera; relative
    /// RMSE, PSNR and speckles of the raw bake and of the compressed file, and PNGs (--out).
    Chain(app::ChainArgs),
    /// Glossy highlights against a path-traced reference: bake at a quality, CPU compression,
    /// probes on every glossy shape in the mirror direction of the brightest light and away
    /// from it; energy ratios raw and compressed, writes highlight.json and probes.csv.
    Highlight(app::HighlightArgs),
    /// Rate–distortion of the direction maps and the map precision: the scene baked with the
    /// planner's maps and with lat-long, each compressed on the CPU at k × η × {f32, f16};
    /// bytes on the GPU, fetches per pixel, Eq. 2.4 and the image error of the glossy shapes
    /// against a path-traced truth; writes results.csv, rd.png and rd.md into --out
    /// (--report-only DIR writes the plot and the report again from DIR/results.csv).
    Rd(app::RdArgs),
    /// What plans predict (bake time, paths, noise per cell, from a pilot) against what their
    /// bakes achieve, per scene for the preset's fixed spp, a budget and an error target;
    /// writes results.csv and report.md into --out.
    Predict(app::PredictArgs),
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    // A value clap cannot parse (`--x 99999999999`, `--x -1`) is an error the user can fix:
    // exit code 1 like every other one (DESIGN §5), not clap's 2; help and version exit 0.
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 1 } else { 0 });
        }
    };
    let cancel = Arc::new(AtomicBool::new(false));
    let flag = cancel.clone();
    // First Ctrl-C: stop after the current piece of work and keep what is done; second: exit.
    // A command that never reads the flag writes its output only at its end (atomically),
    // so it quits at the first.
    let observes_cancel = matches!(
        cli.command,
        Command::Bake(_)
            | Command::Merge(_)
            | Command::Compress(_)
            | Command::Denoise(_)
            | Command::Render(_)
            | Command::Run(_)
            | Command::Bench(
                BenchCommand::Accuracy(_)
                    | BenchCommand::Stages(_)
                    | BenchCommand::Chain(_)
                    | BenchCommand::Highlight(_)
                    | BenchCommand::Rd(_)
                    | BenchCommand::Predict(_)
            )
    );
    let _ = ctrlc::set_handler(move || {
        if !observes_cancel {
            eprintln!("\nerror: interrupted (Ctrl-C): nothing was written");
            std::process::exit(130);
        }
        if flag.swap(true, Ordering::SeqCst) {
            std::process::exit(130);
        }
        eprintln!("\nstopping after the current piece of work (Ctrl-C again to quit at once)");
    });
    let result = match &cli.command {
        Command::Plan(args) => app::plan_command(args, &cancel),
        Command::Bake(args) => app::bake_command(args, cancel.clone()),
        Command::Merge(args) => app::merge_command(args, &cancel),
        Command::Compress(args) => app::compress_command(args, &cancel),
        Command::Denoise(args) => app::denoise_command(args, &cancel),
        Command::Info(args) => app::info_command(args),
        Command::Probe(args) => app::probe_command(args),
        Command::Render(args) => app::render_command(args, &cancel),
        Command::Run(args) => app::run_command(args, &cancel),
        Command::ExportScene(args) => app::export_command(args),
        Command::Bench(BenchCommand::Rays(args)) => app::bench_rays_command(args),
        Command::Bench(BenchCommand::Paths(args)) => app::bench_paths_command(args),
        Command::Bench(BenchCommand::Cpca(args)) => app::bench_cpca_command(args),
        Command::Bench(BenchCommand::Fps(args)) => app::bench_fps_command(args),
        Command::Bench(BenchCommand::Accuracy(args)) => app::bench_accuracy_command(args, &cancel),
        Command::Bench(BenchCommand::Stages(args)) => app::bench_stages_command(args, &cancel),
        Command::Bench(BenchCommand::Chain(args)) => app::bench_chain_command(args, &cancel),
        Command::Bench(BenchCommand::Highlight(args)) => {
            app::bench_highlight_command(args, &cancel)
        }
        Command::Bench(BenchCommand::Rd(args)) => app::bench_rd_command(args, &cancel),
        Command::Bench(BenchCommand::Predict(args)) => app::bench_predict_command(args, &cancel),
        Command::Devices => slfvk::diagnose::devices_report(),
        Command::Selfcheck => slfvk::diagnose::selfcheck_report(),
    };
    match result {
        Ok(report) => {
            print!("{report}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(if cancel.load(Ordering::SeqCst) {
                130
            } else {
                1
            })
        }
    }
}
