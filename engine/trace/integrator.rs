//! The path tracer: L(x→ω) by unidirectional path tracing with next-event estimation,
//! multiple importance sampling (power heuristic) between light and BSDF sampling, and
//! Russian roulette. Rays that leave the scene see the environment (camera rays fully,
//! BSDF-sampled rays weighted against environment sampling). Every random number comes from the [`Sampler`], whose seed the caller
//! derives from (bake seed, shape, point, direction), so results are bit-identical for any
//! thread count. A non-finite path contribution is dropped, never returned.

use super::brdf::Bsdf;
use super::lights::Lights;
use super::sampler::Sampler;
use super::shading::shade;
use super::tracer::{SurfaceHit, Tracer};
use crate::scene::bvh::Ray;
use crate::scene::Scene;
use glam::Vec3;

/// Path-tracer settings.
#[derive(Clone, Copy, Debug)]
pub struct PathParams {
    /// Scattering events after which a path ends. Default 16.
    pub max_bounces: u32,
    /// Bounces before Russian roulette may end a path. Default 3.
    pub roulette_after: u32,
}

impl Default for PathParams {
    fn default() -> Self {
        Self {
            max_bounces: 16,
            roulette_after: 3,
        }
    }
}

/// The scene, its lights and the settings: everything one radiance estimate reads.
pub struct Integrator<'s> {
    pub tracer: Tracer<'s>,
    pub lights: Lights,
    pub params: PathParams,
}

fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 {
        a2 / (a2 + b2)
    } else {
        0.0
    }
}

impl<'s> Integrator<'s> {
    pub fn new(tracer: Tracer<'s>, params: PathParams) -> Self {
        let lights = Lights::new(tracer.scene);
        Self {
            tracer,
            lights,
            params,
        }
    }

    /// The integrator of `scene` with the default parameters but `max_bounces` (what a plan
    /// or a render asks for).
    pub fn with_max_bounces(scene: &'s Scene, max_bounces: u32) -> Self {
        Self::new(
            Tracer::new(scene),
            PathParams {
                max_bounces,
                ..PathParams::default()
            },
        )
    }

    /// One estimate of the radiance leaving surface point `hit` in direction `wo` (unit,
    /// away from the surface), for the sample the sampler was started on.
    pub fn radiance_from(&self, hit: &SurfaceHit, wo: Vec3, sampler: &mut Sampler) -> Vec3 {
        let l = self.trace(*hit, wo, sampler);
        if l.is_finite() {
            l
        } else {
            Vec3::ZERO
        }
    }

    /// One estimate of the radiance arriving along `ray` (towards its origin).
    pub fn radiance_along(&self, ray: &Ray, sampler: &mut Sampler) -> Vec3 {
        let dir = ray.dir.normalize_or_zero();
        match self.tracer.intersect(
            &Ray {
                origin: ray.origin,
                dir,
            },
            f32::INFINITY,
        ) {
            Some(hit) => self.radiance_from(&hit, -dir, sampler),
            None => self.lights.escaped(dir),
        }
    }

    /// Path tracing from `hit` towards `wo`, the first vertex's emission included.
    fn trace(&self, mut hit: SurfaceHit, mut wo: Vec3, sampler: &mut Sampler) -> Vec3 {
        let mut radiance = Vec3::ZERO;
        let mut throughput = Vec3::ONE;
        // Solid-angle pdf of the BSDF sample that found `hit` (None: not found by BSDF
        // sampling, so its emission is counted fully).
        let mut bsdf_pdf: Option<(f32, Vec3)> = None;
        for bounce in 0..=self.params.max_bounces {
            let shading = shade(self.tracer.scene, &hit, wo);
            if shading.emitted != Vec3::ZERO {
                let weight = match bsdf_pdf {
                    Some((pdf, from)) => power_heuristic(pdf, self.lights.pdf_of_hit(from, &hit)),
                    None => 1.0,
                };
                radiance += throughput * shading.emitted * weight;
            }
            if bounce == self.params.max_bounces {
                break;
            }
            let bsdf = Bsdf::new(&shading.bsdf);
            let wo_local = shading.frame.to_local(wo);
            let [pick, _] = sampler.next_2d();
            let light_u = sampler.next_2d();
            let [u0, u1] = sampler.next_2d();
            let [u2, rr] = sampler.next_2d();
            radiance +=
                throughput * self.direct_light(&hit, &shading, &bsdf, wo_local, pick, light_u);

            let Some(sample) = bsdf.sample(wo_local, [u0, u1, u2]) else {
                break;
            };
            let wi = shading.frame.to_world(sample.wi);
            if sample.pdf <= 0.0
                || !sample.weight.is_finite()
                || wi.dot(shading.geometric_normal) * sample.wi.z < 0.0
            {
                break;
            }
            throughput *= sample.weight;
            if bounce + 1 >= self.params.roulette_after {
                let survive = throughput.max_element().min(0.95);
                if rr >= survive {
                    break;
                }
                throughput /= survive;
            }
            let ray = self.tracer.spawn(&hit, wi);
            let Some(next) = self.tracer.intersect(&ray, f32::INFINITY) else {
                radiance += throughput * self.escaped(wi, sample.pdf);
                break;
            };
            bsdf_pdf = Some((sample.pdf, hit.position));
            hit = next;
            wo = -wi;
        }
        radiance
    }

    /// What a BSDF-sampled ray of direction `wi` (sampled with solid-angle pdf `bsdf_pdf`)
    /// that leaves the scene brings back: the environment, weighted against environment
    /// sampling.
    fn escaped(&self, wi: Vec3, bsdf_pdf: f32) -> Vec3 {
        let le = self.lights.escaped(wi);
        if le == Vec3::ZERO {
            return Vec3::ZERO;
        }
        le * power_heuristic(bsdf_pdf, self.lights.pdf_of_escape(wi))
    }

    /// Next-event estimation at `hit`: one light sample, weighted against BSDF sampling.
    fn direct_light(
        &self,
        hit: &SurfaceHit,
        shading: &super::shading::Shading,
        bsdf: &Bsdf,
        wo_local: Vec3,
        pick: f32,
        u: [f32; 2],
    ) -> Vec3 {
        let Some(light) = self.lights.sample(&self.tracer, hit.position, pick, u) else {
            return Vec3::ZERO;
        };
        let wi_local = shading.frame.to_local(light.wi);
        let f = bsdf.eval(wo_local, wi_local);
        if f == Vec3::ZERO || light.wi.dot(shading.geometric_normal) * wi_local.z < 0.0 {
            return Vec3::ZERO;
        }
        let ray = self.tracer.spawn(hit, light.wi);
        let reach = if light.distance.is_finite() {
            (light.distance - (ray.origin - hit.position).length()) * (1.0 - 1e-4)
        } else {
            f32::INFINITY
        };
        if self.tracer.occluded(&ray, reach) {
            return Vec3::ZERO;
        }
        let weight = if light.pdf > 0.0 {
            power_heuristic(light.pdf, bsdf.pdf(wo_local, wi_local))
        } else {
            1.0
        };
        f * light.weighted_radiance * weight
    }
}
