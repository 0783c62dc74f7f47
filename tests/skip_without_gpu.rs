//! The GPU-test harness without a Vulkan driver: a visible SKIP line and a pass by default, a
//! failure under `SLFVK_REQUIRE_GPU=1`. Runs this test binary again as a child process with
//! the loader pointed at no driver, filtered to one GPU test.

mod common;

use std::process::Command;

#[test]
fn gpu_probe() {
    // The child's subject: a GPU test like any other.
    if let Some(gpu) = common::gpu("gpu_probe") {
        gpu.finish();
    }
}

fn run_probe_without_driver(require_gpu: bool) -> std::process::Output {
    let mut child = Command::new(std::env::current_exe().unwrap());
    child
        .args(["--exact", "gpu_probe", "--test-threads", "1"])
        .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
        .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
        .env_remove("SLFVK_REQUIRE_GPU");
    if require_gpu {
        child.env("SLFVK_REQUIRE_GPU", "1");
    }
    child.output().unwrap()
}

#[test]
fn without_a_driver_gpu_tests_print_skip_and_pass() {
    let out = run_probe_without_driver(false);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("SKIP gpu_probe: no Vulkan device"),
        "{stderr}"
    );
}

#[test]
fn without_a_driver_gpu_tests_fail_when_a_gpu_is_required() {
    let out = run_probe_without_driver(true);
    let text = String::from_utf8_lossy(&out.stdout) + String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{text}");
    assert!(
        text.contains("SLFVK_REQUIRE_GPU=1 but no Vulkan device"),
        "{text}"
    );
}
