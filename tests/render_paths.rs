//! The two renderers of a `.slf` draw the same picture: the GPU raster renderer (lavapipe,
//! validation on) and the CPU offline ray caster with every sample through the pixel centre,
//! on the built-in scene's draft bake from its camera, in f32 and f16 storage and for several
//! term counts. Both reconstruct with the interpolation of DESIGN §3; what may differ is the
//! rasteriser's coverage at silhouettes, the f16 HDR target and the hardware's 8-bit filter
//! weights, which together must stay below the threshold. Pixel centres exactly on a border
//! between shapes are ties either renderer may break either way; they are left out (and
//! counted: fewer than 1%).

mod common;

use glam::Vec2;
use slfvk::math::psnr;
use slfvk::pipeline::{compress_file, Backend, CompressOptions};
use slfvk::render::image_file::{tone_map, Image};
use slfvk::render::offline::{FieldFormat, LightField, OfflineParams, OfflineRenderer};
use slfvk::render::raster::{render_offscreen, GpuScene, View};
use slfvk::scene::{Camera, Scene};
use slfvk::slf::compressed::{Precision, SlfReader};
use slfvk::trace::integrator::PathParams;
use slfvk::trace::tracer::Tracer;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// PSNR floor of the issue (tone-mapped 8-bit pixels).
const MIN_PSNR_DB: f64 = 40.0;

fn displayed(image: &Image) -> Vec<f32> {
    image
        .pixels
        .iter()
        .flat_map(|&p| tone_map(p, 0.0).map(|v| f32::from(v) / 255.0))
        .collect()
}

fn compress(scene: &Scene, raw: &Path, slf: &Path, precision: Precision) {
    let options = CompressOptions {
        precision,
        seed: 1,
        ..CompressOptions::new(Backend::Cpu).with_scene(std::sync::Arc::new(scene.clone()))
    };
    compress_file(raw, slf, &options, &AtomicBool::new(false)).unwrap();
}

/// Pixels whose centre lies within 1/1000 pixel of a border between two shapes (or of a
/// silhouette): ties that a rasteriser's fill rule and a ray caster's watertight test may
/// break either way. The built-in camera looks straight down the box, so the box's corner
/// edges run through pixel centres exactly.
fn tie_pixels(scene: &Scene, camera: &Camera, width: u32, height: u32) -> Vec<bool> {
    let tracer = Tracer::new(scene);
    let aspect = width as f32 / height as f32;
    let shape_at = |x: f32, y: f32| {
        let ray = camera.ray(Vec2::new(x / width as f32, y / height as f32), aspect);
        tracer.intersect(&ray, f32::INFINITY).map(|hit| hit.shape)
    };
    (0..width * height)
        .map(|i| {
            let (x, y) = ((i % width) as f32 + 0.5, (i / width) as f32 + 0.5);
            let centre = shape_at(x, y);
            [(1e-3, 0.0), (-1e-3, 0.0), (0.0, 1e-3), (0.0, -1e-3)]
                .iter()
                .any(|&(dx, dy)| shape_at(x + dx, y + dy) != centre)
        })
        .collect()
}

#[test]
fn raster_and_offline_renders_of_one_slf_agree_within_40_db() {
    let Some(gpu) = common::gpu("raster_and_offline_renders_of_one_slf_agree") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("slfvk-render-paths-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let raw = dir.join("scene.slfraw");
    let scene = common::bake::small_builtin_bake(&raw, 8);
    let camera = scene.camera_or_default(None).unwrap();
    let (width, height) = (80, 60);
    let ties = tie_pixels(&scene, &camera, width, height);
    assert!(
        ties.iter().filter(|&&t| t).count() < ties.len() / 100,
        "ties are rare"
    );
    for precision in [Precision::F32, Precision::F16] {
        let slf = dir.join(format!("scene-{precision}.slf"));
        compress(&scene, &raw, &slf, precision);
        let field = LightField::open(&slf, FieldFormat::Compressed, &scene, false).unwrap();
        let gpu_scene =
            GpuScene::upload(&gpu.device, &scene, &SlfReader::open(&slf).unwrap()).unwrap();
        for terms in [0, 1, field.max_terms()] {
            let view = View::from_camera(&camera, width as f32 / height as f32, terms as u32, 0.0);
            let raster = render_offscreen(&gpu.device, &gpu_scene, width, height, &view).unwrap();
            let max_bounces = PathParams::default().max_bounces;
            let offline = OfflineRenderer::new(&scene, &field, Some(terms), max_bounces)
                .unwrap()
                .render(&OfflineParams {
                    width,
                    height,
                    spp: 1,
                    camera: None,
                    seed: 3,
                    terms: Some(terms),
                    max_bounces,
                    jitter: false,
                })
                .unwrap();
            // The camera also sees past the box (misses: black on both paths).
            assert!(
                offline.field_samples > u64::from(width * height) / 2,
                "only {} of {} pixels came from the light field",
                offline.field_samples,
                width * height
            );
            let keep = |image: &Image| -> Vec<f32> {
                let shown = displayed(image);
                (0..shown.len())
                    .filter(|i| !ties[i / 3])
                    .map(|i| shown[i])
                    .collect()
            };
            let db = psnr(&keep(&raster), &keep(&offline.image), 1.0);
            println!(
                "{precision}, {terms} terms: raster vs offline {db:.1} dB ({} tie pixels left out)",
                ties.iter().filter(|&&t| t).count()
            );
            assert!(
                db >= MIN_PSNR_DB,
                "{precision}, {terms} terms: raster vs offline {db:.1} dB < {MIN_PSNR_DB} dB"
            );
        }
    }
    std::fs::remove_dir_all(&dir).ok();
    gpu.finish();
}
