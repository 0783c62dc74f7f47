//! The path-traced reference image (`slfvk render --reference`): the ground truth that SLF
//! renders are measured against. Pixels are independent Sobol sequences seeded by (seed,
//! pixel), jittered within the pixel, so the image is identical for any thread count.
//! A cancel flag (Ctrl-C) is read before every pixel, so a long render stops within a
//! pixel's paths per thread.

use super::image_file::Image;
use crate::math::hash_words;
use crate::scene::Scene;
use crate::trace::integrator::{Integrator, PathParams, Strategies};
use crate::trace::sampler::Sampler;
use anyhow::{bail, Result};
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// Settings of a reference render.
#[derive(Clone, Copy, Debug)]
pub struct ReferenceParams {
    pub width: u32,
    pub height: u32,
    /// Paths per pixel.
    pub spp: u32,
    /// `--camera N`; `None`: the first camera or a framing default.
    pub camera: Option<usize>,
    pub seed: u64,
    pub max_bounces: u32,
}

/// Renders `scene` by path tracing every pixel.
pub fn render_reference(scene: &Scene, params: &ReferenceParams) -> Result<Image> {
    render_reference_until(scene, params, &AtomicBool::new(false))
}

/// [`render_reference`], stopping with an error as soon as `cancel` becomes true.
pub fn render_reference_until(
    scene: &Scene,
    params: &ReferenceParams,
    cancel: &AtomicBool,
) -> Result<Image> {
    super::check_render_size(params.width, params.height, params.spp)?;
    let camera = scene.camera_or_default(params.camera)?;
    let aspect = params.width as f32 / params.height as f32;
    // Only the strategies the scene needs: each switch is exact, so the reference stays
    // unbiased (and Russian roulette with a cap ≥ 64 keeps it so).
    let path = PathParams {
        max_bounces: params.max_bounces,
        ..PathParams::default()
    };
    let integrator = Integrator::configured(scene, Strategies::required(scene), path)?;
    let (w, h) = (params.width, params.height);
    let pixels: Vec<Vec3> = (0..w * h)
        .into_par_iter()
        .map(|i| {
            if cancel.load(Ordering::Relaxed) {
                bail!("the reference render was interrupted");
            }
            let (x, y) = (i % w, i / w);
            let mut sampler = Sampler::new(hash_words(&[params.seed, 0x1ef, u64::from(i)]));
            let mut sum = Vec3::ZERO;
            for s in 0..params.spp {
                sampler.start(s);
                let [jx, jy] = sampler.next_2d();
                let film = Vec2::new((x as f32 + jx) / w as f32, (y as f32 + jy) / h as f32);
                sum += integrator.radiance_along(&camera.ray(film, aspect), &mut sampler);
            }
            Ok(sum / params.spp as f32)
        })
        .collect::<Result<_>>()?;
    Ok(Image {
        width: w,
        height: h,
        pixels,
    })
}
