//! `tools/gpu-bench.sh --small` end to end on this machine's device (lavapipe in CI): the
//! already built debug binary (`SLFVK_BIN`), no test targets (`GPU_TESTS=` — the suite runs
//! them itself, and a cargo inside a cargo test would wait on the build lock), `bench fps` on
//! synthetic small maps at f16 and f32, `bench cpca` on a small matrix; then the JSON and
//! markdown it writes are read back: every step exited 0, both FPS reports carry latency,
//! throughput, bytes per pixel and the measured bandwidth for k = 1, 2, 4, 8.

mod common;

use std::path::Path;
use std::process::Command;

#[test]
fn gpu_bench_script_runs_end_to_end_at_small_sizes() {
    let Some(gpu) = common::gpu("gpu_bench_script_runs_end_to_end_at_small_sizes") else {
        return;
    };
    gpu.finish();
    let dir = common::TempDir::new("gpu-bench");
    let out = dir.file("out");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/gpu-bench.sh");
    let started = std::time::Instant::now();
    let run = Command::new("bash")
        .arg(&script)
        .args(["--small", "--out"])
        .arg(&out)
        .env("SLFVK_BIN", env!("CARGO_BIN_EXE_slfvk"))
        .env("GPU_TESTS", "")
        .env("SLFVK_VALIDATION", common::child_validation())
        .output()
        .unwrap();
    let log =
        String::from_utf8_lossy(&run.stdout).into_owned() + &String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{log}");
    eprintln!(
        "gpu-bench.sh --small: {:.1} s\n{log}",
        started.elapsed().as_secs_f64()
    );

    let text = std::fs::read_to_string(out.join("gpu-bench.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(json["small"], true);
    let steps = json["steps"].as_array().unwrap();
    let names: Vec<&str> = steps.iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["devices", "selfcheck", "fps-f16", "fps-f32", "cpca"]
    );
    for step in steps {
        assert_eq!(step["exit"], 0, "{step}");
    }
    for precision in ["f16", "f32"] {
        let fps = &json[format!("fps_{precision}")];
        assert!(fps["bandwidth_gbs"].as_f64().unwrap() > 0.0, "{fps}");
        assert!(fps["in_flight"].as_u64().unwrap() >= 2, "{fps}");
        let rows = fps["rows"].as_array().unwrap();
        let terms: Vec<u64> = rows.iter().map(|r| r["terms"].as_u64().unwrap()).collect();
        assert_eq!(terms, [1, 2, 4, 8]);
        for row in rows {
            for key in [
                "latency_fps",
                "throughput_fps",
                "latency_ms",
                "throughput_ms",
            ] {
                assert!(row[key].as_f64().unwrap() > 0.0, "{key}: {row}");
            }
            assert!(row["bytes_per_pixel"].as_u64().unwrap() > 0, "{row}");
        }
        // More terms fetch more bytes; f32 maps twice the f16 maps' map bytes.
        let bytes: Vec<u64> = rows
            .iter()
            .map(|r| r["bytes_per_pixel"].as_u64().unwrap())
            .collect();
        assert!(bytes.windows(2).all(|w| w[0] < w[1]), "{bytes:?}");
    }
    let markdown = std::fs::read_to_string(out.join("gpu-bench.md")).unwrap();
    for section in [
        "## devices",
        "## selfcheck",
        "## fps-f16",
        "## fps-f32",
        "## cpca",
    ] {
        assert!(markdown.contains(section), "{markdown}");
    }
}
