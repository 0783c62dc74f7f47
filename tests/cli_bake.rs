//! The bake-side commands of `slfvk` end to end: plan, bake, probe, render, export-scene,
//! with the built-in scene by default, and clear errors (exit code 1) on bad input.

mod common;

use common::models;
use std::path::PathBuf;
use std::process::{Command, Output};

fn slfvk(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slfvk"))
        .args(args)
        .output()
        .unwrap()
}

fn text(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("slfvk-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn plan_of_the_built_in_scene_lists_every_shape_with_reasons_and_effects() {
    let out = slfvk(&["plan", "--quality", "draft"]);
    let plan = text(&out);
    assert!(out.status.success(), "{plan}");
    for needle in [
        "left_wall",
        "torus",
        "blue_sphere",
        "pink_sphere",
        "light",
        "effects: area lights on",
        "one direction per point",
        "GGX lobe",
        "texel density 26.0 texels/m",
        "X×Y 52² from 4.000 m² at 26.0 texels/m",
    ] {
        assert!(plan.contains(needle), "missing {needle:?} in\n{plan}");
    }
}

#[test]
fn a_scene_without_light_plans_and_bakes_in_the_white_environment_with_a_notice() {
    // The built-in scene with its lamp switched off, as glTF. (No model in tests/data/models
    // is both unlit and bakeable yet: their UVs tile or overlap until lightmap UVs are
    // generated; Box.gltf, unlit and without UVs, plans in `bad_environments…` below.)
    let dir = temp_dir("no-light");
    let mut scene = slfvk::scene::builtin::builtin_scene();
    for m in &mut scene.materials {
        m.emissive = glam::Vec3::ZERO;
    }
    let gltf = dir.join("unlit.gltf");
    slfvk::scene::export::export(&scene, &gltf).unwrap();
    let unlit = gltf.to_str().unwrap();
    let out = slfvk(&["plan", unlit, "--quality", "draft"]);
    assert!(out.status.success(), "{}", text(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let notices: Vec<&str> = stderr.lines().filter(|l| l.contains("notice")).collect();
    assert_eq!(notices.len(), 1, "one notice line:\n{stderr}");
    assert!(notices[0].contains("no light") && notices[0].contains("white environment"));
    assert!(text(&out).contains("environment on"), "{}", text(&out));
    assert!(!text(&out).contains("excluded"), "{}", text(&out));
    let raw = dir.join("unlit.slfraw");
    let out = slfvk(&[
        "bake",
        unlit,
        "--quality",
        "draft",
        "-o",
        raw.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("white environment"), "{}", text(&out));
    // The environment is part of the scene: the header's scene hash differs with --env-scale.
    let info = |path: &std::path::Path| text(&slfvk(&["info", path.to_str().unwrap()]));
    let dim = raw.with_file_name("dim.slfraw");
    let out = slfvk(&[
        "bake",
        unlit,
        "--quality",
        "draft",
        "--env",
        "white",
        "--env-scale",
        "0.5",
        "-o",
        dim.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(
        !text(&out).contains("notice"),
        "--env given: no notice\n{}",
        text(&out)
    );
    let hash = |info: &str| {
        let after = info.split_once(", scene ")?.1;
        after.split(',').next().map(str::to_owned)
    };
    let (a, b) = (info(&raw), info(&dim));
    assert!(hash(&a).is_some(), "info names the scene hash:\n{a}");
    assert_ne!(hash(&a), hash(&b), "{a}\n{b}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_environments_and_a_bad_quality_are_errors_with_exit_code_1() {
    for (args, needle) in [
        (
            &["--env", "map.png"][..],
            "expected white, sky or an .exr/.hdr",
        ),
        (&["--env", "/nonexistent/map.exr"], "/nonexistent/map.exr"),
        (
            &["--env", "white", "--turbidity", "3"],
            "apply to --env sky only",
        ),
        (&["--env", "sky", "--turbidity", "20"], "turbidity 20"),
        (&["--env", "sky", "--sun-elevation=-5"], "above the horizon"),
    ] {
        let out = slfvk(&[&["plan"][..], args].concat());
        assert_eq!(out.status.code(), Some(1), "{}", text(&out));
        assert!(text(&out).contains(needle), "{args:?}: {}", text(&out));
    }
    let out = slfvk(&[
        "plan",
        "--env",
        "sky",
        "--sun-elevation",
        "30",
        "--quality",
        "draft",
    ]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("environment on"), "{}", text(&out));
    // Unlit and without UVs: planned (in the white environment), its one shape excluded.
    let no_light = models().join("Box-Embedded/Box.gltf");
    let out = slfvk(&["plan", no_light.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("white environment"), "{}", text(&out));
    let out = slfvk(&["plan", "--quality", "ultra"]);
    assert_eq!(out.status.code(), Some(1));
    for needle in ["'ultra'", "possible values: draft, preview, final, paper"] {
        assert!(text(&out).contains(needle), "{}", text(&out));
    }
    let out = slfvk(&["plan", "/nonexistent/scene.gltf"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out).contains("/nonexistent/scene.gltf"),
        "{}",
        text(&out)
    );
}

#[test]
fn export_then_bake_the_exported_scene() {
    let dir = temp_dir("export");
    let gltf = dir.join("default.gltf");
    let out = slfvk(&["export-scene", "-o", gltf.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out));
    let raw = dir.join("scene.slfraw");
    let args = [
        "bake",
        gltf.to_str().unwrap(),
        "-o",
        raw.to_str().unwrap(),
        "--quality",
        "draft",
        "--x",
        "4",
        "--y",
        "4",
        "--spp",
        "1",
    ];
    let out = slfvk(&args);
    assert!(out.status.success(), "{}", text(&out));
    assert!(text(&out).contains("rows baked"), "{}", text(&out));
    let reader = slfvk::slf::raw::RawReader::open(&raw).unwrap();
    assert_eq!(reader.header().shapes.len(), 9);
    assert!(reader
        .header()
        .shapes
        .iter()
        .all(|s| s.settings.grid.x == 4 && s.settings.grid.y == 4));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn probe_answers_points_on_surfaces_and_names_a_row_off_every_surface() {
    let dir = temp_dir("probe");
    let rays = dir.join("rays.csv");
    let output = dir.join("out.csv");
    // The built-in floor is y = 0 inside x, z ∈ [−1, 1]; the light hangs below y = 2.
    std::fs::write(&rays, "x,y,z,dx,dy,dz\n0.2,0,0.3,0,1,0\n0.2,0,0.3,0,-1,0\n").unwrap();
    let args = [
        "probe",
        "--rays",
        rays.to_str().unwrap(),
        "--reference",
        "--spp",
        "64",
        "-o",
        output.to_str().unwrap(),
    ];
    let out = slfvk(&args);
    assert!(out.status.success(), "{}", text(&out));
    let csv = std::fs::read_to_string(&output).unwrap();
    let rows: Vec<Vec<f32>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(csv.lines().next(), Some("x,y,z,dx,dy,dz,r,g,b"));
    assert!(rows[0][6] > 0.0 && rows[0][7] > 0.0, "lit floor: {csv}");
    assert_eq!(
        &rows[1][6..],
        &[0.0, 0.0, 0.0],
        "below an opaque floor: {csv}"
    );

    std::fs::write(
        &rays,
        "x,y,z,dx,dy,dz\n0.2,0,0.3,0,1,0\n0.2,0.5,0.3,0,1,0\n",
    )
    .unwrap();
    let out = slfvk(&args);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out).contains("row 2"), "{}", text(&out));
    std::fs::write(&rays, "x,y,z\n1,2,3\n").unwrap();
    let out = slfvk(&args);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out).contains("expected x,y,z,dx,dy,dz"),
        "{}",
        text(&out)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn reference_render_writes_png_and_exr_and_refuses_zero_sizes() {
    let dir = temp_dir("render");
    for name in ["img.png", "img.exr"] {
        let path = dir.join(name);
        let out = slfvk(&[
            "render",
            "--reference",
            "--width",
            "16",
            "--height",
            "12",
            "--spp",
            "2",
            "-o",
            path.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", text(&out));
        let bytes = std::fs::read(&path).unwrap();
        let magic: &[u8] = if name.ends_with("png") {
            b"\x89PNG"
        } else {
            &[0x76, 0x2f, 0x31, 0x01]
        };
        assert_eq!(&bytes[..4], magic, "{name}");
    }
    let path = dir.join("zero.png");
    let out = slfvk(&[
        "render",
        "--reference",
        "--width",
        "0",
        "-o",
        path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(!path.exists());
    let out = slfvk(&[
        "render",
        "--reference",
        "--camera",
        "7",
        "-o",
        path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out).contains("--camera 7"), "{}", text(&out));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn compress_then_info_then_probe_the_compressed_file() {
    let dir = temp_dir("compress");
    let raw = dir.join("b.slfraw");
    let slf = dir.join("b.slf");
    let bake = [
        "bake",
        "-o",
        raw.to_str().unwrap(),
        "--quality",
        "draft",
        "--x",
        "6",
        "--y",
        "6",
        "--spp",
        "1",
    ];
    assert!(slfvk(&bake).status.success());
    // The bake's record: what its pilot predicted beside what it achieved.
    let info = text(&slfvk(&["info", raw.to_str().unwrap()]));
    for needle in [
        "record: pilot",
        "predicted",
        "achieved",
        "error per cell median",
    ] {
        assert!(info.contains(needle), "missing {needle:?}:\n{info}");
    }
    let out = slfvk(&[
        "compress",
        raw.to_str().unwrap(),
        "-o",
        slf.to_str().unwrap(),
        "--backend",
        "cpu",
        "--terms",
        "2",
        "--clusters",
        "3",
        "--shape",
        "blue_sphere/blue_sphere#0",
    ]);
    let report = text(&out);
    assert!(out.status.success(), "{report}");
    for needle in [
        "Eq. 2.5",
        "ratio",
        "Eq. 2.4 error",
        "relative RMSE",
        "PSNR",
        "f16 relative RMSE",
        "kmeans",
    ] {
        assert!(report.contains(needle), "missing {needle:?}:\n{report}");
    }
    assert!(
        report.contains(
            "blue_sphere/blue_sphere#0 (6×6 points, 22×22 directions on the reflected map, k=2, η=3"
        ),
        "{report}"
    );
    let out = slfvk(&["info", slf.to_str().unwrap()]);
    assert!(
        out.status.success() && text(&out).contains("compressed, F32"),
        "{}",
        text(&out)
    );
    let out = slfvk(&["info", raw.to_str().unwrap()]);
    assert!(
        out.status.success() && text(&out).contains("raw bake, quality draft"),
        "{}",
        text(&out)
    );
    let rays = dir.join("rays.csv");
    std::fs::write(&rays, "x,y,z,dx,dy,dz\n-0.6,0,-0.6,0,1,0\n").unwrap();
    let answer = |source: &str, file: &PathBuf| {
        let output = dir.join(format!("{source}.csv"));
        let out = slfvk(&[
            "probe",
            "--rays",
            rays.to_str().unwrap(),
            source,
            file.to_str().unwrap(),
            "-o",
            output.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", text(&out));
        std::fs::read_to_string(&output).unwrap()
    };
    // A diffuse floor: k = 1, η = 1 reconstructs the raw data exactly.
    assert_eq!(answer("--slf", &slf), answer("--slfraw", &raw));
    let out = slfvk(&[
        "compress",
        raw.to_str().unwrap(),
        "-o",
        slf.to_str().unwrap(),
        "--backend",
        "tpu",
    ]);
    assert_eq!(out.status.code(), Some(1));
    let out = slfvk(&[
        "compress",
        raw.to_str().unwrap(),
        "-o",
        slf.to_str().unwrap(),
        "--backend",
        "cpu",
        "--shape",
        "nope",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out).contains("no shape \"nope\""), "{}", text(&out));
    std::fs::remove_dir_all(&dir).unwrap();
}
