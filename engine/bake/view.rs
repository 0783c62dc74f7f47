//! What the first view sees of each shape: the share of its image's energy (Σ luminance² over
//! its pixels) that falls on each shape, measured by a small path-traced image from the scene's
//! camera (the one `slfvk run` opens on). A budget weighs each shape's noise by it
//! ([`super::budget`]).
//!
//! # Why
//!
//! The image's relative RMSE against a converged render is √(Σ over pixels of (e·L)² / Σ L²),
//! e a pixel's relative noise and L its radiance: a shape's noise counts by the image energy it
//! covers, not by its texels. Weighed by texels alone, the built-in scene's glossy spheres
//! (256 texels each on the reflected map, against 22 000 for a wall) got one or two paths per
//! sub-direction at a 60 s budget and left the first frame's glossy pixels 0.18 relative RMSE
//! while the walls reached 0.03; they cover a quarter of its image energy.
//!
//! The image is [`VIEW_WIDTH`]×[`VIEW_HEIGHT`] pixels at [`VIEW_POSITIONS`] random points
//! each (≈ 20 000 paths, a few per cent of the pilot's), a point's energy the product of two
//! independent one-path estimates' luminances (an unbiased estimate of L², where the square of
//! one noisy estimate would add its variance). Pixels whose first hit is an emitter are left out, as the first-run
//! check leaves them out: an emitter's radiance is exact and would only dilute the others.
#![forbid(unsafe_code)]

use super::adaptive::luminance;
use super::plan::BakePlan;
use crate::math::hash_words;
use crate::scene::Scene;
use crate::trace::integrator::Integrator;
use crate::trace::sampler::Sampler;
use anyhow::Result;
use glam::Vec2;
use rayon::prelude::*;

/// Width of the view's image in pixels …
pub const VIEW_WIDTH: u32 = 96;
/// … its height (16:9, a screen's aspect, unless the camera sets its own) …
pub const VIEW_HEIGHT: u32 = 54;
/// … and the points per pixel, each at a random place in it (so a highlight smaller than a
/// pixel counts by the area it covers, not by whether a pixel's centre hits it), each with two
/// independent one-path estimates.
pub const VIEW_POSITIONS: u32 = 2;
/// Salt of the view's seeds (neither the bake's nor the pilot's paths).
const VIEW_SALT: u64 = 0x7157_0000_5eed;

/// Per plan shape, the share of the first view's image energy on it (they sum to 1 when any
/// non-emitting shape is seen with light on it, else all are 0).
pub fn view_shares(scene: &Scene, plan: &BakePlan, integrator: &Integrator) -> Result<Vec<f64>> {
    let camera = scene.camera_or_default(None)?;
    let aspect = camera
        .aspect
        .unwrap_or(VIEW_WIDTH as f32 / VIEW_HEIGHT as f32);
    let pixels = (0..VIEW_WIDTH * VIEW_HEIGHT).collect::<Vec<u32>>();
    let hits: Vec<(u32, f64)> = pixels
        .par_iter()
        .flat_map_iter(|&p| {
            let camera = &camera;
            let seed = hash_words(&[plan.seed, VIEW_SALT, u64::from(p)]);
            (0..VIEW_POSITIONS).filter_map(move |j| {
                let mut sampler = Sampler::new(hash_words(&[seed, u64::from(j)]));
                sampler.start(0);
                let [dx, dy] = sampler.next_2d();
                let film = Vec2::new(
                    ((p % VIEW_WIDTH) as f32 + dx) / VIEW_WIDTH as f32,
                    ((p / VIEW_WIDTH) as f32 + dy) / VIEW_HEIGHT as f32,
                );
                let ray = camera.ray(film, aspect);
                let hit = integrator.tracer.intersect(&ray, f32::INFINITY)?;
                let shape = &scene.shapes[hit.shape as usize];
                if scene.materials[shape.material].is_emissive() {
                    return None;
                }
                let estimate = |k: u64| {
                    let mut sampler = Sampler::new(hash_words(&[seed, u64::from(j), k]));
                    sampler.start(0);
                    f64::from(luminance(integrator.radiance_from(
                        &hit,
                        -ray.dir,
                        &mut sampler,
                    )))
                };
                let energy = (estimate(1) * estimate(2)).max(0.0);
                Some((hit.shape, energy))
            })
        })
        .collect();
    // Scene shape → plan shape (a shape the plan leaves out collects nothing).
    let mut planned = vec![None; scene.shapes.len()];
    for (i, s) in plan.shapes.iter().enumerate() {
        planned[s.shape] = Some(i);
    }
    let mut energy = vec![0.0f64; plan.shapes.len()];
    for (scene_shape, e) in hits {
        if let Some(i) = planned[scene_shape as usize] {
            energy[i] += e;
        }
    }
    let total: f64 = energy.iter().sum();
    if total > 0.0 {
        energy.iter_mut().for_each(|e| *e /= total);
    }
    Ok(energy)
}
