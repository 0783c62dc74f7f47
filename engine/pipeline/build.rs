//! Find or build: the up-to-date `.slf` of a scene and plan ([`super::cache`] says which and
//! where), planned, baked and compressed into the cache when none exists.
//!
//! A build says what it does on stderr as it goes (why it bakes, the bake's progress bars, the
//! compression figures), since it runs before a viewer or a host shows anything and can take
//! minutes. A complete raw bake of the plan already in the cache (a lost `.slf`, or the
//! other of the plain and the denoised `.slf`) is compressed again without baking. It
//! compresses on the GPU, or on the CPU when no Vulkan device exists or the device
//! is a CPU implementation (lavapipe), where the CPU backend is far faster. Ctrl-C (the
//! cancel flag) stops the bake after its current tile and keeps the rows for the next run.
#![forbid(unsafe_code)]

use super::cache::{raw_beside, slf_candidates, SlfKey};
use super::compress::{
    choose_backend, compress_file, BackendRequest, CompressOptions, CompressReport, Denoise,
};
use crate::bake::denoise::DenoiseParams;
use crate::bake::plan::BakePlan;
use crate::bake::run::{bake, BakeOptions};
use crate::scene::Scene;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Where the `.slf` came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum SlfSource {
    /// An up-to-date file was found.
    Found(PathBuf),
    /// None was; this one was baked and compressed.
    Built(PathBuf),
}

impl SlfSource {
    /// The `.slf`, found or built.
    pub fn path(&self) -> &Path {
        match self {
            SlfSource::Found(p) | SlfSource::Built(p) => p,
        }
    }
}

/// The up-to-date `.slf` of `scene` and `plan`, building it into `cache` when none exists
/// (bake with progress, then compress on the GPU, or the CPU when no GPU exists).
pub fn find_or_build_slf(
    scene: &Scene,
    scene_path: Option<&Path>,
    plan: &BakePlan,
    cache: &Path,
    cancel: &AtomicBool,
) -> Result<SlfSource> {
    find_or_build_slf_denoised(scene, scene_path, plan, cache, None, cancel)
}

/// [`find_or_build_slf`], denoised before compression with `denoise` when given: its own
/// cache key ([`SlfKey::denoised`]) and file, from the same raw bake as the plain `.slf`
/// (the raw bake beside the plain one's name, so switching baking nothing again).
pub fn find_or_build_slf_denoised(
    scene: &Scene,
    scene_path: Option<&Path>,
    plan: &BakePlan,
    cache: &Path,
    denoise: Option<&DenoiseParams>,
    cancel: &AtomicBool,
) -> Result<SlfSource> {
    let plain = SlfKey::new(scene, plan);
    let key = match denoise {
        Some(params) => plain.denoised(params),
        None => plain,
    };
    let candidates = slf_candidates(scene_path, &key, cache);
    if let Some(found) = candidates.iter().find(|p| key.matches(p)) {
        return Ok(SlfSource::Found(found.clone()));
    }
    let target = candidates.last().context("no cache candidate")?.clone();
    let looked: Vec<String> = candidates.iter().map(|p| p.display().to_string()).collect();
    let looked = format!(
        "no up-to-date .slf for scene {:?} (looked at {})",
        scene.name,
        looked.join(", ")
    );
    std::fs::create_dir_all(cache).with_context(|| format!("creating {}", cache.display()))?;
    let raw = plain_raw(scene_path, &plain, cache);
    if raw_beside(&raw.with_extension("slf"), &plain).is_some() {
        eprintln!("{looked}: compressing its raw bake {}", raw.display());
    } else {
        eprintln!("{looked}: baking at quality {} first", plan.quality.name());
        bake_for_cache(scene, plan, &raw, cancel)?;
    }
    if let Some(params) = denoise {
        let shapes = if params.view_dependent {
            "every shape"
        } else {
            "the diffuse shapes"
        };
        eprintln!(
            "denoising {shapes} in texture space before compression (--denoise off: as baked)"
        );
    }
    let scene = Arc::new(scene.clone());
    let denoise = denoise.map(|params| Denoise {
        scene: scene.clone(),
        params: *params,
    });
    let report = compress_any_backend(&raw, &target, &scene, denoise, cancel)?;
    eprint!("{report}");
    if !key.matches(&target) {
        bail!(
            "{} was just written but does not match scene {:?}'s key {key:?}",
            target.display(),
            scene.name
        );
    }
    Ok(SlfSource::Built(target))
}

/// Where the raw bake of `key` (a plain, not denoised, key) lies in `cache`: beside the cache's
/// plain `.slf`, which both the plain and the denoised `.slf` are compressed from.
fn plain_raw(scene_path: Option<&Path>, key: &SlfKey, cache: &Path) -> PathBuf {
    let candidates = slf_candidates(scene_path, key, cache);
    let slf = candidates
        .last()
        .cloned()
        .unwrap_or_else(|| cache.join("scene.slf"));
    slf.with_extension("slfraw")
}

/// Bakes `plan` into `raw` with progress bars, resuming what an interrupted build left there.
fn bake_for_cache(scene: &Scene, plan: &BakePlan, raw: &Path, cancel: &AtomicBool) -> Result<()> {
    let options = BakeOptions {
        output: raw.to_path_buf(),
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
    Ok(())
}

/// [`compress_file`] of `raw` into `slf` with the plan's settings, on the backend
/// [`choose_backend`] picks for `auto` (the GPU backend on a GPU, the CPU backend on lavapipe
/// or without a device), saying which and why.
fn compress_any_backend(
    raw: &Path,
    slf: &Path,
    scene: &Arc<Scene>,
    denoise: Option<Denoise>,
    cancel: &AtomicBool,
) -> Result<CompressReport> {
    let choice = choose_backend(BackendRequest::Auto)?;
    eprintln!("{}", choice.line("compress"));
    let options = CompressOptions {
        denoise,
        ..choice.options().with_scene(scene.clone())
    };
    compress_file(raw, slf, &options, cancel)
}
