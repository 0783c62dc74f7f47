//! `slfvk run`: the viewer's arguments; [`view_scene`] finds an up-to-date `.slf` for the
//! scene (or plans, bakes and compresses one first, see [`crate::pipeline::cache`]), then opens
//! the viewer. Sizes and frame counts no viewer can use are refused before anything is baked.

use super::args::{EnvArgs, MsaaArgs};
use super::denoise::{DenoiseFlags, DenoiseSwitch};
use crate::bake::budget::parse_budget;
use crate::bake::plan::Quality;
use crate::pipeline::DEFAULT_SEED;
use crate::viewer::{view_scene, SceneRequest, ViewerDesc};
use anyhow::{bail, Result};
use clap::Args;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

/// `slfvk run` arguments: borderless fullscreen on the primary monitor unless `--windowed`
/// (F11 toggles), on X11 or Wayland; headless PNG frames where neither display exists.
#[derive(Args, Clone, Debug)]
pub struct RunArgs {
    /// glTF 2.0 scene (.gltf or .glb); the built-in scene when absent.
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub env: EnvArgs,
    /// Bake this preset as planned when no up-to-date .slf exists; with --budget, the finest
    /// preset the budget may choose (default final).
    #[arg(long, value_enum)]
    pub quality: Option<Quality>,
    /// Bake in about this time when no up-to-date .slf exists (`60s`, `10m`, `2h`): the
    /// finest presets whose predicted noise stays ≤ 5%, spp per shape where noise is high and
    /// paths are cheap (`slfvk bake --budget`); the choice is remembered in the cache, so the
    /// next run finds the .slf. Default 60s unless --quality is given.
    #[arg(long, value_name = "TIME")]
    pub budget: Option<String>,
    /// Open a window of WxH pixels (`--windowed=1600x900`; bare `--windowed`: --width ×
    /// --height) instead of the default borderless fullscreen on the primary monitor; F11
    /// toggles between the two. The size needs the `=`, so a bare flag never takes the scene
    /// after it for a size.
    #[arg(long, value_name = "WxH", num_args = 0..=1, require_equals = true,
          value_parser = parse_size)]
    pub windowed: Option<Option<[u32; 2]>>,
    /// Render a camera path offscreen into PNG frames instead of opening a window (also what
    /// happens, with the reason printed, where no X11 or Wayland display can be reached).
    #[arg(long)]
    pub headless: bool,
    #[command(flatten)]
    pub msaa: MsaaArgs,
    /// Stop after N frames (default: headless 60, windowed until closed).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Directory of headless frames (default slfvk-frames) and screenshots (default .).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Width of the window with --windowed, and of --headless frames.
    #[arg(long, default_value_t = 1280)]
    pub width: u32,
    /// Height of the window with --windowed, and of --headless frames.
    #[arg(long, default_value_t = 720)]
    pub height: u32,
    /// Present without waiting for vertical blank (to measure frame rates).
    #[arg(long)]
    pub no_vsync: bool,
    /// Seed of the bake's random numbers.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Denoise the bake before compressing it (texture space, per direction cell, never
    /// across UV charts; BENCHMARKS.md "Denoising" has the measurements behind the default).
    /// The raw bake is shared: switching bakes nothing again.
    #[arg(long, value_enum, default_value = DEFAULT_DENOISE)]
    pub denoise: DenoiseSwitch,
    #[command(flatten)]
    pub denoise_flags: DenoiseFlags,
    /// Test hook: request this window size (WxH) halfway through --frames.
    #[arg(long, hide = true, value_parser = parse_size)]
    pub test_resize: Option<[u32; 2]>,
    /// Test hook: take a screenshot at this frame.
    #[arg(long, hide = true)]
    pub screenshot_at: Option<usize>,
    /// Test hook: toggle fullscreen (as F11 does) at this frame.
    #[arg(long, hide = true)]
    pub test_toggle_fullscreen: Option<usize>,
}

/// `slfvk run`'s bake budget when neither `--budget` nor `--quality` is given: with the
/// compression and the first frame, a first run of the built-in scene stays within about 90 s
/// on a 2-core machine (BENCHMARKS.md, "First run").
pub const DEFAULT_BUDGET_SECONDS: f64 = 60.0;

/// `slfvk run`'s `--denoise` when not given, chosen by measurement (BENCHMARKS.md,
/// "Denoising").
const DEFAULT_DENOISE: &str = "on";

/// `WxH` → `[W, H]`.
fn parse_size(text: &str) -> Result<[u32; 2], String> {
    let parsed = text
        .split_once('x')
        .and_then(|(w, h)| Some([w.parse().ok()?, h.parse().ok()?]));
    parsed.ok_or_else(|| format!("{text:?} is not WIDTHxHEIGHT"))
}

/// The windowed size (`--windowed WxH`, else `--width × --height`), also the headless frames'.
fn view_size(args: &RunArgs) -> [u32; 2] {
    match args.windowed {
        Some(Some(size)) => size,
        _ => [args.width, args.height],
    }
}

/// The largest window or frame side `slfvk run` accepts before it bakes anything; the device's
/// own `maxImageDimension2D` is checked again when the targets are created.
pub const MAX_VIEW_SIDE: u32 = 16384;

/// Refuses view sizes and frame counts no viewer can use, before a bake is started for them.
fn check_view_args(args: &RunArgs) -> Result<()> {
    let [width, height] = view_size(args);
    for (flag, value) in [("--width", width), ("--height", height)] {
        if !(1..=MAX_VIEW_SIDE).contains(&value) {
            bail!("{flag} {value}: must be between 1 and {MAX_VIEW_SIDE}");
        }
    }
    if args.frames == Some(0) {
        bail!("--frames 0: at least one frame");
    }
    Ok(())
}

/// `slfvk run`: the `.slf` (found or built), then the viewer.
pub fn run_command(args: &RunArgs, cancel: &AtomicBool) -> Result<String> {
    check_view_args(args)?;
    let env = args.env.spec()?;
    let budget = match (&args.budget, args.quality) {
        (Some(text), _) => Some(parse_budget(text)?),
        (None, None) => Some(DEFAULT_BUDGET_SECONDS),
        (None, Some(_)) => None,
    };
    let request = SceneRequest {
        scene: args.scene.as_deref(),
        env: env.as_ref(),
        quality: args.quality.unwrap_or(Quality::Final),
        budget,
        seed: args.seed,
        denoise: match args.denoise {
            DenoiseSwitch::On => Some(args.denoise_flags.params()),
            DenoiseSwitch::Off => None,
        },
    };
    let [width, height] = view_size(args);
    let desc = ViewerDesc {
        width,
        height,
        fullscreen: args.windowed.is_none(),
        msaa: args.msaa.msaa,
        headless: args.headless,
        frames: args.frames,
        out: args.out.clone(),
        vsync: !args.no_vsync,
        resize_to: args.test_resize,
        screenshot_at: args.screenshot_at,
        toggle_fullscreen_at: args.test_toggle_fullscreen,
    };
    view_scene(&request, &desc, cancel)
}
