//! Vulkan result codes as errors; a lost device gets its own message and type.

use ash::vk;
use std::fmt;

/// The device was lost (driver crash, GPU reset, hang detection). Nothing on it can be used
/// again; the message says so instead of surfacing a bare `ERROR_DEVICE_LOST`.
#[derive(Debug)]
pub struct DeviceLost;

impl fmt::Display for DeviceLost {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(
            "the Vulkan device was lost (driver reset or crash); the GPU work in flight is \
             gone and the device cannot be used again: restart the command",
        )
    }
}

impl std::error::Error for DeviceLost {}

/// Converts a Vulkan result into an error, giving `ERROR_DEVICE_LOST` its own type.
pub(crate) fn vk_error(result: vk::Result) -> anyhow::Error {
    if result == vk::Result::ERROR_DEVICE_LOST {
        anyhow::Error::new(DeviceLost)
    } else {
        anyhow::Error::new(result)
    }
}

/// Whether `error` (or anything in its context chain) is a lost device.
pub fn is_device_lost(error: &anyhow::Error) -> bool {
    error.chain().any(|e| e.is::<DeviceLost>())
}

/// No Vulkan device is usable: the loader or a driver is missing, or every device lacks what
/// slfvk needs. Tests skip on this (and only this) error; everything else is a failure.
#[derive(Debug)]
pub struct NoDevice(pub String);

impl fmt::Display for NoDevice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for NoDevice {}

/// Whether `error` (or anything in its context chain) says no Vulkan device is usable.
pub fn is_no_device(error: &anyhow::Error) -> bool {
    error.chain().any(|e| e.is::<NoDevice>())
}
