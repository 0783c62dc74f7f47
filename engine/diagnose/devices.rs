//! `slfvk devices`: every Vulkan device, its driver and API version, and the one slfvk uses.

use crate::gpu::{Instance, InstanceDesc};
use anyhow::Result;
use std::fmt::Write as _;

/// A human-readable listing of the Vulkan devices; the chosen one is marked with `*`.
/// An error (listing the devices) when none is usable.
pub fn devices_report() -> Result<String> {
    let instance = Instance::new(&InstanceDesc::from_env()?)?;
    let adapters = instance.adapters()?;
    let chosen = instance.choose_adapter();
    let mut out = String::new();
    writeln!(out, "Vulkan devices ({}):", adapters.len())?;
    for a in &adapters {
        let mark = match &chosen {
            Ok(c) if c.name == a.name && c.driver_info == a.driver_info => '*',
            _ => ' ',
        };
        writeln!(out, "{mark} {}", a.name)?;
        writeln!(out, "    type:    {}", a.device_type)?;
        writeln!(out, "    driver:  {} ({})", a.driver_name, a.driver_info)?;
        writeln!(out, "    Vulkan:  {}", a.api_version)?;
        writeln!(
            out,
            "    limits:  3D image {}, storage buffer {} MiB, shared memory {} KiB, push constants {} B, \
             sub-texel bits {}",
            a.max_image_dimension_3d,
            a.max_storage_buffer_range >> 20,
            a.max_compute_shared_memory_size >> 10,
            a.max_push_constants_size,
            a.sub_texel_precision_bits
        )?;
        writeln!(
            out,
            "    status:  {}",
            a.unsuitable.as_deref().unwrap_or("usable")
        )?;
    }
    match chosen {
        Ok(c) => writeln!(
            out,
            "slfvk uses: {} (override with SLFVK_DEVICE=<name substring>)",
            c.name
        )?,
        // choose_adapter's error already lists every device and why it is unusable.
        Err(e) => return Err(e),
    }
    Ok(out)
}
