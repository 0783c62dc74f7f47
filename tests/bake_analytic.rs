//! The path tracer against scenes with known radiance (pbrt-v4 `integrators_test.cpp` style):
//! a furnace (closed emissive Lambertian sphere: L = Le / (1 − a)) and a point light at the
//! centre of a Lambertian sphere (L = a·I / (π R² (1 − a))). Seeded, deterministic.

use glam::{Vec2, Vec3, Vec4};
use slfvk::math::hash_words;
use slfvk::scene::{Light, LightKind, Material, Scene, Shape};
use slfvk::trace::integrator::{Integrator, PathParams};
use slfvk::trace::sampler::Sampler;
use slfvk::trace::tracer::Tracer;

/// A UV sphere of `radius` with `seg × rings` quads, wound and normalled to face inwards.
fn inward_sphere(radius: f32, seg: u32, rings: u32) -> Shape {
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut uv0 = Vec::new();
    for r in 0..=rings {
        let phi = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..=seg {
            let theta = 2.0 * std::f32::consts::PI * s as f32 / seg as f32;
            let d = Vec3::new(phi.sin() * theta.cos(), phi.cos(), phi.sin() * theta.sin());
            positions.push(d * radius);
            normals.push(-d);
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
            // Counter-clockwise seen from inside; no zero-area triangles at the poles.
            if r > 0 {
                triangles.push([a, c, b]);
            }
            if r + 1 < rings {
                triangles.push([b, c, d]);
            }
        }
    }
    Shape {
        name: "sphere".into(),
        positions,
        normals,
        uv0,
        triangles,
        ..Default::default()
    }
}

fn lambert(albedo: f32, emissive: f32) -> Material {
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

/// Mean radiance leaving 32 points of shape 0 along their normals, `samples` each. (The
/// furnace's per-path variance is a/(1−a)² in units of Le², so 1% at a = 0.8 needs ~65k paths.)
fn mean_radiance(scene: &Scene, samples: u32, params: PathParams) -> f32 {
    let integrator = Integrator::new(Tracer::new(scene), params);
    let shape = &scene.shapes[0];
    let mut total = 0.0f64;
    let points = 32;
    for p in 0..points {
        let triangle = (p * 7919) % shape.triangles.len() as u32;
        let hit = integrator.tracer.surface(0, triangle, Vec2::new(0.3, 0.3));
        let mut sampler = Sampler::new(hash_words(&[1, u64::from(p)]));
        for i in 0..samples {
            sampler.start(i);
            let l = integrator.radiance_from(&hit, hit.shading_normal, &mut sampler);
            total += f64::from(l.x);
        }
    }
    (total / f64::from(points * samples)) as f32
}

#[test]
fn furnace_closed_emissive_lambertian_sphere_gives_le_over_one_minus_albedo() {
    for (albedo, le) in [(0.0, 1.0), (0.5, 2.0), (0.8, 1.0)] {
        // Fine enough that shading and geometric normals differ by < 3°: a path whose sampled
        // direction falls between them ends, which a coarse mesh turns into visible energy loss.
        let mut sphere = inward_sphere(1.0, 64, 32);
        sphere.material = 0;
        let scene = Scene {
            name: "furnace".into(),
            shapes: vec![sphere],
            materials: vec![lambert(albedo, le)],
            ..Default::default()
        };
        let params = PathParams {
            max_bounces: 128,
            roulette_after: 3,
        };
        let got = mean_radiance(&scene, 2048, params);
        let want = le / (1.0 - albedo);
        assert!(
            (got - want).abs() <= 0.01 * want,
            "albedo {albedo}: L = {got}, expected {want}"
        );
    }
}

#[test]
fn point_light_at_the_centre_of_a_lambertian_sphere_matches_the_analytic_radiance() {
    let (radius, intensity) = (2.0f32, 10.0f32);
    for albedo in [0.3f32, 0.7] {
        let scene = Scene {
            name: "point light in sphere".into(),
            shapes: vec![inward_sphere(radius, 96, 48)],
            materials: vec![lambert(albedo, 0.0)],
            lights: vec![Light {
                name: "centre".into(),
                kind: LightKind::Point,
                position: Vec3::ZERO,
                direction: Vec3::NEG_Z,
                intensity: Vec3::splat(intensity),
                range: None,
            }],
            ..Default::default()
        };
        let params = PathParams {
            max_bounces: 128,
            roulette_after: 3,
        };
        let got = mean_radiance(&scene, 1024, params);
        let want = albedo * intensity / (std::f32::consts::PI * radius * radius * (1.0 - albedo));
        assert!(
            (got - want).abs() <= 0.02 * want,
            "albedo {albedo}: L = {got}, expected {want}"
        );
    }
}
