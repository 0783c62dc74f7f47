//! slfvk embedded in a host's own Vulkan program: the host of `examples/embed.rs` (included
//! here as a module, so the suite runs exactly the example's code) with validation on its own
//! instance, compared with `render_offscreen` of the same camera; the renderer created and
//! destroyed repeatedly on one host device; two frames in flight under synchronization
//! validation.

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
    HostOptions {
        slf: slf(),
        width: WIDTH,
        height: HEIGHT,
        frames,
        frames_in_flight: 2,
        recreate,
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
    run_clean(&options(1, 4, false));
}

#[test]
fn two_frames_in_flight_render_without_synchronization_messages() {
    if common::gpu("two_frames_in_flight_render_without_synchronization_messages").is_none() {
        return;
    }
    let image = run_clean(&options(5, 0, true));
    assert!(image.pixels.iter().any(|p| p.max_element() > 0.0));
}
