//! The viewer: camera controller math, the `.slf` cache key, headless frames, and a real
//! window under Xvfb on lavapipe (frames presented, a resize, a screenshot, zero validation
//! messages).

mod common;

use glam::{Mat4, Vec3};
use slfvk::bake::denoise::DenoiseParams;
use slfvk::bake::plan::{plan, BakePlan, Quality};
use slfvk::pipeline::{
    find_or_build_slf, raw_beside, slf_candidates, SlfKey, SlfSource, DEFAULT_SEED,
};
use slfvk::render::raster::Mode;
use slfvk::render::raster::{render_offscreen_frame, GpuScene, View};
use slfvk::scene::builtin::builtin_scene;
use slfvk::scene::{Camera, Scene};
use slfvk::slf::compressed::{write_slf, Precision, SlfReader};
use slfvk::slf::settings::SettingsOverrides;
use slfvk::viewer::camera::{FreeCamera, MoveInput, MAX_PITCH, SPEED_STEP};
use slfvk::viewer::controls::{key_action, movement, KeyAction, EXPOSURE_STEP};
use slfvk::viewer::next_mode;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::AtomicBool;
use winit::keyboard::KeyCode;

// ---- camera controller ----

fn start() -> FreeCamera {
    let camera = Camera {
        name: "c".into(),
        world_from_camera: Mat4::from_translation(Vec3::new(0.0, 1.0, 5.0)),
        yfov: 0.8,
        aspect: None,
        znear: 0.01,
        zfar: Some(100.0),
    };
    FreeCamera::from_camera(&camera, 2.0)
}

#[test]
fn camera_frame_is_orthonormal_and_right_handed() {
    let mut c = start();
    c.look(123.0, -45.0);
    let (f, r, u) = (c.forward(), c.right(), c.up());
    for v in [f, r, u] {
        assert!((v.length() - 1.0).abs() < 1e-5);
    }
    assert!(f.dot(r).abs() < 1e-5 && f.dot(u).abs() < 1e-5 && r.dot(u).abs() < 1e-5);
    // right × up = back (−forward), as for a camera looking down −Z.
    assert!((r.cross(u) + f).length() < 1e-5);
}

#[test]
fn camera_round_trips_a_scene_camera() {
    let c = start();
    assert!(c.yaw.abs() < 1e-6 && c.pitch.abs() < 1e-6);
    let camera = c.camera();
    let back = FreeCamera::from_camera(&camera, 2.0);
    assert!((back.position - Vec3::new(0.0, 1.0, 5.0)).length() < 1e-6);
    assert!((back.forward() - Vec3::NEG_Z).length() < 1e-6);
    let m = camera.world_from_camera;
    assert!((m.transform_vector3(Vec3::NEG_Z) - c.forward()).length() < 1e-6);
    assert!((m.transform_vector3(Vec3::Y) - c.up()).length() < 1e-6);
    // The primary ray through the film centre looks along the controller's forward.
    let ray = camera.ray(glam::Vec2::splat(0.5), 1.5);
    assert!((ray.dir - c.forward()).length() < 1e-5);
}

#[test]
fn camera_turned_round_trips_its_direction() {
    let mut c = start();
    c.look(300.0, 100.0);
    let back = FreeCamera::from_camera(&c.camera(), 2.0);
    assert!((back.forward() - c.forward()).length() < 1e-5);
    assert!((back.yaw - c.yaw).abs() < 1e-4 && (back.pitch - c.pitch).abs() < 1e-4);
}

#[test]
fn camera_moves_along_the_view_at_its_speed_diagonals_not_faster() {
    let mut c = start();
    let before = c.position;
    c.advance(
        MoveInput {
            forward: 1.0,
            ..Default::default()
        },
        2.0,
    );
    assert!((c.position - before - Vec3::NEG_Z * c.speed * 2.0).length() < 1e-5);
    let before = c.position;
    c.advance(
        MoveInput {
            forward: 1.0,
            right: 1.0,
            up: 0.0,
        },
        1.0,
    );
    assert!(((c.position - before).length() - c.speed).abs() < 1e-5);
    let before = c.position;
    c.advance(
        MoveInput {
            up: 1.0,
            ..Default::default()
        },
        1.0,
    );
    assert!((c.position - before - Vec3::Y * c.speed).length() < 1e-5);
    let before = c.position;
    c.advance(MoveInput::default(), 1.0);
    assert_eq!(c.position, before);
}

#[test]
fn camera_mouse_right_turns_right_mouse_up_looks_up_pitch_clamped() {
    let mut c = start();
    c.look(100.0, 0.0);
    assert!(c.forward().x > 0.0);
    let mut c = start();
    c.look(0.0, -100.0);
    assert!(c.forward().y > 0.0);
    c.look(0.0, -1e6);
    assert_eq!(c.pitch, MAX_PITCH);
    c.look(0.0, 1e6);
    assert_eq!(c.pitch, -MAX_PITCH);
}

#[test]
fn camera_speed_steps_multiply_and_stay_bounded() {
    let mut c = start();
    let s = c.speed;
    c.change_speed(2.0);
    assert!((c.speed - s * SPEED_STEP * SPEED_STEP).abs() < 1e-5);
    c.change_speed(-2.0);
    assert!((c.speed - s).abs() < 1e-5);
    c.change_speed(1000.0);
    assert_eq!(c.speed, 1e4);
}

#[test]
fn camera_path_starts_at_the_start_and_stays_near_it() {
    let c = start();
    assert_eq!(c.path_frame(0, 10), c);
    for i in 0..10 {
        let p = c.path_frame(i, 10);
        assert!((p.position - c.position).length() <= c.speed * 0.5 + 1e-5);
        assert!((p.yaw - c.yaw).abs() <= 20f32.to_radians() + 1e-5);
    }
}

// ---- the keyboard map ----

#[test]
fn keys_plus_minus_change_terms_or_with_shift_the_speed_and_repeat() {
    for (code, sign) in [
        (KeyCode::Equal, 1),
        (KeyCode::NumpadAdd, 1),
        (KeyCode::Minus, -1),
        (KeyCode::NumpadSubtract, -1),
    ] {
        assert_eq!(key_action(code, false, false), Some(KeyAction::Terms(sign)));
        assert_eq!(key_action(code, false, true), Some(KeyAction::Terms(sign)));
        assert_eq!(
            key_action(code, true, false),
            Some(KeyAction::Speed(sign as f32))
        );
    }
}

#[test]
fn keys_for_mode_exposure_fullscreen_screenshot_and_quit_ignore_repeats() {
    let cases = [
        (KeyCode::Escape, KeyAction::Quit),
        (KeyCode::KeyM, KeyAction::NextMode),
        (KeyCode::KeyC, KeyAction::ToggleClusters),
        (KeyCode::BracketLeft, KeyAction::Exposure(-EXPOSURE_STEP)),
        (KeyCode::BracketRight, KeyAction::Exposure(EXPOSURE_STEP)),
        (KeyCode::F11, KeyAction::ToggleFullscreen),
        (KeyCode::KeyP, KeyAction::Screenshot),
        (KeyCode::F12, KeyAction::Screenshot),
    ];
    for (code, action) in cases {
        assert_eq!(key_action(code, false, false), Some(action), "{code:?}");
        assert_eq!(key_action(code, false, true), None, "{code:?} repeated");
    }
    assert_eq!(
        key_action(KeyCode::KeyW, false, false),
        None,
        "W only moves"
    );
    let mut mode = Mode::Radiance;
    for expected in [Mode::Clusters, Mode::Error, Mode::Radiance] {
        mode = next_mode(mode);
        assert_eq!(mode, expected);
    }
}

#[test]
fn held_keys_move_and_opposite_keys_cancel() {
    let held = |keys: &[KeyCode]| keys.iter().copied().collect::<HashSet<_>>();
    assert_eq!(movement(&held(&[])), MoveInput::default());
    let m = movement(&held(&[KeyCode::KeyW, KeyCode::KeyD, KeyCode::Space]));
    assert_eq!((m.forward, m.right, m.up), (1.0, 1.0, 1.0));
    let m = movement(&held(&[KeyCode::KeyS, KeyCode::KeyA, KeyCode::KeyQ]));
    assert_eq!((m.forward, m.right, m.up), (-1.0, -1.0, -1.0));
    let m = movement(&held(&[KeyCode::KeyW, KeyCode::KeyS, KeyCode::ArrowUp]));
    assert_eq!(m.forward, 0.0);
}

// ---- the .slf cache ----

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("slfvk-viewer-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn draft_plan(scene: &Scene, seed: u64) -> BakePlan {
    plan(scene, Quality::Draft, &SettingsOverrides::default(), seed).unwrap()
}

/// A header-only `.slf` carrying `key` (enough for the cache check and an empty view).
fn write_keyed_slf(path: &Path, key: &SlfKey) {
    write_slf(path, key.scene_hash, key.settings_hash, Precision::F32, &[]).unwrap();
}

#[test]
fn cache_key_changes_with_the_scene_and_the_settings() {
    let scene = builtin_scene();
    let key = SlfKey::new(&scene, &draft_plan(&scene, DEFAULT_SEED));
    assert_eq!(key, SlfKey::new(&scene, &draft_plan(&scene, DEFAULT_SEED)));
    let mut changed = scene.clone();
    changed.materials[0].base_color *= 0.5;
    let changed_key = SlfKey::new(&changed, &draft_plan(&changed, DEFAULT_SEED));
    assert_ne!(changed_key.scene_hash, key.scene_hash);
    let reseeded = SlfKey::new(&scene, &draft_plan(&scene, DEFAULT_SEED + 1));
    assert_eq!(reseeded.scene_hash, key.scene_hash);
    assert_ne!(reseeded.settings_hash, key.settings_hash);
    let preview = plan(
        &scene,
        Quality::Preview,
        &SettingsOverrides::default(),
        DEFAULT_SEED,
    )
    .unwrap();
    assert_ne!(
        SlfKey::new(&scene, &preview).settings_hash,
        key.settings_hash
    );
    assert_ne!(key.cache_name("builtin"), changed_key.cache_name("builtin"));
}

#[test]
fn cache_an_up_to_date_slf_is_reused_a_stale_or_damaged_one_is_not() {
    let dir = temp_dir("cache");
    let scene = builtin_scene();
    let plan = draft_plan(&scene, DEFAULT_SEED);
    let key = SlfKey::new(&scene, &plan);
    let candidates = slf_candidates(None, &key, &dir);
    assert_eq!(candidates, vec![dir.join(key.cache_name("builtin"))]);
    let cached = &candidates[0];
    assert!(!key.matches(cached), "a missing file is not up to date");
    write_keyed_slf(cached, &key);
    assert!(key.matches(cached));
    let source = find_or_build_slf(&scene, None, &plan, &dir, &AtomicBool::new(false)).unwrap();
    assert_eq!(source, SlfSource::Found(cached.clone()));

    // A file under the right name but for another scene or settings is not trusted.
    let stale = SlfKey {
        settings_hash: key.settings_hash ^ 1,
        ..key
    };
    write_keyed_slf(cached, &stale);
    assert!(!key.matches(cached));
    std::fs::write(cached, b"SLF? not really").unwrap();
    assert!(!key.matches(cached));

    // Beside a scene file: `scene.slf` first, then the cache.
    let scene_path = dir.join("room.gltf");
    let candidates = slf_candidates(Some(&scene_path), &key, &dir);
    assert_eq!(
        candidates,
        vec![dir.join("room.slf"), dir.join(key.cache_name("room"))]
    );
    write_keyed_slf(&candidates[0], &key);
    let source = find_or_build_slf(
        &scene,
        Some(&scene_path),
        &plan,
        &dir,
        &AtomicBool::new(false),
    )
    .unwrap();
    assert_eq!(source, SlfSource::Found(dir.join("room.slf")));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn cache_a_missing_slf_is_baked_and_compressed_then_reused() {
    let dir = temp_dir("build");
    let scene = builtin_scene();
    let tiny = SettingsOverrides {
        x: Some(4),
        y: Some(4),
        z: Some(2),
        w: Some(2),
        s: Some(1),
        k: Some(1),
        clusters: Some(1),
        spp: Some(1),
        map: None,
    };
    let plan = plan(&scene, Quality::Draft, &tiny, DEFAULT_SEED).unwrap();
    let cancel = AtomicBool::new(false);
    let built = find_or_build_slf(&scene, None, &plan, &dir, &cancel).unwrap();
    let SlfSource::Built(path) = &built else {
        panic!("expected a build, got {built:?}");
    };
    assert!(SlfKey::new(&scene, &plan).matches(path));
    assert_eq!(
        raw_beside(path, &SlfKey::new(&scene, &plan)),
        Some(path.with_extension("slfraw")),
        "the raw bake stays beside the .slf for the error view"
    );
    let again = find_or_build_slf(&scene, None, &plan, &dir, &cancel).unwrap();
    assert_eq!(again, SlfSource::Found(path.clone()));
    std::fs::remove_dir_all(&dir).unwrap();
}

// ---- the binary: headless and windowed ----

/// A cache directory holding a header-only `.slf` for the built-in scene at draft quality,
/// so `slfvk run` opens at once instead of baking.
fn prepared_cache(name: &str) -> PathBuf {
    let dir = temp_dir(name);
    let scene = builtin_scene();
    let key = SlfKey::new(&scene, &draft_plan(&scene, DEFAULT_SEED));
    let cache = dir.join("slfvk");
    std::fs::create_dir_all(&cache).unwrap();
    write_keyed_slf(&cache.join(key.cache_name("builtin")), &key);
    dir
}

fn run_slfvk(args: &[&str], cache: &Path, display: Option<&str>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_slfvk"));
    // The prepared caches hold the draft plan's `.slf` (`run`'s default is a 60 s budget).
    cmd.arg("run")
        .args(["--quality", "draft"])
        .args(args)
        .env("XDG_CACHE_HOME", cache)
        .env("SLFVK_VALIDATION", common::child_validation())
        .env_remove("WAYLAND_DISPLAY");
    match display {
        Some(d) => cmd.env("DISPLAY", d),
        None => cmd.env_remove("DISPLAY"),
    };
    cmd.output().unwrap()
}

fn text(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

/// Decodes a PNG written by the viewer into (width, height, RGBA bytes).
fn read_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut pixels = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut pixels).unwrap();
    pixels.truncate(info.buffer_size());
    (info.width, info.height, pixels)
}

#[test]
fn headless_without_a_display_writes_the_png_frames() {
    let Some(gpu) = common::gpu("headless_without_a_display_writes_the_png_frames") else {
        return;
    };
    gpu.finish();
    let dir = prepared_cache("headless");
    let frames = dir.join("frames");
    let out = run_slfvk(
        &[
            "--frames",
            "3",
            "--width",
            "64",
            "--height",
            "48",
            "--out",
            frames.to_str().unwrap(),
        ],
        &dir,
        None,
    );
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(
        log.contains("no display") && log.contains("running headless"),
        "{log}"
    );
    assert!(log.contains("headless: 3 frames of 64×48"), "{log}");
    assert!(log.contains("validation: 0 message(s), 0 leaked"), "{log}");
    for i in 0..3 {
        let (w, h, pixels) = read_png(&frames.join(format!("frame-{i:04}.png")));
        assert_eq!((w, h, pixels.len()), (64, 48, 64 * 48 * 4));
    }
    assert!(!frames.join("frame-0003.png").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn headless_when_the_display_cannot_be_opened() {
    let Some(gpu) = common::gpu("headless_when_the_display_cannot_be_opened") else {
        return;
    };
    gpu.finish();
    let Some(unused) = (200..300).find(|n| !Path::new(&format!("/tmp/.X11-unix/X{n}")).exists())
    else {
        panic!("no unused X display number in 200..300");
    };
    let dir = prepared_cache("nodisplay");
    let frames = dir.join("frames");
    let display = format!(":{unused}");
    let out = run_slfvk(
        &[
            "--frames",
            "1",
            "--width",
            "16",
            "--height",
            "16",
            "--out",
            frames.to_str().unwrap(),
        ],
        &dir,
        Some(&display),
    );
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(
        log.contains("cannot connect to the window system") && log.contains("running headless"),
        "{log}"
    );
    assert!(frames.join("frame-0000.png").exists(), "{log}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn run_opens_borderless_fullscreen_at_the_screens_size_by_default() {
    let Some(gpu) = common::gpu("run_opens_fullscreen") else {
        return;
    };
    gpu.finish();
    let Some(xvfb) = common::Xvfb::start() else {
        common::skip("run_opens_fullscreen", common::NO_XVFB, true);
        return;
    };
    let dir = prepared_cache("fullscreen");
    // --width/--height are the windowed size only: the fullscreen window ignores them.
    let out = run_slfvk(
        &["--frames", "3", "--width", "160", "--height", "120"],
        &dir,
        Some(&xvfb.display),
    );
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(!log.contains("headless"), "{log}");
    assert!(log.contains("window: 3 frames presented"), "{log}");
    // Xvfb's screen (tests/common) is 1280×720, and it has no window manager: the window
    // covers it by its own size and position, not by a manager honouring the request.
    assert!(log.contains("swapchain extents: 1280×720\n"), "{log}");
    assert!(
        log.contains("window opened fullscreen (borderless) on"),
        "{log}"
    );
    assert!(log.contains("(1280×720)"), "{log}");
    assert!(log.contains("validation: 0 message(s), 0 leaked"), "{log}");
    drop(xvfb);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn f11_toggles_a_window_to_fullscreen_at_the_screens_size() {
    let Some(gpu) = common::gpu("f11_toggles_fullscreen") else {
        return;
    };
    gpu.finish();
    let Some(xvfb) = common::Xvfb::start() else {
        common::skip("f11_toggles_fullscreen", common::NO_XVFB, true);
        return;
    };
    let dir = prepared_cache("toggle");
    // A 160×120 window, F11 (the test hook presses it) before frame 2: the swapchain follows
    // the window to the screen's 1280×720.
    let out = run_slfvk(
        &[
            "--windowed=160x120",
            "--frames",
            "6",
            "--test-toggle-fullscreen",
            "2",
        ],
        &dir,
        Some(&xvfb.display),
    );
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(log.contains("window opened windowed at 160×120"), "{log}");
    assert!(
        log.contains("swapchain extents: 160×120, 1280×720"),
        "{log}"
    );
    assert!(log.contains("validation: 0 message(s), 0 leaked"), "{log}");
    drop(xvfb);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn run_help_documents_fullscreen_windowed_and_msaa() {
    let out = Command::new(env!("CARGO_BIN_EXE_slfvk"))
        .args(["run", "--help"])
        .output()
        .unwrap();
    let help = text(&out);
    assert!(out.status.success(), "{help}");
    for wanted in [
        "fullscreen",
        "--windowed[=<WxH>]",
        "F11",
        "--msaa",
        "Wayland",
        "headless",
    ] {
        assert!(
            help.contains(wanted),
            "`slfvk run --help` lacks {wanted:?}:\n{help}"
        );
    }
}

/// Channel differences between two RGBA8 images of one size: (largest, fraction above 2).
fn rgb_difference(a: &[u8], b: &[u8]) -> (u8, f64) {
    assert_eq!(a.len(), b.len());
    let mut largest = 0;
    let mut above = 0usize;
    let mut count = 0usize;
    for (p, q) in a.chunks_exact(4).zip(b.chunks_exact(4)) {
        for c in 0..3 {
            let d = p[c].abs_diff(q[c]);
            largest = largest.max(d);
            above += usize::from(d > 2);
            count += 1;
        }
    }
    (largest, above as f64 / count as f64)
}

#[test]
fn window_under_xvfb_presents_resizes_and_its_screenshot_equals_the_offscreen_render() {
    let Some(gpu) = common::gpu("window_under_xvfb") else {
        return;
    };
    let Some(xvfb) = common::Xvfb::start() else {
        common::skip("window_under_xvfb", common::NO_XVFB, true);
        gpu.finish();
        return;
    };
    // A first run with an empty cache bakes and compresses the built-in scene (draft).
    let dir = temp_dir("window");
    let (frames, shots) = (dir.join("frames"), dir.join("shots"));
    let size = ["--width", "200", "--height", "100"];
    let first = run_slfvk(
        &[
            &[
                "--headless",
                "--msaa",
                "1",
                "--frames",
                "1",
                "--out",
                frames.to_str().unwrap(),
            ],
            &size[..],
        ]
        .concat(),
        &dir,
        Some(&xvfb.display),
    );
    let log = text(&first);
    assert!(first.status.success(), "{log}");
    assert!(
        log.contains("no up-to-date .slf") && log.contains("built "),
        "{log}"
    );

    // Then the window: it reuses the cache, starts at 160×120, is resized to 200×100, takes a
    // screenshot from the swapchain image and exits after 12 frames.
    let out = run_slfvk(
        &[
            "--windowed",
            "--msaa",
            "1",
            "--frames",
            "12",
            "--width",
            "160",
            "--height",
            "120",
            "--test-resize",
            "200x100",
            "--screenshot-at",
            "8",
            "--out",
            shots.to_str().unwrap(),
        ],
        &dir,
        Some(&xvfb.display),
    );
    let log = text(&out);
    assert!(out.status.success(), "{log}");
    assert!(
        !log.contains("headless") && !log.contains("baking"),
        "{log}"
    );
    assert!(log.contains("using "), "{log}");
    assert!(log.contains("window: 12 frames presented"), "{log}");
    assert!(log.contains("swapchain extents: 160×120, 200×100"), "{log}");
    assert!(log.contains("window opened windowed at 160×120"), "{log}");
    assert!(log.contains("validation: 0 message(s), 0 leaked"), "{log}");
    drop(xvfb);

    let (w, h, screenshot) = read_png(&shots.join("slfvk-screenshot-0000.png"));
    // (The screenshot and both renders below are of one sample per pixel, `--msaa 1`.)
    assert_eq!((w, h), (200, 100));
    // The headless frame of the same (start) camera went through the same renderer.
    let (_, _, headless) = read_png(&frames.join("frame-0000.png"));
    let (largest, above) = rgb_difference(&screenshot, &headless);
    assert!(
        largest <= 2,
        "screenshot vs headless frame: largest difference {largest}"
    );
    assert_eq!(above, 0.0);

    // And the library's offscreen render of that camera (RGBA8 UNORM, sRGB-encoded by the
    // shader rather than by the hardware: a rounding step apart).
    let scene = builtin_scene();
    // `slfvk run` denoises by default: its `.slf` has the denoised key.
    let key =
        SlfKey::new(&scene, &draft_plan(&scene, DEFAULT_SEED)).denoised(&DenoiseParams::default());
    let slf = SlfReader::open(&dir.join("slfvk").join(key.cache_name("builtin"))).unwrap();
    let terms = slf
        .shapes()
        .iter()
        .map(|(info, _)| info.settings.compression.k)
        .max()
        .unwrap();
    let gpu_scene = GpuScene::upload(&gpu.device, &scene, &slf).unwrap();
    let start = FreeCamera::from_camera(&scene.camera_or_default(None).unwrap(), 1.0);
    let view = View::from_camera(&start.camera(), 2.0, terms, 0.0);
    let offscreen = render_offscreen_frame(&gpu.device, &gpu_scene, 200, 100, &view).unwrap();
    let offscreen: Vec<u8> = offscreen.display.concat();
    let (largest, above) = rgb_difference(&screenshot, &offscreen);
    assert!(
        largest <= 8 && above < 0.01,
        "screenshot vs render_offscreen_frame: largest {largest}, {:.2}% above 2",
        above * 100.0
    );
    drop(gpu_scene);
    gpu.finish();
    std::fs::remove_dir_all(&dir).unwrap();
}
