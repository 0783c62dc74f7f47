//! The `slfvk` binary: help, device listing, self-check, and clear errors with exit code 1.

mod common;

use std::process::{Command, Output};

fn slfvk(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_slfvk"));
    cmd.args(args);
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().unwrap()
}

fn text(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

#[test]
fn help_lists_the_subcommands() {
    let out = slfvk(&["--help"], &[]);
    assert!(out.status.success());
    let help = text(&out);
    assert!(
        help.contains("devices") && help.contains("selfcheck"),
        "{help}"
    );
}

#[test]
fn devices_lists_the_chosen_device_with_driver_and_api_version() {
    if common::gpu("devices_lists_the_chosen_device").is_none() {
        return;
    }
    let out = slfvk(&["devices"], &[]);
    let listing = text(&out);
    assert!(out.status.success(), "{listing}");
    assert!(listing.contains("slfvk uses: "), "{listing}");
    assert!(
        listing.lines().any(|l| l.starts_with("* ")),
        "no device marked: {listing}"
    );
    assert!(
        listing.contains("driver:") && listing.contains("Vulkan:  1."),
        "{listing}"
    );
}

#[test]
fn selfcheck_passes_under_the_validation_layer() {
    if common::gpu("selfcheck_passes_under_the_validation_layer").is_none() {
        return;
    }
    let out = slfvk(
        &["selfcheck"],
        &[("SLFVK_VALIDATION", common::child_validation())],
    );
    let report = text(&out);
    assert!(out.status.success(), "{report}");
    assert!(report.contains("validation layer: on"), "{report}");
    assert!(
        report.contains("checks passed; no validation messages, no leaks"),
        "{report}"
    );
}

#[test]
fn a_device_filter_matching_nothing_is_a_clear_error_with_exit_code_1() {
    if common::gpu("a_device_filter_matching_nothing").is_none() {
        return;
    }
    let out = slfvk(&["devices"], &[("SLFVK_DEVICE", "no-such-gpu-xyz")]);
    let message = text(&out);
    assert_eq!(out.status.code(), Some(1), "{message}");
    assert!(
        message.contains("no-such-gpu-xyz") && message.contains("the devices are"),
        "{message}"
    );
}

#[test]
fn no_vulkan_driver_is_a_clear_error_with_exit_code_1() {
    let no_driver = [
        ("VK_ICD_FILENAMES", "/nonexistent/icd.json"),
        ("VK_DRIVER_FILES", "/nonexistent/icd.json"),
    ];
    for command in ["devices", "selfcheck"] {
        let out = slfvk(&[command], &no_driver);
        let message = text(&out);
        assert_eq!(out.status.code(), Some(1), "{command}: {message}");
        assert!(
            message.contains("no Vulkan driver found"),
            "{command}: {message}"
        );
    }
}

#[test]
fn a_bad_validation_setting_is_rejected() {
    let out = slfvk(&["devices"], &[("SLFVK_VALIDATION", "maybe")]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out).contains("SLFVK_VALIDATION=\"maybe\""),
        "{}",
        text(&out)
    );
}
