//! Which `.slf` a scene and plan need, and where it is looked for.
//!
//! A `.slf` is up to date when its header's `scene_hash` equals the scene's content hash and
//! its `settings_hash` equals the one the bake plan gives (the `.slfraw` header's: X, Y, Z, W,
//! s, spp per shape, the seed and the bounce limit; the quality preset also fixes k and η, so
//! the same plan means the same compression settings): the two hashes are its [`SlfKey`]. It
//! is looked for beside the scene (`scene.slf`) and in the cache, `$XDG_CACHE_HOME/slfvk` or
//! `~/.cache/slfvk`, under a name that carries both hashes
//! (`<scene>-<scene hash>-<settings hash>.slf`), so several scenes and qualities live side by
//! side. The built-in scene has only the cache. New files go to the cache.
//!
//! The raw bake (`.slfraw`) stays beside its `.slf`: an interrupted bake resumes from it, a
//! lost `.slf` is recompressed without baking again, and the viewer's error view compares the
//! reconstruction with it. It is the larger file (3.4 MB beside 0.96 MB for the built-in scene
//! at draft quality); deleting it only costs the error view.
#![forbid(unsafe_code)]

use crate::bake::denoise::{denoised_settings_hash, DenoiseParams};
use crate::bake::plan::BakePlan;
use crate::bake::run::raw_header;
use crate::scene::Scene;
use crate::slf::compressed::SlfReader;
use crate::slf::raw::RawReader;
use anyhow::{bail, Result};
use std::path::{Path, PathBuf};

/// What identifies the `.slf` a scene and plan need.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SlfKey {
    /// The scene's content hash.
    pub scene_hash: u64,
    /// The hash of the bake settings of the plan.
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

    /// The key of the same bake denoised with `params` before compression: the settings hash
    /// a denoised `.slf` carries ([`denoised_settings_hash`]), so a denoised and a plain
    /// `.slf` of one bake never stand in for each other.
    pub fn denoised(self, params: &DenoiseParams) -> Self {
        Self {
            settings_hash: denoised_settings_hash(self.settings_hash, params),
            ..self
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
pub(super) fn scene_stem(scene_path: Option<&Path>) -> String {
    scene_path
        .and_then(|p| p.file_stem())
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "builtin".into())
}

/// The raw bake beside `slf` (same name, `.slfraw`) when it exists and has `key`.
pub fn raw_beside(slf: &Path, key: &SlfKey) -> Option<PathBuf> {
    let raw = slf.with_extension("slfraw");
    let reader = RawReader::open(&raw).ok()?;
    let header = reader.header();
    (header.scene_hash == key.scene_hash && header.settings_hash == key.settings_hash)
        .then_some(raw)
}
