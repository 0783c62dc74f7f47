//! The light whose highlight is probed: every area light (an emissive shape) and punctual
//! light of a scene, reduced to a centre, an angular size and an emitted power, and the
//! brightest of them.
//!
//! An area light is one emissive shape: its centre is the area-weighted centroid of its
//! triangles, its size the bounding radius (the farthest vertex from that centre), seen from a
//! point at distance d as the angular radius asin(r/d) (π/2 inside the bounding sphere). Its
//! power is π·A·luminance(Le), twice that when double-sided, as [`crate::trace::lights`]
//! weighs emissive triangles (an emissive texture modulates the radiance, not this estimate).
//! Punctual lights have radius 0 and the sampler's power estimates: 4π·luminance(I) for a
//! point, the cone's solid angle for a spot, E·π·r² over the scene's bounding sphere for a
//! directional light (at infinity: its "centre" is a direction). The environment is no light
//! here: it has no highlight to aim at.
#![forbid(unsafe_code)]

use crate::bake::adaptive::luminance;
use crate::scene::{LightKind, Scene};
use anyhow::{bail, Result};
use glam::Vec3;
use std::f32::consts::{FRAC_PI_2, PI};

/// Where a light is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightPlace {
    /// An emissive shape (index into `Scene::shapes`) about `centre`.
    Area { shape: usize },
    /// A point or spot light (index into `Scene::lights`).
    Point { light: usize },
    /// A directional light (index into `Scene::lights`); `centre` is unused, light arrives
    /// from `towards`.
    Directional { light: usize, towards: Vec3 },
}

/// A light reduced to what the probes need.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbedLight {
    /// The shape's or light's name.
    pub name: String,
    pub place: LightPlace,
    /// Area-weighted centroid (area light) or position (point, spot) \[m\].
    pub centre: Vec3,
    /// Bounding radius about `centre` \[m\]; 0 for punctual lights.
    pub radius: f32,
    /// Emitted power estimate (luminance) \[W\], what "brightest" compares.
    pub power: f32,
}

impl ProbedLight {
    /// `area`, `point`, `spot` or `directional`.
    pub fn kind(&self, scene: &Scene) -> &'static str {
        match self.place {
            LightPlace::Area { .. } => "area",
            LightPlace::Directional { .. } => "directional",
            LightPlace::Point { light } => match scene.lights[light].kind {
                LightKind::Spot { .. } => "spot",
                _ => "point",
            },
        }
    }

    /// The unit direction from `point` to the light's centre and the distance (∞ for a
    /// directional light).
    pub fn towards(&self, point: Vec3) -> (Vec3, f32) {
        match self.place {
            LightPlace::Directional { towards, .. } => (towards, f32::INFINITY),
            _ => {
                let d = self.centre - point;
                let distance = d.length();
                (d / distance.max(f32::MIN_POSITIVE), distance)
            }
        }
    }

    /// The angular radius \[rad\] of the light seen from distance `distance`: asin(r/d), π/2
    /// from inside its bounding sphere.
    pub fn angular_radius(&self, distance: f32) -> f32 {
        if self.radius <= 0.0 || !distance.is_finite() {
            0.0
        } else if distance <= self.radius {
            FRAC_PI_2
        } else {
            (self.radius / distance).asin()
        }
    }

    /// Whether a punctual light sends light to `point` at all: inside a spot's outer cone and
    /// within the light's range. Area and directional lights always do.
    pub fn reaches(&self, scene: &Scene, point: Vec3) -> bool {
        let LightPlace::Point { light } = self.place else {
            return true;
        };
        let light = &scene.lights[light];
        let d = point - light.position;
        if light.range.is_some_and(|range| d.length() > range) {
            return false;
        }
        match light.kind {
            LightKind::Spot { outer_cone, .. } => {
                d.normalize_or_zero().dot(light.direction) > outer_cone.cos()
            }
            _ => true,
        }
    }
}

/// The brightest light and how many lights the scene has.
#[derive(Clone, Debug, PartialEq)]
pub struct LightChoice {
    pub light: ProbedLight,
    /// Every light of the scene (area and punctual), the chosen one included.
    pub count: usize,
}

/// Every area light and punctual light of `scene` with positive power, in scene order
/// (shapes first).
pub fn scene_lights(scene: &Scene) -> Vec<ProbedLight> {
    let radius = bounding_radius(scene);
    let area = scene
        .shapes
        .iter()
        .enumerate()
        .filter_map(|(index, _)| area_light(scene, index));
    let punctual = scene.lights.iter().enumerate().map(|(index, light)| {
        let intensity = luminance(light.intensity);
        let (place, power) = match light.kind {
            LightKind::Point => (LightPlace::Point { light: index }, 4.0 * PI * intensity),
            LightKind::Spot { outer_cone, .. } => (
                LightPlace::Point { light: index },
                2.0 * PI * (1.0 - outer_cone.cos()).max(1e-4) * intensity,
            ),
            LightKind::Directional => (
                LightPlace::Directional {
                    light: index,
                    towards: -light.direction.normalize_or_zero(),
                },
                PI * radius * radius * intensity,
            ),
        };
        ProbedLight {
            name: light.name.clone(),
            place,
            centre: light.position,
            radius: 0.0,
            power,
        }
    });
    area.chain(punctual)
        .filter(|l| l.power > 0.0 && l.power.is_finite())
        .collect()
}

/// The brightest light of `scene` (the first of equals); an error naming the scene when it
/// has none.
pub fn brightest_light(scene: &Scene) -> Result<LightChoice> {
    let lights = scene_lights(scene);
    let Some(light) = lights
        .iter()
        .reduce(|best, l| if l.power > best.power { l } else { best })
    else {
        bail!(
            "scene {:?} has no area light (emissive shape) and no punctual light: there is no \
             highlight to probe (an environment alone has no mirror direction)",
            scene.name
        );
    };
    Ok(LightChoice {
        light: light.clone(),
        count: lights.len(),
    })
}

/// Shape `index` as an area light, when its material emits and it has area.
fn area_light(scene: &Scene, index: usize) -> Option<ProbedLight> {
    let shape = &scene.shapes[index];
    let material = &scene.materials[shape.material];
    if !material.is_emissive() {
        return None;
    }
    let (mut area, mut weighted) = (0.0f32, Vec3::ZERO);
    for t in 0..shape.triangles.len() {
        let [a, b, c] = shape.triangle(t);
        let triangle_area = 0.5 * (b - a).cross(c - a).length();
        if triangle_area > 0.0 && triangle_area.is_finite() {
            area += triangle_area;
            weighted += triangle_area * (a + b + c) / 3.0;
        }
    }
    if area <= 0.0 {
        return None;
    }
    let centre = weighted / area;
    let radius = shape
        .triangles
        .iter()
        .flatten()
        .map(|&v| (shape.positions[v as usize] - centre).length())
        .fold(0.0, f32::max);
    let sides = if material.double_sided { 2.0 } else { 1.0 };
    Some(ProbedLight {
        name: shape.name.clone(),
        place: LightPlace::Area { shape: index },
        centre,
        radius,
        power: PI * area * luminance(material.emissive) * sides,
    })
}

/// Radius of the scene's bounding sphere (the directional lights' power), 1 when empty.
fn bounding_radius(scene: &Scene) -> f32 {
    match scene.bounds() {
        Some((lo, hi)) => 0.5 * (hi - lo).length(),
        None => 1.0,
    }
}
