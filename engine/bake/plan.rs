//! The planner: "simulate only the effects a scene calls for" (DESIGN §4).
//!
//! Per shape it chooses the spatial resolution X×Y, the direction grid Z×W, super-sampling s,
//! the compression plan (k terms, η clusters) and the samples per sub-direction, each with the
//! reason, from the shape's material, its textures and the quality preset; glTF `extras.slf`
//! and command-line overrides win, in that order (command line last). For the scene it lists
//! the light-transport effects present; a scene without light is an error.
//!
//! Rules:
//! - A shape whose material is view-independent (metallic 0, no transmission, and either
//!   specular 0 or roughness ≥ [`DIFFUSE_ROUGHNESS`], where the dielectric lobe is at most ~4%
//!   and broad) bakes one direction per point: Z = W = 1, s = 1, k = 1, η = 1. The single
//!   column holds the radiance along the shading normal.
//! - A glossy shape gets W from its GGX width α = roughness²: about π/(2α) cells over the polar
//!   range so a lobe spans ≥ 2 cells, rounded up to a multiple of 4 and capped by the preset;
//!   Z = 2W (azimuth spans twice the angle).
//! - X = Y from the preset, raised for a textured material up to the texture's resolution
//!   (capped at 4× the preset) so the texture is not blurred by the spatial sampling.
//! - Shapes without lightmap UVs cannot be baked: they are excluded with a warning (later
//!   stages path-trace them). So are shapes whose lightmap UVs are NaN or lie outside
//!   [0, 1]² (the position map's check, [`check_lightmap_uvs`]), with its reason.
//!
//! # Limits
//!
//! Every value, from the preset, `extras.slf` or the command line, is checked once, here,
//! before anything is allocated, and an error names the shape, the value and the limit:
//! each of X, Y, Z, W, s, k, η and spp at least 1; X and Y at most the position map's
//! [`MAX_AXIS`] and X·Y at most [`MAX_TEXELS`]; Z·W at most [`MAX_DIRECTIONS`]; s at most
//! [`MAX_S`]; s²·spp at most [`MAX_SUB_SAMPLES`] (the sample index of one direction is a u32);
//! the radiance matrix X·Y × Z·W × RGB f32, which compression holds in memory, at most
//! [`MAX_MATRIX_BYTES`] (the error gives the size it would need). k above the rank bound
//! min(X·Y, Z·W) and η above the points X·Y are clamped with the reason in the plan: terms
//! beyond the rank and clusters beyond the points add nothing ([`fit_compression`], which
//! `slfvk compress` applies to `--terms`/`--clusters` too).

use super::position_map::{check_lightmap_uvs, MAX_AXIS, MAX_TEXELS};
use crate::scene::{Material, Scene, Shape};
use anyhow::{bail, Result};
use std::fmt;

/// The most directions Z·W of one shape.
pub const MAX_DIRECTIONS: u64 = 1 << 20;
/// The largest super-sampling factor s (s×s sub-directions per direction).
pub const MAX_S: u32 = 64;
/// The most paths per direction cell, s²·spp: sample indices of one cell's Sobol sequence
/// are `u32` (`sub-direction · spp + sample`), kept far from overflow.
pub const MAX_SUB_SAMPLES: u64 = 1 << 24;
/// The largest radiance matrix of one shape, X·Y·Z·W·3 f32 (32 GiB): compression holds a
/// shape's matrix in memory.
pub const MAX_MATRIX_BYTES: u64 = 1 << 35;

/// Roughness from which a non-metallic, non-transmissive material is baked view-independent.
pub const DIFFUSE_ROUGHNESS: f32 = 0.6;

/// Quality presets. `Paper` is the seed's Table 3.1 (X×Y 256², glossy Z×W 64×32, k 8, η 256,
/// s 5), except that view-independent shapes bake one direction, where the seed used 32×16.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    Draft,
    Preview,
    Final,
    Paper,
}

impl Quality {
    pub fn name(self) -> &'static str {
        match self {
            Quality::Draft => "draft",
            Quality::Preview => "preview",
            Quality::Final => "final",
            Quality::Paper => "paper",
        }
    }

    /// Parses `draft|preview|final|paper`.
    pub fn parse(name: &str) -> Result<Self> {
        Ok(match name {
            "draft" => Quality::Draft,
            "preview" => Quality::Preview,
            "final" => Quality::Final,
            "paper" => Quality::Paper,
            other => bail!("quality {other:?} is not one of draft, preview, final, paper"),
        })
    }

    fn settings(self) -> Preset {
        match self {
            Quality::Draft => Preset {
                xy: 32,
                max_w: 8,
                s: 1,
                k: 4,
                clusters: 16,
                spp: 4,
                diffuse_spp: 16,
            },
            Quality::Preview => Preset {
                xy: 64,
                max_w: 16,
                s: 3,
                k: 6,
                clusters: 64,
                spp: 4,
                diffuse_spp: 64,
            },
            Quality::Final => Preset {
                xy: 128,
                max_w: 32,
                s: 5,
                k: 8,
                clusters: 128,
                spp: 8,
                diffuse_spp: 256,
            },
            Quality::Paper => Preset {
                xy: 256,
                max_w: 32,
                s: 5,
                k: 8,
                clusters: 256,
                spp: 4,
                diffuse_spp: 256,
            },
        }
    }
}

/// What a preset sets.
#[derive(Clone, Copy, Debug)]
struct Preset {
    /// Spatial resolution X = Y.
    xy: u32,
    /// Largest W for glossy shapes (Z = 2W).
    max_w: u32,
    s: u32,
    k: u32,
    clusters: u32,
    /// Samples per sub-direction of a glossy shape.
    spp: u32,
    /// Samples per point of a view-independent shape.
    diffuse_spp: u32,
}

/// Command-line overrides (`--x` …), applied after `extras.slf`.
#[derive(Clone, Copy, Debug, Default)]
pub struct PlanOverrides {
    pub x: Option<u32>,
    pub y: Option<u32>,
    pub z: Option<u32>,
    pub w: Option<u32>,
    pub s: Option<u32>,
    pub k: Option<u32>,
    pub clusters: Option<u32>,
    pub spp: Option<u32>,
}

/// The plan of one shape.
#[derive(Clone, Debug)]
pub struct ShapePlan {
    /// Index into `Scene::shapes`.
    pub shape: usize,
    pub name: String,
    pub x: u32,
    pub y: u32,
    pub z: u32,
    pub w: u32,
    pub s: u32,
    pub k: u32,
    pub clusters: u32,
    /// Path samples per sub-direction (per point for a 1×1 direction grid).
    pub spp: u32,
    /// Whether radiance depends on the direction (false: Z = W = 1).
    pub view_dependent: bool,
    /// Whether directions below the surface carry light (transmission).
    pub transmissive: bool,
    /// Why each value is what it is.
    pub reasons: Vec<String>,
}

/// Light-transport effects present in the scene (the path tracer evaluates exactly these).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Effects {
    pub area_lights: bool,
    pub punctual_lights: bool,
    pub glossy: bool,
    pub transmission: bool,
    pub textures: bool,
}

/// The whole plan.
#[derive(Clone, Debug)]
pub struct BakePlan {
    pub quality: Quality,
    pub shapes: Vec<ShapePlan>,
    /// Shapes left out, with the reason.
    pub excluded: Vec<(String, String)>,
    pub effects: Effects,
    /// Bounces before a path ends: 16 with glossy or transmissive paths, else 8.
    pub max_bounces: u32,
    /// Seed of every random number of the bake.
    pub seed: u64,
}

/// Whether `m` is baked view-independent, and why.
fn view_independent(m: &Material) -> (bool, String) {
    if m.metallic > 0.0 {
        return (false, format!("metallic {}", m.metallic));
    }
    if m.transmission > 0.0 {
        return (false, format!("transmission {}", m.transmission));
    }
    if m.specular == 0.0 {
        return (true, "Lambertian (specular 0)".into());
    }
    if m.roughness >= DIFFUSE_ROUGHNESS {
        return (
            true,
            format!(
                "rough dielectric (roughness {} ≥ {DIFFUSE_ROUGHNESS})",
                m.roughness
            ),
        );
    }
    (
        false,
        format!("glossy dielectric (roughness {})", m.roughness),
    )
}

/// W for a GGX lobe of `roughness`: ~π/(2α) cells so a lobe spans ≥ 2, multiple of 4.
fn glossy_w(roughness: f32, max_w: u32) -> u32 {
    let alpha = (roughness * roughness).max(1e-3);
    let w = (std::f32::consts::PI / (2.0 * alpha)).ceil() as u32;
    (w.div_ceil(4) * 4).clamp(4, max_w)
}

/// Plans the bake of `scene`.
pub fn plan(
    scene: &Scene,
    quality: Quality,
    overrides: &PlanOverrides,
    seed: u64,
) -> Result<BakePlan> {
    let effects = scene_effects(scene);
    if !effects.area_lights && !effects.punctual_lights {
        bail!(
            "scene {:?} has no light (no emissive material and no KHR_lights_punctual light): \
             a bake would be black",
            scene.name
        );
    }
    let preset = quality.settings();
    let mut shapes = Vec::new();
    let mut excluded = Vec::new();
    for (i, shape) in scene.shapes.iter().enumerate() {
        if let Some(reason) = unbakeable(shape) {
            excluded.push((shape.name.clone(), reason));
            continue;
        }
        let material = &scene.materials[shape.material];
        let mut p = shape_plan(scene, i, material, preset);
        apply_overrides(&mut p, &shape.slf.into(), "extras.slf");
        apply_overrides(&mut p, overrides, "command line");
        validate(&mut p).map_err(|e| e.context(format!("planning scene {:?}", scene.name)))?;
        shapes.push(p);
    }
    Ok(BakePlan {
        quality,
        shapes,
        excluded,
        effects,
        max_bounces: if effects.glossy || effects.transmission {
            16
        } else {
            8
        },
        seed,
    })
}

/// Why `shape` cannot be baked, if it cannot: no lightmap UVs, or lightmap UVs the position
/// map would refuse (NaN, outside [0, 1]²).
fn unbakeable(shape: &Shape) -> Option<String> {
    if shape.lightmap_uvs().is_empty() {
        return Some("no lightmap UVs (TEXCOORD_0/1)".to_string());
    }
    check_lightmap_uvs(shape).err().map(|e| format!("{e:#}"))
}

fn shape_plan(scene: &Scene, index: usize, m: &Material, preset: Preset) -> ShapePlan {
    let shape = &scene.shapes[index];
    let (diffuse, why) = view_independent(m);
    let mut reasons = Vec::new();
    let texture = [
        &m.base_color_texture,
        &m.metallic_roughness_texture,
        &m.emissive_texture,
        &m.normal_texture,
    ]
    .into_iter()
    .flatten()
    .map(|t| &scene.textures[t.texture])
    .map(|t| t.width.max(t.height))
    .max();
    let xy = match texture {
        Some(size) if size > preset.xy => {
            let xy = size.min(4 * preset.xy);
            reasons.push(format!(
                "X×Y {xy}² from a {size}-texel texture (preset {})",
                preset.xy
            ));
            xy
        }
        _ => {
            reasons.push(format!("X×Y {}² from the preset", preset.xy));
            preset.xy
        }
    };
    let (z, w, s, k, clusters, spp) = if diffuse {
        reasons.push(format!(
            "{why}: one direction per point (Z=W=1, s=1, k=1, η=1)"
        ));
        (1, 1, 1, 1, 1, preset.diffuse_spp)
    } else {
        let w = glossy_w(m.roughness, preset.max_w);
        reasons.push(format!(
            "{why}: Z×W {}×{w} for a GGX lobe of α={:.3} (preset cap W={}), s={}, k={}, η={}",
            2 * w,
            (m.roughness * m.roughness).max(1e-3),
            preset.max_w,
            preset.s,
            preset.k,
            preset.clusters
        ));
        (2 * w, w, preset.s, preset.k, preset.clusters, preset.spp)
    };
    ShapePlan {
        shape: index,
        name: shape.name.clone(),
        x: xy,
        y: xy,
        z,
        w,
        s,
        k,
        clusters,
        spp,
        view_dependent: !diffuse,
        transmissive: m.transmission > 0.0,
        reasons,
    }
}

impl From<crate::scene::SlfOverrides> for PlanOverrides {
    fn from(o: crate::scene::SlfOverrides) -> Self {
        Self {
            x: o.x,
            y: o.y,
            z: o.z,
            w: o.w,
            s: o.s,
            k: o.k,
            clusters: o.clusters,
            spp: None,
        }
    }
}

fn apply_overrides(p: &mut ShapePlan, o: &PlanOverrides, source: &str) {
    let fields: [(&str, Option<u32>, &mut u32); 8] = [
        ("x", o.x, &mut p.x),
        ("y", o.y, &mut p.y),
        ("z", o.z, &mut p.z),
        ("w", o.w, &mut p.w),
        ("s", o.s, &mut p.s),
        ("k", o.k, &mut p.k),
        ("clusters", o.clusters, &mut p.clusters),
        ("spp", o.spp, &mut p.spp),
    ];
    let mut set = Vec::new();
    for (name, value, slot) in fields {
        if let Some(v) = value {
            *slot = v;
            set.push(format!("{name}={v}"));
        }
    }
    if !set.is_empty() {
        p.reasons
            .push(format!("{} from the {source}", set.join(", ")));
        p.view_dependent = p.z * p.w > 1;
    }
}

/// Rejects values no bake can use, naming the shape, the value and the limit; clamps k and η
/// to what the matrix can use, with the reason (module docs, "Limits").
fn validate(p: &mut ShapePlan) -> Result<()> {
    for (name, v) in [
        ("x", p.x),
        ("y", p.y),
        ("z", p.z),
        ("w", p.w),
        ("s", p.s),
        ("k", p.k),
        ("clusters", p.clusters),
        ("spp", p.spp),
    ] {
        if v == 0 {
            bail!(
                "shape {:?}: {name} = 0 (every setting must be at least 1)",
                p.name
            );
        }
    }
    for (name, v) in [("x", p.x), ("y", p.y)] {
        if v > MAX_AXIS {
            bail!(
                "shape {:?}: {name} = {v} exceeds {MAX_AXIS} texels per axis",
                p.name
            );
        }
    }
    let points = u64::from(p.x) * u64::from(p.y);
    if points > MAX_TEXELS {
        bail!(
            "shape {:?}: X×Y = {}×{} exceeds {MAX_TEXELS} points",
            p.name,
            p.x,
            p.y
        );
    }
    let directions = u64::from(p.z) * u64::from(p.w);
    if directions > MAX_DIRECTIONS {
        bail!(
            "shape {:?}: Z×W = {}×{} exceeds {MAX_DIRECTIONS} directions",
            p.name,
            p.z,
            p.w
        );
    }
    if p.s > MAX_S {
        bail!("shape {:?}: s = {} exceeds {MAX_S}", p.name, p.s);
    }
    let sub_samples = u64::from(p.s) * u64::from(p.s) * u64::from(p.spp);
    if sub_samples > MAX_SUB_SAMPLES {
        bail!(
            "shape {:?}: s²·spp = {}²·{} = {sub_samples} paths per direction exceeds \
             {MAX_SUB_SAMPLES}",
            p.name,
            p.s,
            p.spp
        );
    }
    let bytes = points * directions * 12;
    if bytes > MAX_MATRIX_BYTES {
        bail!(
            "shape {:?}: the radiance matrix of X×Y×Z×W = {}×{}×{}×{} RGB f32 would need {}, \
             more than the {} a shape may hold in memory to compress",
            p.name,
            p.x,
            p.y,
            p.z,
            p.w,
            gib(bytes),
            gib(MAX_MATRIX_BYTES)
        );
    }
    let fit = fit_compression(&p.name, points, directions, p.k, p.clusters)?;
    p.k = fit.terms;
    p.clusters = fit.clusters;
    p.reasons.extend(fit.notes);
    Ok(())
}

/// A byte count in GiB, for messages.
fn gib(bytes: u64) -> String {
    format!("{:.1} GiB", bytes as f64 / f64::from(1u32 << 30))
}

/// Compression settings that fit a matrix, and why they differ from those asked for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CompressionFit {
    pub terms: u32,
    pub clusters: u32,
    /// One note per clamped value, naming the value asked for and the bound.
    pub notes: Vec<String>,
}

/// Clamps `terms` to the rank bound min(points, directions) and `clusters` to the points of
/// shape `shape`'s `points × directions` matrix: terms beyond the rank reconstruct nothing
/// (they would be zero maps) and a cluster needs a point, so the clamp loses nothing. Then
/// refuses settings whose view maps (η · directions · k RGB f32, seed Eq. 2.5) would exceed
/// [`MAX_MATRIX_BYTES`], naming k, η and the size. Zero is left to the caller's own check.
pub fn fit_compression(
    shape: &str,
    points: u64,
    directions: u64,
    terms: u32,
    clusters: u32,
) -> Result<CompressionFit> {
    let rank = points.min(directions);
    let mut notes = Vec::new();
    let terms = if u64::from(terms) > rank {
        notes.push(format!(
            "k {terms} clamped to {rank}: the rank bound min(X·Y = {points}, Z·W = {directions})"
        ));
        rank as u32
    } else {
        terms
    };
    let clusters = if u64::from(clusters) > points {
        notes.push(format!(
            "η {clusters} clamped to {points}: a cluster needs a point (X·Y = {points})"
        ));
        points as u32
    } else {
        clusters
    };
    let view_bytes = u128::from(clusters) * u128::from(directions) * u128::from(terms) * 12;
    let view_bytes = u64::try_from(view_bytes).unwrap_or(u64::MAX);
    if view_bytes > MAX_MATRIX_BYTES {
        bail!(
            "shape {shape:?}: η = {clusters} view maps of {directions} directions × k = {terms} \
             terms would need {}, more than {}",
            gib(view_bytes),
            gib(MAX_MATRIX_BYTES)
        );
    }
    Ok(CompressionFit {
        terms,
        clusters,
        notes,
    })
}

fn scene_effects(scene: &Scene) -> Effects {
    let used: Vec<&Material> = scene
        .shapes
        .iter()
        .map(|s| &scene.materials[s.material])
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
        glossy: used.iter().any(|m| !view_independent(m).0),
        transmission: used.iter().any(|m| m.transmission > 0.0),
        textures: !scene.textures.is_empty(),
    }
}

impl fmt::Display for BakePlan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let e = &self.effects;
        let on = |b: bool| if b { "on" } else { "off" };
        writeln!(
            f,
            "quality {}; seed {}; up to {} bounces",
            self.quality.name(),
            self.seed,
            self.max_bounces
        )?;
        writeln!(
            f,
            "effects: area lights {}, punctual lights {}, glossy paths {}, transmission {}, textures {}",
            on(e.area_lights),
            on(e.punctual_lights),
            on(e.glossy),
            on(e.transmission),
            on(e.textures)
        )?;
        writeln!(
            f,
            "{:<32} {:>5} {:>5} {:>4} {:>4} {:>3} {:>3} {:>5} {:>5}",
            "shape", "X", "Y", "Z", "W", "s", "k", "η", "spp"
        )?;
        for p in &self.shapes {
            writeln!(
                f,
                "{:<32} {:>5} {:>5} {:>4} {:>4} {:>3} {:>3} {:>5} {:>5}",
                p.name, p.x, p.y, p.z, p.w, p.s, p.k, p.clusters, p.spp
            )?;
            for r in &p.reasons {
                writeln!(f, "    {r}")?;
            }
        }
        for (name, why) in &self.excluded {
            writeln!(f, "{name:<32} excluded: {why}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Light, LightKind, Shape};
    use glam::{Vec2, Vec3, Vec4};

    fn quad(material: usize) -> Shape {
        Shape {
            name: format!("quad{material}"),
            material,
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            normals: vec![Vec3::Z; 4],
            uv0: vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            ..Default::default()
        }
    }

    fn material(metallic: f32, roughness: f32, emissive: f32) -> Material {
        Material {
            base_color: Vec4::splat(0.8),
            metallic,
            roughness,
            emissive: Vec3::splat(emissive),
            ..Default::default()
        }
    }

    fn scene(materials: Vec<Material>) -> Scene {
        Scene {
            name: "test".into(),
            shapes: (0..materials.len()).map(quad).collect(),
            materials,
            ..Default::default()
        }
    }

    #[test]
    fn diffuse_shapes_get_one_direction_and_glossy_ones_a_denser_grid_for_sharper_lobes() {
        let s = scene(vec![
            material(0.0, 1.0, 5.0),
            material(1.0, 0.5, 0.0),
            material(1.0, 0.2, 0.0),
        ]);
        let p = plan(&s, Quality::Final, &PlanOverrides::default(), 1).unwrap();
        let [diffuse, rough, sharp] = [&p.shapes[0], &p.shapes[1], &p.shapes[2]];
        assert_eq!(
            (diffuse.z, diffuse.w, diffuse.s, diffuse.k, diffuse.clusters),
            (1, 1, 1, 1, 1)
        );
        assert!(!diffuse.view_dependent);
        assert!(rough.w > 1 && rough.z == 2 * rough.w);
        assert!(
            sharp.w > rough.w,
            "sharper lobe → more directions: {} vs {}",
            sharp.w,
            rough.w
        );
        assert!(p.effects.area_lights && p.effects.glossy && !p.effects.punctual_lights);
    }

    #[test]
    fn a_scene_without_light_is_an_error() {
        let s = scene(vec![material(0.0, 1.0, 0.0)]);
        let err = plan(&s, Quality::Draft, &PlanOverrides::default(), 1).unwrap_err();
        assert!(err.to_string().contains("no light"), "{err}");
        let mut lit = s.clone();
        lit.lights.push(Light {
            name: "sun".into(),
            kind: LightKind::Directional,
            position: Vec3::ZERO,
            direction: Vec3::NEG_Y,
            intensity: Vec3::ONE,
            range: None,
        });
        assert!(
            plan(&lit, Quality::Draft, &PlanOverrides::default(), 1)
                .unwrap()
                .effects
                .punctual_lights
        );
    }

    #[test]
    fn extras_then_command_line_override_the_planner_and_zero_is_refused() {
        let mut s = scene(vec![material(0.0, 1.0, 1.0)]);
        s.shapes[0].slf.x = Some(77);
        s.shapes[0].slf.z = Some(8);
        let o = PlanOverrides {
            z: Some(16),
            w: Some(8),
            ..Default::default()
        };
        let p = plan(&s, Quality::Draft, &o, 1).unwrap();
        let shape = &p.shapes[0];
        assert_eq!((shape.x, shape.z, shape.w), (77, 16, 8));
        assert!(shape.view_dependent);
        assert!(shape.reasons.iter().any(|r| r.contains("extras.slf")));
        let bad = PlanOverrides {
            x: Some(0),
            ..Default::default()
        };
        let err = format!("{:#}", plan(&s, Quality::Draft, &bad, 1).unwrap_err());
        assert!(err.contains("quad0") && err.contains("x = 0"), "{err}");
        assert!(err.contains("planning scene \"test\""), "{err}");
    }

    fn refusal(overrides: PlanOverrides) -> String {
        let s = scene(vec![material(0.0, 1.0, 1.0)]);
        format!("{:#}", plan(&s, Quality::Draft, &overrides, 1).unwrap_err())
    }

    #[test]
    fn absurd_sizes_are_refused_with_the_value_and_the_limit() {
        let err = refusal(PlanOverrides {
            y: Some(MAX_AXIS + 1),
            ..Default::default()
        });
        assert!(err.contains("y = 65537 exceeds 65536"), "{err}");
        let err = refusal(PlanOverrides {
            s: Some(8),
            spp: Some(1 << 20),
            ..Default::default()
        });
        assert!(err.contains("s²·spp = 8²·1048576 = 67108864"), "{err}");
        let err = refusal(PlanOverrides {
            x: Some(4096),
            y: Some(4096),
            z: Some(1024),
            w: Some(1024),
            ..Default::default()
        });
        assert!(
            err.contains("4096×4096×1024×1024") && err.contains("196608.0 GiB"),
            "{err}"
        );
    }

    #[test]
    fn terms_beyond_the_rank_and_clusters_beyond_the_points_are_clamped_with_the_reason() {
        let s = scene(vec![material(1.0, 0.3, 1.0)]);
        let o = PlanOverrides {
            x: Some(2),
            y: Some(3),
            z: Some(4),
            w: Some(2),
            k: Some(100),
            clusters: Some(100),
            ..Default::default()
        };
        let p = &plan(&s, Quality::Draft, &o, 1).unwrap().shapes[0];
        assert_eq!((p.k, p.clusters), (6, 6));
        assert!(p.reasons.iter().any(|r| r.contains("k 100 clamped to 6")));
        assert!(p.reasons.iter().any(|r| r.contains("η 100 clamped to 6")));
        let fit = fit_compression("s", 10, 5, 3, 2).unwrap();
        assert_eq!((fit.terms, fit.clusters, fit.notes.len()), (3, 2, 0));
        let err = fit_compression("s", 1 << 26, 1 << 20, 1 << 20, 1 << 26).unwrap_err();
        assert!(err.to_string().contains("view maps"), "{err}");
    }

    #[test]
    fn shapes_with_nan_or_outside_lightmap_uvs_are_excluded_with_the_reason() {
        let mut s = scene(vec![
            material(0.0, 1.0, 1.0),
            material(0.0, 1.0, 0.0),
            material(0.0, 1.0, 0.0),
        ]);
        s.shapes[1].uv0[2] = Vec2::new(f32::NAN, 0.5);
        s.shapes[2].uv0[2] = Vec2::new(2.0, 0.5);
        let p = plan(&s, Quality::Draft, &PlanOverrides::default(), 1).unwrap();
        assert_eq!(p.shapes.len(), 1);
        assert_eq!(p.excluded.len(), 2);
        assert!(p.excluded[0].1.contains("not finite"), "{:?}", p.excluded);
        assert!(
            p.excluded[1].1.contains("outside [0, 1]²"),
            "{:?}",
            p.excluded
        );
    }

    #[test]
    fn shapes_without_uvs_are_excluded_with_the_reason() {
        let mut s = scene(vec![material(0.0, 1.0, 1.0), material(0.0, 1.0, 0.0)]);
        s.shapes[1].uv0.clear();
        let p = plan(&s, Quality::Draft, &PlanOverrides::default(), 1).unwrap();
        assert_eq!(p.shapes.len(), 1);
        assert_eq!(p.excluded[0].0, "quad1");
        assert!(p.to_string().contains("excluded: no lightmap UVs"));
    }

    #[test]
    fn the_paper_preset_is_table_3_1_for_the_spheres() {
        let s = scene(vec![material(0.0, 1.0, 1.0), material(1.0, 0.02, 0.0)]);
        let p = plan(&s, Quality::Paper, &PlanOverrides::default(), 1).unwrap();
        let sphere = &p.shapes[1];
        assert_eq!(
            (
                sphere.x,
                sphere.y,
                sphere.z,
                sphere.w,
                sphere.k,
                sphere.clusters,
                sphere.s
            ),
            (256, 256, 64, 32, 8, 256, 5)
        );
    }
}
