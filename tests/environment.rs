//! The environment against analytic answers (DESIGN §4, §5):
//! - a Lambertian sphere of albedo a alone in the white environment (radiance 1) has outgoing
//!   radiance exactly a in every direction (convex: nothing but the environment is seen);
//! - a white furnace: albedo-1 shapes that see each other, in the white environment, have
//!   radiance 1 everywhere, however many bounces a path takes;
//! - in a map environment the same sphere has L = a/π ∫ Le(ω) max(0, n·ω) dω, the integral
//!   computed here by quadrature over the map's texels (an oracle independent of the tracer's
//!   importance sampling and MIS);
//! - `.exr` and `.hdr` maps are read as written, with `--env-scale` applied.

mod common;

use common::shapes::sphere;
use glam::{Vec2, Vec3, Vec4};
use slfvk::math::{hash_words, latlong_direction};
use slfvk::scene::{Environment, EnvironmentMap, Material, Scene, Shape};
use slfvk::trace::integrator::{Integrator, PathParams};
use slfvk::trace::sampler::Sampler;
use slfvk::trace::tracer::{SurfaceHit, Tracer};
use std::f32::consts::PI;

fn lambert(albedo: f32) -> Material {
    Material {
        base_color: Vec4::new(albedo, albedo, albedo, 1.0),
        metallic: 0.0,
        roughness: 1.0,
        specular: 0.0,
        double_sided: true,
        ..Default::default()
    }
}

fn scene(shapes: Vec<Shape>, materials: Vec<Material>, env: Environment) -> Scene {
    Scene {
        name: "environment test".into(),
        shapes,
        materials,
        environment: Some(env),
        ..Default::default()
    }
}

/// Mean radiance leaving `hit` towards `wo` over `samples` paths.
fn radiance(
    integrator: &Integrator<'_>,
    hit: &SurfaceHit,
    wo: Vec3,
    samples: u32,
    seed: u64,
) -> Vec3 {
    let mut sampler = Sampler::new(seed);
    let mut sum = Vec3::ZERO;
    for i in 0..samples {
        sampler.start(i);
        sum += integrator.radiance_from(hit, wo, &mut sampler);
    }
    sum / samples as f32
}

/// Points on shape `shape` (one per picked triangle) and an outgoing direction at each, in
/// the hemisphere of its normal and varied from point to point.
fn probes(integrator: &Integrator<'_>, shape: u32, count: u32) -> Vec<(SurfaceHit, Vec3)> {
    let triangles = integrator.tracer.scene.shapes[shape as usize]
        .triangles
        .len() as u32;
    (0..count)
        .map(|p| {
            let hit =
                integrator
                    .tracer
                    .surface(shape, (p * 7919 + 13) % triangles, Vec2::new(0.3, 0.3));
            let n = hit.geometric_normal;
            let t = n.any_orthonormal_vector();
            let tilt = 1.2 * p as f32 / count as f32;
            let wo = (n * tilt.cos() + t * tilt.sin()).normalize();
            (hit, wo)
        })
        .collect()
}

#[test]
fn a_lambertian_sphere_in_the_white_environment_has_radiance_equal_to_its_albedo() {
    let albedo = 0.6;
    let s = scene(
        vec![sphere(Vec3::ZERO, 1.0, 128, 64, 0)],
        vec![lambert(albedo)],
        Environment::WHITE,
    );
    let integrator = Integrator::new(Tracer::new(&s), PathParams::default());
    for (p, (hit, wo)) in probes(&integrator, 0, 8).into_iter().enumerate() {
        let l = radiance(&integrator, &hit, wo, 8192, hash_words(&[7, p as u64]));
        eprintln!("white environment, albedo {albedo}: probe {p} L = {l}");
        for c in l.to_array() {
            assert!(
                (c - albedo).abs() < 0.01 * albedo,
                "probe {p}: L = {l} for albedo {albedo}"
            );
        }
    }
}

#[test]
fn a_white_furnace_of_shapes_that_see_each_other_has_radiance_one_everywhere() {
    // Two touching-close albedo-1 spheres: light bounces between them, nothing is absorbed.
    let s = scene(
        vec![
            sphere(Vec3::ZERO, 1.0, 64, 32, 0),
            sphere(Vec3::new(2.1, 0.0, 0.0), 1.0, 64, 32, 0),
        ],
        vec![lambert(1.0)],
        Environment::WHITE,
    );
    let params = PathParams {
        max_bounces: 256,
        roulette_after: 3,
    };
    let integrator = Integrator::new(Tracer::new(&s), params);
    // The side of sphere 0 that faces sphere 1 sees it over much of its hemisphere.
    let facing = integrator
        .tracer
        .intersect(
            &slfvk::scene::bvh::Ray {
                origin: Vec3::new(1.05, 0.05, 0.02),
                dir: Vec3::NEG_X,
            },
            f32::INFINITY,
        )
        .expect("sphere 0 faces the gap");
    let mut points = probes(&integrator, 1, 4);
    points.push((facing, Vec3::X));
    for (p, (hit, wo)) in points.into_iter().enumerate() {
        let l = radiance(&integrator, &hit, wo, 4096, hash_words(&[9, p as u64]));
        eprintln!("white furnace: probe {p} L = {l}");
        for c in l.to_array() {
            assert!((c - 1.0).abs() < 0.02, "probe {p}: L = {l}, not 1");
        }
    }
}

/// A sky: a broad bright patch above +X, a blue gradient, a dark ground.
fn sky_map(width: u32, height: u32) -> EnvironmentMap {
    let texels = (0..width * height)
        .map(|i| {
            let (x, y) = (i % width, i / width);
            let d = latlong_direction(
                2.0 * (x as f32 + 0.5) / width as f32,
                (y as f32 + 0.5) / height as f32,
            );
            let sun = Vec3::new(0.6, 0.5, 0.2).normalize();
            let patch = if d.dot(sun) > 0.9 { 8.0 } else { 0.0 };
            if d.y > 0.0 {
                Vec3::new(0.3, 0.5, 1.0) * (0.5 + d.y) + Vec3::splat(patch)
            } else {
                Vec3::new(0.1, 0.08, 0.05)
            }
        })
        .collect();
    EnvironmentMap::new("sky".into(), width, height, texels, 1.0).unwrap()
}

/// ∫ Le(ω) max(0, n·ω) dω by quadrature: `sub × sub` points per texel, each of solid angle
/// sin θ dθ dφ.
fn irradiance(map: &EnvironmentMap, n: Vec3, sub: u32) -> Vec3 {
    let (w, h) = (map.width, map.height);
    let mut sum = Vec3::ZERO;
    let d_theta = PI / (h * sub) as f32;
    let d_phi = 2.0 * PI / (w * sub) as f32;
    for y in 0..h * sub {
        for x in 0..w * sub {
            let (u, v) = (
                (x as f32 + 0.5) / (w * sub) as f32,
                (y as f32 + 0.5) / (h * sub) as f32,
            );
            let d = latlong_direction(2.0 * u, v);
            let texel = map.texels[((y / sub) * w + x / sub) as usize];
            sum += texel * n.dot(d).max(0.0) * (PI * v).sin() * d_theta * d_phi;
        }
    }
    sum
}

#[test]
fn a_lambertian_sphere_in_a_map_has_the_quadrature_radiance() {
    let albedo = 0.5;
    let map = sky_map(64, 32);
    let s = scene(
        vec![sphere(Vec3::ZERO, 1.0, 128, 64, 0)],
        vec![lambert(albedo)],
        Environment::Map(map.clone()),
    );
    let integrator = Integrator::new(Tracer::new(&s), PathParams::default());
    for (p, (hit, wo)) in probes(&integrator, 0, 6).into_iter().enumerate() {
        let expected = irradiance(&map, hit.shading_normal, 4) * (albedo / PI);
        let l = radiance(&integrator, &hit, wo, 8192, hash_words(&[11, p as u64]));
        let error = (l - expected).abs().max_element() / expected.max_element();
        eprintln!("map: probe {p} L = {l}, quadrature {expected} (error {error:.4})");
        assert!(error < 0.02, "probe {p}: L = {l}, quadrature {expected}");
    }
}

#[test]
fn exr_and_hdr_maps_are_read_as_written_and_scaled() {
    let dir = std::env::temp_dir().join(format!("slfvk-env-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (w, h) = (8usize, 4usize);
    let value = |x: usize, y: usize| Vec3::new(x as f32 * 0.5, y as f32 + 0.25, 2.0);
    let exr_path = dir.join("map.exr");
    exr::prelude::write_rgb_file(&exr_path, w, h, |x, y| {
        let v = value(x, y);
        (v.x, v.y, v.z)
    })
    .unwrap();
    let hdr_path = dir.join("map.hdr");
    let pixels: Vec<image::Rgb<f32>> = (0..w * h)
        .map(|i| image::Rgb(value(i % w, i / w).to_array()))
        .collect();
    let file = std::io::BufWriter::new(std::fs::File::create(&hdr_path).unwrap());
    image::codecs::hdr::HdrEncoder::new(file)
        .encode(&pixels, w, h)
        .unwrap();
    for (path, tolerance) in [(&exr_path, 0.0), (&hdr_path, 0.01)] {
        let Environment::Map(map) = Environment::load_map(path, 3.0).unwrap() else {
            panic!("{} is not a map", path.display());
        };
        assert_eq!((map.width, map.height), (w as u32, h as u32));
        for y in 0..h {
            for x in 0..w {
                let got = map.texels[y * w + x];
                let want = value(x, y) * 3.0;
                let error = (got - want).abs().max_element();
                assert!(
                    error <= tolerance * want.max_element(),
                    "{} texel ({x}, {y}): {got} vs {want}",
                    path.display()
                );
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
