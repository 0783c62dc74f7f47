//! Generated lightmap UVs (engine/scene/lightmap.rs): shapes without a usable set get an atlas
//! that the position map accepts without overlap, inside [0, 1]², the same on every run and
//! thread count, covered by the content hash, written by `export-scene` as `TEXCOORD_1`, and
//! leaving material UVs and already usable sets alone.

mod common;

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
