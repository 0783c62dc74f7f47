//! The built-in scene: the seed's test scene (§3, Table 3.1) rebuilt in code, so every command
//! has a scene without a file and tests have a deterministic one.
//!
//! A diffuse Cornell box 2 m wide, deep and high (x, z ∈ [−1, 1], y ∈ [0, 2], open towards +z),
//! with a white floor, ceiling and back wall, a red left wall and a green right wall. The left
//! wall is a single quad (4 vertices) carrying a fine sRGB checker (256², 4-texel cells), the
//! case the seed shows per-vertex methods fail on. Inside: a diffuse torus on the floor, a
//! blue glossy dielectric sphere (roughness 0.2) and a pink glossy metal sphere (roughness
//! 0.35) whose mesh is bulged and non-uniformly scaled. An emissive quad (17 W/(m²·sr)) just
//! below the ceiling lights it; a camera at z = 3.9 looks into the box (40° vertical field). Closed shapes rest
//! 1–5 mm above the floor so no surfaces touch.
//!
//! Units are metres. Every shape has `TEXCOORD_0` in [0, 1]² with one non-overlapping chart
//! (quads map to the full square, sphere and torus use their (u, v) parameterisation with a
//! duplicated seam). Shapes are named like imported ones (`node/mesh#primitive`), so an
//! export → load round trip keeps the names. SLF settings are left to the planner.

use std::collections::HashMap;
use std::f32::consts::{PI, TAU};

use glam::{Affine2, Mat4, Vec2, Vec3, Vec4};

use super::import::area_weighted_normals;
use super::texture::srgb_to_linear;
use super::{Camera, Material, Scene, Shape, Texture, TextureRef, Wrap};

/// Checker texture size (texels per side) and cell size (texels).
const CHECKER_SIZE: u32 = 256;
const CHECKER_CELL: u32 = 4;
/// Emitted radiance of the area light [W/(m²·sr)].
const LIGHT_RADIANCE: f32 = 17.0;

/// The built-in Cornell-box scene (see the module docs); identical on every call.
pub fn builtin_scene() -> Scene {
    Scene {
        name: "built-in".into(),
        shapes: shapes(),
        materials: materials(),
        textures: vec![checker_texture()],
        lights: Vec::new(),
        cameras: vec![camera()],
        environment: None,
    }
}

/// The materials, indexed by [`shapes`]: white, red (the checker), green, light, torus, blue,
/// pink.
fn materials() -> Vec<Material> {
    vec![
        diffuse("white", Vec3::splat(0.73)),
        Material {
            base_color_texture: Some(TextureRef {
                texture: 0,
                texcoord: 0,
                transform: Affine2::IDENTITY,
            }),
            ..diffuse("red", Vec3::new(0.63, 0.065, 0.05))
        },
        diffuse("green", Vec3::new(0.14, 0.45, 0.091)),
        Material {
            base_color: Vec4::new(0.0, 0.0, 0.0, 1.0),
            emissive: Vec3::splat(LIGHT_RADIANCE),
            ..diffuse("light", Vec3::ZERO)
        },
        diffuse("torus", Vec3::new(0.75, 0.7, 0.3)),
        Material {
            roughness: 0.2,
            specular: 1.0,
            ..diffuse("blue", Vec3::new(0.1, 0.2, 0.8))
        },
        Material {
            metallic: 1.0,
            roughness: 0.35,
            specular: 1.0,
            ..diffuse("pink", Vec3::new(0.95, 0.45, 0.65))
        },
    ]
}

/// The box's five walls, the light quad, the torus and the two spheres.
fn shapes() -> Vec<Shape> {
    vec![
        quad(
            "floor",
            0,
            Vec3::new(-1.0, 0.0, 1.0),
            Vec3::X * 2.0,
            Vec3::NEG_Z * 2.0,
        ),
        quad(
            "ceiling",
            0,
            Vec3::new(-1.0, 2.0, -1.0),
            Vec3::X * 2.0,
            Vec3::Z * 2.0,
        ),
        quad(
            "back_wall",
            0,
            Vec3::new(-1.0, 0.0, -1.0),
            Vec3::X * 2.0,
            Vec3::Y * 2.0,
        ),
        quad(
            "left_wall",
            1,
            Vec3::new(-1.0, 0.0, 1.0),
            Vec3::NEG_Z * 2.0,
            Vec3::Y * 2.0,
        ),
        quad(
            "right_wall",
            2,
            Vec3::new(1.0, 0.0, -1.0),
            Vec3::Z * 2.0,
            Vec3::Y * 2.0,
        ),
        quad(
            "light",
            3,
            Vec3::new(-0.25, 1.98, -0.25),
            Vec3::X * 0.5,
            Vec3::Z * 0.5,
        ),
        torus("torus", 4, Vec3::new(0.45, 0.101, 0.4), 0.28, 0.1),
        sphere("blue_sphere", 5, Vec3::new(-0.45, 0.352, -0.3), 0.35, false),
        sphere("pink_sphere", 6, Vec3::new(0.35, 0.38, -0.45), 0.3, true),
    ]
}

/// The camera at z = 3.9 looking into the box, 40° vertical field of view.
fn camera() -> Camera {
    Camera {
        name: "camera".into(),
        world_from_camera: Mat4::from_translation(Vec3::new(0.0, 1.0, 3.9)),
        yfov: 40f32.to_radians(),
        aspect: Some(1.0),
        znear: 0.05,
        zfar: None,
    }
}

/// An opaque, single-sided Lambertian material (specular 0 through `KHR_materials_specular`:
/// no dielectric Fresnel lobe, so the planner bakes it view-independent exactly).
fn diffuse(name: &str, color: Vec3) -> Material {
    Material {
        name: name.into(),
        base_color: color.extend(1.0),
        metallic: 0.0,
        roughness: 1.0,
        specular: 0.0,
        ..Material::default()
    }
}

/// A shape named like an imported single-primitive mesh on its own node.
fn shape(
    name: &str,
    material: usize,
    positions: Vec<Vec3>,
    uv0: Vec<Vec2>,
    triangles: Vec<[u32; 3]>,
) -> Shape {
    Shape {
        name: format!("{name}/{name}#0"),
        material,
        normals: smooth_normals(&positions, &triangles),
        positions,
        uv0,
        triangles,
        ..Shape::default()
    }
}

/// A parallelogram `corner + s·edge_u + t·edge_v`, (s, t) ∈ [0,1]² = its UVs, facing
/// `edge_u × edge_v` (counter-clockwise seen from the front).
fn quad(name: &str, material: usize, corner: Vec3, edge_u: Vec3, edge_v: Vec3) -> Shape {
    let uv0 = vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y];
    let positions = uv0
        .iter()
        .map(|uv| corner + edge_u * uv.x + edge_v * uv.y)
        .collect();
    shape(name, material, positions, uv0, vec![[0, 1, 2], [0, 2, 3]])
}

/// A (u, v) grid of `(columns + 1) × (rows + 1)` vertices with UVs `(j/columns, i/rows)`,
/// positions from `surface(u, v)`, outward-facing for a surface whose `∂/∂v × ∂/∂u` points out.
fn grid(
    columns: u32,
    rows: u32,
    surface: impl Fn(f32, f32) -> Vec3,
) -> (Vec<Vec3>, Vec<Vec2>, Vec<[u32; 3]>) {
    let mut positions = Vec::new();
    let mut uvs = Vec::new();
    for i in 0..=rows {
        for j in 0..=columns {
            let uv = Vec2::new(j as f32 / columns as f32, i as f32 / rows as f32);
            positions.push(surface(uv.x, uv.y));
            uvs.push(uv);
        }
    }
    let vertex = |i: u32, j: u32| i * (columns + 1) + j;
    let mut triangles = Vec::new();
    for i in 0..rows {
        for j in 0..columns {
            let (a, b) = (vertex(i, j), vertex(i, j + 1));
            let (c, d) = (vertex(i + 1, j + 1), vertex(i + 1, j));
            for t in [[a, c, b], [a, d, c]] {
                let [p, q, r] = t.map(|v| positions[v as usize]);
                if (q - p).cross(r - p).length_squared() > 0.0 {
                    triangles.push(t);
                }
            }
        }
    }
    (positions, uvs, triangles)
}

/// A UV sphere (64 × 32 segments, 3968 triangles). `distorted` bulges it with a low-order
/// wave and scales it non-uniformly (1.1, 1.25, 0.85), the seed's "distorted" pink sphere.
fn sphere(name: &str, material: usize, centre: Vec3, radius: f32, distorted: bool) -> Shape {
    let (positions, uvs, triangles) = grid(64, 32, |u, v| {
        let (azimuth, polar) = (u * TAU, v * PI);
        let direction = Vec3::new(
            polar.sin() * azimuth.cos(),
            polar.cos(),
            -polar.sin() * azimuth.sin(),
        );
        if distorted {
            let bulge = 1.0 + 0.1 * polar.sin().powi(2) * (3.0 * azimuth).cos();
            centre + direction * radius * bulge * Vec3::new(1.1, 1.25, 0.85)
        } else {
            centre + direction * radius
        }
    });
    shape(name, material, positions, uvs, triangles)
}

/// A torus lying on the floor (axis +Y), 48 × 24 segments (2304 triangles).
fn torus(name: &str, material: usize, centre: Vec3, major: f32, minor: f32) -> Shape {
    let (positions, uvs, triangles) = grid(48, 24, |u, v| {
        let (around, tube) = (u * TAU, v * TAU);
        let ring = major + minor * tube.cos();
        centre
            + Vec3::new(
                ring * around.cos(),
                -minor * tube.sin(),
                -ring * around.sin(),
            )
    });
    shape(name, material, positions, uvs, triangles)
}

/// Area-weighted normals averaged over vertices at the same position, so duplicated seam and
/// pole vertices shade alike.
fn smooth_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let per_vertex = area_weighted_normals(positions, triangles);
    let mut sums: HashMap<[u32; 3], Vec3> = HashMap::new();
    let key = |p: Vec3| p.to_array().map(f32::to_bits);
    let mut weights = vec![Vec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let face = (b - a).cross(c - a);
        for &i in t {
            weights[i as usize] += face;
        }
    }
    for (p, w) in positions.iter().zip(&weights) {
        *sums.entry(key(*p)).or_default() += *w;
    }
    positions
        .iter()
        .zip(per_vertex)
        .map(|(p, fallback)| sums[&key(*p)].try_normalize().unwrap_or(fallback))
        .collect()
}

/// The left wall's fine checker: sRGB 8-bit levels 235 and 60, decoded to linear.
fn checker_texture() -> Texture {
    let [light, dark] = [235.0f32, 60.0].map(|level| srgb_to_linear(level / 255.0));
    let texels = (0..CHECKER_SIZE * CHECKER_SIZE)
        .map(|i| {
            let (x, y) = (
                i % CHECKER_SIZE / CHECKER_CELL,
                i / CHECKER_SIZE / CHECKER_CELL,
            );
            let level = if (x + y) % 2 == 0 { light } else { dark };
            Vec3::splat(level).extend(1.0)
        })
        .collect();
    Texture {
        name: "checker".into(),
        width: CHECKER_SIZE,
        height: CHECKER_SIZE,
        texels,
        wrap: [Wrap::Repeat; 2],
        linear: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_surfaces_face_outwards() {
        let scene = builtin_scene();
        for name in ["blue_sphere", "pink_sphere", "torus"] {
            let shape = scene
                .shapes
                .iter()
                .find(|s| s.name.starts_with(name))
                .unwrap();
            let centre = shape.positions.iter().sum::<Vec3>() / shape.positions.len() as f32;
            // Signed volume > 0 ⇔ counter-clockwise faces seen from outside.
            let volume: f32 = (0..shape.triangles.len())
                .map(|i| {
                    let [a, b, c] = shape.triangle(i).map(|p| p - centre);
                    a.dot(b.cross(c))
                })
                .sum();
            assert!(volume > 0.0, "{name} faces inwards");
        }
    }
}
