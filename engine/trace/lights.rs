//! Light sampling for next-event estimation: emissive triangles (area lights) and
//! `KHR_lights_punctual` lights, chosen in proportion to an estimate of their power.
//!
//! Emissive triangles are weighted by luminance(emissive factor) × area (textures modulate
//! the radiance at the sampled point, not the choice); point lights by 4π·luminance(I), spots
//! by the solid angle of their cone, directional lights by E·π·r² over the scene's bounding
//! sphere, the environment by π r²·4π·(its mean luminance), the power it sends into that
//! sphere. The pdf of choosing an emissive triangle or an environment direction by BSDF
//! sampling is known for MIS. A scene without an environment has no environment emitter, so
//! its light choices (and bakes) are those it had before environments existed.

use super::environment::EnvSampler;
use super::tracer::{SurfaceHit, Tracer};
use crate::scene::{Light, LightKind, Scene, Shape};
use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// One light the sampler can pick.
#[derive(Clone, Copy, Debug)]
enum Emitter {
    Triangle {
        shape: u32,
        triangle: u32,
        area: f32,
    },
    Punctual(usize),
    Environment,
}

/// A sampled light contribution towards a shading point.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Unit direction from the shading point to the light.
    pub wi: Vec3,
    /// Distance to the light point (∞ for directional lights).
    pub distance: f32,
    /// Incident radiance divided by the probability of this sample (solid-angle measure for
    /// area lights), including the choice of light.
    pub weighted_radiance: Vec3,
    /// Solid-angle pdf for MIS against BSDF sampling; 0 for punctual lights (delta).
    pub pdf: f32,
}

/// The lights of a scene and the distribution that picks among them.
pub struct Lights {
    emitters: Vec<Emitter>,
    /// Cumulative weights, normalised so the last is 1.
    cdf: Vec<f32>,
    /// Probability of picking emitter i.
    probability: Vec<f32>,
    /// Emitter index of each (shape, triangle), `u32::MAX` when it does not emit.
    triangle_emitter: Vec<Vec<u32>>,
    punctual: Vec<Light>,
    /// The environment's sampler and its emitter index.
    environment: Option<(EnvSampler, usize)>,
}

/// The area of triangle `t` of `shape` when it can emit: positive and finite.
fn emitting_area(shape: &Shape, t: usize) -> Option<f32> {
    let [a, b, c] = shape.triangle(t);
    let area = 0.5 * (b - a).cross(c - a).length();
    (area > 0.0 && area.is_finite()).then_some(area)
}

/// Whether `scene` has an emissive triangle that [`Lights::new`] makes an emitter.
pub fn has_area_lights(scene: &Scene) -> bool {
    scene.shapes.iter().any(|shape| {
        scene.materials[shape.material].is_emissive()
            && (0..shape.triangles.len()).any(|t| emitting_area(shape, t).is_some())
    })
}

/// Whether `scene` has a punctual light of positive intensity.
pub fn has_punctual_lights(scene: &Scene) -> bool {
    scene.lights.iter().any(|l| l.intensity.max_element() > 0.0)
}

/// Adds the triangles of shape `s` with area as emitters (when its material emits) and
/// returns each triangle's emitter index (`u32::MAX` for none).
fn emissive_triangles(
    scene: &Scene,
    s: usize,
    shape: &Shape,
    emitters: &mut Vec<Emitter>,
    weights: &mut Vec<f32>,
) -> Vec<u32> {
    let material = &scene.materials[shape.material];
    let mut ids = vec![u32::MAX; shape.triangles.len()];
    if material.is_emissive() {
        let sides = if material.double_sided { 2.0 } else { 1.0 };
        for (t, id) in ids.iter_mut().enumerate() {
            if let Some(area) = emitting_area(shape, t) {
                *id = emitters.len() as u32;
                emitters.push(Emitter::Triangle {
                    shape: s as u32,
                    triangle: t as u32,
                    area,
                });
                weights.push(luminance(material.emissive) * area * PI * sides);
            }
        }
    }
    ids
}

/// A punctual light's power estimate: 4π·luminance(I) for a point, the cone's solid angle for
/// a spot, E·π·r² over the scene's bounding sphere for a directional light.
fn punctual_power(light: &Light, scene_radius: f32) -> f32 {
    luminance(light.intensity)
        * match light.kind {
            LightKind::Point => 4.0 * PI,
            LightKind::Spot { outer_cone, .. } => 2.0 * PI * (1.0 - outer_cone.cos()).max(1e-4),
            LightKind::Directional => PI * scene_radius * scene_radius,
        }
}

/// Each weight's probability and the cumulative distribution (its last entry exactly 1).
fn distribution(weights: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let total: f32 = weights.iter().sum();
    let probability: Vec<f32> = weights
        .iter()
        .map(|w| if total > 0.0 { w / total } else { 0.0 })
        .collect();
    let mut acc = 0.0;
    let mut cdf: Vec<f32> = probability
        .iter()
        .map(|p| {
            acc += p;
            acc
        })
        .collect();
    if let Some(last) = cdf.last_mut() {
        *last = 1.0;
    }
    (probability, cdf)
}

fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

impl Lights {
    /// The emissive triangles and punctual lights of `scene`, with the distribution that
    /// picks them in proportion to their estimated power (module docs).
    pub fn new(scene: &Scene) -> Self {
        let scene_radius = bounding_radius(scene);
        let mut emitters = Vec::new();
        let mut weights = Vec::new();
        let triangle_emitter = scene
            .shapes
            .iter()
            .enumerate()
            .map(|(s, shape)| emissive_triangles(scene, s, shape, &mut emitters, &mut weights))
            .collect();
        for (i, light) in scene.lights.iter().enumerate() {
            emitters.push(Emitter::Punctual(i));
            weights.push(punctual_power(light, scene_radius));
        }
        let environment = scene.environment.as_ref().map(|env| {
            let sampler = EnvSampler::new(env);
            emitters.push(Emitter::Environment);
            weights.push(4.0 * PI * PI * scene_radius * scene_radius * sampler.mean_luminance());
            (sampler, emitters.len() - 1)
        });
        let (probability, cdf) = distribution(&weights);
        Self {
            emitters,
            cdf,
            probability,
            triangle_emitter,
            punctual: scene.lights.clone(),
            environment,
        }
    }

    /// Whether the scene has any light at all.
    pub fn is_empty(&self) -> bool {
        self.emitters.is_empty() || self.cdf.last().is_none_or(|&c| c <= 0.0)
    }

    /// Samples a light as seen from `p`: `pick` chooses the light, `u` the point on it.
    pub fn sample(
        &self,
        tracer: &Tracer<'_>,
        p: Vec3,
        pick: f32,
        u: [f32; 2],
    ) -> Option<LightSample> {
        if self.is_empty() {
            return None;
        }
        let i = self
            .cdf
            .partition_point(|&c| c <= pick)
            .min(self.emitters.len() - 1);
        let chosen = self.probability[i];
        if chosen <= 0.0 {
            return None;
        }
        match self.emitters[i] {
            Emitter::Triangle {
                shape,
                triangle,
                area,
            } => {
                let (su, sv) = (u[0].sqrt(), u[1]);
                let bary = Vec2::new(su * (1.0 - sv), su * sv);
                let light_point = tracer.surface(shape, triangle, bary);
                let to_light = light_point.position - p;
                let distance_sq = to_light.length_squared();
                let distance = distance_sq.sqrt();
                if distance <= 0.0 || !distance.is_finite() {
                    return None;
                }
                let wi = to_light / distance;
                let shading = super::shading::shade(tracer.scene, &light_point, -wi);
                let cos_light = wi.dot(light_point.geometric_normal).abs();
                if cos_light <= 0.0 || shading.emitted == Vec3::ZERO {
                    return None;
                }
                let pdf = chosen * distance_sq / (cos_light * area);
                Some(LightSample {
                    wi,
                    distance,
                    weighted_radiance: shading.emitted / pdf,
                    pdf,
                })
            }
            Emitter::Punctual(l) => self.sample_punctual(l, p, chosen),
            Emitter::Environment => {
                let sample = self.environment.as_ref()?.0.sample(u)?;
                let pdf = chosen * sample.pdf;
                Some(LightSample {
                    wi: sample.wi,
                    distance: f32::INFINITY,
                    weighted_radiance: sample.radiance / pdf,
                    pdf,
                })
            }
        }
    }

    /// `Le(dir)` for a ray of unit direction `dir` that leaves the scene (zero without an
    /// environment).
    pub fn escaped(&self, dir: Vec3) -> Vec3 {
        self.environment
            .as_ref()
            .map_or(Vec3::ZERO, |(env, _)| env.radiance(dir))
    }

    /// The solid-angle pdf with which [`Self::sample`] would have produced the environment
    /// direction `dir` (for MIS when a BSDF-sampled ray escapes).
    pub fn pdf_of_escape(&self, dir: Vec3) -> f32 {
        self.environment
            .as_ref()
            .map_or(0.0, |(env, id)| self.probability[*id] * env.pdf(dir))
    }

    fn sample_punctual(&self, l: usize, p: Vec3, chosen: f32) -> Option<LightSample> {
        let light = self.punctual.get(l)?;
        let (wi, distance, incident) = match light.kind {
            LightKind::Directional => (-light.direction, f32::INFINITY, light.intensity),
            LightKind::Point | LightKind::Spot { .. } => {
                let to_light = light.position - p;
                let d2 = to_light.length_squared();
                let d = d2.sqrt();
                if d <= 0.0 {
                    return None;
                }
                let wi = to_light / d;
                let window = light
                    .range
                    .map_or(1.0, |r| (1.0 - (d / r).powi(4)).clamp(0.0, 1.0).powi(2));
                let cone = match light.kind {
                    LightKind::Spot {
                        inner_cone,
                        outer_cone,
                    } => {
                        let cos = (-wi).dot(light.direction);
                        let (ci, co) = (inner_cone.cos(), outer_cone.cos());
                        let t = ((cos - co) / (ci - co).max(1e-4)).clamp(0.0, 1.0);
                        t * t
                    }
                    _ => 1.0,
                };
                (wi, d, light.intensity * (window * cone / d2))
            }
        };
        if incident == Vec3::ZERO {
            return None;
        }
        Some(LightSample {
            wi,
            distance,
            weighted_radiance: incident / chosen,
            pdf: 0.0,
        })
    }

    /// The solid-angle pdf with which [`Self::sample`] would have produced the emissive point
    /// `hit` seen from `p` (for MIS when a BSDF-sampled ray hits a light).
    pub fn pdf_of_hit(&self, p: Vec3, hit: &SurfaceHit) -> f32 {
        let Some(&id) = self
            .triangle_emitter
            .get(hit.shape as usize)
            .and_then(|ids| ids.get(hit.triangle as usize))
        else {
            return 0.0;
        };
        let Some(Emitter::Triangle { area, .. }) = self.emitters.get(id as usize) else {
            return 0.0;
        };
        let to_light = hit.position - p;
        let d2 = to_light.length_squared();
        let cos_light = (to_light.normalize_or_zero())
            .dot(hit.geometric_normal)
            .abs();
        if cos_light <= 0.0 {
            return 0.0;
        }
        self.probability[id as usize] * d2 / (cos_light * area)
    }
}

/// Radius of the scene's bounding sphere (1 for an empty scene).
fn bounding_radius(scene: &Scene) -> f32 {
    match scene.bounds() {
        Some((lo, hi)) => ((hi - lo).length() * 0.5).max(1e-3),
        None => 1.0,
    }
}
