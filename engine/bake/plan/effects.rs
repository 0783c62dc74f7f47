//! The scene's light-transport effects and the path-tracer strategies they call for: "simulate
//! only the effects a scene calls for" (DESIGN §4) applied to the integrator. Each effect that is
//! off turns off the strategy that would only ever add zero ([`Strategies`]): light sampling
//! without emissive surfaces or punctual lights, environment sampling without an environment,
//! the specular and transmission lobes when every surface is Lambertian (metallic, specular and
//! transmission factors 0). Glossy (view-dependent) shapes are a different, coarser question:
//! a rough dielectric bakes one direction per point, yet its 4% specular lobe is traced.

use crate::scene::{Material, Scene};
use crate::trace::integrator::{is_lambertian, Strategies};

/// Light-transport effects present in the scene; they configure the path tracer
/// ([`Effects::strategies`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Effects {
    pub area_lights: bool,
    pub punctual_lights: bool,
    /// An environment lights the scene (`--env`, or white for a scene without light).
    pub environment: bool,
    pub glossy: bool,
    pub transmission: bool,
    /// Some surface has a specular layer or transmission (metallic, specular or transmission
    /// factor non-zero), so the path tracer needs the full glTF BSDF; off, every surface is
    /// Lambertian, even a rough dielectric the plan bakes view-independent is not.
    pub specular_layer: bool,
    pub textures: bool,
}

impl Effects {
    /// The integrator strategies these effects need: light sampling only with emitters,
    /// environment sampling only with an environment, the full BSDF only with a specular layer
    /// (each exact: [`Strategies`]).
    pub fn strategies(&self) -> Strategies {
        Strategies {
            emitters: self.area_lights || self.punctual_lights,
            environment: self.environment,
            specular: self.specular_layer,
        }
    }
}

/// The effects of `scene`, whose materials as their textures have them are `effective`.
pub(super) fn scene_effects(scene: &Scene, effective: &[(Material, Option<String>)]) -> Effects {
    let used: Vec<&Material> = scene
        .shapes
        .iter()
        .map(|s| &effective[s.material].0)
        .collect();
    let emitting = scene.shapes.iter().any(|s| {
        scene.materials[s.material].is_emissive()
            && (0..s.triangles.len()).any(|t| {
                let [a, b, c] = s.triangle(t);
                (b - a).cross(c - a).length_squared() > 0.0
            })
    });
    Effects {
        area_lights: emitting,
        punctual_lights: scene.lights.iter().any(|l| l.intensity.max_element() > 0.0),
        environment: scene.environment.is_some(),
        glossy: used.iter().any(|m| !super::view_independent(m).0),
        transmission: used.iter().any(|m| m.transmission > 0.0),
        specular_layer: scene
            .shapes
            .iter()
            .any(|s| !is_lambertian(&scene.materials[s.material])),
        textures: !scene.textures.is_empty(),
    }
}
