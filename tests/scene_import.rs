//! glTF import, export and the built-in scene, on real files nobody here wrote
//! (`tests/data/models`), the Khronos validator corpus (`tests/data/validator`), and small
//! hand-written files.

mod common;

use common::{models, validator_corpus};
use std::f32::consts::{FRAC_1_SQRT_2, FRAC_PI_2};
use std::path::{Path, PathBuf};

use glam::{Affine2, Mat4, Vec2, Vec3};
use serde_json::{json, Value};
use slfvk::scene::builtin::builtin_scene;
use slfvk::scene::export::export;
use slfvk::scene::import::load;
use slfvk::scene::{AlphaMode, LightKind, Scene, TextureRef};

/// A fresh empty directory under the target directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("scene_import")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The JSON of a `.gltf` or the JSON chunk of a `.glb`, read without the loader.
fn json_of(path: &Path) -> Value {
    let bytes = std::fs::read(path).unwrap();
    let json = if bytes.starts_with(b"glTF") {
        let length = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
        bytes[20..20 + length].to_vec()
    } else {
        bytes
    };
    serde_json::from_slice(&json).unwrap()
}

/// Triangles the file declares in its default scene: for every node instance of a mesh, each
/// TRIANGLES primitive's index count (or POSITION count) / 3. Independent of the loader.
fn declared_triangles(json: &Value) -> usize {
    let scene = json["scene"].as_u64().unwrap_or(0) as usize;
    let mut stack: Vec<usize> = json["scenes"][scene]["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_u64().unwrap() as usize)
        .collect();
    let mut triangles = 0;
    while let Some(node) = stack.pop() {
        let node = &json["nodes"][node];
        if let Some(mesh) = node["mesh"].as_u64() {
            for primitive in json["meshes"][mesh as usize]["primitives"]
                .as_array()
                .unwrap()
            {
                assert_eq!(primitive["mode"].as_u64().unwrap_or(4), 4);
                let accessor = primitive["indices"]
                    .as_u64()
                    .or(primitive["attributes"]["POSITION"].as_u64())
                    .unwrap();
                triangles += json["accessors"][accessor as usize]["count"]
                    .as_u64()
                    .unwrap() as usize
                    / 3;
            }
        }
        if let Some(children) = node["children"].as_array() {
            stack.extend(children.iter().map(|c| c.as_u64().unwrap() as usize));
        }
    }
    triangles
}

fn triangle_count(scene: &Scene) -> usize {
    scene.shapes.iter().map(|s| s.triangles.len()).sum()
}

#[test]
fn real_models_load_with_their_declared_triangles() {
    // The counts in tests/data/README.md (checked with the Khronos validator).
    let cases = [
        ("Box-Embedded/Box.gltf", 12),
        ("BoxTextured-Embedded/BoxTextured.gltf", 12),
        ("Duck/Duck.gltf", 4212),
        ("Duck/Duck.glb", 4212),
        ("Cube-tinygltf/Cube.gltf", 12),
        ("Suzanne/suzanne.glb", 3936),
        ("Suzanne/suzanne_decoded.gltf", 3936),
        ("CompareEmissiveStrength/CompareEmissiveStrength.glb", 2560),
        ("CompareMetallic/CompareMetallic.glb", 2560),
        ("CompareRoughness/CompareRoughness.glb", 2560),
    ];
    for (file, readme_triangles) in cases {
        let path = models().join(file);
        let scene = load(&path).unwrap_or_else(|e| panic!("{file}: {e:#}"));
        let declared = declared_triangles(&json_of(&path));
        assert_eq!(triangle_count(&scene), declared, "{file}");
        assert_eq!(declared, readme_triangles, "{file}");
        for shape in &scene.shapes {
            assert_eq!(shape.normals.len(), shape.positions.len(), "{}", shape.name);
            assert!(shape
                .normals
                .iter()
                .all(|n| (n.length() - 1.0).abs() < 1e-4));
            assert!(shape.positions.iter().all(|p| p.is_finite()));
        }
    }
}

#[test]
fn real_model_materials_and_textures() {
    let duck = load(&models().join("Duck/Duck.gltf")).unwrap();
    let material = &duck.materials[duck.shapes[0].material];
    let texture = &duck.textures[material.base_color_texture.unwrap().texture];
    assert!(texture.width > 0 && texture.texels.len() == (texture.width * texture.height) as usize);
    assert!(!duck.cameras.is_empty(), "the Duck has a camera");

    let emissive =
        load(&models().join("CompareEmissiveStrength/CompareEmissiveStrength.glb")).unwrap();
    // emissiveFactor [1,1,1] without and with KHR_materials_emissive_strength 3 (JSON read by hand).
    let mut strengths: Vec<f32> = emissive
        .materials
        .iter()
        .map(|m| m.emissive.max_element())
        .collect();
    strengths.sort_by(f32::total_cmp);
    assert_eq!(strengths, vec![1.0, 3.0]);

    let cube = load(&models().join("Cube-tinygltf/Cube.gltf")).unwrap();
    let m = &cube.materials[cube.shapes[0].material];
    let base = m.base_color_texture.unwrap().texture;
    let data = m.metallic_roughness_texture.unwrap().texture;
    assert_ne!(base, data);
}

#[test]
fn validator_corpus_never_panics() {
    let files = validator_corpus();
    assert!(files.len() > 300, "found {} files", files.len());
    let (mut loaded, mut refused, mut panicked) = (0, 0, Vec::new());
    let (mut valid, mut valid_loaded) = (0, 0);
    for file in &files {
        let declared_valid = validator_errors(file) == Some(0);
        valid += usize::from(declared_valid);
        match std::panic::catch_unwind(|| load(file)) {
            Ok(Ok(_)) => {
                loaded += 1;
                valid_loaded += usize::from(declared_valid);
            }
            Ok(Err(error)) => {
                let message = format!("{error:#}");
                assert!(message.contains(&file.display().to_string()), "{message}");
                refused += 1;
            }
            Err(_) => panicked.push(file.clone()),
        }
    }
    eprintln!(
        "validator corpus: {loaded} loaded, {refused} refused, {} panicked",
        panicked.len()
    );
    eprintln!("validator corpus: {valid_loaded} of {valid} files without validator errors loaded");
    assert!(panicked.is_empty(), "panicked on {panicked:?}");
    // Regression floor, measured: the rest are refused by the gltf crate's parser (textures
    // without a source, integers written as floats, animation targets without a node, ...).
    assert!(
        valid_loaded >= 96,
        "only {valid_loaded} of {valid} valid files loaded"
    );
}

/// `issues.numErrors` of the validator's report beside a test file.
fn validator_errors(file: &Path) -> Option<u64> {
    let report = std::fs::read_to_string(format!("{}.report.json", file.display())).ok()?;
    let report: Value = serde_json::from_str(&report).ok()?;
    report["issues"]["numErrors"].as_u64()
}

#[test]
fn builtin_scene_properties() {
    let scene = builtin_scene();
    let left = scene
        .shapes
        .iter()
        .find(|s| s.name.starts_with("left_wall"))
        .unwrap();
    assert_eq!(left.positions.len(), 4);
    assert_eq!(left.triangles.len(), 2);
    let left_material = &scene.materials[left.material];
    let checker = &scene.textures[left_material.base_color_texture.unwrap().texture];
    assert!(checker.width >= 128);
    assert!(
        scene.materials.iter().any(|m| m.is_emissive()),
        "an area light exists"
    );
    let names: std::collections::HashSet<_> = scene.shapes.iter().map(|s| &s.name).collect();
    assert_eq!(names.len(), scene.shapes.len(), "unique names");
    for shape in &scene.shapes {
        assert_eq!(shape.uv0.len(), shape.positions.len(), "{}", shape.name);
        assert!(shape
            .uv0
            .iter()
            .all(|uv| uv.cmpge(Vec2::ZERO).all() && uv.cmple(Vec2::ONE).all()));
        assert!(
            shape.triangles.len() <= 4096,
            "{}: {}",
            shape.name,
            shape.triangles.len()
        );
        assert!(shape
            .normals
            .iter()
            .all(|n| (n.length() - 1.0).abs() < 1e-4));
    }
    let glossy: Vec<_> = scene
        .materials
        .iter()
        .filter(|m| m.roughness < 0.5)
        .collect();
    assert_eq!(glossy.len(), 2);
    assert_eq!(scene.cameras.len(), 1);
    // Deterministic.
    let again = builtin_scene();
    for (a, b) in scene.shapes.iter().zip(&again.shapes) {
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.triangles, b.triangles);
    }
    eprintln!("built-in scene: {} triangles", triangle_count(&scene));
}

/// Asserts two scenes are equal up to float round-off of the file round trip.
fn assert_scenes_equal(a: &Scene, b: &Scene) {
    const EPS: f32 = 1e-5;
    assert_eq!(a.shapes.len(), b.shapes.len());
    for (x, y) in a.shapes.iter().zip(&b.shapes) {
        assert_eq!(x.name, y.name);
        assert_eq!(x.triangles, y.triangles, "{}", x.name);
        assert_eq!(x.positions, y.positions, "{}", x.name);
        assert_eq!(x.uv0, y.uv0, "{}", x.name);
        assert_eq!(x.uv1, y.uv1, "{}", x.name);
        assert_eq!(x.slf, y.slf, "{}", x.name);
        assert_eq!(x.normals.len(), y.normals.len());
        assert!(
            x.normals
                .iter()
                .zip(&y.normals)
                .all(|(m, n)| m.abs_diff_eq(*n, EPS)),
            "{}",
            x.name
        );
        assert_eq!(x.tangents.len(), y.tangents.len());
        assert!(x
            .tangents
            .iter()
            .zip(&y.tangents)
            .all(|(m, n)| m.abs_diff_eq(*n, EPS)));
        let (m, n) = (&a.materials[x.material], &b.materials[y.material]);
        assert_eq!(m.name, n.name);
        assert_eq!(m.base_color, n.base_color);
        assert_eq!(
            (m.metallic, m.roughness, m.ior),
            (n.metallic, n.roughness, n.ior)
        );
        assert!(m
            .emissive
            .abs_diff_eq(n.emissive, EPS * m.emissive.max_element().max(1.0)));
        assert_eq!(
            (m.specular, m.specular_color, m.transmission),
            (n.specular, n.specular_color, n.transmission)
        );
        assert_eq!(m.double_sided, n.double_sided);
        assert_eq!(m.alpha_mode, n.alpha_mode, "{}", m.name);
        assert_eq!(m.normal_scale, n.normal_scale);
        for (s, t) in [
            (m.base_color_texture, n.base_color_texture),
            (m.metallic_roughness_texture, n.metallic_roughness_texture),
            (m.emissive_texture, n.emissive_texture),
            (m.normal_texture, n.normal_texture),
        ] {
            assert_eq!(s.is_some(), t.is_some(), "{}", m.name);
            if let (Some(s), Some(t)) = (s, t) {
                assert_eq!(s.texcoord, t.texcoord);
                assert!(s.transform.abs_diff_eq(t.transform, EPS));
                let (p, q) = (&a.textures[s.texture], &b.textures[t.texture]);
                assert_eq!(
                    (p.width, p.height, p.wrap, p.linear),
                    (q.width, q.height, q.wrap, q.linear)
                );
                let worst = p
                    .texels
                    .iter()
                    .zip(&q.texels)
                    .map(|(u, v)| (*u - *v).abs().max_element())
                    .fold(0.0, f32::max);
                // 8-bit data is exact; other values go through 16 bits (±0.5/65535).
                assert!(
                    worst <= 0.5 / 65535.0,
                    "texture {} differs by {worst}",
                    p.name
                );
            }
        }
    }
    assert_eq!(a.lights.len(), b.lights.len());
    for (l, k) in a.lights.iter().zip(&b.lights) {
        assert_eq!(l.kind, k.kind);
        assert!(l.position.abs_diff_eq(k.position, EPS));
        assert!(l.direction.abs_diff_eq(k.direction, EPS));
        assert!(l
            .intensity
            .abs_diff_eq(k.intensity, EPS * l.intensity.max_element().max(1.0)));
        assert_eq!(l.range, k.range);
    }
    assert_eq!(a.cameras.len(), b.cameras.len());
    for (c, d) in a.cameras.iter().zip(&b.cameras) {
        assert!(c.world_from_camera.abs_diff_eq(d.world_from_camera, EPS));
        assert_eq!(
            (c.yfov, c.aspect, c.znear, c.zfar),
            (d.yfov, d.aspect, d.znear, d.zfar)
        );
    }
}

#[test]
fn builtin_scene_round_trips_through_gltf_and_glb() {
    let dir = scratch("builtin");
    let mut scene = builtin_scene();
    // Exercise lights, overrides and extensions too.
    scene.lights.push(slfvk::scene::Light {
        name: "spot".into(),
        kind: LightKind::Spot {
            inner_cone: 0.2,
            outer_cone: 0.5,
        },
        position: Vec3::new(0.0, 1.9, 0.0),
        direction: Vec3::new(0.3, -1.0, 0.1).normalize(),
        intensity: Vec3::new(5.0, 4.0, 3.0),
        range: Some(10.0),
    });
    scene.shapes[0].slf.x = Some(128);
    scene.shapes[0].slf.clusters = Some(64);
    scene.materials[5].ior = 1.33;
    scene.materials[5].specular = 0.5;
    scene.materials[5].transmission = 0.25;
    // The checker as colour on the left wall and, transformed, as a normal map on the blue
    // sphere: the file must hold it twice (sRGB and linear).
    let checker = scene.materials[1].base_color_texture.unwrap();
    scene.materials[5].normal_texture = Some(TextureRef {
        texcoord: 0,
        transform: Affine2::from_scale_angle_translation(
            Vec2::new(4.0, 2.0),
            0.3,
            Vec2::new(0.5, 0.25),
        ),
        ..checker
    });
    scene.materials[5].normal_scale = 0.5;
    scene.materials[1].alpha_mode = AlphaMode::Mask(0.3);
    scene.materials[4].alpha_mode = AlphaMode::Blend;
    let blue = scene.shapes.iter_mut().find(|s| s.material == 5).unwrap();
    blue.tangents = blue
        .normals
        .iter()
        .map(|n| n.any_orthonormal_vector().extend(1.0))
        .collect();
    for file in ["builtin.gltf", "builtin.glb"] {
        let path = dir.join(file);
        export(&scene, &path).unwrap();
        let back = load(&path).unwrap_or_else(|e| panic!("{e:#}"));
        assert_scenes_equal(&scene, &back);
    }
}

#[test]
fn real_model_round_trips() {
    let dir = scratch("duck");
    let duck = load(&models().join("Duck/Duck.glb")).unwrap();
    let path = dir.join("duck.glb");
    export(&duck, &path).unwrap();
    assert_scenes_equal(&duck, &load(&path).unwrap());
}

#[test]
fn export_refuses_unknown_extensions_and_keeps_the_old_file() {
    let dir = scratch("atomic");
    let path = dir.join("scene.gltf");
    std::fs::write(&path, b"old").unwrap();
    let mut broken = builtin_scene();
    broken.shapes[0].triangles.push([0, 1, 99]);
    assert!(export(&broken, &path).is_err());
    assert_eq!(std::fs::read(&path).unwrap(), b"old");
    assert!(export(&builtin_scene(), &dir.join("scene.obj")).is_err());
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        1,
        "no temporary file left"
    );
}

/// A one-triangle glTF with `extra` merged into the root (objects by key, arrays by index),
/// written to `dir/name`.
fn write_triangle(dir: &Path, name: &str, positions: [[f32; 3]; 3], extra: Value) -> PathBuf {
    let bytes: Vec<u8> = positions
        .iter()
        .flatten()
        .flat_map(|c| c.to_le_bytes())
        .collect();
    let uri = format!(
        "data:application/octet-stream;base64,{}",
        base64_encode(&bytes)
    );
    let mut root = json!({
        "asset": { "version": "2.0" },
        "scene": 0,
        "scenes": [{ "nodes": [0] }],
        "nodes": [{ "name": "tri", "mesh": 0 }],
        "meshes": [{ "name": "m", "primitives": [{ "attributes": { "POSITION": 0 } }] }],
        "accessors": [{ "bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3" }],
        "bufferViews": [{ "buffer": 0, "byteLength": 36 }],
        "buffers": [{ "byteLength": 36, "uri": uri }],
    });
    merge(&mut root, extra);
    let path = dir.join(name);
    std::fs::write(&path, serde_json::to_vec(&root).unwrap()).unwrap();
    path
}

fn merge(target: &mut Value, extra: Value) {
    match (target, extra) {
        (Value::Object(t), Value::Object(e)) => {
            for (k, v) in e {
                merge(t.entry(k).or_insert(Value::Null), v);
            }
        }
        (Value::Array(t), Value::Array(e)) => {
            for (i, v) in e.into_iter().enumerate() {
                match t.get_mut(i) {
                    Some(slot) => merge(slot, v),
                    None => t.push(v),
                }
            }
        }
        (t, e) => *t = e,
    }
}

fn base64_encode(bytes: &[u8]) -> String {
    const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            *chunk.get(1).unwrap_or(&0),
            *chunk.get(2).unwrap_or(&0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for i in 0..4 {
            if i <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * i) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

const TRIANGLE: [[f32; 3]; 3] = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];

#[test]
fn required_unsupported_extension_is_named() {
    let dir = scratch("required");
    let path = write_triangle(
        &dir,
        "required.gltf",
        TRIANGLE,
        json!({ "extensionsUsed": ["EXT_made_up"], "extensionsRequired": ["EXT_made_up"] }),
    );
    let message = format!("{:#}", load(&path).unwrap_err());
    assert!(
        message.contains("EXT_made_up") && message.contains("required.gltf"),
        "{message}"
    );
    // Only used, it is a warning.
    let used = write_triangle(
        &dir,
        "used.gltf",
        TRIANGLE,
        json!({ "extensionsUsed": ["EXT_made_up"] }),
    );
    assert_eq!(load(&used).unwrap().shapes.len(), 1);
}

#[test]
fn nan_position_drops_its_triangle_and_a_shape_left_empty() {
    // The importer's decision (its "Hostile input" docs): a NaN vertex drops the triangles
    // that use it, with a warning naming the shape; a shape left without triangles is
    // skipped. tests/hostile_input.rs checks the warnings and the bake.
    let dir = scratch("nan");
    let path = write_triangle(
        &dir,
        "nan.gltf",
        [[0.0; 3], [f32::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]],
        json!({}),
    );
    assert!(load(&path).unwrap().shapes.is_empty());
}

#[test]
fn out_of_range_accessor_and_missing_buffer_are_errors() {
    let dir = scratch("ranges");
    let long = write_triangle(
        &dir,
        "long.gltf",
        TRIANGLE,
        json!({ "accessors": [{ "count": 4 }] }),
    );
    assert!(load(&long).is_err());
    let missing = write_triangle(
        &dir,
        "missing.gltf",
        TRIANGLE,
        json!({ "buffers": [{ "uri": "nowhere.bin" }] }),
    );
    let message = format!("{:#}", load(&missing).unwrap_err());
    assert!(message.contains("nowhere.bin"), "{message}");
}

#[test]
fn slf_extras_are_read_and_validated() {
    let dir = scratch("slf");
    let good = write_triangle(
        &dir,
        "good.gltf",
        TRIANGLE,
        json!({
            "nodes": [{ "extras": { "slf": { "x": 64, "k": 4 } } }],
            "meshes": [{ "extras": { "slf": { "x": 32, "y": 16 } } }],
        }),
    );
    let slf = load(&good).unwrap().shapes[0].slf;
    assert_eq!(
        (slf.x, slf.y, slf.k, slf.z),
        (Some(64), Some(16), Some(4), None)
    );
    let bad = write_triangle(
        &dir,
        "bad.gltf",
        TRIANGLE,
        json!({ "nodes": [{ "extras": { "slf": { "z": -3 } } }] }),
    );
    let message = format!("{:#}", load(&bad).unwrap_err());
    assert!(
        message.contains("tri/m#0") && message.contains("slf.z"),
        "{message}"
    );
}

#[test]
fn node_transforms_reach_world_space_and_mirrors_flip_winding() {
    let dir = scratch("transforms");
    let path = write_triangle(
        &dir,
        "mirror.gltf",
        TRIANGLE,
        json!({
            "nodes": [{ "translation": [0.0, 0.0, 5.0], "scale": [-2.0, 1.0, 1.0] }],
            "materials": [{ "normalTexture": { "index": 0 } }],
            "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 }, "material": 0 }] }],
            "textures": [{ "source": 0 }],
            "images": [{ "uri": "data:image/png;base64,iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg==" }],
        }),
    );
    let scene = load(&path).unwrap();
    let shape = &scene.shapes[0];
    assert_eq!(shape.positions[1], Vec3::new(-2.0, 0.0, 5.0));
    assert_eq!(shape.triangles[0], [0, 2, 1], "winding flipped");
    // The mirrored triangle still faces +Z with its flipped winding.
    assert!(shape.normals.iter().all(|n| n.abs_diff_eq(Vec3::Z, 1e-6)));
    assert_eq!(
        shape.tangents.len(),
        3,
        "tangents for a normal-mapped material"
    );
    assert_eq!(scene.textures.len(), 1);
}

#[test]
fn lights_cameras_and_texture_transform_from_a_file() {
    let dir = scratch("extensions");
    let path = write_triangle(
        &dir,
        "ext.gltf",
        TRIANGLE,
        json!({
            "extensionsUsed": ["KHR_lights_punctual", "KHR_texture_transform"],
            "scenes": [{ "nodes": [0, 1, 2] }],
            "nodes": [
                { "mesh": 0 },
                { "name": "lamp", "translation": [1.0, 2.0, 3.0], "rotation": [-FRAC_1_SQRT_2, 0.0, 0.0, FRAC_1_SQRT_2],
                  "extensions": { "KHR_lights_punctual": { "light": 0 } } },
                { "name": "eye", "camera": 0, "translation": [0.0, 0.0, 4.0], "scale": [3.0, 3.0, 3.0] }
            ],
            "cameras": [{ "type": "perspective", "perspective": { "yfov": 0.8, "znear": 0.1, "aspectRatio": 1.5 } }],
            "extensions": { "KHR_lights_punctual": { "lights": [
                { "type": "spot", "color": [1.0, 0.5, 0.25], "intensity": 8.0, "spot": { "outerConeAngle": 0.6 } }
            ] } },
            "materials": [{ "pbrMetallicRoughness": { "metallicRoughnessTexture": { "index": 0 }, "baseColorTexture": { "index": 0,
                "extensions": { "KHR_texture_transform": {
                    "offset": [0.0, 1.0], "rotation": FRAC_PI_2, "scale": [0.5, 0.5], "texCoord": 1 } } } } }],
            "meshes": [{ "primitives": [{ "attributes": { "POSITION": 0 }, "material": 0 }] }],
            "textures": [{ "source": 0 }],
            "images": [{ "uri": "gray%20128.png" }],
        }),
    );
    write_gray_png(&dir.join("gray 128.png"), 128);
    let scene = load(&path).unwrap();
    let light = &scene.lights[0];
    assert_eq!(light.position, Vec3::new(1.0, 2.0, 3.0));
    assert!(
        light.direction.abs_diff_eq(Vec3::NEG_Y, 1e-5),
        "{}",
        light.direction
    );
    assert_eq!(light.intensity, Vec3::new(8.0, 4.0, 2.0));
    assert_eq!(
        light.kind,
        LightKind::Spot {
            inner_cone: 0.0,
            outer_cone: 0.6
        }
    );
    let camera = &scene.cameras[0];
    assert!(camera
        .world_from_camera
        .abs_diff_eq(Mat4::from_translation(Vec3::new(0.0, 0.0, 4.0)), 1e-6));
    assert_eq!(
        (camera.yfov, camera.aspect, camera.zfar),
        (0.8, Some(1.5), None)
    );
    let reference = scene.materials[0].base_color_texture.unwrap();
    assert_eq!(reference.texcoord, 1);
    // The extension's example: the lower-left quadrant.
    let corner = reference.uv(Vec2::ZERO, Vec2::new(1.0, 1.0));
    assert!(corner.abs_diff_eq(Vec2::new(0.5, 0.5), 1e-5), "{corner}");
    // One image used as colour and as data becomes two textures: sRGB-decoded and as stored.
    assert_eq!(scene.textures.len(), 2);
    let colour = scene.textures[reference.texture].texels[0];
    let data = scene.textures[scene.materials[0]
        .metallic_roughness_texture
        .unwrap()
        .texture]
        .texels[0];
    assert!((colour.x - 0.215_860_5).abs() < 1e-6, "{colour}");
    assert!((data.x - 128.0 / 255.0).abs() < 1e-6, "{data}");
    assert_eq!((colour.w, data.w), (1.0, 1.0));
}

/// A 1×1 opaque grey RGBA PNG.
fn write_gray_png(path: &Path, level: u8) {
    let file = std::fs::File::create(path).unwrap();
    let mut encoder = png::Encoder::new(file, 1, 1);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header().unwrap();
    writer
        .write_image_data(&[level, level, level, 255])
        .unwrap();
    writer.finish().unwrap();
}
