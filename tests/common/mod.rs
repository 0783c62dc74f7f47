//! The GPU-test harness: a device with the validation layer required, a visible SKIP line
//! when no Vulkan device exists (a failure under `SLFVK_REQUIRE_GPU=1`), and a teardown that
//! fails the test on any validation message or leaked allocation.
#![allow(dead_code)] // each test target uses a different part of the harness

use slfvk::gpu::{is_no_device, Device, Diagnostics, Instance, InstanceDesc, Validation};
use std::io::Write as _;
use std::sync::Arc;

/// A device for one test; call [`GpuTest::finish`] at the end.
pub struct GpuTest {
    pub device: Arc<Device>,
    diagnostics: Arc<Diagnostics>,
}

impl GpuTest {
    /// Tears the device down and asserts that the validation layer and the allocator reported
    /// nothing (the layer reports leaked objects only at device destruction).
    pub fn finish(self) {
        let diagnostics = self.diagnostics;
        assert_eq!(
            Arc::strong_count(&self.device),
            1,
            "a resource still holds the device"
        );
        drop(self.device);
        if let Err(e) = diagnostics.check_clean() {
            panic!("{e:#}");
        }
    }
}

/// Opens the default device with validation required (`SLFVK_VALIDATION=sync` adds
/// synchronization validation), or prints a SKIP line and returns `None` when there is none.
pub fn gpu(test: &str) -> Option<GpuTest> {
    match open() {
        Ok(device) => {
            let diagnostics = device.diagnostics();
            Some(GpuTest {
                device,
                diagnostics,
            })
        }
        Err(e) if is_no_device(&e) => {
            if std::env::var("SLFVK_REQUIRE_GPU").as_deref() == Ok("1") {
                panic!("SLFVK_REQUIRE_GPU=1 but no Vulkan device: {e:#}");
            }
            // Written to the real stderr, not the captured test output, so it shows.
            let _ = writeln!(
                std::io::stderr(),
                "SKIP {test}: no Vulkan device ({e:#}); SLFVK_REQUIRE_GPU=1 makes this a failure"
            );
            None
        }
        Err(e) => panic!("{test}: cannot open the GPU: {e:#}"),
    }
}

/// The `SLFVK_VALIDATION` for a spawned `slfvk` that must run under the validation layer:
/// `sync` in the synchronization-validation pass of `tools/test.sh`, else `required`.
pub fn child_validation() -> &'static str {
    match std::env::var("SLFVK_VALIDATION").as_deref() {
        Ok("sync") => "sync",
        _ => "required",
    }
}

fn open() -> anyhow::Result<Arc<Device>> {
    let mut desc = InstanceDesc::from_env()?;
    desc.validation = Validation::Required;
    let instance = Instance::new(&desc)?;
    let adapter = instance.choose_adapter()?;
    Device::new(instance, &adapter)
}
