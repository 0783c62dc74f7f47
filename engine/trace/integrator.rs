//! The path tracer: L(x→ω) by unidirectional path tracing with next-event estimation,
//! multiple importance sampling (power heuristic) between light and BSDF sampling, and
//! Russian roulette. Rays that leave the scene see the environment (camera rays fully,
//! BSDF-sampled rays weighted against environment sampling). Every random number comes from
//! the [`Sampler`], whose seed the caller derives from (bake seed, shape, point, direction), so
//! results are bit-identical for any thread count. A non-finite path contribution is dropped,
//! never returned.
//!
//! # Which work a path does: [`Strategies`]
//! The integrator is built from the strategies a scene can use (the bake plan's effects, DESIGN
//! §4): next-event estimation towards emissive triangles and punctual lights, the environment
//! (its sampling and what escaped rays see), and the full glTF BSDF. Each switch is exact: it is
//! off only where its contribution is zero (no emitter, no environment, every surface
//! Lambertian), [`Integrator::configured`] refuses a switch the scene contradicts, and a
//! switched-off strategy still draws its sampler dimensions, so each path reads the same random
//! numbers and returns the same value, only sooner. The one switch that saves real work per
//! vertex is the BSDF: a Lambert-only scene evaluates [`Lambert`] instead of building [`Bsdf`]
//! (whose specular-albedo table column costs two 32-node interpolations and two integrals).
//!
//! # How paths end
//! Russian roulette from bounce [`PathParams::roulette_after`] on: after the BSDF sample, the
//! path survives with probability `q = min(max(throughput), 0.95)` (the throughput includes the
//! earlier survivals' `1/q`) and its throughput is divided by `q`, which keeps the estimate
//! unbiased. The decision reads a fixed dimension of each bounce's block of four 2D draws (the
//! fourth draw's second value: dimension `8·bounce + 7` after the caller's own draws, such as a
//! camera ray's film jitter), so it is a pure function of (seed, point, direction, sample,
//! dimension) like every other number. [`PathParams::max_bounces`] is a safety limit
//! only ([`SAFETY_MAX_BOUNCES`] = 64 by default): a diffuse enclosure of albedo 0.8 loses
//! 0.8⁶⁵ ≈ 5·10⁻⁷ of its interreflection to it, where the old cap of 8 lost 0.8⁹ ≈ 13%.
//!
//! # Caustics
//! [`Integrator::caustics`] (off unless the bake plan sets it, `super::caustics`) roughens
//! glossy vertices reached after a diffuse one; the bake clamps each cell's samples with the
//! indirect part [`Integrator::radiance_split_from`] gives. Every term the path adds can be
//! shown to a [`PathObserver`] (a diagnostic; the plain calls pass `()`, whose `term` is an
//! empty inlined function), tagged with its [`PathEvent`]: how many scattering vertices, which
//! were glossy, and whether the light was found by BSDF sampling, light sampling or escape.

use super::brdf::{Bsdf, BsdfSample, Lambert};
use super::caustics::{
    is_glossy_vertex, CausticRemedy, IndirectPart, PathEvent, PathObserver, Via,
};
use super::lights::{has_area_lights, has_punctual_lights, Lights};
use super::sampler::Sampler;
use super::shading::{shade, Shading};
use super::tracer::{SurfaceHit, Tracer};
use crate::scene::bvh::Ray;
use crate::scene::{Material, Scene};
use anyhow::{bail, Result};
use glam::Vec3;
use std::fmt;

/// The default bounce limit: a safety limit for paths Russian roulette has not ended (DESIGN
/// §1), never a way to save time.
pub const SAFETY_MAX_BOUNCES: u32 = 64;

/// Path-tracer settings.
#[derive(Clone, Copy, Debug)]
pub struct PathParams {
    /// Scattering events after which a path ends: a safety limit, default
    /// [`SAFETY_MAX_BOUNCES`].
    pub max_bounces: u32,
    /// Bounces before Russian roulette may end a path. Default 3.
    pub roulette_after: u32,
}

impl Default for PathParams {
    fn default() -> Self {
        Self {
            max_bounces: SAFETY_MAX_BOUNCES,
            roulette_after: 3,
        }
    }
}

/// The sampling strategies the integrator runs (module docs). [`Strategies::ALL`] is the full
/// integrator; [`Strategies::required`] is the least a scene needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Strategies {
    /// Next-event estimation towards emissive triangles and punctual lights. Off: the scene has
    /// none.
    pub emitters: bool,
    /// Environment sampling and the environment seen by escaped rays. Off: no environment.
    pub environment: bool,
    /// The full glTF BSDF (specular layer, transmission). Off: every surface's metallic,
    /// specular and transmission factors are 0 (textures multiply factors, so they are 0
    /// everywhere) and each vertex evaluates and samples [`Lambert`].
    pub specular: bool,
}

impl Strategies {
    /// Every strategy on.
    pub const ALL: Strategies = Strategies {
        emitters: true,
        environment: true,
        specular: true,
    };

    /// The strategies `scene` cannot do without.
    pub fn required(scene: &Scene) -> Strategies {
        Strategies {
            emitters: has_area_lights(scene) || has_punctual_lights(scene),
            environment: scene.environment.is_some(),
            specular: needs_full_bsdf(scene),
        }
    }

    /// What is off and why, one phrase per switch (empty when everything is on).
    pub fn turned_off(&self) -> Vec<&'static str> {
        [
            (
                self.emitters,
                "light sampling (no emissive surface or punctual light)",
            ),
            (self.environment, "environment sampling (no environment)"),
            (
                self.specular,
                "specular and transmission lobes (every surface Lambertian: Lambert BSDF only)",
            ),
        ]
        .into_iter()
        .filter_map(|(on, what)| (!on).then_some(what))
        .collect()
    }
}

impl fmt::Display for Strategies {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let off = self.turned_off();
        if off.is_empty() {
            write!(f, "full (light and environment sampling, glTF BSDF)")
        } else {
            write!(f, "off: {}", off.join("; "))
        }
    }
}

/// Whether some shape of `scene` is not Lambertian ([`is_lambertian`]), so the path tracer
/// needs the full glTF BSDF.
pub fn needs_full_bsdf(scene: &Scene) -> bool {
    scene
        .shapes
        .iter()
        .any(|s| !is_lambertian(&scene.materials[s.material]))
}

/// Whether `m` shades as a Lambertian surface everywhere: metallic, specular and transmission
/// factors exactly 0 ([`Bsdf::is_diffuse_only`] for every texel, textures being finite).
pub fn is_lambertian(m: &Material) -> bool {
    m.metallic == 0.0 && m.specular == 0.0 && m.transmission == 0.0
}

/// The scene, its lights and the settings: everything one radiance estimate reads.
pub struct Integrator<'s> {
    pub tracer: Tracer<'s>,
    pub lights: Lights,
    pub params: PathParams,
    pub strategies: Strategies,
    /// What the bake does about caustic paths ([`super::caustics`]); [`CausticRemedy::OFF`]
    /// unless the bake plan sets it. The path tracer applies regularisation; the bake applies
    /// the clamp to each cell's samples ([`Integrator::radiance_split_from`]).
    pub caustics: CausticRemedy,
}

/// The BSDF one vertex evaluates: the full one or, in a Lambert-only scene, [`Lambert`].
// One per vertex, on the stack: boxing the full BSDF would allocate at every bounce.
#[allow(clippy::large_enum_variant)]
enum VertexBsdf {
    Full(Bsdf),
    Lambert(Lambert),
}

impl VertexBsdf {
    fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        match self {
            VertexBsdf::Full(b) => b.eval(wo, wi),
            VertexBsdf::Lambert(b) => b.eval(wo, wi),
        }
    }

    fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        match self {
            VertexBsdf::Full(b) => b.pdf(wo, wi),
            VertexBsdf::Lambert(b) => b.pdf(wo, wi),
        }
    }

    fn sample(&self, wo: Vec3, u: [f32; 3]) -> Option<BsdfSample> {
        match self {
            VertexBsdf::Full(b) => b.sample(wo, u),
            VertexBsdf::Lambert(b) => b.sample(wo, u),
        }
    }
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
    /// The full integrator ([`Strategies::ALL`]).
    pub fn new(tracer: Tracer<'s>, params: PathParams) -> Self {
        let lights = Lights::new(tracer.scene);
        Self {
            tracer,
            lights,
            params,
            strategies: Strategies::ALL,
            caustics: CausticRemedy::OFF,
        }
    }

    /// The integrator of `scene` that runs only `strategies`; an error if the scene needs one
    /// they turn off (the switch would change the answer, not only its cost).
    pub fn configured(
        scene: &'s Scene,
        strategies: Strategies,
        params: PathParams,
    ) -> Result<Self> {
        let need = Strategies::required(scene);
        let missing: Vec<&str> = [
            (
                need.emitters && !strategies.emitters,
                "light sampling (it has emissive surfaces or punctual lights)",
            ),
            (
                need.environment && !strategies.environment,
                "environment sampling (it has an environment)",
            ),
            (
                need.specular && !strategies.specular,
                "the specular and transmission lobes (a surface is not Lambertian)",
            ),
        ]
        .into_iter()
        .filter_map(|(m, what)| m.then_some(what))
        .collect();
        if !missing.is_empty() {
            bail!(
                "scene {:?} needs {}, which the integrator was asked to leave out: that would \
                 change the radiance, not only its cost",
                scene.name,
                missing.join(", ")
            );
        }
        let mut integrator = Self::new(Tracer::new(scene), params);
        integrator.strategies = strategies;
        Ok(integrator)
    }

    /// The full integrator of `scene` with the default parameters but `max_bounces`.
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
        self.observed_radiance_from(hit, wo, sampler, &mut ())
    }

    /// [`Integrator::radiance_from`] and its indirect part (the terms that reached the point
    /// through another vertex, [`PathEvent::is_indirect`]); both zero when non-finite. The
    /// total is bit-identical to `radiance_from`'s.
    pub fn radiance_split_from(
        &self,
        hit: &SurfaceHit,
        wo: Vec3,
        sampler: &mut Sampler,
    ) -> (Vec3, Vec3) {
        let mut indirect = IndirectPart::default();
        let total = self.observed_radiance_from(hit, wo, sampler, &mut indirect);
        if total == Vec3::ZERO || !indirect.0.is_finite() {
            return (total, Vec3::ZERO);
        }
        (total, indirect.0)
    }

    /// [`Integrator::radiance_from`], showing `observer` every term it adds (a diagnostic:
    /// `tests/caustics.rs` breaks cells down by path signature with it). A non-finite
    /// estimate is dropped after the observer has seen its terms.
    pub fn observed_radiance_from<O: PathObserver>(
        &self,
        hit: &SurfaceHit,
        wo: Vec3,
        sampler: &mut Sampler,
        observer: &mut O,
    ) -> Vec3 {
        let l = self.trace(*hit, wo, sampler, observer);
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

    /// Path tracing from `hit` towards `wo`, the first vertex's emission included; every term
    /// added is shown to `observer`.
    fn trace<O: PathObserver>(
        &self,
        mut hit: SurfaceHit,
        mut wo: Vec3,
        sampler: &mut Sampler,
        observer: &mut O,
    ) -> Vec3 {
        let mut radiance = Vec3::ZERO;
        let mut throughput = Vec3::ONE;
        // Solid-angle pdf of the BSDF sample that found `hit` (None: not found by BSDF
        // sampling, so its emission is counted fully).
        let mut bsdf_pdf: Option<(f32, Vec3)> = None;
        let mut path = PathState::default();
        for bounce in 0..=self.params.max_bounces {
            let mut shading = shade(self.tracer.scene, &hit, wo);
            if let Some(term) = self.emission(&shading, &hit, bsdf_pdf, throughput) {
                radiance += term;
                let via = [Via::BsdfHit, Via::Emission][usize::from(bounce == 0)];
                observer.term(path.event(bounce, via), term);
            }
            if bounce == self.params.max_bounces {
                break;
            }
            path.scatter(bounce, &mut shading, self.caustics.regularize);
            let bsdf = self.vertex_bsdf(&shading);
            let wo_local = shading.frame.to_local(wo);
            let [pick, _] = sampler.next_2d();
            let light_u = sampler.next_2d();
            let [u0, u1] = sampler.next_2d();
            let [u2, rr] = sampler.next_2d();
            let direct =
                throughput * self.direct_light(&hit, &shading, &bsdf, wo_local, pick, light_u);
            radiance += direct;
            observer.term(path.event(bounce + 1, Via::LightSample), direct);

            let step = Step {
                shading: &shading,
                wo_local,
                u: [u0, u1, u2],
                rr,
                bounce,
            };
            let Some((wi, pdf)) = self.continue_path(&bsdf, &step, &mut throughput) else {
                break;
            };
            let ray = self.tracer.spawn(&hit, wi);
            let Some(next) = self.tracer.intersect(&ray, f32::INFINITY) else {
                let term = throughput * self.escaped(wi, pdf);
                radiance += term;
                observer.term(path.event(bounce + 1, Via::Escape), term);
                break;
            };
            bsdf_pdf = Some((pdf, hit.position));
            hit = next;
            wo = -wi;
        }
        radiance
    }

    /// The emission of `hit` towards the path, times `throughput`: fully when the vertex was
    /// not found by BSDF sampling (`bsdf_pdf` None), else weighted against light sampling.
    /// `None` when it emits nothing.
    fn emission(
        &self,
        shading: &Shading,
        hit: &SurfaceHit,
        bsdf_pdf: Option<(f32, Vec3)>,
        throughput: Vec3,
    ) -> Option<Vec3> {
        if shading.emitted == Vec3::ZERO {
            return None;
        }
        let weight = match bsdf_pdf {
            Some((pdf, from)) => power_heuristic(pdf, self.lights.pdf_of_hit(from, hit)),
            None => 1.0,
        };
        Some(throughput * shading.emitted * weight)
    }

    /// The direction (world space) and solid-angle pdf of the BSDF sample that continues the
    /// path at `step`'s vertex, `throughput` multiplied by its weight and Russian roulette's
    /// `1/q`; `None` ends the path (no sample, a sample below the geometric surface, or
    /// roulette).
    fn continue_path(
        &self,
        bsdf: &VertexBsdf,
        step: &Step,
        throughput: &mut Vec3,
    ) -> Option<(Vec3, f32)> {
        let sample = bsdf.sample(step.wo_local, step.u)?;
        let shading = step.shading;
        let wi = shading.frame.to_world(sample.wi);
        if sample.pdf <= 0.0
            || !sample.weight.is_finite()
            || wi.dot(shading.geometric_normal) * sample.wi.z < 0.0
        {
            return None;
        }
        *throughput *= sample.weight;
        if step.bounce + 1 >= self.params.roulette_after {
            let survive = throughput.max_element().min(0.95);
            if step.rr >= survive {
                return None;
            }
            *throughput /= survive;
        }
        Some((wi, sample.pdf))
    }

    /// The BSDF of a vertex: [`Lambert`] when the specular strategies are off.
    fn vertex_bsdf(&self, shading: &Shading) -> VertexBsdf {
        if self.strategies.specular {
            VertexBsdf::Full(Bsdf::new(&shading.bsdf))
        } else {
            VertexBsdf::Lambert(Lambert::new(&shading.bsdf))
        }
    }

    /// What a BSDF-sampled ray of direction `wi` (sampled with solid-angle pdf `bsdf_pdf`)
    /// that leaves the scene brings back: the environment, weighted against environment
    /// sampling.
    fn escaped(&self, wi: Vec3, bsdf_pdf: f32) -> Vec3 {
        if !self.strategies.environment {
            return Vec3::ZERO;
        }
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
        shading: &Shading,
        bsdf: &VertexBsdf,
        wo_local: Vec3,
        pick: f32,
        u: [f32; 2],
    ) -> Vec3 {
        if !(self.strategies.emitters || self.strategies.environment) {
            return Vec3::ZERO;
        }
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

/// One vertex's BSDF-sampling inputs: its shading, the outgoing direction in its frame, the
/// BSDF sample's three numbers, roulette's number and the bounce index.
struct Step<'a> {
    shading: &'a Shading,
    wo_local: Vec3,
    u: [f32; 3],
    rr: f32,
    bounce: u32,
}

/// What a path has been through: which vertices were glossy, and whether a diffuse one came
/// before (regularisation's condition).
#[derive(Clone, Copy, Debug, Default)]
struct PathState {
    glossy: u64,
    after_diffuse: bool,
}

impl PathState {
    /// Records scattering vertex `bounce`; a glossy one after a diffuse one is roughened to
    /// `regularize` when given ([`CausticRemedy::regularize`]).
    fn scatter(&mut self, bounce: u32, shading: &mut Shading, regularize: Option<f32>) {
        let glossy = is_glossy_vertex(&shading.bsdf);
        if glossy {
            if let (true, Some(r)) = (self.after_diffuse, regularize) {
                shading.bsdf.roughness = shading.bsdf.roughness.max(r);
            }
            if bounce < 64 {
                self.glossy |= 1 << bounce;
            }
        } else {
            self.after_diffuse = true;
        }
    }

    fn event(&self, vertices: u32, via: Via) -> PathEvent {
        PathEvent {
            vertices,
            glossy: self.glossy,
            via,
        }
    }
}
