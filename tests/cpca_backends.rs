//! The two CPCA backends on the same input (lavapipe in CI, under the validation layer): a
//! Gram dimension above the shaders' reduce width (256) against the CPU, a real bake (the
//! built-in scene at draft, cut small) whose per-shape Eq. 2.4 errors agree within 1e-3
//! relative, the GPU's output identical on a second run, and `slfvk compress` choosing its
//! backend by the device (`auto`: the CPU on lavapipe) and running to success with `gpu`.

mod common;

use slfvk::cpca::{self, CpcaParams, ShapeMatrix};
use slfvk::gpu::DeviceType;
use slfvk::pipeline::{compress_file, Backend, CompressOptions, CompressReport, TermsOverride};
use slfvk::scene::builtin::builtin_scene;
use slfvk::slf::compressed::SlfReader;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// m × n RGB rows: a mean, `rank` smooth patterns with weights 1/(t+1)² and a little noise;
/// deterministic.
fn low_rank(m: usize, n: usize, rank: usize, seed: u64) -> Vec<f32> {
    let mut rng = common::Rng(seed);
    let patterns: Vec<Vec<f32>> = (0..rank).map(|_| rng.floats(n * 3, -1.0, 1.0)).collect();
    let mut data = Vec::with_capacity(m * n * 3);
    for _ in 0..m {
        let offset = rng.float(1.0, 2.0);
        let weights: Vec<f32> = (0..rank)
            .map(|t| rng.float(-1.0, 1.0) / ((t + 1) * (t + 1)) as f32)
            .collect();
        for i in 0..n * 3 {
            let v: f32 = weights.iter().zip(&patterns).map(|(w, p)| w * p[i]).sum();
            data.push(offset + v + 1e-3 * rng.float(-1.0, 1.0));
        }
    }
    data
}

#[test]
fn gram_dimensions_above_the_reduce_width_match_the_cpu() {
    let Some(gpu) = common::gpu("gram_dimensions_above_the_reduce_width_match_the_cpu") else {
        return;
    };
    // G Gᵀ of 300 rows (m < n) and Gᵀ G of 272 columns (m ≥ n): both above 256.
    for (m, n, k) in [(300, 320, 4), (560, 272, 5)] {
        let data = low_rank(m, n, 12, m as u64);
        let matrix = ShapeMatrix {
            name: "wide gram",
            rows: m,
            columns: n,
            data: &data,
        };
        let params = CpcaParams::new(k, 1);
        let (cpu, _) = cpca::cpu::compress(&matrix, &params).unwrap();
        let (on_gpu, report) = cpca::gpu::compress(&gpu.device, &matrix, &params).unwrap();
        assert!(report.warnings.is_empty(), "{:?}", report.warnings);
        let a = cpca::cpu::error_stats(&matrix, &cpu).eq24_error;
        let b = cpca::cpu::error_stats(&matrix, &on_gpu).eq24_error;
        let relative = (b - a) / a;
        eprintln!("{m}×{n}, k {k}: Eq. 2.4 CPU {a:.6e}, GPU {b:.6e} ({relative:.2e} relative)");
        assert!(
            relative.abs() <= 1e-4,
            "{m}×{n}: GPU Eq. 2.4 error {b:.6e} vs CPU {a:.6e} ({relative:.2e} relative)"
        );
    }
    gpu.finish();
}

/// The built-in scene baked at draft with 16 × 16 texels per shape and 1 spp (seconds).
fn small_bake(dir: &Path) -> PathBuf {
    let raw = dir.join("scene.slfraw");
    common::bake::small_builtin_bake(&raw, 16);
    raw
}

/// Larger k and η than the draft plan's, so that the PCA has work on every glossy shape.
fn options(backend: Backend, device: Option<Arc<slfvk::gpu::Device>>) -> CompressOptions {
    CompressOptions {
        device,
        overrides: vec![TermsOverride {
            shape: None,
            terms: Some(6),
            clusters: Some(4),
        }],
        ..CompressOptions::new(backend).with_scene(Arc::new(builtin_scene()))
    }
}

fn compress(raw: &Path, slf: &Path, options: &CompressOptions) -> CompressReport {
    compress_file(raw, slf, options, &AtomicBool::new(false)).unwrap()
}

#[test]
fn a_real_bake_gives_the_same_errors_on_both_backends_and_the_same_file_twice_on_the_gpu() {
    let test = "a_real_bake_gives_the_same_errors_on_both_backends";
    let Some(gpu) = common::gpu(test) else {
        return;
    };
    let dir = common::TempDir::new("cpca-backends");
    let raw = small_bake(&dir.0);
    let cpu = compress(&raw, &dir.file("cpu.slf"), &options(Backend::Cpu, None));
    let gpu_options = options(Backend::Gpu, Some(gpu.device.clone()));
    let (first, second) = (dir.file("gpu1.slf"), dir.file("gpu2.slf"));
    let on_gpu = compress(&raw, &first, &gpu_options);
    assert!(
        !on_gpu.notes.iter().any(|(_, n)| n.contains("cap")),
        "{:?}",
        on_gpu.notes
    );
    let mut compared = 0;
    for ((info, a), (_, b)) in cpu.shapes.iter().zip(&on_gpu.shapes) {
        let relative = (b.eq24_error - a.eq24_error) / a.eq24_error.max(f64::MIN_POSITIVE);
        eprintln!(
            "{} (k {}, η {}): Eq. 2.4 CPU {:.6e}, GPU {:.6e} ({relative:.2e} relative)",
            info.name,
            info.settings.compression.k,
            info.settings.compression.clusters,
            a.eq24_error,
            b.eq24_error
        );
        if info.settings.compression.k > 0 {
            compared += 1;
            assert!(
                relative.abs() <= 1e-3,
                "{}: GPU Eq. 2.4 error {:.6e} vs CPU {:.6e} ({relative:.2e} relative)",
                info.name,
                b.eq24_error,
                a.eq24_error
            );
        }
    }
    assert!(compared > 0, "no shape of the bake has PCA terms");

    // The same bake again: the same maps and figures, bit for bit, and without the stage
    // times (the only bytes two runs differ in) the same file byte for byte.
    compress(&raw, &second, &gpu_options);
    let reproducible = CompressOptions {
        stage_times: false,
        ..gpu_options.clone()
    };
    let (third, fourth) = (dir.file("gpu3.slf"), dir.file("gpu4.slf"));
    compress(&raw, &third, &reproducible);
    compress(&raw, &fourth, &reproducible);
    assert!(
        std::fs::read(&third).unwrap() == std::fs::read(&fourth).unwrap(),
        "two reproducible GPU compressions of one bake differ"
    );
    drop(reproducible);
    let (a, b) = (
        SlfReader::open(&first).unwrap(),
        SlfReader::open(&second).unwrap(),
    );
    assert_eq!(a.shapes().len(), b.shapes().len());
    for index in 0..a.shapes().len() {
        let (x, y) = (a.read_shape(index).unwrap(), b.read_shape(index).unwrap());
        let name = &x.info.name;
        let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(x.data.cluster_of, y.data.cluster_of, "{name}: cluster ids");
        assert_eq!(bits(&x.data.mean), bits(&y.data.mean), "{name}: mean map");
        assert_eq!(
            bits(&x.data.surface),
            bits(&y.data.surface),
            "{name}: surface map"
        );
        assert_eq!(bits(&x.data.view), bits(&y.data.view), "{name}: view maps");
        assert_eq!(
            x.figures.eq24_error.to_bits(),
            y.figures.eq24_error.to_bits(),
            "{name}: Eq. 2.4 error"
        );
    }
    drop(gpu_options);
    gpu.finish();
}

#[test]
fn slfvk_compress_chooses_its_backend_by_the_device() {
    let test = "slfvk_compress_chooses_its_backend_by_the_device";
    let Some(gpu) = common::gpu(test) else {
        return;
    };
    let cpu_device = gpu.device.adapter().device_type == DeviceType::Cpu;
    gpu.finish();
    let dir = common::TempDir::new("cpca-backend-cli");
    let raw = small_bake(&dir.0);
    let run = |backend: Option<&str>, out: &str| {
        let mut command = Command::new(env!("CARGO_BIN_EXE_slfvk"));
        command
            .arg("compress")
            .arg(&raw)
            .arg("-o")
            .arg(dir.file(out))
            .args(["--terms", "4", "--clusters", "2"])
            .env("SLFVK_VALIDATION", common::child_validation());
        if let Some(backend) = backend {
            command.args(["--backend", backend]);
        }
        let output = command.output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr).to_string();
        assert!(
            output.status.success(),
            "slfvk compress {backend:?}: {stderr}"
        );
        stderr
    };
    let auto = run(None, "auto.slf");
    let expected = if cpu_device {
        "compress: CPU backend (auto: "
    } else {
        "compress: GPU backend on "
    };
    assert!(auto.contains(expected), "auto said: {auto}");
    assert!(auto.contains("auto: "), "auto said: {auto}");
    let forced = run(Some("gpu"), "gpu.slf");
    assert!(
        forced.contains("compress: GPU backend on ") && forced.contains("(asked for)"),
        "--backend gpu said: {forced}"
    );
    let cpu = run(Some("cpu"), "cpu.slf");
    assert!(cpu.contains("compress: CPU backend (asked for)"), "{cpu}");
}

#[test]
fn bench_cpca_on_the_gpu_backend_prints_each_stages_gpu_time() {
    let test = "bench_cpca_on_the_gpu_backend_prints_each_stages_gpu_time";
    let Some(gpu) = common::gpu(test) else {
        return;
    };
    let cpu_device = gpu.device.adapter().device_type == DeviceType::Cpu;
    let timestamps = gpu.device.adapter().timestamp_period_ns.is_some();
    gpu.finish();
    let output = Command::new(env!("CARGO_BIN_EXE_slfvk"))
        .args(["bench", "cpca", "--backend", "gpu", "--rows", "512"])
        .args(["--columns", "48", "--terms", "3", "--clusters", "4"])
        .env("SLFVK_VALIDATION", common::child_validation())
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr),
    );
    assert!(output.status.success(), "{stdout}\n{stderr}");
    for needle in [
        "k-means assignment",
        "pca",
        "block power iterations",
        "Eq. 2.4 error",
    ] {
        assert!(stdout.contains(needle), "missing {needle:?}:\n{stdout}");
    }
    if timestamps {
        assert!(stdout.contains("GPU ms per stage (timestamps)"), "{stdout}");
        assert!(stdout.contains("power iteration (A X)"), "{stdout}");
    }
    assert_eq!(stdout.contains("is a CPU device"), cpu_device, "{stdout}");
}

#[test]
fn a_power_iteration_stopped_by_its_cap_is_a_warning_naming_the_cluster() {
    let Some(gpu) = common::gpu("a_power_iteration_stopped_by_its_cap_is_a_warning") else {
        return;
    };
    let data = low_rank(64, 24, 8, 5);
    let matrix = ShapeMatrix {
        name: "capped",
        rows: 64,
        columns: 24,
        data: &data,
    };
    let params = CpcaParams {
        max_power_iterations: 1,
        ..CpcaParams::new(3, 2)
    };
    let (_, report) = cpca::gpu::compress(&gpu.device, &matrix, &params).unwrap();
    assert!(!report.warnings.is_empty(), "no warning at a cap of 1 step");
    for warning in &report.warnings {
        assert!(
            warning.contains("shape \"capped\", cluster ")
                && warning.contains(", channel ")
                && warning.contains("cap of 1 steps"),
            "{warning}"
        );
    }
    gpu.finish();
}
