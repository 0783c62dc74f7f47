//! slfvk embedded in a host's own Vulkan program: the host of `examples/embed.rs` (included
//! here as a module, so the suite runs exactly the example's code) with validation on its own
//! instance, compared with `render_offscreen` of the same camera; the renderer created and
//! destroyed repeatedly on one host device; two frames in flight under synchronization
//! validation; and the per-object transform (an object moved with its camera looks the same).

mod common;
#[allow(dead_code)]
#[path = "../examples/embed.rs"]
mod example;

use example::{draft_slf, run, HostOptions};
use slfvk::math::psnr;
use slfvk::render::image_file::Image;
use slfvk::render::raster::{render_offscreen, GpuScene, View};
use slfvk::scene::builtin::builtin_scene;
use slfvk::slf::compressed::SlfReader;
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

const WIDTH: u32 = 96;
const HEIGHT: u32 = 72;

/// The draft `.slf` of the built-in scene, baked once per test run (tests run in parallel).
fn slf() -> PathBuf {
    static SLF: OnceLock<Mutex<Option<PathBuf>>> = OnceLock::new();
    let cell = SLF.get_or_init(|| Mutex::new(None));
    let mut path = cell.lock().unwrap();
    if path.is_none() {
        let cache = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("embed-cache");
        *path = Some(draft_slf(&cache).expect("draft .slf of the built-in scene"));
    }
    path.clone().unwrap()
}

fn options(frames: usize, recreate: usize, sync_validation: bool) -> HostOptions {
    options_with(frames, recreate, sync_validation, true)
}

fn options_with(
    frames: usize,
    recreate: usize,
    sync_validation: bool,
    share_allocator: bool,
) -> HostOptions {
    HostOptions {
        slf: slf(),
        width: WIDTH,
        height: HEIGHT,
        frames,
        frames_in_flight: 2,
        recreate,
        share_allocator,
        validation: true,
        sync_validation: sync_validation
            || std::env::var("SLFVK_VALIDATION").as_deref() == Ok("sync"),
    }
}

/// Runs the example's host and asserts that slfvk's messenger on the host's instance saw no
/// validation message and its device wrapper leaked nothing.
fn run_clean(options: &HostOptions) -> Image {
    let (image, diagnostics) = run(options).expect("the embedding host runs");
    if let Err(e) = diagnostics.check_clean() {
        panic!("{e:#}");
    }
    assert_eq!(diagnostics.leaked_allocations(), 0);
    image
}

fn channels(image: &Image) -> Vec<f32> {
    image.pixels.iter().flat_map(|p| p.to_array()).collect()
}

#[test]
fn example_host_equals_render_offscreen_of_the_same_camera() {
    let Some(gpu) = common::gpu("example_host_equals_render_offscreen_of_the_same_camera") else {
        return;
    };
    let embedded = run_clean(&options(1, 0, false));
    let scene = builtin_scene();
    let reader = SlfReader::open(&slf()).unwrap();
    let gpu_scene = GpuScene::upload(&gpu.device, &scene, &reader).unwrap();
    let camera = scene.camera_or_default(None).unwrap();
    let view = View::from_camera(&camera, WIDTH as f32 / HEIGHT as f32, 8, 0.0);
    let reference = render_offscreen(&gpu.device, &gpu_scene, WIDTH, HEIGHT, &view).unwrap();
    drop(gpu_scene);
    gpu.finish();
    let (result, expected) = (channels(&embedded), channels(&reference));
    let peak = expected.iter().fold(0f32, |m, &v| m.max(v));
    assert!(peak > 0.0, "the reference image is black");
    let db = psnr(&result, &expected, f64::from(peak));
    eprintln!("embedded host vs render_offscreen: PSNR {db:.1} dB (peak {peak})");
    assert!(db >= 40.0, "PSNR {db:.1} dB < 40 dB");
}

#[test]
fn renderer_created_and_destroyed_repeatedly_on_one_host_device_leaks_nothing() {
    if common::gpu("renderer_created_and_destroyed_repeatedly").is_none() {
        return;
    }
    // Once with the host's allocator shared, once with slfvk's own on the host's device.
    run_clean(&options(1, 4, false));
    run_clean(&options_with(1, 4, false, false));
}

#[test]
fn two_frames_in_flight_render_without_synchronization_messages() {
    if common::gpu("two_frames_in_flight_render_without_synchronization_messages").is_none() {
        return;
    }
    let image = run_clean(&options(5, 0, true));
    assert!(image.pixels.iter().any(|p| p.max_element() > 0.0));
}

/// Renders `params` of `gpu_scene` through the public renderer inside a `Recorder` scope
/// (RGBA16F colour, reversed-Z depth) and returns the linear RGB channels.
fn draw_public(
    device: &std::sync::Arc<slfvk::gpu::Device>,
    gpu_scene: &GpuScene,
    params: &slfvk::embed::DrawParams,
) -> Vec<f32> {
    draw_public_msaa(device, gpu_scene, params, 1)
}

/// [`draw_public`] into attachments of `samples` samples per pixel, resolved (as a host
/// would) into a one-sample image that is read back.
fn draw_public_msaa(
    device: &std::sync::Arc<slfvk::gpu::Device>,
    gpu_scene: &GpuScene,
    params: &slfvk::embed::DrawParams,
    samples: u32,
) -> Vec<f32> {
    use slfvk::embed::{Format, SlfRenderer, SlfRendererDesc};
    use slfvk::gpu::{ColorAttachment, Image, ImageDesc, ImageUsage, Recorder, RenderingDesc};
    let desc =
        SlfRendererDesc::new(Format::Rgba16Float, Some(Format::Depth32Float)).samples(samples);
    let renderer = SlfRenderer::new(device, &desc).unwrap();
    let color = Image::new(
        device,
        ImageDesc::new_2d(Format::Rgba16Float, [WIDTH, HEIGHT]).usage(ImageUsage::COLOR_ATTACHMENT),
        "transform test colour",
    )
    .unwrap();
    let color_samples = (samples > 1).then(|| {
        Image::new(
            device,
            ImageDesc::new_2d(Format::Rgba16Float, [WIDTH, HEIGHT])
                .usage(ImageUsage::COLOR_ATTACHMENT)
                .samples(samples),
            "host MSAA colour",
        )
        .unwrap()
    });
    let depth = Image::new(
        device,
        ImageDesc::new_2d(Format::Depth32Float, [WIDTH, HEIGHT])
            .usage(ImageUsage::DEPTH_ATTACHMENT)
            .samples(samples),
        "transform test depth",
    )
    .unwrap();
    let clear = Some([0.0, 0.0, 0.0, 1.0]);
    let attachment = match &color_samples {
        Some(ms) => ColorAttachment::new(ms, clear).resolved_into(&color),
        None => ColorAttachment::new(&color, clear),
    };
    let mut rec = Recorder::new(device, "transform test").unwrap();
    rec.begin_rendering(&RenderingDesc {
        color: &[attachment],
        depth: Some((&depth, 0.0)),
        reads: &[],
        vertex_buffers: &[],
    })
    .unwrap();
    renderer.draw(&mut rec, gpu_scene, params).unwrap();
    rec.end_rendering().unwrap();
    let readback = rec.readback_image(&color).unwrap();
    device.submit(rec).unwrap();
    readback
        .bytes()
        .unwrap()
        .chunks_exact(8)
        .flat_map(|t| {
            (0..3).map(move |i| half::f16::from_le_bytes([t[2 * i], t[2 * i + 1]]).to_f32())
        })
        .collect()
}

#[test]
fn an_object_moved_together_with_its_camera_renders_the_same_image() {
    use glam::{Mat4, Vec3};
    use slfvk::embed::DrawParams;
    let Some(gpu) = common::gpu("an_object_moved_together_with_its_camera_renders_the_same_image")
    else {
        return;
    };
    let scene = builtin_scene();
    let reader = SlfReader::open(&slf()).unwrap();
    let gpu_scene = GpuScene::upload(&gpu.device, &scene, &reader).unwrap();
    let camera = scene.camera_or_default(None).unwrap();
    let aspect = WIDTH as f32 / HEIGHT as f32;
    let still = draw_public(
        &gpu.device,
        &gpu_scene,
        &DrawParams::from_view(&View::from_camera(&camera, aspect, 8, 0.0)),
    );
    let model = Mat4::from_translation(Vec3::new(1.5, -2.0, 3.0)) * Mat4::from_rotation_y(0.7);
    let mut moved_camera = camera.clone();
    moved_camera.world_from_camera = model * camera.world_from_camera;
    let moved = draw_public(
        &gpu.device,
        &gpu_scene,
        &DrawParams::from_view(&View::from_camera(&moved_camera, aspect, 8, 0.0)).with_model(model),
    );
    // The camera alone moved gives another image: the comparison can fail.
    let camera_only = draw_public(
        &gpu.device,
        &gpu_scene,
        &DrawParams::from_view(&View::from_camera(&moved_camera, aspect, 8, 0.0)),
    );
    drop(gpu_scene);
    gpu.finish();
    let peak = f64::from(still.iter().fold(0f32, |m, &v| m.max(v)));
    let same = psnr(&moved, &still, peak);
    let different = psnr(&camera_only, &still, peak);
    eprintln!("moved object + camera: {same:.1} dB; camera alone: {different:.1} dB");
    assert!(same >= 40.0, "PSNR {same:.1} dB < 40 dB");
    assert!(
        different < 30.0,
        "moving the camera alone changed little ({different:.1} dB)"
    );
}

#[test]
fn a_host_chooses_msaa_and_resolves_the_same_image_with_smoother_edges() {
    use slfvk::embed::{msaa_samples, DrawParams};
    let Some(gpu) = common::gpu("a_host_chooses_msaa_and_resolves_the_same_image") else {
        return;
    };
    let (samples, note) = msaa_samples(&gpu.device, 4);
    assert!((1..=4).contains(&samples), "{note:?}");
    let scene = builtin_scene();
    let reader = SlfReader::open(&slf()).unwrap();
    let gpu_scene = GpuScene::upload(&gpu.device, &scene, &reader).unwrap();
    let camera = scene.camera_or_default(None).unwrap();
    let params = DrawParams::from_view(&View::from_camera(
        &camera,
        WIDTH as f32 / HEIGHT as f32,
        8,
        0.0,
    ));
    let one = draw_public(&gpu.device, &gpu_scene, &params);
    let resolved = draw_public_msaa(&gpu.device, &gpu_scene, &params, samples);
    drop(gpu_scene);
    gpu.finish();
    let peak = f64::from(one.iter().fold(0f32, |m, &v| m.max(v)));
    let agreement = psnr(&resolved, &one, peak);
    eprintln!("{samples}× MSAA resolved against 1 sample: {agreement:.1} dB");
    // The same image up to its edges: close, and (with MSAA) not identical.
    assert!(agreement >= 25.0, "PSNR {agreement:.1} dB < 25 dB");
    assert!(samples == 1 || resolved != one, "MSAA changed no pixel");
}

#[test]
fn a_renderer_for_other_attachments_than_the_scope_is_an_error_not_a_validation_message() {
    use slfvk::embed::{DrawParams, Format, SlfRenderer, SlfRendererDesc};
    use slfvk::gpu::{ColorAttachment, Image, ImageDesc, ImageUsage, Recorder, RenderingDesc};
    let Some(gpu) = common::gpu("a_renderer_for_other_attachments_than_the_scope_is_an_error")
    else {
        return;
    };
    let device = &gpu.device;
    let scene = builtin_scene();
    let reader = SlfReader::open(&slf()).unwrap();
    let gpu_scene = GpuScene::upload(device, &scene, &reader).unwrap();
    let base = SlfRendererDesc::new(Format::Rgba16Float, Some(Format::Depth32Float));
    let msaa = SlfRenderer::new(device, &base.samples(4)).expect("a 4× MSAA pipeline");
    let no_depth = SlfRenderer::new(device, &SlfRendererDesc::new(Format::Rgba16Float, None))
        .expect("a pipeline without depth");
    let error = SlfRenderer::new(device, &SlfRendererDesc::new(Format::R32Uint, None))
        .err()
        .expect("R32Uint is no colour output");
    assert!(format!("{error:#}").contains("R32Uint"), "{error:#}");
    let color = Image::new(
        device,
        ImageDesc::new_2d(Format::Rgba16Float, [8, 8]).usage(ImageUsage::COLOR_ATTACHMENT),
        "scope colour",
    )
    .unwrap();
    let depth = Image::new(
        device,
        ImageDesc::new_2d(Format::Depth32Float, [8, 8]).usage(ImageUsage::DEPTH_ATTACHMENT),
        "scope depth",
    )
    .unwrap();
    let camera = scene.camera_or_default(None).unwrap();
    let params = DrawParams::from_view(&View::from_camera(&camera, 1.0, 8, 0.0));
    let mut rec = Recorder::new(device, "mismatched scope").unwrap();
    rec.begin_rendering(&RenderingDesc {
        color: &[ColorAttachment::new(&color, Some([0.0; 4]))],
        depth: Some((&depth, 0.0)),
        reads: &[],
        vertex_buffers: &[],
    })
    .unwrap();
    for (renderer, what) in [(&msaa, "4 sample"), (&no_depth, "None")] {
        let error = renderer
            .draw(&mut rec, &gpu_scene, &params)
            .err()
            .unwrap_or_else(|| panic!("a {what} renderer drew into a 1-sample depth scope"));
        assert!(format!("{error:#}").contains("the scope has"), "{error:#}");
    }
    rec.end_rendering().unwrap();
    drop(rec);
    drop((msaa, no_depth, color, depth, gpu_scene));
    gpu.finish();
}

#[test]
fn reversed_z_perspective_is_the_projection_of_view_from_camera() {
    let mut camera = builtin_scene().camera_or_default(None).unwrap();
    camera.zfar = None;
    let aspect = 4.0 / 3.0;
    let view = View::from_camera(&camera, aspect, 1, 0.0);
    let projection = slfvk::embed::reversed_z_perspective(camera.yfov, aspect, camera.znear, None);
    let expected = projection * camera.world_from_camera.inverse();
    assert!(
        view.view_proj.abs_diff_eq(expected, 1e-5),
        "{:?} vs {expected:?}",
        view.view_proj
    );
    let params = slfvk::embed::DrawParams::new(camera.world_from_camera.inverse(), projection, 1);
    assert!(params.eye.abs_diff_eq(view.eye, 1e-4));
    assert!(params.view_proj.abs_diff_eq(view.view_proj, 1e-5));
}
