//! `KHR_draco_mesh_compression` import: the Draco-compressed Suzanne against its decoded twin
//! (`tests/data/models/Suzanne`), and truncated, corrupted or mis-described Draco streams
//! refused with a message naming the file and the shape instead of a panic.

mod common;

use common::{models, Rng, TempDir};
use glam::Vec3;
use serde_json::Value;
use slfvk::scene::import::load;
use slfvk::scene::Scene;
use std::panic::{catch_unwind, AssertUnwindSafe};

/// The shape `node/mesh#primitive` of Suzanne's one primitive, as error messages name it.
const SHAPE: &str = "Suzanne/Suzanne#0";

/// The JSON and binary chunks of a GLB.
fn split_glb(bytes: &[u8]) -> (Value, Vec<u8>) {
    let word = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
    let json_len = word(12);
    let json = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
    let bin_at = 20 + json_len;
    let bin_len = word(bin_at);
    (json, bytes[bin_at + 8..bin_at + 8 + bin_len].to_vec())
}

/// A GLB of `json` and `bin` (both chunks padded to 4 bytes as the format requires).
fn join_glb(json: &Value, bin: &[u8]) -> Vec<u8> {
    let mut json = serde_json::to_vec(json).unwrap();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let mut bin = bin.to_vec();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    for (chunk, kind) in [(&json, b"JSON"), (&bin, b"BIN\0")] {
        out.extend_from_slice(&(chunk.len() as u32).to_le_bytes());
        out.extend_from_slice(kind);
        out.extend_from_slice(chunk);
    }
    out
}

fn suzanne_glb() -> (Value, Vec<u8>) {
    split_glb(&std::fs::read(models().join("Suzanne/suzanne.glb")).unwrap())
}

/// The Draco stream's buffer view (offset, length) in the binary chunk.
fn draco_view(json: &Value) -> (usize, usize) {
    let primitive = &json["meshes"][0]["primitives"][0];
    let view_index = primitive["extensions"]["KHR_draco_mesh_compression"]["bufferView"]
        .as_u64()
        .unwrap() as usize;
    let view = &json["bufferViews"][view_index];
    let offset = view["byteOffset"].as_u64().unwrap_or(0) as usize;
    (offset, view["byteLength"].as_u64().unwrap() as usize)
}

/// Writes GLB bytes to `dir/name` and loads the file as `slfvk` does, turning a panic into a
/// test failure that says which input.
fn load_glb(dir: &TempDir, bytes: &[u8], name: &str) -> anyhow::Result<Scene> {
    let path = dir.file(name);
    std::fs::write(&path, bytes).unwrap();
    let result = catch_unwind(AssertUnwindSafe(|| load(&path)))
        .unwrap_or_else(|_| panic!("{name}: the importer panicked"));
    std::fs::remove_file(&path).unwrap();
    result
}

fn bounds(points: &[Vec3]) -> (Vec3, Vec3) {
    points.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), &p| (lo.min(p), hi.max(p)),
    )
}

#[test]
fn suzanne_decodes_to_its_twin_within_the_quantisation_step() {
    let draco = load(&models().join("Suzanne/suzanne.glb")).unwrap();
    let twin = load(&models().join("Suzanne/suzanne_decoded.gltf")).unwrap();
    assert_eq!(draco.shapes.len(), 1);
    let (a, b) = (&draco.shapes[0], &twin.shapes[0]);
    assert_eq!(a.name, SHAPE);
    assert_eq!((a.positions.len(), a.triangles.len()), (7872, 3936));
    assert_eq!((a.uv0.len(), a.normals.len()), (7872, 7872));

    // The GLB's POSITION min/max are the values before Draco quantised them: the decoded box
    // lies within one quantisation step (gltf-transform's default of 14 position bits over the
    // largest extent) of them.
    let (json, _) = suzanne_glb();
    let accessor = &json["accessors"][json["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
        .as_u64()
        .unwrap() as usize];
    let vec3 =
        |v: &Value| Vec3::from_slice(&serde_json::from_value::<Vec<f32>>(v.clone()).unwrap());
    let (min, max) = (vec3(&accessor["min"]), vec3(&accessor["max"]));
    let step = (max - min).max_element() / ((1 << 14) - 1) as f32;
    let (lo, hi) = bounds(&a.positions);
    assert!(
        (lo - min).abs().max_element() <= step && (hi - max).abs().max_element() <= step,
        "decoded box {lo}..{hi}, declared {min}..{max}, step {step}"
    );

    // The twin was decoded by Draco's own decoder (gltf-transform, draco3d): same vertex order,
    // same triangles, values within the step (measured: bit-identical).
    assert_eq!(a.triangles, b.triangles);
    let worst = |x: &[Vec3], y: &[Vec3]| {
        x.iter()
            .zip(y)
            .map(|(p, q)| (*p - *q).abs().max_element())
            .fold(0.0f32, f32::max)
    };
    assert!(worst(&a.positions, &b.positions) <= step);
    assert!(worst(&a.normals, &b.normals) <= 1e-3);
    let uv_worst = a
        .uv0
        .iter()
        .zip(&b.uv0)
        .map(|(p, q)| (*p - *q).abs().max_element())
        .fold(0.0f32, f32::max);
    assert!(uv_worst <= 1e-3, "UVs differ by {uv_worst}");
}

/// The nearest of `candidates` to `vertex` under the per-attribute tolerances (position,
/// normal, UV), as (the lowest index at the least error, that error in tolerances).
fn nearest(vertex: &Vertex, candidates: &[Vertex], tolerance: &Vertex) -> (usize, f32) {
    let mut best = (usize::MAX, f32::INFINITY);
    for (i, c) in candidates.iter().enumerate() {
        let error = ((vertex.0 - c.0).length() / tolerance.0.x)
            .max((vertex.1 - c.1).length() / tolerance.1.x)
            .max((vertex.2 - c.2).length() / tolerance.2.x);
        if error < best.1 {
            best = (i, error);
        }
    }
    best
}

/// A world-space vertex: position, normal, TEXCOORD_0.
type Vertex = (Vec3, Vec3, glam::Vec2);

fn vertices(shape: &slfvk::scene::Shape) -> Vec<Vertex> {
    (0..shape.positions.len())
        .map(|i| (shape.positions[i], shape.normals[i], shape.uv0[i]))
        .collect()
}

/// Triangles over canonical vertex ids, each rotated to start at its least id (winding kept),
/// sorted: equal lists are the same surface with the same orientation.
fn canonical_triangles(triangles: &[[u32; 3]], ids: &[usize]) -> Vec<[usize; 3]> {
    let mut out: Vec<[usize; 3]> = triangles
        .iter()
        .map(|t| {
            let t = t.map(|i| ids[i as usize]);
            let first = (0..3).min_by_key(|&k| t[k]).unwrap_or(0);
            [t[first], t[(first + 1) % 3], t[(first + 2) % 3]]
        })
        .collect();
    out.sort_unstable();
    out
}

/// The Khronos Duck compressed by gltf-transform 4.5.1 (Google's draco3dgltf 1.5.7 encoder,
/// default quantisation: 14 position bits, 10 normal bits, 12 texture-coordinate bits) with the
/// sequential and the edgebreaker method, and (`quantized`) quantised first with
/// `KHR_mesh_quantization` (normalized shorts for positions, normals and UVs, which Draco keeps
/// as integers, at the same bit counts), decodes to the uncompressed Duck: every decoded vertex
/// lies within one quantisation step of an original vertex, and the triangles over those
/// vertices are the original triangles with their winding.
#[test]
fn draco_duck_matches_the_uncompressed_duck_within_the_quantisation_step() {
    let original = load(&models().join("Duck/Duck.glb")).unwrap();
    let original = &original.shapes[0];
    let reference = vertices(original);
    let (lo, hi) = bounds(&original.positions);
    let uv_extent = original.uv0.iter().fold(
        (glam::Vec2::INFINITY, glam::Vec2::NEG_INFINITY),
        |(a, b), &uv| (a.min(uv), b.max(uv)),
    );
    // One step of each attribute's grid, as a bound on the length of the error: positions over
    // the box's diagonal (it bounds any extent of the local, scaled and rotated box); normals:
    // half an octahedral step h = 2/(2^10 − 2) per axis moves (u, v, 1 − |u| − |v|) by at most
    // √1.5·h, and normalising a vector of length ≥ 1/√3 at most multiplies that by 2√3, so
    // 3√2·h; UVs over their box's diagonal.
    let octahedral_step = 2.0 / ((1 << 10) - 2) as f32;
    let tolerance: Vertex = (
        Vec3::splat((hi - lo).length() / ((1 << 14) - 1) as f32),
        Vec3::splat(3.0 * std::f32::consts::SQRT_2 * octahedral_step),
        glam::Vec2::splat((uv_extent.1 - uv_extent.0).length() / ((1 << 12) - 1) as f32),
    );
    let reference_ids: Vec<usize> = reference
        .iter()
        .map(|v| nearest(v, &reference, &tolerance).0)
        .collect();
    let expected = canonical_triangles(&original.triangles, &reference_ids);
    for variant in ["sequential", "edgebreaker", "quantized"] {
        let scene = load(&models().join(format!("Duck-Draco/Duck-{variant}.glb"))).unwrap();
        assert_eq!(scene.shapes.len(), 1, "{variant}");
        let shape = &scene.shapes[0];
        assert_eq!(shape.triangles.len(), 4212, "{variant}");
        let mut worst = 0.0f32;
        let ids: Vec<usize> = vertices(shape)
            .iter()
            .map(|v| {
                let (id, error) = nearest(v, &reference, &tolerance);
                worst = worst.max(error);
                id
            })
            .collect();
        assert!(
            worst <= 1.0,
            "{variant}: a vertex is {worst} steps from any original one"
        );
        assert!(
            canonical_triangles(&shape.triangles, &ids) == expected,
            "{variant}: the triangles differ from the original's"
        );
    }
}

/// Every truncation of the Draco stream (each of the first 64 lengths, then every 61st) is
/// refused with an error naming the file, the shape and the extension.
#[test]
fn truncated_streams_are_refused_by_name() {
    let dir = TempDir::new("draco");
    let (mut json, bin) = suzanne_glb();
    let (offset, length) = draco_view(&json);
    let view = json["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]
        ["bufferView"]
        .as_u64()
        .unwrap() as usize;
    let lengths: Vec<usize> = (0..64).chain((64..length).step_by(61)).collect();
    for &cut in &lengths {
        json["bufferViews"][view]["byteLength"] = cut.into();
        let name = format!("suzanne-cut-{cut}.glb");
        let error = match load_glb(&dir, &join_glb(&json, &bin), &name) {
            Ok(scene) => panic!(
                "{name}: a stream cut to {cut} of {length} bytes (at {offset}) loaded {} shapes",
                scene.shapes.len()
            ),
            Err(e) => format!("{e:#}"),
        };
        for part in [name.as_str(), SHAPE, "KHR_draco_mesh_compression"] {
            assert!(error.contains(part), "{name}: {error}");
        }
    }
}

/// Random byte corruption of the stream never panics; what loads has indices in range and
/// finite positions, and what is refused names the file and the shape.
#[test]
fn corrupted_streams_never_panic() {
    let dir = TempDir::new("draco");
    let (json, bin) = suzanne_glb();
    let (offset, length) = draco_view(&json);
    let mut rng = Rng(0xd7ac0);
    let (mut loaded, mut refused) = (0, 0);
    for trial in 0..300 {
        let mut bytes = bin.clone();
        for _ in 0..1 + trial % 4 {
            let at = offset + rng.below(length);
            bytes[at] ^= 1 + rng.below(255) as u8;
        }
        let name = format!("suzanne-corrupt-{trial}.glb");
        match load_glb(&dir, &join_glb(&json, &bytes), &name) {
            Ok(scene) => {
                loaded += 1;
                for shape in &scene.shapes {
                    let n = shape.positions.len() as u32;
                    assert!(shape.triangles.iter().flatten().all(|&i| i < n), "{name}");
                    assert!(shape.positions.iter().all(|p| p.is_finite()), "{name}");
                }
            }
            Err(e) => {
                refused += 1;
                let error = format!("{e:#}");
                assert!(error.contains(&name) && error.contains(SHAPE), "{error}");
            }
        }
    }
    eprintln!("corrupted Draco streams: {loaded} loaded, {refused} refused");
    assert!(
        refused > 0,
        "no corruption was detected: the test does not reach the decoder"
    );
}

/// The extension object itself: a missing or out-of-range buffer view, or an attribute id the
/// stream does not have, is an error naming what is wrong.
#[test]
fn bad_extension_objects_are_refused() {
    let dir = TempDir::new("draco");
    let (json, bin) = suzanne_glb();
    let cases: [(&str, Value, &str); 4] = [
        ("bufferView", Value::from(99), "buffer view 99"),
        ("bufferView", Value::from("zero"), "no bufferView"),
        (
            "attributes",
            serde_json::json!({"POSITION": 0, "NORMAL": 7, "TEXCOORD_0": 2}),
            "NORMAL is Draco attribute 7",
        ),
        (
            "attributes",
            serde_json::json!({"POSITION": 2, "NORMAL": 1, "TEXCOORD_0": 0}),
            "POSITION has 2 components",
        ),
    ];
    for (key, value, expected) in cases {
        let mut json = json.clone();
        json["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"][key] =
            value.clone();
        let name = format!("suzanne-{key}.glb");
        let error = format!(
            "{:#}",
            load_glb(&dir, &join_glb(&json, &bin), &name)
                .err()
                .unwrap_or_else(|| panic!("{name}: {key} = {value} loaded"))
        );
        assert!(
            error.contains(expected) && error.contains(&name) && error.contains(SHAPE),
            "{name}: {error}"
        );
    }
}
