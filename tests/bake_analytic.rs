//! The path tracer against scenes with known radiance (pbrt-v4 `integrators_test.cpp` style):
//! a furnace (closed emissive Lambertian sphere: L = Le / (1 − a)) and a point light at the
//! centre of a Lambertian sphere (L = a·I / (π R² (1 − a))); the furnace again through the
//! bake plan's own integrator (its strategies, Russian roulette, the safety cap), and a
//! Lambert-only scene whose cheaper integrator gives the full one's answer. Seeded,
//! deterministic.

mod common;

use common::shapes::{inward_sphere, lambert};
use glam::{Vec2, Vec3};
use slfvk::bake::plan::{plan, Quality};
use slfvk::math::hash_words;
use slfvk::scene::{Light, LightKind, Scene, Shape};
use slfvk::slf::settings::SettingsOverrides;
use slfvk::trace::integrator::{Integrator, PathParams, Strategies};
use slfvk::trace::sampler::Sampler;
use slfvk::trace::tracer::Tracer;

/// Mean radiance leaving 32 points of shape 0 along their normals, `samples` each. (The
/// furnace's per-path variance is a/(1−a)² in units of Le², so 1% at a = 0.8 needs ~65k paths.)
fn mean_radiance(scene: &Scene, samples: u32, params: PathParams) -> f32 {
    let integrator = Integrator::new(Tracer::new(scene), params);
    estimates(&integrator, samples).0 as f32
}

/// The red radiance of each of `samples` paths from each of 32 points of shape 0 along their
/// normals, in order, with their mean and its standard error (treating the paths as
/// independent, which overstates the error of the stratified samples).
fn estimates(integrator: &Integrator<'_>, samples: u32) -> (f64, f64, Vec<f32>) {
    let shape = &integrator.tracer.scene.shapes[0];
    let mut values = Vec::new();
    let points = 32;
    for p in 0..points {
        let triangle = (p * 7919) % shape.triangles.len() as u32;
        let hit = integrator.tracer.surface(0, triangle, Vec2::new(0.3, 0.3));
        let mut sampler = Sampler::new(hash_words(&[1, u64::from(p)]));
        for i in 0..samples {
            sampler.start(i);
            let l = integrator.radiance_from(&hit, hit.shading_normal, &mut sampler);
            values.push(l.x);
        }
    }
    let n = values.len() as f64;
    let mean = values.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let var = values
        .iter()
        .map(|&v| (f64::from(v) - mean).powi(2))
        .sum::<f64>()
        / (n - 1.0);
    (mean, (var / n).sqrt(), values)
}

/// The closed emissive Lambertian sphere of albedo `albedo` emitting `le`.
fn furnace(albedo: f32, le: f32) -> Scene {
    // Fine enough that shading and geometric normals differ by < 3°: a path whose sampled
    // direction falls between them ends, which a coarse mesh turns into visible energy loss.
    Scene {
        name: "furnace".into(),
        shapes: vec![inward_sphere(1.0, 64, 32)],
        materials: vec![lambert(albedo, le)],
        ..Default::default()
    }
}

#[test]
fn furnace_closed_emissive_lambertian_sphere_gives_le_over_one_minus_albedo() {
    for (albedo, le) in [(0.0, 1.0), (0.5, 2.0), (0.8, 1.0)] {
        let scene = furnace(albedo, le);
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

#[test]
fn the_furnace_at_albedo_0_8_through_the_bake_plans_integrator_is_within_one_percent() {
    let scene = furnace(0.8, 1.0);
    let p = plan(&scene, Quality::Draft, &SettingsOverrides::default(), 7).unwrap();
    let integrator = p.integrator(&scene).unwrap();
    // Lambert-only, lit by its own emission: the cheaper integrator, no environment.
    assert_eq!(
        integrator.strategies,
        Strategies {
            emitters: true,
            environment: false,
            specular: false
        }
    );
    let want = 1.0 / (1.0 - 0.8);
    let (got, se, _) = estimates(&integrator, 2048);
    let error = (got - want) / want;
    println!(
        "furnace a = 0.8 through the plan (cap {}): L = {got:.4} ± {se:.4}, error {:+.2}%",
        p.max_bounces,
        100.0 * error
    );
    assert!(error.abs() <= 0.01, "L = {got}, expected {want}");
    // The old planner's cap of 8 bounces cut 0.8⁹ ≈ 13% of the interreflection.
    let capped = Integrator::configured(
        &scene,
        p.effects.strategies(),
        PathParams {
            max_bounces: 8,
            ..PathParams::default()
        },
    )
    .unwrap();
    let (old, _, _) = estimates(&capped, 2048);
    println!(
        "furnace a = 0.8 at the old cap of 8: error {:+.2}%",
        100.0 * (old - want) / want
    );
    assert!((old - want) / want < -0.10, "cap 8: L = {old}");
}

/// Two triangles facing `-Y` at height `y`: a small ceiling light.
fn ceiling_light(y: f32, half: f32) -> Shape {
    let p = |x: f32, z: f32| Vec3::new(x, y, z);
    Shape {
        name: "light".into(),
        material: 1,
        positions: vec![
            p(-half, -half),
            p(half, -half),
            p(half, half),
            p(-half, half),
        ],
        normals: vec![Vec3::NEG_Y; 4],
        uv0: vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
        ..Default::default()
    }
}

#[test]
fn a_lambert_only_scene_takes_the_cheaper_integrator_and_gives_the_full_ones_answer() {
    // An albedo-0.6 enclosure lit by a small area light inside it: direct light by NEE and
    // MIS, interreflection by BSDF sampling.
    let scene = Scene {
        name: "lit enclosure".into(),
        shapes: vec![inward_sphere(1.0, 64, 32), ceiling_light(0.8, 0.15)],
        materials: vec![lambert(0.6, 0.0), lambert(0.0, 10.0)],
        ..Default::default()
    };
    let p = plan(&scene, Quality::Draft, &SettingsOverrides::default(), 7).unwrap();
    assert!(!p.effects.specular_layer);
    assert!(
        p.to_string()
            .contains("integrator: off: environment sampling (no environment); specular"),
        "{p}"
    );
    let cheap = p.integrator(&scene).unwrap();
    assert!(!cheap.strategies.specular && cheap.strategies.emitters);
    let full = Integrator::new(Tracer::new(&scene), PathParams::default());
    assert_eq!(full.strategies, Strategies::ALL);
    let samples = 512;
    // Build the full BSDF's specular albedo table (once per process) before timing.
    estimates(&full, 1);
    let started = std::time::Instant::now();
    let (a, se_a, paths_a) = estimates(&cheap, samples);
    let cheap_s = started.elapsed().as_secs_f64();
    let started = std::time::Instant::now();
    let (b, se_b, paths_b) = estimates(&full, samples);
    let full_s = started.elapsed().as_secs_f64();
    let n = paths_a.len() as f64;
    println!(
        "Lambert-only: cheaper {a:.5} ± {se_a:.5} ({:.0} paths/s), full {b:.5} ± {se_b:.5} \
         ({:.0} paths/s)",
        n / cheap_s,
        n / full_s
    );
    // Within noise: 3 standard errors of the difference of two independent estimates
    // (measured, about 1% of the mean here).
    let tolerance = 3.0 * (se_a * se_a + se_b * se_b).sqrt();
    assert!(
        (a - b).abs() <= tolerance,
        "{a} vs {b} (tolerance {tolerance})"
    );
    // And in fact path by path: the switches drop exact zeros and keep the sampler's
    // dimensions, so every path reads the same numbers and returns the same bits.
    let differing = paths_a
        .iter()
        .zip(&paths_b)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count();
    assert_eq!(differing, 0, "of {} paths", paths_a.len());
}

#[test]
fn an_integrator_refuses_a_switch_the_scene_contradicts() {
    let mut scene = furnace(0.8, 1.0);
    scene.materials[0].metallic = 1.0;
    let lambert_only = Strategies {
        specular: false,
        ..Strategies::ALL
    };
    let err = Integrator::configured(&scene, lambert_only, PathParams::default())
        .err()
        .expect("a metal scene cannot be traced Lambert-only");
    assert!(err.to_string().contains("specular"), "{err:#}");
    assert!(
        Integrator::configured(&scene, Strategies::required(&scene), PathParams::default()).is_ok()
    );
}
