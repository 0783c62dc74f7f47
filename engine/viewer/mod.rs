//! `slfvk run`: the interactive viewer, and its headless twin.
//!
//! The viewer sits above [`crate::pipeline`]: [`view_scene`] finds or builds the scene's
//! `.slf` there before it opens a window; [`run`] views a `.slf` already at hand (the FPS
//! benchmark's window run). It draws with the raster renderer of [`crate::render`], which
//! knows nothing of it.
//!
//! - [`camera`]: the free camera (WASD + mouse look), pure math.
//! - [`controls`]: the keyboard map, pure functions of key codes.
//! - `window`: the winit event loop, the swapchain, the controls and the title bar.
//! - `headless`: when no display exists (no `DISPLAY`/`WAYLAND_DISPLAY`, or the event loop or
//!   the surface cannot be made), a camera path rendered offscreen into PNG frames.
//! - `session`: `slfvk run` as one call, the `.slf` found or built, then the viewer.
//! - `paint`: what a frame draws (the raster renderer), shared by both, so a screenshot, a
//!   headless frame and the window show the same image.
//!
//! Controls: W/A/S/D move, E/Space up, Q down, hold the right mouse button (or left) to look,
//! wheel or Shift+`+`/`−` change the speed, `+`/`−` the PCA terms, C the cluster view, M
//! cycles radiance / clusters / error (error needs the raw bake beside the `.slf`), `[`/`]`
//! exposure by half a stop, F11 fullscreen, P or F12 a screenshot (PNG, written atomically),
//! Esc or Ctrl-C quits.
//! The title shows the frame rate and frame time, the terms, the mode and the exposure.
//!
//! `slfvk run` opens borderless fullscreen on the primary monitor by default (what a viewer
//! of a scene is for); the window is also sized to the monitor, so a display without a window
//! manager to honour the fullscreen request (Xvfb) is covered all the same. winit is built
//! with X11 and Wayland (the Wayland client library loaded at run time, so nothing is needed
//! to build); with neither display the viewer runs headless and says why.
#![forbid(unsafe_code)]

pub mod camera;
pub mod controls;
mod headless;
mod paint;
mod session;
mod window;

pub use session::{view_scene, SceneRequest};

use crate::gpu::{explain_device_lost, Diagnostics};
use crate::render::raster::Mode;
use crate::scene::Scene;
use anyhow::{bail, Result};
use camera::FreeCamera;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The next mode of the M key's cycle: radiance → clusters → error → radiance.
pub fn next_mode(mode: Mode) -> Mode {
    match mode {
        Mode::Radiance => Mode::Clusters,
        Mode::Clusters => Mode::Error,
        Mode::Error => Mode::Radiance,
    }
}

/// The mode's name in the title bar.
pub fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Radiance => "radiance",
        Mode::Clusters => "clusters",
        Mode::Error => "error",
    }
}

/// The user-controlled state of a view: camera, terms, exposure, mode.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewState {
    pub camera: FreeCamera,
    /// PCA terms used in reconstruction, 1..=`max_terms`.
    pub terms: u32,
    /// The largest k stored in the `.slf`.
    pub max_terms: u32,
    /// Stops of exposure before tone mapping.
    pub exposure: f32,
    pub mode: Mode,
}

impl ViewState {
    /// All terms, exposure 0, radiance, at `camera`.
    pub fn new(camera: FreeCamera, max_terms: u32) -> Self {
        let max_terms = max_terms.max(1);
        Self {
            camera,
            terms: max_terms,
            max_terms,
            exposure: 0.0,
            mode: Mode::Radiance,
        }
    }

    /// Adds `delta` terms, kept within 1..=`max_terms`.
    pub fn change_terms(&mut self, delta: i32) {
        let terms = i64::from(self.terms) + i64::from(delta);
        self.terms = terms.clamp(1, i64::from(self.max_terms)) as u32;
    }
}

/// How to run the viewer.
#[derive(Clone, Debug)]
pub struct ViewerDesc {
    /// The window's size when windowed (also after F11 leaves fullscreen), or the headless
    /// frame size, in pixels.
    pub width: u32,
    pub height: u32,
    /// Open borderless fullscreen on the primary monitor (the current one where the window
    /// system names no primary, as Wayland does). Default `false`; `slfvk run` sets it
    /// unless `--windowed` is given. F11 toggles either way.
    pub fullscreen: bool,
    /// Samples per pixel of the raster renderer's targets (1, 2, 4, 8; clamped to the
    /// device's). Default 1.
    pub msaa: u32,
    /// Render offscreen even when a display exists.
    pub headless: bool,
    /// Stop after this many frames (presented, or written when headless). Headless default:
    /// 60; windowed default: run until closed.
    pub frames: Option<usize>,
    /// Where headless frames (`frame-NNNN.png`) and screenshots go. Headless default
    /// `slfvk-frames`; screenshots default to the current directory.
    pub out: Option<PathBuf>,
    /// FIFO presentation (vsync). Default `true`; off to measure frame rates.
    pub vsync: bool,
    /// Test hooks: request this window size after half of `frames` (checks resizing), and
    /// take a screenshot at this frame.
    pub resize_to: Option<[u32; 2]>,
    pub screenshot_at: Option<usize>,
    /// Test hook: press F11 (toggle fullscreen) before drawing this frame.
    pub toggle_fullscreen_at: Option<usize>,
}

impl Default for ViewerDesc {
    fn default() -> Self {
        Self {
            width: 1280,
            height: 720,
            fullscreen: false,
            msaa: 1,
            headless: false,
            frames: None,
            out: None,
            vsync: true,
            resize_to: None,
            screenshot_at: None,
            toggle_fullscreen_at: None,
        }
    }
}

/// What the viewer shows: the scene and its compressed light field.
pub struct ViewerInput<'a> {
    pub scene: &'a Scene,
    /// The `.slf` of `scene`.
    pub slf: &'a Path,
    /// The raw bake the `.slf` was compressed from, for the error view (`None`: the error
    /// view shows no data).
    pub raw: Option<&'a Path>,
    /// Largest number of terms stored in the `.slf` (the `+` key's limit).
    pub max_terms: u32,
    /// Set (by Ctrl-C) to end the window loop or the headless path after the current frame.
    pub stop: &'a AtomicBool,
}

/// Opens a window on `input` (or runs headless, saying why) and returns the report: frames,
/// FPS, files written and the validation-message count.
pub fn run(input: &ViewerInput<'_>, desc: &ViewerDesc) -> Result<String> {
    let why_headless = if desc.headless {
        Some("--headless".to_string())
    } else {
        display_missing()
    };
    let report = match why_headless {
        Some(reason) => headless::run(input, desc, &reason),
        None => window::run(input, desc).and_then(|outcome| match outcome {
            window::Outcome::Ran(report) => Ok(report),
            window::Outcome::NoWindow(reason) => headless::run(input, desc, &reason),
        }),
    }
    .map_err(explain_device_lost)?;
    // Ctrl-C is an interruption like any other command's (exit code 130), not a success;
    // the frames and screenshots written so far are complete files and stay.
    if input.stop.load(Ordering::SeqCst) {
        bail!("{report}interrupted (Ctrl-C): the viewer stopped");
    }
    Ok(report)
}

/// Why no window can be opened, judged by the environment alone: `None` when `DISPLAY` or
/// `WAYLAND_DISPLAY` names a display.
pub fn display_missing() -> Option<String> {
    let set = |name: &str| std::env::var_os(name).is_some_and(|v| !v.is_empty());
    if set("DISPLAY") || set("WAYLAND_DISPLAY") {
        None
    } else {
        Some("no display (DISPLAY and WAYLAND_DISPLAY are unset)".into())
    }
}

/// The start of the view: the scene's camera, speed from the scene's size.
fn start_view(input: &ViewerInput<'_>) -> Result<ViewState> {
    let camera = input.scene.camera_or_default(None)?;
    let radius = scene_radius(input.scene);
    Ok(ViewState::new(
        FreeCamera::from_camera(&camera, radius),
        input.max_terms,
    ))
}

/// Half the diagonal of the scene's bounding box (1 for an empty scene).
fn scene_radius(scene: &Scene) -> f32 {
    match scene.bounds() {
        Some((lo, hi)) => ((hi - lo).length() * 0.5).max(1e-3),
        None => 1.0,
    }
}

/// The line reporting validation messages (the viewer's tests read it).
fn validation_line(enabled: bool, diagnostics: &Arc<Diagnostics>) -> String {
    if enabled {
        format!(
            "validation: {} message(s), {} leaked allocation(s)\n",
            diagnostics.validation_messages(),
            diagnostics.leaked_allocations()
        )
    } else {
        "validation: layer not loaded\n".into()
    }
}

/// Writes 8-bit RGBA pixels (top row first) as a PNG, atomically.
fn write_png(path: &Path, width: u32, height: u32, rgba: &[u8]) -> Result<()> {
    use anyhow::Context;
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, width, height);
        encoder.set_color(png::ColorType::Rgba);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let mut writer = encoder
            .write_header()
            .with_context(|| format!("encoding {}", path.display()))?;
        writer
            .write_image_data(rgba)
            .with_context(|| format!("encoding {}", path.display()))?;
    }
    crate::files::write_bytes_atomically(path, &bytes)
}
