//! Shapes with known geometry that several test targets build scenes from.

use glam::{Vec2, Vec3, Vec4};
use slfvk::scene::{Environment, Material, Scene, Shape};
use std::f32::consts::PI;

/// A UV sphere of `radius` about `centre`, facing outwards, `seg × rings` quads.
pub fn sphere(centre: Vec3, radius: f32, seg: u32, rings: u32, material: usize) -> Shape {
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut uv0 = Vec::new();
    for r in 0..=rings {
        let phi = PI * r as f32 / rings as f32;
        for s in 0..=seg {
            let theta = 2.0 * PI * s as f32 / seg as f32;
            let d = Vec3::new(phi.sin() * theta.cos(), phi.cos(), phi.sin() * theta.sin());
            positions.push(centre + d * radius);
            normals.push(d);
            uv0.push(Vec2::new(s as f32 / seg as f32, r as f32 / rings as f32));
        }
    }
    let mut triangles = Vec::new();
    let row = seg + 1;
    for r in 0..rings {
        for s in 0..seg {
            let (a, b, c, d) = (
                r * row + s,
                r * row + s + 1,
                (r + 1) * row + s,
                (r + 1) * row + s + 1,
            );
            // Counter-clockwise seen from outside; no zero-area triangles at the poles.
            if r > 0 {
                triangles.push([a, b, c]);
            }
            if r + 1 < rings {
                triangles.push([b, d, c]);
            }
        }
    }
    Shape {
        name: format!("sphere{material}"),
        material,
        positions,
        normals,
        uv0,
        triangles,
        ..Default::default()
    }
}

/// The [`sphere`] of `radius` about the origin turned inside out: normals inwards, every
/// triangle wound counter-clockwise seen from inside; named `sphere`, material 0.
pub fn inward_sphere(radius: f32, seg: u32, rings: u32) -> Shape {
    let mut shape = sphere(Vec3::ZERO, radius, seg, rings, 0);
    shape.name = "sphere".into();
    for n in &mut shape.normals {
        *n = -*n;
    }
    for t in &mut shape.triangles {
        t.swap(1, 2);
    }
    shape
}

/// A Lambertian material (glTF with specular 0) of grey `albedo`, emitting `emissive`.
pub fn lambert(albedo: f32, emissive: f32) -> Material {
    Material {
        name: "lambert".into(),
        base_color: Vec4::new(albedo, albedo, albedo, 1.0),
        metallic: 0.0,
        roughness: 1.0,
        specular: 0.0,
        emissive: Vec3::splat(emissive),
        ..Default::default()
    }
}

/// A Lambertian sphere of `albedo` (radius 1 at the origin) alone in the white environment
/// (radiance 1): its outgoing radiance is exactly `albedo` in every direction.
pub fn lambertian_sphere_in_white(albedo: f32) -> Scene {
    Scene {
        name: "lambertian sphere in the white environment".into(),
        shapes: vec![sphere(Vec3::ZERO, 1.0, 96, 48, 0)],
        materials: vec![lambert(albedo, 0.0)],
        environment: Some(Environment::WHITE),
        ..Default::default()
    }
}

/// A quad with corners `origin`, `origin + a`, `origin + a + b`, `origin + b`, facing a × b.
pub fn quad(name: &str, material: usize, origin: Vec3, a: Vec3, b: Vec3) -> Shape {
    let n = a.cross(b).normalize();
    Shape {
        name: name.into(),
        material,
        positions: vec![origin, origin + a, origin + a + b, origin + b],
        normals: vec![n; 4],
        uv0: vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
        ..Default::default()
    }
}

/// The small bake scene's shapes: a 2 m floor (material 0), a 0.6 m tile just above it
/// (material 1) and a square panel of side `panel` 1.5 m up facing down (material 2).
pub fn floor_tile_panel(panel: f32) -> Vec<Shape> {
    vec![
        quad(
            "floor",
            0,
            Vec3::new(-1.0, 0.0, 1.0),
            Vec3::X * 2.0,
            Vec3::NEG_Z * 2.0,
        ),
        quad(
            "tile",
            1,
            Vec3::new(-0.3, 0.01, 0.3),
            Vec3::X * 0.6,
            Vec3::NEG_Z * 0.6,
        ),
        quad(
            "panel",
            2,
            Vec3::new(-0.5 * panel, 1.5, -0.5 * panel),
            Vec3::X * panel,
            Vec3::Z * panel,
        ),
    ]
}
