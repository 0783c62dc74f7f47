//! Every model in the repository (`tests/data/models`) works as a new user runs it (issue 14):
//! `slfvk plan MODEL` excludes no shape, and `slfvk run MODEL --headless --frames 3` with no
//! other flag than a small frame size and a short budget (`--budget 3s`: the run's default is
//! 60 s, too long for a suite that runs ten models; the budget's pilot and choice run on each)
//! bakes it, lit by the white environment where it has no light, compresses it, writes three
//! frames and exits 0,
//! with zero validation messages; each frame shows the model (its pixels are not all one
//! colour).
//!
//! One model per directory (the `.glb` where a directory holds a `.glb` and its `.gltf` twin),
//! so a model added to `tests/data/models` is covered without editing this file.

mod common;

use slfvk::bake::plan::{plan, Quality};
use slfvk::pipeline::{load_scene, DEFAULT_SEED};
use slfvk::slf::settings::SettingsOverrides;
use std::path::{Path, PathBuf};
use std::process::Command;

/// One scene file per model directory: its `.glb`, else its first `.gltf`.
fn repository_models() -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(common::models())
        .expect("reading tests/data/models")
        .map(|e| e.expect("reading tests/data/models").path())
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    dirs.iter()
        .filter_map(|dir| {
            let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
                .expect("reading a model directory")
                .map(|e| e.expect("reading a model directory").path())
                .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("glb" | "gltf")))
                .collect();
            files.sort_by_key(|p| (p.extension().is_some_and(|e| e != "glb"), p.clone()));
            files.into_iter().next()
        })
        .collect()
}

#[test]
fn every_model_plans_without_excluding_a_shape() {
    let models = repository_models();
    assert!(models.len() >= 8, "{models:?}");
    let mut failures = Vec::new();
    for model in &models {
        let planned = load_scene(Some(model), None).and_then(|scene| {
            plan(
                &scene,
                Quality::Draft,
                &SettingsOverrides::default(),
                DEFAULT_SEED,
            )
        });
        match planned {
            Ok(p) if p.excluded.is_empty() && !p.shapes.is_empty() => {}
            Ok(p) => failures.push(format!("{}: excluded {:?}", model.display(), p.excluded)),
            Err(e) => failures.push(format!("{}: {e:#}", model.display())),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// `slfvk run MODEL --headless --frames 3` in a fresh cache; the log, or the failure.
fn run_headless(model: &Path, dir: &common::TempDir) -> Result<String, String> {
    let frames = dir.file("frames");
    let out = Command::new(env!("CARGO_BIN_EXE_slfvk"))
        .arg("run")
        .arg(model)
        .args([
            "--headless",
            "--budget",
            "3s",
            "--frames",
            "3",
            "--width",
            "48",
            "--height",
            "36",
        ])
        .arg("--out")
        .arg(&frames)
        .env("XDG_CACHE_HOME", dir.file("cache"))
        .env("SLFVK_VALIDATION", common::child_validation())
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .map_err(|e| format!("spawning slfvk: {e}"))?;
    let log =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    if !out.status.success() {
        return Err(format!("exit {:?}\n{log}", out.status.code()));
    }
    if !log.contains("validation: 0 message(s), 0 leaked") || log.contains("excluded") {
        return Err(log);
    }
    for i in 0..3 {
        let path = frames.join(format!("frame-{i:04}.png"));
        let pixels = read_rgba(&path)?;
        let first = &pixels[..4];
        if pixels.chunks_exact(4).all(|p| p == first) {
            return Err(format!(
                "{}: every pixel is {first:?}\n{log}",
                path.display()
            ));
        }
    }
    Ok(log)
}

fn read_rgba(path: &Path) -> Result<Vec<u8>, String> {
    let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut pixels = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader
        .next_frame(&mut pixels)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    pixels.truncate(info.buffer_size());
    Ok(pixels)
}

#[test]
fn every_model_runs_headless_with_no_flag() {
    let Some(gpu) = common::gpu("every_model_runs_headless_with_no_flag") else {
        return;
    };
    gpu.finish();
    let mut failures = Vec::new();
    for model in repository_models() {
        let dir = common::TempDir::new("model-run");
        match run_headless(&model, &dir) {
            Ok(log) => eprintln!("{}: ok\n{log}", model.display()),
            Err(why) => failures.push(format!("{}: {why}", model.display())),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}
