//! `slfvk run` as one call: the scene, its plan, the up-to-date `.slf` (found, or baked and
//! compressed into the cache by [`crate::pipeline::find_or_build_slf`], denoised before
//! compression when asked), the raw bake beside it for the error view when there is one, then
//! the viewer.

use super::{run, ViewerDesc, ViewerInput};
use crate::bake::denoise::DenoiseParams;
use crate::bake::plan::{plan, Quality};
use crate::pipeline::{
    budgeted_plan, cache_dir, find_or_build_slf_denoised, load_scene, raw_beside, slf_candidates,
    EnvSpec, SlfKey, SlfSource,
};
use crate::slf::compressed::SlfReader;
use crate::slf::settings::SettingsOverrides;
use anyhow::Result;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// Which scene to view and how to bake it when no up-to-date `.slf` exists.
#[derive(Clone, Copy, Debug)]
pub struct SceneRequest<'a> {
    /// A glTF 2.0 file; `None`: the built-in scene.
    pub scene: Option<&'a Path>,
    /// `--env`; `None`: none, or white when the scene has no light.
    pub env: Option<&'a EnvSpec>,
    /// The plan's quality preset (the planner's defaults otherwise); with a budget, the finest
    /// preset it may choose.
    pub quality: Quality,
    /// Bake in about this many seconds ([`crate::pipeline::budgeted_plan`]); `None`: the
    /// preset as planned.
    pub budget: Option<f64>,
    /// Seed of the bake's random numbers.
    pub seed: u64,
    /// Denoise the bake before compression with these settings (`None`: compress it as is).
    pub denoise: Option<DenoiseParams>,
}

/// Views the scene of `request` as `desc` says, finding or building its `.slf` first; the
/// report names the `.slf` used (or built) above the viewer's own. `stop` (Ctrl-C) stops a
/// build after its current piece of work and the viewer after its current frame.
pub fn view_scene(request: &SceneRequest, desc: &ViewerDesc, stop: &AtomicBool) -> Result<String> {
    let scene = load_scene(request.scene, request.env)?;
    let cache = cache_dir()?;
    let plan = match request.budget {
        None => plan(
            &scene,
            request.quality,
            &SettingsOverrides::default(),
            request.seed,
        )?,
        Some(seconds) => {
            let budgeted = budgeted_plan(
                &scene,
                request.scene,
                seconds,
                request.quality,
                request.seed,
                &cache,
                stop,
            )?;
            budgeted.lines.iter().for_each(|line| eprintln!("{line}"));
            budgeted.plan
        }
    };
    let denoise = request.denoise.as_ref();
    let source = find_or_build_slf_denoised(&scene, request.scene, &plan, &cache, denoise, stop)?;
    let reader = SlfReader::open(source.path())?;
    let max_terms = reader
        .shapes()
        .iter()
        .map(|(info, _)| info.settings.compression.k)
        .max()
        .unwrap_or(1);
    // The raw bake beside the `.slf`, or (for a denoised one) beside the plain one's name.
    let key = SlfKey::new(&scene, &plan);
    let plain = slf_candidates(request.scene, &key, &cache);
    let raw = raw_beside(source.path(), &key)
        .or_else(|| plain.iter().find_map(|slf| raw_beside(slf, &key)));
    let input = ViewerInput {
        scene: &scene,
        slf: source.path(),
        raw: raw.as_deref(),
        max_terms,
        stop,
    };
    let how = match &source {
        SlfSource::Found(p) => format!("using {}", p.display()),
        SlfSource::Built(p) => format!("built {}", p.display()),
    };
    let report = run(&input, desc)?;
    Ok(format!("{how}\n{report}"))
}
