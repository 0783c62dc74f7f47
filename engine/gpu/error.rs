//! Vulkan result codes as errors; a lost device gets its own message and type.

use ash::vk;
use std::fmt;

/// The device was lost (driver crash, GPU reset, hang detection). Nothing on it can be used
/// again; the message says so instead of surfacing a bare `ERROR_DEVICE_LOST`.
#[derive(Debug, Default)]
pub struct DeviceLost {
    /// What was being done, outermost first ("compressing", "waiting for GPU work"), once
    /// [`explain_device_lost`] has collected it.
    pub during: Vec<String>,
}

impl fmt::Display for DeviceLost {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("the GPU device was lost (driver reset or crash)")?;
        if !self.during.is_empty() {
            write!(f, " while {}", self.during.join(": "))?;
        }
        f.write_str(
            "; the GPU work in flight is gone and the device cannot be used again: run the \
             command again (SLFVK_DEVICE=<name> picks another device)",
        )
    }
}

impl std::error::Error for DeviceLost {}

/// Converts a Vulkan result into an error, giving `ERROR_DEVICE_LOST` its own type.
pub(crate) fn vk_error(result: vk::Result) -> anyhow::Error {
    if result == vk::Result::ERROR_DEVICE_LOST {
        anyhow::Error::new(DeviceLost::default())
    } else {
        anyhow::Error::new(result)
    }
}

/// Whether `error` (or anything in its context chain) is a lost device.
pub fn is_device_lost(error: &anyhow::Error) -> bool {
    error.chain().any(|e| e.is::<DeviceLost>())
}

/// A lost device's error as one message that leads with the loss and says what was being
/// done (the context the error gathered on its way up, outermost first), instead of the loss
/// being the last item of a long context chain. Any other error is returned as it is.
pub fn explain_device_lost(error: anyhow::Error) -> anyhow::Error {
    if !is_device_lost(&error) {
        return error;
    }
    let during = error
        .chain()
        .take_while(|e| !e.is::<DeviceLost>())
        .map(|e| e.to_string())
        .collect();
    anyhow::Error::new(DeviceLost { during })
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
