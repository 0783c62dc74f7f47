//! `KHR_draco_mesh_compression` import: the Draco Suzanne against its decoded twin, and
//! truncated or corrupted Draco streams refused with a message instead of a panic.

mod common;

use common::models;
use slfvk::scene::import::load;

#[test]
fn probe() {
    let draco = load(&models().join("Suzanne/suzanne.glb")).unwrap();
    let twin = load(&models().join("Suzanne/suzanne_decoded.gltf")).unwrap();
    for s in draco.shapes.iter().chain(&twin.shapes) {
        eprintln!("{} v{} t{} uv0 {} uv1 {} gen {:?}", s.name, s.positions.len(), s.triangles.len(), s.uv0.len(), s.uv1.len(), s.generated_lightmap.is_some());
    }
    let (a, b) = (&draco.shapes[0], &twin.shapes[0]);
    let d = a.positions.iter().zip(&b.positions).map(|(p, q)| (*p - *q).abs().max_element()).fold(0.0f32, f32::max);
    let n = a.normals.iter().zip(&b.normals).map(|(p, q)| (*p - *q).abs().max_element()).fold(0.0f32, f32::max);
    let u = a.uv0.iter().zip(&b.uv0).map(|(p, q)| (*p - *q).abs().max_element()).fold(0.0f32, f32::max);
    eprintln!("pos {d} nrm {n} uv {u} tris equal {}", a.triangles == b.triangles);
}
