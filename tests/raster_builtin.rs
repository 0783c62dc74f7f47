//! The built-in scene end to end through the library: a draft bake (tiny X×Y so it takes
//! seconds), CPU compression to an f16 `.slf`, upload, offscreen render from the scene's
//! camera in every mode, under validation; the image is finite, deterministic and lit.

mod common;

use slfvk::pipeline::{compress_file, Backend, CompressOptions};
use slfvk::render::raster::{render_offscreen, GpuScene, Mode, View};
use slfvk::slf::compressed::{Precision, SlfReader};
use std::sync::atomic::AtomicBool;

#[test]
fn the_built_in_scene_bakes_compresses_and_renders_lit_without_validation_messages() {
    let Some(gpu) = common::gpu("the_built_in_scene_bakes_compresses_and_renders") else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("slfvk-raster-builtin-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (raw, slf) = (dir.join("scene.slfraw"), dir.join("scene.slf"));
    let scene = common::bake::small_builtin_bake(&raw, 8);
    let options = CompressOptions {
        precision: Precision::F16,
        seed: 1,
        ..CompressOptions::new(Backend::Cpu).with_scene(std::sync::Arc::new(scene.clone()))
    };
    compress_file(&raw, &slf, &options, &AtomicBool::new(false)).unwrap();

    let reader = SlfReader::open(&slf).unwrap();
    let mut gpu_scene = GpuScene::upload(&gpu.device, &scene, &reader).unwrap();
    assert!(
        gpu_scene.plain_shapes().is_empty(),
        "every built-in shape is baked"
    );
    let raw_reader = slfvk::slf::raw::RawReader::open(&raw).unwrap();
    assert_eq!(
        gpu_scene.attach_raw(&raw_reader).unwrap(),
        scene.shapes.len()
    );
    let camera = scene.camera_or_default(None).unwrap();
    let (width, height) = (64, 48);
    let view = View::from_camera(&camera, width as f32 / height as f32, 4, 0.0);
    let image = render_offscreen(&gpu.device, &gpu_scene, width, height, &view).unwrap();
    assert!(image.pixels.iter().all(|p| p.is_finite()));
    let lit = image
        .pixels
        .iter()
        .filter(|p| p.max_element() > 0.01)
        .count();
    assert!(
        lit > image.pixels.len() / 2,
        "{lit} of {} pixels lit",
        image.pixels.len()
    );
    let mean = image
        .pixels
        .iter()
        .map(|p| p.element_sum() / 3.0)
        .sum::<f32>()
        / image.pixels.len() as f32;
    assert!((0.02..20.0).contains(&mean), "mean radiance {mean}");
    let again = render_offscreen(&gpu.device, &gpu_scene, width, height, &view).unwrap();
    assert_eq!(
        image.pixels, again.pixels,
        "render_offscreen is deterministic"
    );
    let clusters = render_offscreen(
        &gpu.device,
        &gpu_scene,
        width,
        height,
        &view.with_mode(Mode::Clusters),
    )
    .unwrap();
    // Every cluster colour has each channel ≥ 0.15: only the background is darker.
    let coloured = clusters
        .pixels
        .iter()
        .filter(|p| p.min_element() > 0.14)
        .count();
    assert!(coloured > clusters.pixels.len() / 2, "{coloured} coloured");
    // The diffuse walls reconstruct their raw bake up to f16 rounding (~2e-4 relative): the
    // error view is dark there (heat 0 is black, 10% is bright red).
    let error = render_offscreen(
        &gpu.device,
        &gpu_scene,
        width,
        height,
        &view.with_mode(Mode::Error),
    )
    .unwrap();
    assert!(error.pixels.iter().all(|p| p.is_finite()));
    let dark = error
        .pixels
        .iter()
        .filter(|p| p.max_element() < 0.1)
        .count();
    assert!(
        dark > error.pixels.len() / 2,
        "{dark} of {} dark",
        error.pixels.len()
    );
    drop(gpu_scene);
    gpu.finish();
    let _ = std::fs::remove_dir_all(&dir);
}
