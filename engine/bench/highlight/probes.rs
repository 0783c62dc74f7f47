//! Where the highlight benchmark looks: points on every view-dependent shape of a plan that
//! see the light, and per point the mirror direction of the light and directions well away
//! from it.
//!
//! - **Points** are covered texels of the shape's position map (the points its bake
//!   evaluates, [`ShapePlan::position_map`]) whose surface sees the light's centre (a shadow
//!   ray; a ray that reaches the light's own shape counts as seeing it) with n·l above
//!   [`MIN_COS_LIGHT`] (a highlight at grazing light is faint and lies on the horizon). N of
//!   them are drawn without replacement by a seeded partial Fisher–Yates shuffle of the
//!   eligible texels in texel order, so the draw depends on the seed, the shape and the texel
//!   layout only.
//! - **Mirror probe**: ω = 2(n·l)n − l about the shading normal n (the interpolated vertex
//!   normal, as the tracer's surface has it), the direction in which a viewer sees the light's
//!   highlight; only where ω is also above the geometric surface (else the bake stores 0).
//! - **Off probes**: [`OFF_PER_POINT`] directions per point above the surface, at least
//!   [`OFF_FACTOR`] × the highlight's angular radius from ω. The radius is the light's angular
//!   radius seen from the point plus the GGX lobe's width ≈ 2α = 2·roughness² (roughness from
//!   the material's factor times its metallic-roughness texture at the point). They are
//!   cosine-distributed about n and rejected inside the cone: cosine, because that is how
//!   often a view direction meets a surface in an image (projected area), so the figure
//!   weighs directions as pixels do and not the horizon, where the lat-long bake's cells
//!   straddle the surface, more than a picture would. A point whose allowed region is empty
//!   (or missed in [`MAX_OFF_TRIES`] draws) gets fewer, and the report counts them.
//!
//! Every random number is a hash of (seed, shape, point, probe, try, dimension) (STYLE rule 8).
//! Each probe is finally located as `slfvk probe` locates it (traced from just off the point
//! back onto the surface); one whose surface is another shape (a point where two shapes touch)
//! is dropped and counted.
#![forbid(unsafe_code)]

use super::light::{brightest_light, LightChoice, LightPlace, ProbedLight};
use crate::bake::plan::{BakePlan, ShapePlan};
use crate::bake::position_map::TexelKind;
use crate::math::{hash_words, unit_f32, Frame};
use crate::scene::Scene;
use crate::trace::probe::{locate, ProbeRay};
use crate::trace::tracer::{SurfaceHit, Tracer};
use anyhow::{bail, Result};
use glam::Vec3;
use rayon::prelude::*;
use std::f32::consts::PI;

/// Least n·l at a point: the light is at least ≈ 11.5° above its horizon.
pub const MIN_COS_LIGHT: f32 = 0.2;
/// Least cosine between a probe's direction and the geometric normal (≈ 5.7° above the
/// surface): at grazing directions `slfvk probe`'s surface search (a ray back along the
/// direction from just off the point) can miss the point it left.
pub const MIN_COS_VIEW: f32 = 0.1;
/// Off probes per point.
pub const OFF_PER_POINT: usize = 2;
/// Off probes lie at least this many highlight radii from the mirror direction.
pub const OFF_FACTOR: f32 = 3.0;
/// Draws per off probe before giving up on it.
pub const MAX_OFF_TRIES: u32 = 1024;

/// Salts of the random streams.
const POINT_SALT: u64 = 0x6869_6768_706f_696e;
const OFF_SALT: u64 = 0x6869_6768_6f66_6600;

/// Which kind of direction a probe looks in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ProbeClass {
    /// The mirror direction of the light's centre.
    Mirror,
    /// A direction at least [`OFF_FACTOR`] highlight radii from it.
    Off,
}

impl ProbeClass {
    pub const ALL: [ProbeClass; 2] = [ProbeClass::Mirror, ProbeClass::Off];

    /// `mirror` or `off`, as the CSV and JSON spell it.
    pub fn name(self) -> &'static str {
        match self {
            ProbeClass::Mirror => "mirror",
            ProbeClass::Off => "off",
        }
    }
}

/// One probe with where it came from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HighlightProbe {
    /// Index into `Scene::shapes`.
    pub shape: usize,
    pub class: ProbeClass,
    /// The point's index among its shape's drawn points, and its texel in the position map.
    pub point: usize,
    pub texel: usize,
    /// The surface point and outgoing direction.
    pub ray: ProbeRay,
    /// Unit shading and geometric normals at the point.
    pub normal: Vec3,
    pub geometric_normal: Vec3,
    /// The point's mirror direction of the light.
    pub mirror: Vec3,
    /// The highlight's angular radius at the point \[rad\] (light + lobe).
    pub highlight_radius: f32,
}

/// What the draw found on one shape.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeDraw {
    /// Index into `Scene::shapes`, and its name.
    pub shape: usize,
    pub name: String,
    /// Covered texels of its position map, and those that see the light.
    pub covered: usize,
    pub eligible: usize,
    /// Points drawn (at most the asked number).
    pub points: usize,
    /// Mean roughness and highlight radius \[rad\] over the drawn points.
    pub roughness: f32,
    pub highlight_radius: f32,
    /// Probes not made: mirror directions below the geometric surface, off directions that
    /// found no room, and probes whose located surface was another shape.
    pub mirror_missing: usize,
    pub off_missing: usize,
    pub dropped: usize,
}

/// Every probe of a plan's glossy shapes.
#[derive(Clone, Debug, PartialEq)]
pub struct ProbeSet {
    pub light: LightChoice,
    pub shapes: Vec<ShapeDraw>,
    /// In shape order, then point order, the mirror probe before the off ones.
    pub probes: Vec<HighlightProbe>,
}

/// The probes of every view-dependent shape of `plan`: `points` points each, drawn with
/// `seed` (module docs). Errors name what is missing: a light, a glossy shape, a point that
/// sees the light.
pub fn highlight_probes(
    scene: &Scene,
    plan: &BakePlan,
    points: usize,
    seed: u64,
) -> Result<ProbeSet> {
    if points == 0 {
        bail!("probes 0: at least one point per glossy shape is needed");
    }
    let light = brightest_light(scene)?;
    let glossy: Vec<&ShapePlan> = plan
        .shapes
        .iter()
        .filter(|p| {
            p.view_dependent && !scene.materials[scene.shapes[p.shape].material].is_emissive()
        })
        .collect();
    if glossy.is_empty() {
        bail!(
            "scene {:?} has no view-dependent (glossy) shape in its {} plan: no highlight to \
             measure (a shape is glossy when metallic > 0, transmissive, or a dielectric with \
             specular > 0 and roughness below the planner's diffuse threshold)",
            scene.name,
            plan.quality.name()
        );
    }
    let tracer = Tracer::new(scene);
    let mut shapes = Vec::new();
    let mut probes = Vec::new();
    for shape_plan in glossy {
        let (draw, shape_probes) = shape_probes(&tracer, shape_plan, &light.light, points, seed)?;
        shapes.push(draw);
        probes.extend(shape_probes);
    }
    drop_foreign_hits(&tracer, &mut shapes, &mut probes)?;
    if probes.is_empty() {
        bail!(
            "no point of scene {:?}'s glossy shapes sees light {:?} with n·l > {MIN_COS_LIGHT}: \
             nothing to probe",
            scene.name,
            light.light.name
        );
    }
    Ok(ProbeSet {
        light,
        shapes,
        probes,
    })
}

/// A surface point that sees the light: its texel, surface and direction to the light.
struct Eligible {
    texel: usize,
    hit: SurfaceHit,
    to_light: Vec3,
    distance: f32,
}

/// One shape's points and probes.
fn shape_probes(
    tracer: &Tracer,
    shape_plan: &ShapePlan,
    light: &ProbedLight,
    points: usize,
    seed: u64,
) -> Result<(ShapeDraw, Vec<HighlightProbe>)> {
    let map = shape_plan.position_map(tracer.scene)?;
    let covered: Vec<(usize, u32, glam::Vec2)> = map
        .samples
        .iter()
        .zip(&map.kinds)
        .enumerate()
        .filter_map(|(texel, (sample, kind))| match (sample, kind) {
            (Some(s), TexelKind::Covered) => Some((texel, s.triangle, s.barycentric)),
            _ => None,
        })
        .collect();
    let shape = shape_plan.shape as u32;
    let mut eligible: Vec<Eligible> = covered
        .par_iter()
        .filter_map(|&(texel, triangle, barycentric)| {
            let hit = tracer.surface(shape, triangle, barycentric);
            sees_light(tracer, &hit, light).map(|(to_light, distance)| Eligible {
                texel,
                hit,
                to_light,
                distance,
            })
        })
        .collect();
    let eligible_count = eligible.len();
    let drawn = draw(
        &mut eligible,
        points,
        hash_words(&[seed, POINT_SALT, shape.into()]),
    );
    let mut draw = ShapeDraw {
        shape: shape_plan.shape,
        name: shape_plan.name.clone(),
        covered: covered.len(),
        eligible: eligible_count,
        points: drawn.len(),
        // The material's factor until points are drawn (their mean replaces it).
        roughness: if drawn.is_empty() {
            tracer.scene.materials[tracer.scene.shapes[shape_plan.shape].material].roughness
        } else {
            0.0
        },
        highlight_radius: 0.0,
        mirror_missing: 0,
        off_missing: 0,
        dropped: 0,
    };
    let mut probes = Vec::new();
    for (point, e) in drawn.iter().enumerate() {
        let roughness = roughness_at(tracer.scene, &e.hit);
        let n = e.hit.shading_normal;
        let mirror = (2.0 * n.dot(e.to_light) * n - e.to_light).normalize();
        let radius = light.angular_radius(e.distance) + 2.0 * roughness * roughness;
        draw.roughness += roughness / drawn.len() as f32;
        draw.highlight_radius += radius / drawn.len() as f32;
        let probe = |class, direction| HighlightProbe {
            shape: shape_plan.shape,
            class,
            point,
            texel: e.texel,
            ray: ProbeRay {
                point: e.hit.position,
                direction,
            },
            normal: n,
            geometric_normal: e.hit.geometric_normal,
            mirror,
            highlight_radius: radius,
        };
        if mirror.dot(e.hit.geometric_normal) > MIN_COS_VIEW {
            probes.push(probe(ProbeClass::Mirror, mirror));
        } else {
            draw.mirror_missing += 1;
        }
        for k in 0..OFF_PER_POINT {
            let words = [seed, OFF_SALT, shape.into(), point as u64, k as u64];
            match off_direction(&e.hit, mirror, OFF_FACTOR * radius, &words) {
                Some(direction) => probes.push(probe(ProbeClass::Off, direction)),
                None => draw.off_missing += 1,
            }
        }
    }
    Ok((draw, probes))
}

/// The direction and distance to the light's centre from `hit`, when the light reaches it,
/// n·l > [`MIN_COS_LIGHT`] on both normals and nothing but the light's own shape is in the way.
fn sees_light(tracer: &Tracer, hit: &SurfaceHit, light: &ProbedLight) -> Option<(Vec3, f32)> {
    let (to_light, distance) = light.towards(hit.position);
    let above = hit.shading_normal.dot(to_light) > MIN_COS_LIGHT
        && hit.geometric_normal.dot(to_light) > 0.0;
    if !above || !light.reaches(tracer.scene, hit.position) {
        return None;
    }
    let ray = tracer.spawn(hit, to_light);
    let blocker = tracer.intersect(&ray, distance);
    let own = |b: &SurfaceHit| matches!(light.place, LightPlace::Area { shape } if b.shape as usize == shape);
    blocker
        .is_none_or(|b| own(&b))
        .then_some((to_light, distance))
}

/// Up to `n` items of `items` drawn without replacement (a partial Fisher–Yates shuffle
/// seeded by `seed`), in the order drawn.
fn draw<T>(items: &mut [T], n: usize, seed: u64) -> &[T] {
    let n = n.min(items.len());
    for j in 0..n {
        let left = (items.len() - j) as u64;
        let pick = j + (hash_words(&[seed, j as u64]) % left) as usize;
        items.swap(j, pick);
    }
    &items[..n]
}

/// The roughness the lobe width uses at `hit`: the material's factor times the green channel
/// of its metallic-roughness texture there (glTF), clamped to [0, 1].
fn roughness_at(scene: &Scene, hit: &SurfaceHit) -> f32 {
    let material = &scene.materials[scene.shapes[hit.shape as usize].material];
    let texture = material.metallic_roughness_texture.map_or(1.0, |t| {
        scene.textures[t.texture].sample(t.uv(hit.uv0, hit.uv1)).y
    });
    (material.roughness * texture).clamp(0.0, 1.0)
}

/// A cosine-distributed direction about the shading normal, above the geometric surface and at
/// least `min_angle` from `mirror`; `None` when none exists or [`MAX_OFF_TRIES`] draws miss.
/// `words` seed the draws.
fn off_direction(hit: &SurfaceHit, mirror: Vec3, min_angle: f32, words: &[u64]) -> Option<Vec3> {
    if min_angle >= PI {
        return None;
    }
    let max_cos = min_angle.cos();
    let frame = Frame::from_normal(hit.shading_normal);
    (0..MAX_OFF_TRIES).find_map(|attempt| {
        let mut key = words.to_vec();
        key.push(u64::from(attempt));
        let h = hash_words(&key);
        let (u1, u2) = (unit_f32(h), unit_f32(hash_words(&[h, 1])));
        // Malley's method: a uniform point on the disc lifted onto the hemisphere.
        let (r, phi) = (u1.sqrt(), 2.0 * PI * u2);
        let z = (1.0 - u1).max(0.0).sqrt();
        let d = frame.to_world(Vec3::new(r * phi.cos(), r * phi.sin(), z));
        let ok = z > 0.0 && d.dot(hit.geometric_normal) > MIN_COS_VIEW && d.dot(mirror) <= max_cos;
        ok.then_some(d)
    })
}

/// Drops the probes whose located surface (as `slfvk probe` finds it) is another shape,
/// counting them per shape.
fn drop_foreign_hits(
    tracer: &Tracer,
    shapes: &mut [ShapeDraw],
    probes: &mut Vec<HighlightProbe>,
) -> Result<()> {
    let rays: Vec<ProbeRay> = probes.iter().map(|p| p.ray).collect();
    let hits = locate(tracer, &rays)?;
    let keep: Vec<bool> = hits
        .iter()
        .zip(probes.iter())
        .map(|(h, p)| h.shape as usize == p.shape)
        .collect();
    let mut verdicts = keep.into_iter();
    let mut dropped = Vec::new();
    probes.retain(|p| {
        let kept = verdicts.next().unwrap_or(false);
        if !kept {
            dropped.push(p.shape);
        }
        kept
    });
    for shape in dropped {
        if let Some(draw) = shapes.iter_mut().find(|d| d.shape == shape) {
            draw.dropped += 1;
        }
    }
    Ok(())
}
