//! The scene's light-transport effects and the path-tracer strategies they call for: "simulate
//! only the effects a scene calls for" (DESIGN §4) applied to the integrator. Each effect that is
//! off turns off the strategy that would only ever add zero ([`Strategies`]): light sampling
//! without emissive surfaces or punctual lights, environment sampling without an environment,
//! the specular and transmission lobes when every surface is Lambertian (metallic, specular and
//! transmission factors 0). Glossy (view-dependent) shapes are a different, coarser question:
//! a rough dielectric bakes one direction per point, yet its 4% specular lobe is traced.
//!
//! # Caustics
//! The caustic remedy (`trace::caustics`) is on only where caustic paths exist: a glossy
//! surface (a specular layer of roughness below 0.6, `is_glossy_vertex`) and a light (emitter
//! or environment) it can send energy from, and a diffuse surface to receive it. Without one of
//! the three no path carries light light → glossy → diffuse, so the remedy would only cost
//! (the clamp) or change the answer for nothing (regularisation): the plan turns it off and
//! says why. A glossy surface must also *see* a light (`glossy_sees_light`, a sampled
//! visibility test): caustic paths then start there (light → glossy → diffuse); one lit only
//! through other surfaces sends the diffuse surfaces light that NEE at those finds anyway.
//! `--caustics` overrides the choice ([`CausticsChoice`]).

use super::BakePlan;
use crate::scene::{LightKind, Material, Scene};
use crate::trace::brdf::BsdfParams;
use crate::trace::caustics::{
    is_glossy_vertex, CausticRemedy, DEFAULT_CLAMP_FACTOR, DEFAULT_REGULARIZE_ROUGHNESS,
};
use crate::trace::integrator::{needs_full_bsdf, Strategies};
use crate::trace::lights::{has_area_lights, has_punctual_lights};
use crate::trace::tracer::Tracer;
use anyhow::{bail, Result};
use glam::{Vec2, Vec3};
use std::fmt;
use std::str::FromStr;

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
    /// Caustic paths exist: a glossy surface, a light and a diffuse surface (module docs).
    pub caustics: bool,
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

/// The effects of `scene`, whose materials as their textures have them are `effective`;
/// `caustic_surfaces`: whether [`caustic_paths`] found a glossy surface that sees a light and
/// a diffuse one.
pub(super) fn scene_effects(
    scene: &Scene,
    effective: &[(Material, Option<String>)],
    caustic_surfaces: bool,
) -> Effects {
    let used: Vec<&Material> = scene
        .shapes
        .iter()
        .map(|s| &effective[s.material].0)
        .collect();
    let area_lights = has_area_lights(scene);
    let punctual_lights = has_punctual_lights(scene);
    let environment = scene.environment.is_some();
    Effects {
        area_lights,
        punctual_lights,
        environment,
        glossy: used.iter().any(|m| !super::view_independent(m).0),
        transmission: used.iter().any(|m| m.transmission > 0.0),
        specular_layer: needs_full_bsdf(scene),
        textures: !scene.textures.is_empty(),
        caustics: caustic_surfaces && (area_lights || punctual_lights || environment),
    }
}

/// Whether `m` (as its textures have it) is a glossy surface for caustics.
fn glossy_material(m: &Material) -> bool {
    is_glossy_vertex(&BsdfParams {
        metallic: m.metallic,
        roughness: m.roughness,
        specular: m.specular,
        transmission: m.transmission,
        ..BsdfParams::default()
    })
}

/// Why caustic paths can exist among the materials of `scene`'s shapes (as their textures
/// have them, `effective`): a glossy one that can reflect light onto a diffuse one (a
/// non-glossy one with a non-black base colour); or why they cannot. Lights are not checked.
pub(super) fn caustic_paths(
    scene: &Scene,
    effective: &[(Material, Option<String>)],
) -> Result<String, String> {
    let used: Vec<&Material> = scene
        .shapes
        .iter()
        .map(|s| &effective[s.material].0)
        .collect();
    let Some(glossy) = used.iter().find(|m| glossy_material(m)) else {
        return Err("no glossy surface".into());
    };
    let receives = |m: &&&Material| !glossy_material(m) && m.base_color.max_element() > 0.0;
    let Some(diffuse) = used.iter().find(receives) else {
        return Err("no diffuse surface".into());
    };
    if !glossy_sees_light(scene, effective) {
        return Err("no glossy surface sees a light".into());
    }
    Ok(format!(
        "glossy {:?} (roughness {}) can send a light's energy to diffuse {:?}",
        glossy.name, glossy.roughness, diffuse.name
    ))
}

/// Points of a shape [`glossy_sees_light`] tries (triangle centroids, evenly strided), and
/// of an emitter it aims at.
const SIGHT_POINTS: usize = 64;

/// Whether some point of a glossy shape has an unoccluded line to a light: an emissive
/// triangle's centroid, a punctual light, or (with an environment) the sky along one of 26
/// fixed directions. A sampled test (centroids of up to [`SIGHT_POINTS`] triangles per shape):
/// a glossy shape that sees a light only between them is missed.
fn glossy_sees_light(scene: &Scene, effective: &[(Material, Option<String>)]) -> bool {
    let tracer = &Tracer::new(scene);
    let points = |shape: usize| {
        let n = scene.shapes[shape].triangles.len();
        let stride = n.div_ceil(SIGHT_POINTS).max(1);
        (0..n)
            .step_by(stride)
            .map(move |t| tracer.surface(shape as u32, t as u32, Vec2::splat(1.0 / 3.0)))
    };
    let mut targets: Vec<Vec3> = Vec::new();
    for (i, shape) in scene.shapes.iter().enumerate() {
        if scene.materials[shape.material].is_emissive() {
            targets.extend(points(i).map(|hit| hit.position));
        }
    }
    let mut directions: Vec<Vec3> = Vec::new();
    for light in &scene.lights {
        match light.kind {
            LightKind::Directional => directions.push(-light.direction),
            _ => targets.push(light.position),
        }
    }
    if scene.environment.is_some() {
        let axis = [-1.0f32, 0.0, 1.0];
        for (x, y, z) in axis_triples(axis) {
            if (x, y, z) != (0.0, 0.0, 0.0) {
                directions.push(Vec3::new(x, y, z).normalize());
            }
        }
    }
    let glossy = (0..scene.shapes.len())
        .filter(|&i| glossy_material(&effective[scene.shapes[i].material].0));
    glossy.flat_map(points).any(|hit| {
        let sees = |dir: Vec3, reach: f32| !tracer.occluded(&tracer.spawn(&hit, dir), reach);
        targets.iter().any(|&t| {
            let d = t - hit.position;
            let len = d.length();
            len > 0.0 && sees(d / len, len * (1.0 - 1e-3))
        }) || directions.iter().any(|&d| sees(d, f32::INFINITY))
    })
}

/// The 27 triples of `axis` values.
fn axis_triples(axis: [f32; 3]) -> impl Iterator<Item = (f32, f32, f32)> {
    axis.into_iter().flat_map(move |x| {
        axis.into_iter()
            .flat_map(move |y| axis.into_iter().map(move |z| (x, y, z)))
    })
}

/// What `--caustics` asks for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CausticsChoice {
    /// The default remedy ([`CausticsChoice::Both`]) where caustic paths exist, off
    /// elsewhere.
    #[default]
    Auto,
    Off,
    /// The clamp only.
    Clamp,
    /// Regularisation only.
    Regularize,
    /// Regularisation, then the clamp (the default remedy).
    Both,
}

impl FromStr for CausticsChoice {
    type Err = anyhow::Error;

    fn from_str(text: &str) -> Result<Self> {
        Ok(match text {
            "auto" => CausticsChoice::Auto,
            "off" => CausticsChoice::Off,
            "clamp" => CausticsChoice::Clamp,
            "regularize" | "regularise" => CausticsChoice::Regularize,
            "both" => CausticsChoice::Both,
            other => bail!("--caustics {other:?}: expected auto, off, clamp, regularize or both"),
        })
    }
}

/// The caustic remedy of a scene whose caustic paths are `paths` ([`caustic_paths`]) and
/// effects `effects`, under `choice`, and the plan's line saying why.
fn caustic_remedy(
    paths: &Result<String, String>,
    effects: &Effects,
    choice: CausticsChoice,
) -> (CausticRemedy, String) {
    let clamp = CausticRemedy {
        clamp: Some(DEFAULT_CLAMP_FACTOR),
        regularize: None,
    };
    let regularize = CausticRemedy {
        clamp: None,
        regularize: Some(DEFAULT_REGULARIZE_ROUGHNESS),
    };
    // Both, chosen by measurement (BENCHMARKS.md "Caustics").
    let both = CausticRemedy {
        clamp: clamp.clamp,
        regularize: regularize.regularize,
    };
    let (remedy, why) = match (choice, paths.clone()) {
        (CausticsChoice::Off, _) => (CausticRemedy::OFF, "--caustics off".to_string()),
        (CausticsChoice::Clamp, _) => (clamp, "--caustics clamp".into()),
        (CausticsChoice::Regularize, _) => (regularize, "--caustics regularize".into()),
        (CausticsChoice::Both, _) => (both, "--caustics both".into()),
        (CausticsChoice::Auto, Err(why)) => (CausticRemedy::OFF, why),
        (CausticsChoice::Auto, Ok(_)) if !effects.caustics => {
            (CausticRemedy::OFF, "no light".into())
        }
        (CausticsChoice::Auto, Ok(why)) => (both, why),
    };
    let line = if remedy.is_off() {
        format!("caustic remedy: off: {why}")
    } else {
        format!("caustic remedy: {remedy}, because {why}")
    };
    (remedy, line)
}

impl BakePlan {
    /// Sets the caustic remedy as `--caustics` asks (`Auto`: the default remedy only where
    /// caustic paths exist).
    pub fn set_caustics(&mut self, choice: CausticsChoice) {
        (self.caustics, self.caustics_line) =
            caustic_remedy(&self.caustic_paths, &self.effects, choice);
    }
}

impl fmt::Display for Effects {
    /// The plan's `effects:` line and its `integrator:` line (what the effects turn off).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let on = |b: bool| if b { "on" } else { "off" };
        write!(
            f,
            "effects: area lights {}, punctual lights {}, environment {}, glossy paths {}, \
             transmission {}, textures {}, caustics {}\nintegrator: {}",
            on(self.area_lights),
            on(self.punctual_lights),
            on(self.environment),
            on(self.glossy),
            on(self.transmission),
            on(self.textures),
            on(self.caustics),
            self.strategies()
        )
    }
}
