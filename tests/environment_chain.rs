//! The whole chain against an analytic answer (issue 14): a Lambertian sphere of albedo a,
//! alone in the white environment (radiance 1), has outgoing radiance exactly a in every
//! direction. Baked at `preview`, compressed (CPU backend) and drawn by the raster renderer on
//! the GPU, every pixel that sees the sphere away from its silhouette must be within 3% of a:
//! the bake's noise, the position map's coverage at chart borders and poles, the compression
//! and the raster lookup all count. (`tests/environment.rs` checks the path tracer alone, to
//! 1%.)

mod common;

use common::shapes::lambertian_sphere_in_white;
use glam::{Mat4, Vec2, Vec3};
use slfvk::bake::plan::{plan, Quality};
use slfvk::bake::run::{bake, BakeOptions};
use slfvk::pipeline::{compress_file, Backend, CompressOptions, DEFAULT_SEED};
use slfvk::render::raster::{render_offscreen, GpuScene, View};
use slfvk::scene::Camera;
use slfvk::slf::compressed::SlfReader;
use slfvk::slf::settings::SettingsOverrides;
use std::sync::atomic::AtomicBool;

const ALBEDO: f32 = 0.6;
const SIZE: u32 = 48;

/// Looks at the sphere from +Z and a little above, so a pole is in view.
fn camera() -> Camera {
    let eye = Vec3::new(0.0, 1.2, 3.2);
    let pitch = (eye.y / eye.z).atan();
    Camera {
        name: "chain".into(),
        world_from_camera: Mat4::from_translation(eye) * Mat4::from_rotation_x(-pitch),
        yfov: 0.9,
        aspect: None,
        znear: 0.05,
        zfar: Some(20.0),
    }
}

/// Whether the ray through pixel (x, y) meets the unit sphere with |n·v| ≥ 0.3 (away from
/// the silhouette, where a pixel mixes the sphere and the background).
fn sees_sphere_face_on(camera: &Camera, x: u32, y: u32) -> bool {
    let film = Vec2::new(
        (x as f32 + 0.5) / SIZE as f32,
        (y as f32 + 0.5) / SIZE as f32,
    );
    let ray = camera.ray(film, 1.0);
    let b = ray.origin.dot(ray.dir);
    let c = ray.origin.length_squared() - 1.0;
    let disc = b * b - c;
    if disc <= 0.0 {
        return false;
    }
    let t = -b - disc.sqrt();
    let n = (ray.origin + ray.dir * t).normalize();
    t > 0.0 && n.dot(-ray.dir) >= 0.3
}

#[test]
fn a_lambertian_sphere_in_the_white_environment_survives_the_chain_within_3_percent() {
    let Some(gpu) = common::gpu("a_lambertian_sphere_in_the_white_environment_survives_the_chain")
    else {
        return;
    };
    let dir = common::TempDir::new("environment-chain");
    let scene = lambertian_sphere_in_white(ALBEDO);
    let p = plan(
        &scene,
        Quality::Preview,
        &SettingsOverrides::default(),
        DEFAULT_SEED,
    )
    .unwrap();
    assert!(p.excluded.is_empty(), "{p}");
    let raw = dir.file("sphere.slfraw");
    let options = BakeOptions {
        output: raw.clone(),
        fresh: true,
        progress: false,
        shard: None,
    };
    let cancel = AtomicBool::new(false);
    bake(&scene, &p, &options, &cancel).unwrap();
    let slf = dir.file("sphere.slf");
    compress_file(&raw, &slf, &CompressOptions::new(Backend::Cpu), &cancel).unwrap();

    let reader = SlfReader::open(&slf).unwrap();
    let gpu_scene = GpuScene::upload(&gpu.device, &scene, &reader).unwrap();
    let camera = camera();
    let view = View::from_camera(&camera, 1.0, 1, 0.0);
    let image = render_offscreen(&gpu.device, &gpu_scene, SIZE, SIZE, &view).unwrap();
    drop(gpu_scene);

    let mut errors = Vec::new();
    for y in 0..SIZE {
        for x in 0..SIZE {
            if sees_sphere_face_on(&camera, x, y) {
                let l = image.pixels[(y * SIZE + x) as usize];
                let worst = l.to_array().map(|c| (c - ALBEDO).abs() / ALBEDO);
                errors.push((worst.into_iter().fold(0.0, f32::max), x, y, l));
            }
        }
    }
    assert!(errors.len() > 400, "only {} sphere pixels", errors.len());
    errors.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mean: f32 = errors.iter().map(|e| e.0).sum::<f32>() / errors.len() as f32;
    eprintln!(
        "{} sphere pixels: mean relative error {:.3}%, largest {:.3}% at ({}, {}) = {}",
        errors.len(),
        100.0 * mean,
        100.0 * errors[0].0,
        errors[0].1,
        errors[0].2,
        errors[0].3
    );
    assert!(
        errors[0].0 <= 0.03,
        "largest error {:.2}% at pixel ({}, {}): {} for albedo {ALBEDO}",
        100.0 * errors[0].0,
        errors[0].1,
        errors[0].2,
        errors[0].3
    );
    gpu.finish();
}
