//! Generated lightmap UVs (engine/scene/lightmap.rs): shapes without a usable set get an atlas
//! that the position map accepts without overlap, inside [0, 1]², the same on every run and
//! thread count, covered by the content hash, written by `export-scene` as `TEXCOORD_1`, and
//! leaving material UVs and already usable sets alone.

mod common;

use common::seams::chart_seam;

use std::path::PathBuf;

use common::models;
use glam::{Affine2, Vec2, Vec3};
use slfvk::bake::plan::{plan, Quality};
use slfvk::bake::position_map::{rasterize, PositionMapParams};
use slfvk::scene::builtin::builtin_scene;
use slfvk::scene::export::export;
use slfvk::scene::import::load;
use slfvk::scene::lightmap::generate_missing;
use slfvk::scene::{Material, Scene, Shape, TextureRef};
use slfvk::slf::settings::SettingsOverrides;

fn emissive_spheres() -> PathBuf {
    models().join("CompareEmissiveStrength/CompareEmissiveStrength.glb")
}

/// No overlap at all: the position map's own check with a tolerance of zero.
fn no_overlap() -> PositionMapParams {
    PositionMapParams {
        max_overlap_fraction: 0.0,
        ..Default::default()
    }
}

fn assert_in_unit_square(shape: &Shape) {
    assert_eq!(shape.uv1.len(), shape.positions.len(), "{}", shape.name);
    assert!(
        shape
            .uv1
            .iter()
            .all(|uv| uv.is_finite() && uv.cmpge(Vec2::ZERO).all() && uv.cmple(Vec2::ONE).all()),
        "{}: generated UVs leave [0, 1]²",
        shape.name
    );
}

#[test]
fn a_model_excluded_before_now_plans_every_shape() {
    let scene = load(&emissive_spheres()).unwrap();
    for shape in &scene.shapes {
        let generated = shape.generated_lightmap.as_ref().expect("generated UVs");
        assert!(
            generated.reason.starts_with("TEXCOORD_0 tiles"),
            "{generated}"
        );
        assert!(generated.charts >= 1);
        assert_in_unit_square(shape);
    }
    let p = plan(&scene, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
    assert!(p.excluded.is_empty(), "{:?}", p.excluded);
    assert_eq!(p.shapes.len(), scene.shapes.len());
    let text = p.to_string();
    assert!(text.contains("generated lightmap UVs, "), "{text}");
    for sp in &p.shapes {
        let shape = &scene.shapes[sp.shape];
        let (x, y) = (sp.settings.grid.x, sp.settings.grid.y);
        for (x, y) in [(x, y), (32, 32), (64, 64), (256, 256)] {
            let map = rasterize(shape, x, y, &no_overlap())
                .unwrap_or_else(|e| panic!("{}: {x}×{y}: {e:#}", shape.name));
            assert!(map.covered_fraction() > 0.2, "{}: {x}×{y}", shape.name);
        }
    }
}

#[test]
fn a_shape_without_uvs_gets_them() {
    let scene = load(&models().join("Box-Embedded/Box.gltf")).unwrap();
    let shape = &scene.shapes[0];
    assert!(shape.uv0.is_empty());
    let generated = shape.generated_lightmap.as_ref().expect("generated UVs");
    assert_eq!(generated.reason, "no TEXCOORD_0/1");
    assert_eq!(generated.charts, 6, "a box unwraps into its six faces");
    assert_in_unit_square(shape);
    rasterize(shape, 64, 64, &no_overlap()).unwrap();
}

#[test]
fn same_uvs_on_a_second_run_and_on_one_thread() {
    let first = load(&emissive_spheres()).unwrap();
    let second = load(&emissive_spheres()).unwrap();
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| load(&emissive_spheres()).unwrap());
    for other in [&second, &one_thread] {
        for (a, b) in first.shapes.iter().zip(&other.shapes) {
            let bits = |s: &Shape| -> Vec<[u32; 2]> {
                s.uv1
                    .iter()
                    .map(|v| [v.x.to_bits(), v.y.to_bits()])
                    .collect()
            };
            assert_eq!(bits(a), bits(b), "{}", a.name);
            assert_eq!(a.triangles, b.triangles, "{}", a.name);
        }
        assert_eq!(first.content_hash(), other.content_hash());
    }
}

#[test]
fn generated_uvs_are_in_the_content_hash_and_exported_as_texcoord_1() {
    let scene = load(&emissive_spheres()).unwrap();
    let mut moved = scene.clone();
    moved.shapes[0].uv1[0].x *= 0.5;
    assert_ne!(scene.content_hash(), moved.content_hash());

    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("lightmap_uvs");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("spheres.glb");
    export(&scene, &path).unwrap();
    let again = load(&path).unwrap();
    for (a, b) in scene.shapes.iter().zip(&again.shapes) {
        assert!(b.generated_lightmap.is_none(), "{}: regenerated", b.name);
        assert_eq!(a.uv1, b.uv1, "{}", a.name);
        assert_eq!(a.uv0, b.uv0, "{}", a.name);
        assert_eq!(a.positions, b.positions, "{}", a.name);
        assert_eq!(a.triangles, b.triangles, "{}", a.name);
    }
}

/// A 4×4-quad grid over [0, 2]² in z = 0 whose TEXCOORD_0 tiles three times, with a material
/// texture reading TEXCOORD_`texcoord`.
fn tiling_grid(texcoord: u32) -> Scene {
    let n = 4;
    let mut shape = Shape {
        name: "grid".into(),
        ..Default::default()
    };
    for i in 0..=n {
        for j in 0..=n {
            let (s, t) = (j as f32 / n as f32, i as f32 / n as f32);
            shape.positions.push(Vec3::new(2.0 * s, 2.0 * t, 0.0));
            shape.normals.push(Vec3::Z);
            shape.uv0.push(Vec2::new(3.0 * s, 3.0 * t));
        }
    }
    for i in 0..n {
        for j in 0..n {
            let v = (i * (n + 1) + j) as u32;
            let w = v + n as u32 + 1;
            shape.triangles.push([v, v + 1, w + 1]);
            shape.triangles.push([v, w + 1, w]);
        }
    }
    let material = Material {
        base_color_texture: Some(TextureRef {
            texture: 0,
            texcoord,
            transform: Affine2::IDENTITY,
        }),
        ..Default::default()
    };
    Scene {
        shapes: vec![shape],
        materials: vec![material],
        ..Default::default()
    }
}

#[test]
fn material_uvs_stay_on_every_triangle_corner() {
    let before = tiling_grid(0);
    let mut after = before.clone();
    generate_missing(&mut after).unwrap();
    let (a, b) = (&before.shapes[0], &after.shapes[0]);
    let generated = b.generated_lightmap.as_ref().expect("generated UVs");
    assert!(
        generated.reason.starts_with("TEXCOORD_0 tiles"),
        "{generated}"
    );
    assert_eq!(a.triangles.len(), b.triangles.len());
    for (ta, tb) in a.triangles.iter().zip(&b.triangles) {
        for (&va, &vb) in ta.iter().zip(tb) {
            let (va, vb) = (va as usize, vb as usize);
            assert_eq!(a.positions[va], b.positions[vb]);
            assert_eq!(a.normals[va], b.normals[vb]);
            assert_eq!(a.uv0[va], b.uv0[vb], "TEXCOORD_0 changed");
        }
    }
    assert_in_unit_square(b);
    rasterize(b, 32, 32, &no_overlap()).unwrap();
}

#[test]
fn usable_sets_and_texcoord_1_materials_are_left_alone() {
    let builtin = builtin_scene();
    let mut again = builtin.clone();
    generate_missing(&mut again).unwrap();
    assert!(again.shapes.iter().all(|s| s.generated_lightmap.is_none()));
    assert_eq!(builtin.content_hash(), again.content_hash());

    let before = tiling_grid(1);
    let mut after = before.clone();
    generate_missing(&mut after).unwrap();
    assert!(after.shapes[0].generated_lightmap.is_none());
    assert_eq!(before.content_hash(), after.content_hash());
}

/// Every repository model that loads (suzanne.glb is Draco-compressed), lit as the pipeline
/// lights it.
fn repository_models() -> Vec<(String, Scene)> {
    let mut scenes = Vec::new();
    for dir in std::fs::read_dir(models()).unwrap() {
        for file in std::fs::read_dir(dir.unwrap().path()).unwrap() {
            let path = file.unwrap().path();
            let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
            if !matches!(ext, "gltf" | "glb") {
                continue;
            }
            if let Ok(scene) = slfvk::pipeline::load_scene(Some(&path), None) {
                scenes.push((path.display().to_string(), scene));
            }
        }
    }
    scenes.sort_by(|a, b| a.0.cmp(&b.0));
    assert!(scenes.len() >= 8, "{} models loaded", scenes.len());
    scenes
}

/// Per triangle, its chart: triangles joined through bit-identical lightmap UVs (uvunwrap
/// keeps charts ≥ 4 texels apart on their page, so two charts never share a UV point).
fn charts_of(shape: &Shape) -> Vec<usize> {
    let uvs = shape.lightmap_uvs();
    let mut parent: Vec<usize> = (0..shape.triangles.len()).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let mut first = std::collections::HashMap::new();
    for (t, tri) in shape.triangles.iter().enumerate() {
        for &v in tri {
            let uv = uvs[v as usize];
            let other = *first.entry([uv.x.to_bits(), uv.y.to_bits()]).or_insert(t);
            let (a, b) = (root(&mut parent, t), root(&mut parent, other));
            parent[a] = b;
        }
    }
    (0..parent.len()).map(|t| root(&mut parent, t)).collect()
}

/// Points of `shape`'s lightmap triangles (a barycentric lattice, edges and corners
/// included) whose bilinear footprint at X×Y reads a texel baked from another chart (bleeding
/// across a gutter), of how many points looked at, and how many read an empty texel (a chart
/// so small at X×Y that it covers no texel centre, so no texel is baked for it).
fn bilinear_bleeds(shape: &Shape, x: u32, y: u32) -> Bleeds {
    let map = rasterize(shape, x, y, &no_overlap()).unwrap();
    let chart = charts_of(shape);
    let uvs = shape.lightmap_uvs();
    let (mut bleeding, mut points, mut empty) = (0, 0, 0);
    let n = 8;
    for (t, tri) in shape.triangles.iter().enumerate() {
        let c = tri.map(|v| uvs[v as usize]);
        if (c[1] - c[0]).perp_dot(c[2] - c[0]).abs() < 1e-12 {
            continue;
        }
        for i in 0..=n {
            for j in 0..=n - i {
                let (a, b) = (i as f32 / n as f32, j as f32 / n as f32);
                let p = c[0] + a * (c[1] - c[0]) + b * (c[2] - c[0]);
                let fx = (p.x * x as f32 - 0.5).floor() as i64;
                let fy = (p.y * y as f32 - 0.5).floor() as i64;
                let footprint = [(0, 0), (1, 0), (0, 1), (1, 1)].map(|(dx, dy)| {
                    let tx = (fx + dx).clamp(0, i64::from(x) - 1) as u32;
                    let ty = (fy + dy).clamp(0, i64::from(y) - 1) as u32;
                    map.samples[map.index(tx, ty)].map(|s| chart[s.triangle as usize])
                });
                let foreign = footprint.iter().flatten().any(|&c| c != chart[t]);
                empty += usize::from(footprint.iter().any(Option::is_none));
                points += 1;
                bleeding += usize::from(foreign);
            }
        }
    }
    Bleeds {
        bleeding,
        points,
        empty,
    }
}

/// What [`bilinear_bleeds`] counts.
#[derive(Debug)]
struct Bleeds {
    bleeding: usize,
    points: usize,
    empty: usize,
}

#[test]
fn duck_overlapping_texcoord_0_gets_generated_uvs_and_bakes_at_draft() {
    let duck = models().join("Duck/Duck.glb");
    let scene = slfvk::pipeline::load_scene(Some(&duck), None).unwrap();
    let shape = &scene.shapes[0];
    let generated = shape.generated_lightmap.as_ref().expect("generated UVs");
    assert!(
        generated.reason.starts_with("TEXCOORD_0 overlaps (9") && generated.reason.contains('%'),
        "{generated}"
    );
    // The asset's own set is what the position map refused before.
    let mut asset = shape.clone();
    asset.uv1.clear();
    assert!(slfvk::scene::lightmap::overlap_fraction(&asset) > 0.9);
    assert!(rasterize(&asset, 128, 128, &PositionMapParams::default()).is_err());

    let p = plan(&scene, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
    assert!(p.excluded.is_empty(), "{:?}", p.excluded);
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("lightmap_uvs");
    std::fs::create_dir_all(&dir).unwrap();
    let options = slfvk::bake::run::BakeOptions {
        output: dir.join("duck.slfraw"),
        fresh: true,
        progress: false,
        shard: None,
    };
    let cancel = std::sync::atomic::AtomicBool::new(false);
    slfvk::bake::run::bake(&scene, &p, &options, &cancel).unwrap();
    let raw = slfvk::slf::raw::RawReader::open(&options.output).unwrap();
    let values = raw.read_shape(0).unwrap();
    assert!(!values.is_empty() && values.iter().all(|v| v.is_finite()));
    assert!(values.iter().any(|&v| v > 0.0), "a black bake");
    // Charts too small to cover a texel centre at 128² get the texel under them (the position
    // map's isolated-triangle rule): no lookup on Duck reads an empty texel (1.2% did before).
    let (x, y) = (p.shapes[0].settings.grid.x, p.shapes[0].settings.grid.y);
    let b = bilinear_bleeds(shape, x, y);
    assert_eq!((b.bleeding, b.empty), (0, 0), "{b:?}");
}

#[test]
fn generated_uvs_never_overlap_and_gutters_hold_under_bilinear_lookup() {
    for (name, scene) in repository_models() {
        let p = plan(&scene, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
        assert!(p.excluded.is_empty(), "{name}: {:?}", p.excluded);
        for sp in &p.shapes {
            let shape = &scene.shapes[sp.shape];
            let Some(generated) = &shape.generated_lightmap else {
                continue;
            };
            let (x, y) = (sp.settings.grid.x, sp.settings.grid.y);
            assert!(x.min(y) >= generated.page, "{name}: {x}×{y} below the page");
            // At the planned X×Y and at the smallest the planner allows (the page).
            for (x, y) in [(x, y), (generated.page, generated.page)] {
                let b = bilinear_bleeds(shape, x, y);
                println!("{name} {}: {x}×{y}: {b:?}", shape.name);
                assert_eq!(b.bleeding, 0, "{name} {}: {x}×{y}: {b:?}", shape.name);
            }
        }
    }
}

#[test]
fn the_isolated_triangle_rule_leaves_the_built_in_scene_as_it_was() {
    // The rule changes a map only where it claims a texel, and then it warns: no built-in
    // shape at any preset's X×Y has a chart alone in its gutter, so its bake is unchanged.
    let scene = builtin_scene();
    for quality in [
        Quality::Draft,
        Quality::Preview,
        Quality::Final,
        Quality::Paper,
    ] {
        let p = plan(&scene, quality, &SettingsOverrides::default(), 1).unwrap();
        for sp in &p.shapes {
            let map = sp.position_map(&scene).unwrap();
            assert!(
                map.warnings
                    .iter()
                    .all(|w| !w.contains("alone in their gutter")),
                "{}: {:?}",
                sp.name,
                map.warnings
            );
        }
    }
}

#[test]
fn the_bleed_measure_sees_charts_packed_closer_than_a_texel() {
    // Baked at a quarter of its page, Duck's charts sit one texel apart, and bilinear lookups
    // at their borders read the neighbours (the measure can fail).
    let scene = load(&models().join("Duck/Duck.glb")).unwrap();
    let shape = &scene.shapes[0];
    let page = shape.generated_lightmap.as_ref().unwrap().page;
    let b = bilinear_bleeds(shape, page / 4, page / 4);
    assert!(b.bleeding * 20 > b.points, "{b:?}");
}

#[test]
fn a_small_shape_is_raised_to_its_atlas_page_with_its_texels_per_metre() {
    let mut scene = load(&models().join("Box-Embedded/Box.gltf")).unwrap();
    let mut small = scene.shapes[0].clone();
    small.name = "small box".into();
    for p in &mut small.positions {
        *p *= 0.1;
    }
    scene.shapes.push(small);
    scene.environment = Some(slfvk::scene::Environment::WHITE);
    let p = plan(&scene, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
    let small = &p.shapes[1];
    let page = scene.shapes[1].generated_lightmap.as_ref().unwrap().page;
    assert_eq!(small.settings.grid.x, page, "{:?}", small.reasons);
    let text = small.reasons.join("\n");
    assert!(
        text.contains("raised from") && text.contains("texels/m"),
        "{text}"
    );
    let b = bilinear_bleeds(&scene.shapes[1], page, page);
    assert_eq!(b.bleeding, 0, "{b:?}");
    // An override below the page still wins, with a warning in the plan.
    let low = SettingsOverrides {
        x: Some(8),
        y: Some(8),
        ..Default::default()
    };
    let p = plan(&scene, Quality::Draft, &low, 1).unwrap();
    assert!(p.shapes[1].reasons.iter().any(|r| r.contains("gutter")));
}

/// A ridge along z, `y = 4·(1 − |x|)` for x ∈ [−1, 1], z ∈ [−1, 1], without UVs: its faces lie
/// 76° either side of their mean normal, beyond uvunwrap's 70° chart cone, so the generated
/// atlas cuts it into two charts along the crest x = 0. Lit by a point light above the crest
/// and off-centre in z: each face has a gradient, both faces see the same light at mirrored
/// points (so the true radiance is continuous across the crest), no noise (a point light's
/// direct light is exact, and the faces do not see each other).
fn ridge() -> Scene {
    let (n, k) = (8, 4.0);
    let mut shape = Shape {
        name: "ridge".into(),
        ..Default::default()
    };
    // Each face its own vertices with its own flat normal (the crest's vertices doubled, at
    // bit-identical positions, so uvunwrap still sees one surface).
    for side in [-1.0f32, 1.0] {
        let first = shape.positions.len() as u32;
        let normal = Vec3::new(side * k, 1.0, 0.0).normalize();
        for i in 0..=n {
            for j in 0..=n {
                let x = side * j as f32 / n as f32;
                let z = -1.0 + 2.0 * i as f32 / n as f32;
                shape.positions.push(Vec3::new(x, k * (1.0 - x.abs()), z));
                shape.normals.push(normal);
            }
        }
        let row = n as u32 + 1;
        for i in 0..n as u32 {
            for j in 0..n as u32 {
                let v = first + i * row + j;
                let w = v + row;
                // Wound to face up and outwards (x runs the other way on the left face).
                if side > 0.0 {
                    shape.triangles.push([v, w + 1, v + 1]);
                    shape.triangles.push([v, w, w + 1]);
                } else {
                    shape.triangles.push([v, v + 1, w + 1]);
                    shape.triangles.push([v, w + 1, w]);
                }
            }
        }
    }
    let mut scene = Scene {
        name: "ridge".into(),
        shapes: vec![shape],
        materials: vec![Material {
            base_color: glam::Vec4::splat(0.8),
            metallic: 0.0,
            roughness: 1.0,
            specular: 0.0,
            ..Default::default()
        }],
        lights: vec![slfvk::scene::Light {
            name: "lamp".into(),
            kind: slfvk::scene::LightKind::Point,
            position: Vec3::new(0.0, 6.0, 0.6),
            direction: Vec3::NEG_Y,
            intensity: Vec3::splat(30.0),
            range: None,
        }],
        ..Default::default()
    };
    generate_missing(&mut scene).unwrap();
    scene
}

#[test]
fn no_seam_where_generated_charts_meet_at_draft_and_at_the_page() {
    use slfvk::render::offline::{Answer, FieldFormat, LightField, OfflineRenderer};
    let scene = ridge();
    let generated = scene.shapes[0].generated_lightmap.clone().unwrap();
    assert!(generated.charts >= 2, "{generated}");
    let page = generated.page;
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("lightmap_uvs");
    std::fs::create_dir_all(&dir).unwrap();
    // The draft plan's X×Y, the page (the least the planner gives), and a quarter of the page,
    // where charts sit one texel apart and the measure must see the seam.
    for xy in [None, Some(page), Some(page / 4)] {
        let overrides = SettingsOverrides {
            x: xy,
            y: xy,
            spp: Some(1),
            ..Default::default()
        };
        let p = plan(&scene, Quality::Draft, &overrides, 1).unwrap();
        let x = p.shapes[0].settings.grid.x;
        let options = slfvk::bake::run::BakeOptions {
            output: dir.join(format!("ridge-{x}.slfraw")),
            fresh: true,
            progress: false,
            shard: None,
        };
        let cancel = std::sync::atomic::AtomicBool::new(false);
        slfvk::bake::run::bake(&scene, &p, &options, &cancel).unwrap();
        let field = LightField::open(&options.output, FieldFormat::Raw, &scene, false).unwrap();
        let renderer = OfflineRenderer::new(&scene, &field, None, 8).unwrap();
        let rendered = |x: f32, z: f32| {
            let ray = slfvk::scene::bvh::Ray {
                origin: Vec3::new(x, 10.0, z),
                dir: Vec3::NEG_Y,
            };
            let mut sampler = slfvk::trace::sampler::Sampler::new(0);
            let (radiance, answer) = renderer.radiance_along(&ray, &mut sampler).unwrap();
            assert_eq!(answer, Answer::LightField);
            radiance
        };
        // One texel is sqrt(A_world / A_uv) / X metres on the surface; a face rises 4 m per
        // metre of x, so a texel spans 1/sqrt(17) of that in x.
        let shape = &scene.shapes[0];
        let (mut world, mut uv) = (0.0, 0.0);
        for (t, tri) in shape.triangles.iter().enumerate() {
            let [a, b, c] = shape.triangle(t);
            world += 0.5 * (b - a).cross(c - a).length();
            let [p, q, r] = tri.map(|v| shape.uv1[v as usize]);
            uv += 0.5 * (q - p).perp_dot(r - p).abs();
        }
        let texel = (world / uv).sqrt() / x as f32 / 17f32.sqrt();
        let (seam, variation) = chart_seam(&rendered, texel);
        println!("ridge at {x}² (page {page}²): rms seam {seam:.3e}, variation {variation:.3e}");
        assert!(variation > 1e-3, "the light gives the faces a gradient");
        if x >= page {
            assert!(
                seam <= 0.5 * variation,
                "{x}²: seam {seam:.3e} > half {variation:.3e}"
            );
        } else {
            assert!(seam > 0.5 * variation, "{x}²: the measure misses the seam");
        }
    }
}
