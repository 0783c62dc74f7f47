//! The pipeline as a library: scene → plan → bake → compress → an up-to-date `.slf` in the
//! cache. What the command line (`app`), the viewer, the benchmarks and host programs
//! (`embed`) call, so each of them states *what* it wants and none re-implements a step.
//!
//! - [`load_scene`] and [`DEFAULT_SEED`]: the scene a command names (or the built-in one),
//!   lit by the environment an [`EnvSpec`] asks for (white when it has no light), and the
//!   seed of every random number unless the caller picks another.
//! - [`cache`]: the key that says whether a `.slf` is up to date ([`SlfKey`]), where one is
//!   looked for ([`slf_candidates`], [`cache_dir`]) and the raw bake beside it.
//! - [`budgeted`]: [`budgeted_plan`], the plan of a time budget, chosen by a pilot once and
//!   remembered in the cache so later runs find the `.slf` it built.
//! - [`build`]: [`find_or_build_slf`], the up-to-date `.slf` of a scene and plan, baked and
//!   compressed into the cache when none exists.
//! - [`compress`]: [`compress_file`], every shape of a `.slfraw` into a `.slf`, on the one
//!   [`Backend`] enum; the one compression loop of the crate.
//! - [`inspect`]: what a `.slfraw` or `.slf` holds (`slfvk info`).
//! - [`probe`]: radiance looked up in a file at surface points (`slfvk probe`).
//! - [`image`]: the image `slfvk render` makes (path-traced, or from a light field on the CPU
//!   or the GPU).
//!
//! Results are data (reports with fields), never pre-formatted text. Where a report is also
//! printed by a layer below the command line (find-or-build prints what it compressed on
//! stderr, as `slfvk compress` prints it on stdout), its `Display` lives here beside it, so both
//! print the same words. Command-line flags, parsing and everything else about text are
//! `app`'s; this layer never imports `app`, the viewer or the benchmarks.
#![forbid(unsafe_code)]

pub mod budgeted;
pub mod build;
pub mod cache;
pub mod compress;
pub mod image;
pub mod inspect;
pub mod probe;

pub use budgeted::{budgeted_plan, BudgetedPlan};
pub use build::{find_or_build_slf, find_or_build_slf_denoised, SlfSource};
pub use cache::{cache_dir, raw_beside, slf_candidates, SlfKey};
pub use compress::{
    choose_backend, compress_file, Backend, BackendChoice, BackendRequest, CompressOptions,
    CompressReport, Denoise, ShapeSummary, TermsOverride,
};

use crate::gpu::Device;
use crate::scene::{self, Environment, Scene};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The seed of every random number unless `--seed` says otherwise.
pub const DEFAULT_SEED: u64 = 0x5EED_51F0;

/// The environment a command asks for (`--env`, `--env-scale`).
#[derive(Clone, Debug, PartialEq)]
pub enum EnvSpec {
    /// A uniform radiance `scale` (`--env white`: 1, the white furnace).
    White { scale: f32 },
    /// An equirectangular `.exr` or `.hdr` map, times `scale`.
    Map { path: PathBuf, scale: f32 },
    /// The Preetham sky ([`scene::sky`]) with the sun towards `sun`, times `scale`.
    Sky {
        sun: glam::Vec3,
        turbidity: f32,
        scale: f32,
    },
}

impl EnvSpec {
    /// The environment itself (a map read from its file).
    pub fn load(&self) -> Result<Environment> {
        match self {
            EnvSpec::White { scale } => {
                anyhow::ensure!(
                    scale.is_finite() && *scale >= 0.0,
                    "--env-scale {scale}: must be a finite number ≥ 0"
                );
                Ok(Environment::Uniform(glam::Vec3::splat(*scale)))
            }
            EnvSpec::Map { path, scale } => Environment::load_map(path, *scale),
            EnvSpec::Sky {
                sun,
                turbidity,
                scale,
            } => {
                let map = scene::sky::Sky::new(*sun, *turbidity)
                    .and_then(|sky| sky.to_map(*scale))
                    .context("--env sky")?;
                Ok(Environment::Map(map))
            }
        }
    }
}

/// Loads `path`, or the built-in scene when `None`, lit by the environment `env` asks for.
/// Without `env`, a scene that has no light of its own (no emissive triangle, no punctual
/// light) gets the uniform white environment (radiance 1, DESIGN §4) and a one-line notice on
/// stderr, so it bakes and shows instead of being refused; a scene with light gets none, and
/// keeps the content hash, cache key and bake it had before environments existed.
pub fn load_scene(path: Option<&Path>, env: Option<&EnvSpec>) -> Result<Scene> {
    let mut scene = match path {
        Some(p) => scene::import::load(p)?,
        None => scene::builtin::builtin_scene(),
    };
    scene.environment = match env {
        Some(spec) => Some(spec.load()?),
        None if !scene.has_light() => {
            eprintln!(
                "notice: scene {:?} has no light; it is lit by the uniform white environment \
                 (radiance 1; --env picks another)",
                scene.name
            );
            Some(Environment::WHITE)
        }
        None => None,
    };
    Ok(scene)
}

/// The device GPU work runs on: `device` when the caller opened one (and shares it), else the
/// default device, opened now.
pub fn device_or_default(device: Option<&Arc<Device>>) -> Result<Arc<Device>> {
    match device {
        Some(device) => Ok(device.clone()),
        None => Device::open_default().context("the GPU backend needs a Vulkan device"),
    }
}
