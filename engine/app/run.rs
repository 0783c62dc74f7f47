//! `slfvk run`: finds an up-to-date `.slf` for the scene, or plans, bakes and compresses one
//! first, then opens the viewer.
//!
//! A `.slf` is up to date when its header's `scene_hash` equals the scene's content hash and
//! its `settings_hash` equals the one the bake plan gives (the `.slfraw` header's: X, Y, Z, W,
//! s, spp per shape, the seed and the bounce limit; the quality preset also fixes k and η, so
//! the same plan means the same compression settings). It is looked for beside the scene
//! (`scene.slf`) and in the cache, `$XDG_CACHE_HOME/slfvk` or `~/.cache/slfvk`, under a name
//! that carries both hashes (`<scene>-<scene hash>-<settings hash>.slf`), so several scenes
//! and qualities live side by side. The built-in scene has only the cache. New files go to the
//! cache. The raw bake (`.slfraw`) stays beside its `.slf`: an interrupted bake resumes from
//! it, a lost `.slf` is recompressed without baking again, and the viewer's error view
//! compares the reconstruction with it. It is the larger file (3.4 MB beside 0.96 MB for the
//! built-in scene at draft quality); deleting it only costs the error view.

use super::commands::{load_scene, DEFAULT_SEED};
use super::compress::{compress_command, CompressArgs};
use crate::bake::plan::{plan, BakePlan, Quality};
use crate::bake::run::{bake, raw_header, BakeOptions};
use crate::render::viewer::{self, ViewerDesc, ViewerInput};
use crate::scene::Scene;
use crate::slf::compressed::SlfReader;
use crate::slf::raw::RawReader;
use crate::slf::settings::SettingsOverrides;
use anyhow::{bail, Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// `slfvk run` arguments.
#[derive(Args, Clone, Debug)]
pub struct RunArgs {
    /// glTF 2.0 scene (.gltf or .glb); the built-in scene when absent.
    pub scene: Option<PathBuf>,
    /// Bake quality when no up-to-date .slf exists: draft | preview | final | paper. Default
    /// draft, so a first run bakes the built-in scene in seconds, not minutes.
    #[arg(long, default_value = "draft")]
    pub quality: String,
    /// Render a camera path offscreen into PNG frames instead of opening a window.
    #[arg(long)]
    pub headless: bool,
    /// Stop after N frames (default: headless 60, windowed until closed).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Directory of headless frames (default slfvk-frames) and screenshots (default .).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long, default_value_t = 1280)]
    pub width: u32,
    #[arg(long, default_value_t = 720)]
    pub height: u32,
    /// Present without waiting for vertical blank (to measure frame rates).
    #[arg(long)]
    pub no_vsync: bool,
    /// Seed of the bake's random numbers.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Test hook: request this window size (WxH) halfway through --frames.
    #[arg(long, hide = true, value_parser = parse_size)]
    pub test_resize: Option<[u32; 2]>,
    /// Test hook: take a screenshot at this frame.
    #[arg(long, hide = true)]
    pub screenshot_at: Option<usize>,
}

/// `WxH` → `[W, H]`.
fn parse_size(text: &str) -> Result<[u32; 2], String> {
    let parsed = text
        .split_once('x')
        .and_then(|(w, h)| Some([w.parse().ok()?, h.parse().ok()?]));
    parsed.ok_or_else(|| format!("{text:?} is not WIDTHxHEIGHT"))
}

/// What identifies the `.slf` a scene and plan need.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SlfKey {
    pub scene_hash: u64,
    pub settings_hash: u64,
}

impl SlfKey {
    /// The key of `scene` baked with `plan` (the hashes its `.slfraw` header would carry).
    pub fn new(scene: &Scene, plan: &BakePlan) -> Self {
        let header = raw_header(scene, plan);
        Self {
            scene_hash: header.scene_hash,
            settings_hash: header.settings_hash,
        }
    }

    /// The cache file name for a scene called `stem`.
    pub fn cache_name(&self, stem: &str) -> String {
        format!(
            "{stem}-{:016x}-{:016x}.slf",
            self.scene_hash, self.settings_hash
        )
    }

    /// Whether `path` is a readable `.slf` with this key. A missing, foreign or damaged
    /// file is simply not up to date (it is rebuilt, never trusted).
    pub fn matches(&self, path: &Path) -> bool {
        match SlfReader::open(path) {
            Ok(reader) => {
                let header = reader.header();
                header.scene_hash == self.scene_hash && header.settings_hash == self.settings_hash
            }
            Err(_) => false,
        }
    }
}

/// `$XDG_CACHE_HOME/slfvk`, else `$HOME/.cache/slfvk`.
pub fn cache_dir() -> Result<PathBuf> {
    let nonempty = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty());
    if let Some(xdg) = nonempty("XDG_CACHE_HOME") {
        return Ok(PathBuf::from(xdg).join("slfvk"));
    }
    match nonempty("HOME") {
        Some(home) => Ok(PathBuf::from(home).join(".cache").join("slfvk")),
        None => bail!("neither XDG_CACHE_HOME nor HOME is set: no cache directory for .slf files"),
    }
}

/// Where a scene's `.slf` may be, in order: beside the scene file, then the cache.
pub fn slf_candidates(scene_path: Option<&Path>, key: &SlfKey, cache: &Path) -> Vec<PathBuf> {
    let mut candidates: Vec<PathBuf> = scene_path
        .map(|p| p.with_extension("slf"))
        .into_iter()
        .collect();
    candidates.push(cache.join(key.cache_name(&scene_stem(scene_path))));
    candidates
}

/// The scene file's stem, `builtin` for the built-in scene.
fn scene_stem(scene_path: Option<&Path>) -> String {
    scene_path
        .and_then(|p| p.file_stem())
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "builtin".into())
}

/// Where the `.slf` came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SlfSource {
    /// An up-to-date file was found.
    Found(PathBuf),
    /// None was; this one was baked and compressed.
    Built(PathBuf),
}

impl SlfSource {
    pub fn path(&self) -> &Path {
        match self {
            SlfSource::Found(p) | SlfSource::Built(p) => p,
        }
    }
}

/// The up-to-date `.slf` of `scene` and `plan`, building it into `cache` when none exists
/// (bake with progress, then compress on the GPU, or the CPU when no Vulkan device exists).
pub fn find_or_build_slf(
    scene: &Scene,
    scene_path: Option<&Path>,
    plan: &BakePlan,
    cache: &Path,
    cancel: &AtomicBool,
) -> Result<SlfSource> {
    let key = SlfKey::new(scene, plan);
    let candidates = slf_candidates(scene_path, &key, cache);
    if let Some(found) = candidates.iter().find(|p| key.matches(p)) {
        return Ok(SlfSource::Found(found.clone()));
    }
    let target = candidates.last().context("no cache candidate")?.clone();
    let looked: Vec<String> = candidates.iter().map(|p| p.display().to_string()).collect();
    eprintln!(
        "no up-to-date .slf for scene {:?} (looked at {}): baking at quality {} first",
        scene.name,
        looked.join(", "),
        plan.quality.name()
    );
    std::fs::create_dir_all(cache).with_context(|| format!("creating {}", cache.display()))?;
    let raw = target.with_extension("slfraw");
    let options = BakeOptions {
        output: raw.clone(),
        fresh: false,
        progress: true,
        shard: None,
    };
    let report = bake(scene, plan, &options, cancel)?;
    if report.cancelled || cancel.load(Ordering::SeqCst) {
        bail!(
            "interrupted: the finished rows are kept in {}; run again to resume",
            raw.display()
        );
    }
    eprintln!(
        "baked {} rows in {:.1} s; compressing",
        report.rows_computed,
        report.elapsed.as_secs_f64()
    );
    let figures = compress_any_backend(&raw, &target, cancel)?;
    eprint!("{figures}");
    if !key.matches(&target) {
        bail!(
            "{} was just written but does not match scene {:?}'s key {key:?}",
            target.display(),
            scene.name
        );
    }
    Ok(SlfSource::Built(target))
}

/// The raw bake beside `slf` (same name, `.slfraw`) when it exists and has `key`.
pub fn raw_beside(slf: &Path, key: &SlfKey) -> Option<PathBuf> {
    let raw = slf.with_extension("slfraw");
    let reader = RawReader::open(&raw).ok()?;
    let header = reader.header();
    (header.scene_hash == key.scene_hash && header.settings_hash == key.settings_hash)
        .then_some(raw)
}

/// `slfvk compress` of `raw` into `slf`: on the GPU, on the CPU when no device exists.
fn compress_any_backend(raw: &Path, slf: &Path, cancel: &AtomicBool) -> Result<String> {
    let mut args = CompressArgs {
        input: raw.to_path_buf(),
        output: slf.to_path_buf(),
        backend: "gpu".into(),
        terms: None,
        clusters: None,
        shape: None,
        precision: "f32".into(),
        seed: crate::cpca::CpcaParams::new(1, 1).seed,
    };
    match compress_command(&args, cancel) {
        Err(e) if crate::gpu::is_no_device(&e) => {
            eprintln!("no Vulkan device for compression ({e:#}); compressing on the CPU");
            args.backend = "cpu".into();
            compress_command(&args, cancel)
        }
        result => result,
    }
}

/// The largest window or frame side `slfvk run` accepts before it bakes anything; the device's
/// own `maxImageDimension2D` is checked again when the targets are created.
pub const MAX_VIEW_SIDE: u32 = 16384;

/// Refuses view sizes and frame counts no viewer can use, before a bake is started for them.
fn check_view_args(args: &RunArgs) -> Result<()> {
    for (flag, value) in [("--width", args.width), ("--height", args.height)] {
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
    let scene = load_scene(args.scene.as_deref())?;
    let quality = Quality::parse(&args.quality)?;
    let plan = plan(&scene, quality, &SettingsOverrides::default(), args.seed)?;
    let cache = cache_dir()?;
    let source = find_or_build_slf(&scene, args.scene.as_deref(), &plan, &cache, cancel)?;
    let reader = SlfReader::open(source.path())?;
    let max_terms = reader
        .shapes()
        .iter()
        .map(|(info, _)| info.settings.compression.k)
        .max()
        .unwrap_or(1);
    let desc = ViewerDesc {
        width: args.width,
        height: args.height,
        headless: args.headless,
        frames: args.frames,
        out: args.out.clone(),
        vsync: !args.no_vsync,
        resize_to: args.test_resize,
        screenshot_at: args.screenshot_at,
    };
    let raw = raw_beside(source.path(), &SlfKey::new(&scene, &plan));
    let input = ViewerInput {
        scene: &scene,
        slf: source.path(),
        raw: raw.as_deref(),
        max_terms,
        stop: cancel,
    };
    let how = match &source {
        SlfSource::Found(p) => format!("using {}", p.display()),
        SlfSource::Built(p) => format!("built {}", p.display()),
    };
    let report = viewer::run(&input, &desc)?;
    Ok(format!("{how}\n{report}"))
}
