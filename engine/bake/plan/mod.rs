//! The planner: "simulate only the effects a scene calls for" (DESIGN §4).
//!
//! Per shape it chooses the spatial resolution X×Y, the direction grid Z×W, super-sampling s,
//! the compression plan (k terms, η clusters) and the samples per sub-direction, each with the
//! reason, from the shape's material, its textures and the quality preset; glTF `extras.slf`
//! and command-line overrides win, in that order (command line last). For the scene it lists
//! the light-transport effects present, which configure the path tracer (`effects`); a scene
//! without light is an error.
//!
//! Rules:
//! - A shape whose material is view-independent (metallic 0, no transmission, and either
//!   specular 0 or roughness ≥ [`DIFFUSE_ROUGHNESS`], where the dielectric lobe is at most ~4%
//!   and broad) bakes one direction per point: Z = W = 1, s = 1, k = 1, η = 1. The single
//!   column holds the radiance along the shading normal.
//! - Metallic and roughness are the material's as its metallic-roughness texture has them
//!   (`gloss`: a high quantile of the metalness, a low one of the specular texels' roughness),
//!   so an asset whose roughness map is glossy does not bake as diffuse.
//! - A glossy shape gets a direction map and its Z×W, s and spp from its GGX width
//!   α = roughness² (`directions`): transmissive shapes the seed's lat-long map (W ≈ π/(2α),
//!   capped by the preset, Z = 2W), flat opaque ones the hemisphere map, curved opaque ones the
//!   reflected map, N×N with three cells across the lobe under the preset's budget of directions,
//!   trading up to half of X (and Y) for N where the lobe needs more.
//! - X = Y by area (`density`): one scene-wide density ρ texels/m from the preset's texel budget
//!   over the baked shapes' areas, each side ρ·sqrt(A_world / A_uv), rounded (a room's wall gets
//!   more texels than a vase); the paper preset fixes 256². Raised for a textured material up
//!   to the texture's resolution (capped at 4× the preset's X) so the texture is not blurred
//!   by the spatial sampling.
//! - Shapes without lightmap UVs cannot be baked: they are excluded with a warning (later
//!   stages path-trace them). So are shapes whose lightmap UVs are NaN or lie outside
//!   [0, 1]² (the position map's check, [`check_lightmap_uvs`]), with its reason. The
//!   importer generates lightmap UVs for such shapes ([`crate::scene::lightmap`]), so this
//!   happens only to scenes built in code and to shapes whose material reads `TEXCOORD_1`; a
//!   shape with generated UVs gets the reason as its first plan line
//!   (`TEXCOORD_0 tiles (…): generated lightmap UVs, N charts packed for P² …`).
//! - A shape with a generated atlas bakes at X = Y ≥ the page P its atlas was packed for, so
//!   its charts keep ≥ 2 texels of gutter each side at the X×Y baked (`scene::lightmap`):
//!   density by area is raised to P with the reason and the shape's texels per metre. An
//!   `extras.slf` or command-line X or Y below P still wins, with a warning in the reasons.
//!
//! # Limits
//!
//! Every value, from the preset, `extras.slf` or the command line, is checked once, here,
//! before anything is allocated, and an error names the shape, the value and the limit:
//! each of X, Y, Z, W, s, k, η and spp at least 1; X and Y at most the position map's
//! [`MAX_AXIS`](crate::bake::position_map::MAX_AXIS) and X·Y at most
//! [`MAX_TEXELS`](crate::bake::position_map::MAX_TEXELS); Z·W at most [`MAX_DIRECTIONS`]; s at most
//! [`MAX_S`]; s²·spp at most [`MAX_SUB_SAMPLES`] (the sample index of one direction is a u32);
//! the radiance matrix X·Y × Z·W × RGB f32, which compression holds in memory, at most
//! [`MAX_MATRIX_BYTES`] (the error gives the size it would need). k above the rank bound
//! min(X·Y, Z·W) and η above the points X·Y are clamped with the reason in the plan: terms
//! beyond the rank and clusters beyond the points add nothing ([`fit_compression`], which
//! `slfvk compress` applies to `--terms`/`--clusters` too).
//!
//! The settings are [`crate::slf::settings`]'s vocabulary: a [`ShapePlan`] holds a
//! [`ShapeSettings`], and `extras.slf` and the command line are both a [`SettingsOverrides`].
//! Files: `quality` (the presets), `density` (X×Y by area), `limits` (the checks above),
//! `target` (the adaptive stop rule a plan may carry, `--target-error`), this file (the rules).

use super::adaptive::Adaptive;
use super::position_map::{check_lightmap_uvs, rasterize, PositionMap, PositionMapParams};
use crate::math::DirectionMap;
use crate::scene::{Material, Scene, Shape};
use crate::slf::settings::{Compression, Grid, Sampling, SettingsOverrides, ShapeSettings};
use crate::trace::integrator::{Integrator, PathParams, SAFETY_MAX_BOUNCES};
use anyhow::{bail, Context, Result};
use std::fmt;

mod density;
mod directions;
mod effects;
mod gloss;
mod limits;
mod quality;
mod target;

use crate::trace::caustics::CausticRemedy;
use effects::{caustic_paths, scene_effects};
pub use effects::{CausticsChoice, Effects};
pub use limits::{
    fit_compression, CompressionFit, MAX_DIRECTIONS, MAX_MATRIX_BYTES, MAX_S, MAX_SUB_SAMPLES,
};
use quality::Preset;
pub use quality::Quality;

/// Roughness from which a non-metallic, non-transmissive material is baked view-independent.
pub const DIFFUSE_ROUGHNESS: f32 = 0.6;

/// The plan of one shape.
#[derive(Clone, Debug)]
pub struct ShapePlan {
    /// Index into `Scene::shapes`.
    pub shape: usize,
    /// The shape's name (mesh/primitive).
    pub name: String,
    /// Its grid, sampling (spp per sub-direction, per point for a 1×1 direction grid) and
    /// compression.
    pub settings: ShapeSettings,
    /// Whether radiance depends on the direction (false: Z = W = 1).
    pub view_dependent: bool,
    /// Whether directions below the surface carry light (transmission).
    pub transmissive: bool,
    /// Why each value is what it is.
    pub reasons: Vec<String>,
}

impl ShapePlan {
    /// The position map of the planned shape: its X×Y points (the rows of its matrix).
    pub fn position_map(&self, scene: &Scene) -> Result<PositionMap> {
        let shape = &scene.shapes[self.shape];
        let grid = self.settings.grid;
        rasterize(shape, grid.x, grid.y, &PositionMapParams::default())
            .with_context(|| format!("position map of shape {:?}", shape.name))
    }
}

/// The whole plan.
#[derive(Clone, Debug)]
pub struct BakePlan {
    pub quality: Quality,
    pub shapes: Vec<ShapePlan>,
    /// Shapes left out, with the reason.
    pub excluded: Vec<(String, String)>,
    pub effects: Effects,
    /// The scene-wide texel density ρ [texels/m] the shapes' X×Y come from (`None`: the
    /// preset fixes X×Y, or no baked shape has area).
    pub texel_density: Option<f64>,
    /// The path tracer's safety limit on bounces ([`SAFETY_MAX_BOUNCES`]); Russian roulette
    /// ends paths long before it (DESIGN §1).
    pub max_bounces: u32,
    /// Seed of every random number of the bake.
    pub seed: u64,
    /// What the bake does about caustic paths (`effects`' docs; `--caustics` sets it with
    /// [`BakePlan::set_caustics`]), and the plan's line saying what and why.
    pub caustics: CausticRemedy,
    pub caustics_line: String,
    /// Why caustic paths exist in the scene (a glossy and a diffuse surface), or why not.
    pub caustic_paths: Result<String, String>,
    /// Adaptive sampling's stop rule (`--target-error`, [`BakePlan::with_target_error`]);
    /// `None`: every cell takes its spp per sub-direction.
    pub adaptive: Option<Adaptive>,
}

impl BakePlan {
    /// The path tracer this plan bakes with: the strategies its effects call for, Russian
    /// roulette and the safety cap on bounces.
    pub fn integrator<'s>(&self, scene: &'s Scene) -> Result<Integrator<'s>> {
        let params = PathParams {
            max_bounces: self.max_bounces,
            ..PathParams::default()
        };
        let mut integrator = Integrator::configured(scene, self.effects.strategies(), params)
            .with_context(|| format!("building the integrator of scene {:?}", scene.name))?;
        integrator.caustics = self.caustics;
        Ok(integrator)
    }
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

/// Plans the bake of `scene`.
pub fn plan(
    scene: &Scene,
    quality: Quality,
    overrides: &SettingsOverrides,
    seed: u64,
) -> Result<BakePlan> {
    // Each material's metallic and roughness as its metallic-roughness texture has them.
    let effective: Vec<(Material, Option<String>)> = scene
        .materials
        .iter()
        .map(|m| gloss::effective(scene, m))
        .collect();
    // Built once: it may trace visibility rays (a BVH of the scene).
    let caustic_paths = caustic_paths(scene, &effective);
    let effects = scene_effects(scene, &effective, caustic_paths.is_ok());
    if !effects.area_lights && !effects.punctual_lights && !effects.environment {
        bail!(
            "scene {:?} has no light (no emissive material, no KHR_lights_punctual light and \
             no environment): a bake would be black",
            scene.name
        );
    }
    let preset = quality.settings();
    let mut excluded = Vec::new();
    let mut bakeable = Vec::new();
    for (i, shape) in scene.shapes.iter().enumerate() {
        match unbakeable(shape) {
            Some(reason) => excluded.push((shape.name.clone(), reason)),
            None => bakeable.push(i),
        }
    }
    let texel_density = preset.texel_budget.and_then(|budget| {
        let areas = bakeable
            .iter()
            .filter_map(|&i| density::world_per_uv(&scene.shapes[i]));
        density::scene_density(budget, areas)
    });
    let mut shapes = Vec::new();
    for i in bakeable {
        let shape = &scene.shapes[i];
        let forced_map = overrides.map.or(shape.slf.map);
        let mut p = shape_plan(
            scene,
            i,
            &effective[shape.material],
            preset,
            texel_density,
            forced_map,
        );
        apply_all_overrides(&mut p, shape, overrides);
        if p.transmissive && !p.settings.grid.map.full_sphere() && p.view_dependent {
            bail!(
                "planning scene {:?}: shape {:?} transmits light, which leaves it below its \
                 surface too; the {} map holds only the directions above it (use latlong or \
                 reflected)",
                scene.name,
                p.name,
                p.settings.grid.map
            );
        }
        let notes = limits::validate(&p.name, &mut p.settings)
            .map_err(|e| e.context(format!("planning scene {:?}", scene.name)))?;
        p.reasons.extend(notes);
        shapes.push(p);
    }
    let mut plan = BakePlan {
        quality,
        shapes,
        excluded,
        effects,
        texel_density,
        max_bounces: SAFETY_MAX_BOUNCES,
        seed,
        caustics: CausticRemedy::OFF,
        caustics_line: String::new(),
        caustic_paths,
        adaptive: None,
    };
    plan.set_caustics(CausticsChoice::Auto);
    Ok(plan)
}

/// Why `shape` cannot be baked, if it cannot: no lightmap UVs, or lightmap UVs the position
/// map would refuse (NaN, outside [0, 1]²).
fn unbakeable(shape: &Shape) -> Option<String> {
    if shape.lightmap_uvs().is_empty() {
        return Some("no lightmap UVs (TEXCOORD_0/1)".to_string());
    }
    check_lightmap_uvs(shape).err().map(|e| format!("{e:#}"))
}

fn shape_plan(
    scene: &Scene,
    index: usize,
    (m, gloss_note): &(Material, Option<String>),
    preset: Preset,
    texel_density: Option<f64>,
    forced_map: Option<DirectionMap>,
) -> ShapePlan {
    let (diffuse, why) = view_independent(m);
    let shape = &scene.shapes[index];
    // Generated lightmap UVs first: they decide what the rest of the reasons are about.
    let mut reasons: Vec<String> = (shape.generated_lightmap.iter().map(ToString::to_string))
        .chain(gloss_note.iter().cloned())
        .collect();
    let xy = spatial_resolution(scene, shape, m, preset, texel_density, &mut reasons);
    let transmissive = m.transmission > 0.0;
    let settings = if diffuse {
        reasons.push(format!(
            "{why}: one direction per point (Z=W=1, s=1, k=1, η=1)"
        ));
        let xy = gutter_floor(shape, xy, &mut reasons);
        ShapeSettings {
            grid: Grid {
                x: xy,
                y: xy,
                z: 1,
                w: 1,
                map: DirectionMap::LatLong,
            },
            sampling: Sampling {
                s: 1,
                spp: preset.diffuse_spp,
            },
            compression: Compression { k: 1, clusters: 1 },
        }
    } else {
        let (map, map_why) = directions::choose_map(shape, transmissive, forced_map, &preset);
        let alpha = (m.roughness * m.roughness).max(1e-3);
        let choice = directions::choose_grid(map, alpha, xy, &preset);
        reasons.push(format!(
            "{why}: {map_why}; k={}, η={}",
            preset.k, preset.clusters
        ));
        reasons.extend(choice.reasons);
        let xy = gutter_floor(shape, choice.xy, &mut reasons);
        ShapeSettings {
            grid: Grid {
                x: xy,
                y: xy,
                z: choice.z,
                w: choice.w,
                map,
            },
            sampling: Sampling {
                s: choice.s,
                spp: choice.spp,
            },
            compression: Compression {
                k: preset.k,
                clusters: preset.clusters,
            },
        }
    };
    ShapePlan {
        shape: index,
        name: scene.shapes[index].name.clone(),
        settings,
        view_dependent: !diffuse,
        transmissive,
        reasons,
    }
}

/// X = Y: from the scene's texel density and the shape's areas (`density`), or the preset's
/// where the preset fixes it or the shape has no area; raised for a textured material up to
/// its largest texture (at most 4× the preset's X) so the texture is not blurred. The reason
/// goes to `reasons`.
fn spatial_resolution(
    scene: &Scene,
    shape: &Shape,
    m: &Material,
    preset: Preset,
    texel_density: Option<f64>,
    reasons: &mut Vec<String>,
) -> u32 {
    let by_area = texel_density.zip(density::world_per_uv(shape));
    let (xy, why) = match by_area {
        Some((rho, world_per_uv)) => {
            let (world, _) = density::shape_areas(shape);
            let xy = density::side(rho, world_per_uv);
            let why = format!(
                "X×Y {xy}² from {world:.3} m² at {rho:.1} texels/m ({:.3} m² per UV², \
                 scene budget {} texels, rounded to a multiple of {}, at least {})",
                world_per_uv,
                preset.texel_budget.unwrap_or(0),
                density::ROUND,
                density::MIN_SIDE
            );
            (xy, why)
        }
        None if preset.texel_budget.is_some() => (
            preset.xy,
            format!(
                "X×Y {}² from the preset (no world or lightmap-UV area to scale by)",
                preset.xy
            ),
        ),
        None => (preset.xy, format!("X×Y {}² from the preset", preset.xy)),
    };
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
    match texture {
        Some(size) if size.min(4 * preset.xy) > xy => {
            let raised = size.min(4 * preset.xy);
            reasons.push(format!(
                "X×Y {raised}² from a {size}-texel texture (cap 4×{}; by area: {xy}²)",
                preset.xy
            ));
            raised
        }
        _ => {
            reasons.push(why);
            xy
        }
    }
}

/// `xy` raised to the page a generated atlas was packed for, where it is below it, so every
/// chart keeps ≥ 2 texels of gutter on each side ([`crate::scene::lightmap`]: gutters); the
/// reason gives the texels per metre the shape then has.
fn gutter_floor(shape: &Shape, xy: u32, reasons: &mut Vec<String>) -> u32 {
    let Some(page) = shape.generated_lightmap.as_ref().map(|g| g.page) else {
        return xy;
    };
    if xy >= page {
        return xy;
    }
    let density = density::world_per_uv(shape)
        .map(|w| format!(", {:.1} texels/m on this shape", f64::from(page) / w.sqrt()))
        .unwrap_or_default();
    reasons.push(format!(
        "X×Y raised from {xy}² to {page}², the page its generated atlas is packed for, so every \
         chart keeps ≥ 2 texels of gutter{density}"
    ));
    page
}

/// A note when the settings bake a generated atlas below its page (an `extras.slf` or
/// command-line X or Y): its charts then keep less than two texels of gutter, and bilinear
/// lookups at their borders can mix neighbouring charts.
fn gutter_note(shape: &Shape, settings: &ShapeSettings) -> Option<String> {
    let page = shape.generated_lightmap.as_ref()?.page;
    let Grid { x, y, .. } = settings.grid;
    (x.min(y) < page).then(|| {
        format!(
            "warning: X×Y {x}×{y} is below the {page}² its generated atlas is packed for: \
             charts keep less than two texels of gutter, so lookups at their borders may bleed"
        )
    })
}

/// `extras.slf`, then the command line, over the planner's settings; then the gutter warning
/// when they bake a generated atlas below its page.
fn apply_all_overrides(p: &mut ShapePlan, shape: &Shape, overrides: &SettingsOverrides) {
    apply_overrides(p, &shape.slf, "extras.slf");
    apply_overrides(p, overrides, "command line");
    p.reasons.extend(gutter_note(shape, &p.settings));
}

fn apply_overrides(p: &mut ShapePlan, o: &SettingsOverrides, source: &str) {
    let set = p.settings.apply(o);
    if !set.is_empty() {
        p.reasons
            .push(format!("{} from the {source}", set.join(", ")));
        p.view_dependent = p.settings.grid.columns() > 1;
    }
}

impl BakePlan {
    /// The plan's first lines: quality, seed and how paths end; the effects and what they
    /// turn off in the integrator.
    fn write_summary(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "quality {}; seed {}; Russian roulette after {} bounces, safety cap {}",
            self.quality.name(),
            self.seed,
            PathParams::default().roulette_after,
            self.max_bounces
        )?;
        writeln!(f, "{}\n{}", self.effects, self.caustics_line)
    }
}

impl fmt::Display for BakePlan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.write_summary(f)?;
        if let Some(adaptive) = &self.adaptive {
            writeln!(f, "{adaptive}")?;
        }
        if let Some(rho) = self.texel_density {
            writeln!(
                f,
                "texel density {rho:.1} texels/m: the preset's texel budget shared by world area"
            )?;
        }
        writeln!(
            f,
            "{:<32} {:>5} {:>5} {:>4} {:>4} {:>3} {:>3} {:>5} {:>5}",
            "shape", "X", "Y", "Z", "W", "s", "k", "η", "spp"
        )?;
        for p in &self.shapes {
            let ShapeSettings {
                grid: g,
                sampling: s,
                compression: c,
            } = p.settings;
            writeln!(
                f,
                "{:<32} {:>5} {:>5} {:>4} {:>4} {:>3} {:>3} {:>5} {:>5}",
                p.name, g.x, g.y, g.z, g.w, s.s, c.k, c.clusters, s.spp
            )?;
            for r in &p.reasons {
                writeln!(f, "    {r}")?;
            }
        }
        for (name, why) in &self.excluded {
            writeln!(f, "{name:<32} excluded: {why}")?;
        }
        if !self.excluded.is_empty() {
            // What `render::raster::fallback` and `render::offline` do with them.
            writeln!(
                f,
                "    excluded shapes are path-traced by `render --slf`; `run` and `render --gpu` \
                 draw a light's emission, anything else its base colour lit by the environment's \
                 irradiance (under a headlight in a scene without an environment)"
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bake::position_map::MAX_AXIS;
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
        let p = plan(&s, Quality::Final, &SettingsOverrides::default(), 1).unwrap();
        let [diffuse, rough, sharp] = [&p.shapes[0], &p.shapes[1], &p.shapes[2]];
        assert_eq!(
            (
                diffuse.settings.grid.z,
                diffuse.settings.grid.w,
                diffuse.settings.sampling.s,
                diffuse.settings.compression.k,
                diffuse.settings.compression.clusters
            ),
            (1, 1, 1, 1, 1)
        );
        assert!(!diffuse.view_dependent);
        // Flat (the test's shapes are quads) and opaque: the hemisphere map, N×N.
        assert_eq!(rough.settings.grid.map, DirectionMap::Hemisphere);
        assert!(rough.settings.grid.w > 1 && rough.settings.grid.z == rough.settings.grid.w);
        assert!(
            sharp.settings.grid.w > rough.settings.grid.w,
            "sharper lobe → more directions: {} vs {}",
            sharp.settings.grid.w,
            rough.settings.grid.w
        );
        assert!(p.effects.area_lights && p.effects.glossy && !p.effects.punctual_lights);
    }

    #[test]
    fn a_scene_without_light_or_environment_is_an_error() {
        let s = scene(vec![material(0.0, 1.0, 0.0)]);
        let err = plan(&s, Quality::Draft, &SettingsOverrides::default(), 1).unwrap_err();
        assert!(err.to_string().contains("no light"), "{err}");
        let mut furnace = s.clone();
        furnace.environment = Some(crate::scene::Environment::WHITE);
        let p = plan(&furnace, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
        assert!(p.effects.environment && p.to_string().contains("environment on"));
        // Lit by the environment alone, glTF-default specular: no light sampling, full BSDF.
        assert!(
            p.to_string().contains(
                "\nintegrator: off: light sampling (no emissive surface or punctual light)\n"
            ),
            "{p}"
        );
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
            plan(&lit, Quality::Draft, &SettingsOverrides::default(), 1)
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
        let o = SettingsOverrides {
            z: Some(16),
            w: Some(8),
            ..Default::default()
        };
        let p = plan(&s, Quality::Draft, &o, 1).unwrap();
        let shape = &p.shapes[0];
        assert_eq!(
            (
                shape.settings.grid.x,
                shape.settings.grid.z,
                shape.settings.grid.w
            ),
            (77, 16, 8)
        );
        assert!(shape.view_dependent);
        assert!(shape.reasons.iter().any(|r| r.contains("extras.slf")));
        let bad = SettingsOverrides {
            x: Some(0),
            ..Default::default()
        };
        let err = format!("{:#}", plan(&s, Quality::Draft, &bad, 1).unwrap_err());
        assert!(err.contains("quad0") && err.contains("x = 0"), "{err}");
        assert!(err.contains("planning scene \"test\""), "{err}");
    }

    fn refusal(overrides: SettingsOverrides) -> String {
        let s = scene(vec![material(0.0, 1.0, 1.0)]);
        format!("{:#}", plan(&s, Quality::Draft, &overrides, 1).unwrap_err())
    }

    #[test]
    fn absurd_sizes_are_refused_with_the_value_and_the_limit() {
        let err = refusal(SettingsOverrides {
            y: Some(MAX_AXIS + 1),
            ..Default::default()
        });
        assert!(err.contains("y = 65537 exceeds 65536"), "{err}");
        let err = refusal(SettingsOverrides {
            s: Some(8),
            spp: Some(1 << 20),
            ..Default::default()
        });
        assert!(err.contains("s²·spp = 8²·1048576 = 67108864"), "{err}");
        let err = refusal(SettingsOverrides {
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
        let o = SettingsOverrides {
            x: Some(2),
            y: Some(3),
            z: Some(4),
            w: Some(2),
            k: Some(100),
            clusters: Some(100),
            ..Default::default()
        };
        let p = &plan(&s, Quality::Draft, &o, 1).unwrap().shapes[0];
        assert_eq!(
            (p.settings.compression.k, p.settings.compression.clusters),
            (6, 6)
        );
        assert!(p.reasons.iter().any(|r| r.contains("k 100 clamped to 6")));
        assert!(p.reasons.iter().any(|r| r.contains("η 100 clamped to 6")));
        let fit = fit_compression("s", 10, 5, 3, 2).unwrap();
        assert_eq!(
            (fit.compression.k, fit.compression.clusters, fit.notes.len()),
            (3, 2, 0)
        );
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
        let p = plan(&s, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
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
        let p = plan(&s, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
        assert_eq!(p.shapes.len(), 1);
        assert_eq!(p.excluded[0].0, "quad1");
        assert!(p.to_string().contains("excluded: no lightmap UVs"));
        assert!(p.to_string().contains("path-traced by `render --slf`"));
    }

    #[test]
    fn four_times_the_area_gets_twice_the_side_and_extras_and_flags_win() {
        let mut s = scene(vec![material(0.0, 1.0, 1.0), material(0.0, 1.0, 0.0)]);
        for p in &mut s.shapes[1].positions {
            *p *= 2.0;
        }
        let p = plan(&s, Quality::Preview, &SettingsOverrides::default(), 1).unwrap();
        let (small, big) = (p.shapes[0].settings.grid, p.shapes[1].settings.grid);
        assert!(
            big.x.abs_diff(2 * small.x) <= density::ROUND,
            "{small:?} {big:?}"
        );
        assert_eq!((small.x, big.x), (small.y, big.y));
        assert!(p.to_string().contains("texels/m"), "{p}");
        s.shapes[1].slf.x = Some(20);
        let o = SettingsOverrides {
            y: Some(12),
            ..Default::default()
        };
        let p = plan(&s, Quality::Preview, &o, 1).unwrap();
        let g = p.shapes[1].settings.grid;
        assert_eq!((g.x, g.y), (20, 12));
    }

    #[test]
    fn a_glossy_roughness_texture_makes_a_shape_view_dependent() {
        use crate::scene::{Texture, TextureRef, Wrap};
        let rough = material(0.0, 1.0, 0.0);
        let mut s = scene(vec![material(0.0, 1.0, 1.0), rough.clone()]);
        let p = plan(&s, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
        assert!(!p.shapes[1].view_dependent, "factors alone: roughness 1");
        // Roughness 0.15 on 30% of the texels, 1 elsewhere: the 10th percentile is glossy.
        let texels = (0..100)
            .map(|i| Vec4::new(0.0, if i % 10 < 3 { 0.15 } else { 1.0 }, 0.0, 1.0))
            .collect();
        s.textures.push(Texture {
            name: "mr".into(),
            width: 10,
            height: 10,
            texels,
            wrap: [Wrap::Repeat; 2],
            linear: true,
        });
        s.materials[1].metallic_roughness_texture = Some(TextureRef {
            texture: 0,
            texcoord: 0,
            transform: glam::Affine2::IDENTITY,
        });
        let p = plan(&s, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
        let shape = &p.shapes[1];
        assert!(shape.view_dependent && shape.settings.grid.w > 1, "{p}");
        assert!(p.effects.glossy);
        assert!(shape.reasons[0].contains("roughness 0.150"), "{p}");
        assert!(shape.reasons.iter().any(|r| r.contains("α=0.023")), "{p}");
    }

    #[test]
    fn the_paper_preset_is_table_3_1_for_the_spheres() {
        let s = scene(vec![material(0.0, 1.0, 1.0), material(1.0, 0.02, 0.0)]);
        let p = plan(&s, Quality::Paper, &SettingsOverrides::default(), 1).unwrap();
        let sphere = &p.shapes[1];
        assert_eq!(
            (
                sphere.settings.grid.x,
                sphere.settings.grid.y,
                sphere.settings.grid.z,
                sphere.settings.grid.w,
                sphere.settings.compression.k,
                sphere.settings.compression.clusters,
                sphere.settings.sampling.s
            ),
            (256, 256, 64, 32, 8, 256, 5)
        );
    }
}
