//! Physical devices: what each offers, whether slfvk can use it, and which one to pick.
//!
//! Order of preference: discrete > integrated > virtual > CPU (lavapipe) > other, first
//! enumerated wins a tie. `SLFVK_DEVICE=<substring>` picks by name (case-insensitive) instead.

use super::error::NoDevice;
use super::instance::{version_string, Instance};
use anyhow::{bail, Result};
use ash::vk;
use std::fmt;

/// The kind of a physical device, in order of preference (best first).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum DeviceType {
    Discrete,
    Integrated,
    Virtual,
    Cpu,
    Other,
}

impl fmt::Display for DeviceType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DeviceType::Discrete => "discrete GPU",
            DeviceType::Integrated => "integrated GPU",
            DeviceType::Virtual => "virtual GPU",
            DeviceType::Cpu => "CPU",
            DeviceType::Other => "other",
        })
    }
}

/// One physical device as slfvk sees it.
#[derive(Clone, Debug)]
pub struct AdapterInfo {
    pub name: String,
    pub device_type: DeviceType,
    /// Driver name and build (e.g. `llvmpipe`, `Mesa 22.3.6`).
    pub driver_name: String,
    pub driver_info: String,
    /// Highest Vulkan API version the device supports, `major.minor.patch`.
    pub api_version: String,
    /// Why slfvk cannot use this device; `None` when it can.
    pub unsuitable: Option<String>,
    /// Limits that later stages size their work by.
    pub max_image_dimension_2d: u32,
    pub max_image_dimension_3d: u32,
    pub max_storage_buffer_range: u32,
    pub max_compute_shared_memory_size: u32,
    pub max_push_constants_size: u32,
    /// Fractional bits of the filtering weights (`subTexelPrecisionBits`: 8 on lavapipe and
    /// desktop GPUs, 4 at Vulkan's minimum): what a bilinear weight may be off by, 2^−bits.
    pub sub_texel_precision_bits: u32,
    /// Nanoseconds per timestamp tick; `None` when the queue has no timestamps.
    pub timestamp_period_ns: Option<f32>,
    /// Samples per pixel a colour and depth attachment pair may have, as a bit set (the value
    /// k stands for k samples, as in `VkSampleCountFlags`; `framebufferColorSampleCounts & framebufferDepthSampleCounts`).
    pub framebuffer_sample_counts: u32,
    pub(crate) raw: vk::PhysicalDevice,
    pub(crate) api: u32,
    pub(crate) queue_family: u32,
}

impl AdapterInfo {
    /// The most samples per pixel up to `wanted` (at least 1) that a colour + depth target
    /// of this device may have: `wanted` itself when supported, else the next lower count.
    pub fn msaa_samples(&self, wanted: u32) -> u32 {
        let wanted = wanted.max(1);
        let mut samples = wanted.next_power_of_two();
        if samples > wanted {
            samples /= 2;
        }
        while samples > 1 && self.framebuffer_sample_counts & samples == 0 {
            samples /= 2;
        }
        samples
    }

    /// Whether the device uses the core 1.3 entry points (else the KHR extensions).
    pub(crate) fn is_vulkan_1_3(&self) -> bool {
        self.api >= vk::API_VERSION_1_3
    }
}

impl Instance {
    /// Every physical device the loader reports, suitable or not.
    pub fn adapters(&self) -> Result<Vec<AdapterInfo>> {
        // SAFETY: valid instance.
        let devices =
            unsafe { self.raw.enumerate_physical_devices() }.map_err(super::error::vk_error)?;
        Ok(devices.into_iter().map(|pd| self.describe(pd)).collect())
    }

    /// The device slfvk would use: `SLFVK_DEVICE` if set, else the best suitable one.
    pub fn choose_adapter(&self) -> Result<AdapterInfo> {
        let filter = std::env::var("SLFVK_DEVICE").ok().filter(|s| !s.is_empty());
        choose(self.adapters()?, filter.as_deref())
    }

    pub(crate) fn describe(&self, pd: vk::PhysicalDevice) -> AdapterInfo {
        let mut driver = vk::PhysicalDeviceDriverProperties::default();
        let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut driver);
        // SAFETY: pd comes from this instance; driver properties are core in 1.2, and older
        // devices ignore the chained struct (they are refused below anyway).
        unsafe { self.raw.get_physical_device_properties2(pd, &mut props2) };
        let props = props2.properties;
        let name = props
            .device_name_as_c_str()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|_| "<unnamed>".into());
        let device_type = match props.device_type {
            vk::PhysicalDeviceType::DISCRETE_GPU => DeviceType::Discrete,
            vk::PhysicalDeviceType::INTEGRATED_GPU => DeviceType::Integrated,
            vk::PhysicalDeviceType::VIRTUAL_GPU => DeviceType::Virtual,
            vk::PhysicalDeviceType::CPU => DeviceType::Cpu,
            _ => DeviceType::Other,
        };
        let text = |r: std::result::Result<&std::ffi::CStr, _>| {
            r.map(|s: &std::ffi::CStr| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        };
        // SAFETY: pd comes from this instance.
        let families = unsafe { self.raw.get_physical_device_queue_family_properties(pd) };
        let wanted = vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE;
        let family = families
            .iter()
            .position(|f| f.queue_flags.contains(wanted) && f.queue_count > 0);
        let timestamps = family.is_some_and(|i| families[i].timestamp_valid_bits > 0);
        let mut info = AdapterInfo {
            name,
            device_type,
            driver_name: text(driver.driver_name_as_c_str()),
            driver_info: text(driver.driver_info_as_c_str()),
            api_version: version_string(props.api_version),
            unsuitable: None,
            max_image_dimension_2d: props.limits.max_image_dimension2_d,
            max_image_dimension_3d: props.limits.max_image_dimension3_d,
            max_storage_buffer_range: props.limits.max_storage_buffer_range,
            max_compute_shared_memory_size: props.limits.max_compute_shared_memory_size,
            max_push_constants_size: props.limits.max_push_constants_size,
            sub_texel_precision_bits: props.limits.sub_texel_precision_bits,
            timestamp_period_ns: timestamps.then_some(props.limits.timestamp_period),
            framebuffer_sample_counts: (props.limits.framebuffer_color_sample_counts
                & props.limits.framebuffer_depth_sample_counts)
                .as_raw(),
            raw: pd,
            api: props.api_version,
            queue_family: family.unwrap_or(0) as u32,
        };
        info.unsuitable = self.unsuitable_reason(&info, family.is_some());
        info
    }

    /// Why a device cannot run slfvk, or `None`.
    fn unsuitable_reason(&self, info: &AdapterInfo, has_queue: bool) -> Option<String> {
        if info.api < vk::API_VERSION_1_2 {
            return Some(format!("Vulkan {} < 1.2", info.api_version));
        }
        if !has_queue {
            return Some("no queue family with graphics and compute".into());
        }
        let mut missing = Vec::new();
        if !info.is_vulkan_1_3() {
            // SAFETY: info.raw comes from this instance.
            let extensions = unsafe { self.raw.enumerate_device_extension_properties(info.raw) }
                .unwrap_or_default();
            for wanted in [
                ash::khr::synchronization2::NAME,
                ash::khr::dynamic_rendering::NAME,
            ] {
                if !extensions
                    .iter()
                    .any(|e| e.extension_name_as_c_str() == Ok(wanted))
                {
                    missing.push(wanted.to_string_lossy().into_owned());
                }
            }
        }
        let mut v12 = vk::PhysicalDeviceVulkan12Features::default();
        let mut sync2 = vk::PhysicalDeviceSynchronization2Features::default();
        let mut dynamic = vk::PhysicalDeviceDynamicRenderingFeatures::default();
        let mut features = vk::PhysicalDeviceFeatures2::default()
            .push_next(&mut v12)
            .push_next(&mut sync2)
            .push_next(&mut dynamic);
        // SAFETY: info.raw comes from this instance; the chained structs are 1.2/1.3 core or
        // their extensions, checked above.
        unsafe {
            self.raw
                .get_physical_device_features2(info.raw, &mut features)
        };
        if missing.is_empty() {
            for (ok, name) in [
                (v12.timeline_semaphore, "timelineSemaphore"),
                (sync2.synchronization2, "synchronization2"),
                (dynamic.dynamic_rendering, "dynamicRendering"),
            ] {
                if ok == vk::FALSE {
                    missing.push(name.into());
                }
            }
        }
        (!missing.is_empty()).then(|| format!("lacks {}", missing.join(", ")))
    }
}

/// Picks a device: by name substring when `filter` is given, else the best suitable type.
fn choose(adapters: Vec<AdapterInfo>, filter: Option<&str>) -> Result<AdapterInfo> {
    let listing = || {
        if adapters.is_empty() {
            return "  (none: is a Vulkan driver installed? lavapipe is mesa-vulkan-drivers)"
                .to_string();
        }
        adapters
            .iter()
            .map(|a| {
                let status = a.unsuitable.as_deref().unwrap_or("usable");
                format!(
                    "  {} ({}, {}, Vulkan {}): {status}",
                    a.name, a.device_type, a.driver_name, a.api_version
                )
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    let candidates: Vec<&AdapterInfo> = match filter {
        Some(f) => {
            let f = f.to_lowercase();
            adapters
                .iter()
                .filter(|a| a.name.to_lowercase().contains(&f))
                .collect()
        }
        None => adapters.iter().collect(),
    };
    let best = candidates
        .iter()
        .filter(|a| a.unsuitable.is_none())
        .min_by_key(|a| a.device_type);
    match (best, filter) {
        (Some(a), _) => Ok((*a).clone()),
        // A filter that matches nothing is a user error, not a missing device.
        (None, Some(f)) => bail!(
            "SLFVK_DEVICE={f:?} matches no usable Vulkan device; the devices are:\n{}",
            listing()
        ),
        (None, None) => Err(NoDevice(format!(
            "no usable Vulkan device; the devices are:\n{}",
            listing()
        ))
        .into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn adapter(name: &str, device_type: DeviceType, unsuitable: Option<&str>) -> AdapterInfo {
        AdapterInfo {
            name: name.into(),
            device_type,
            driver_name: "d".into(),
            driver_info: String::new(),
            api_version: "1.3.0".into(),
            unsuitable: unsuitable.map(String::from),
            max_image_dimension_2d: 16384,
            max_image_dimension_3d: 2048,
            max_storage_buffer_range: 1 << 27,
            max_compute_shared_memory_size: 1 << 15,
            max_push_constants_size: 128,
            sub_texel_precision_bits: 8,
            timestamp_period_ns: Some(1.0),
            framebuffer_sample_counts: 0b1111,
            raw: vk::PhysicalDevice::null(),
            api: vk::API_VERSION_1_3,
            queue_family: 0,
        }
    }

    #[test]
    fn msaa_samples_clamp_to_the_supported_counts() {
        let mut a = adapter("a", DeviceType::Discrete, None);
        a.framebuffer_sample_counts = 0b0101; // 1 and 4
        assert_eq!(
            [0, 1, 2, 3, 4, 8].map(|n| a.msaa_samples(n)),
            [1, 1, 1, 1, 4, 4]
        );
    }

    #[test]
    fn prefers_discrete_then_integrated_then_cpu() {
        let list = vec![
            adapter("llvmpipe", DeviceType::Cpu, None),
            adapter("Intel UHD", DeviceType::Integrated, None),
            adapter("NVIDIA H100", DeviceType::Discrete, None),
        ];
        assert_eq!(choose(list.clone(), None).unwrap().name, "NVIDIA H100");
        assert_eq!(choose(list[..2].to_vec(), None).unwrap().name, "Intel UHD");
        assert_eq!(choose(list[..1].to_vec(), None).unwrap().name, "llvmpipe");
    }

    #[test]
    fn skips_unsuitable_devices() {
        let list = vec![
            adapter("old GPU", DeviceType::Discrete, Some("Vulkan 1.1 < 1.2")),
            adapter("llvmpipe", DeviceType::Cpu, None),
        ];
        assert_eq!(choose(list, None).unwrap().name, "llvmpipe");
    }

    #[test]
    fn name_filter_overrides_type_and_lists_devices_when_nothing_matches() {
        let list = vec![
            adapter("llvmpipe", DeviceType::Cpu, None),
            adapter("NVIDIA H100", DeviceType::Discrete, None),
        ];
        assert_eq!(choose(list.clone(), Some("LLVM")).unwrap().name, "llvmpipe");
        let err = choose(list, Some("radeon")).unwrap_err().to_string();
        assert!(
            err.contains("radeon") && err.contains("llvmpipe") && err.contains("NVIDIA H100"),
            "{err}"
        );
    }

    #[test]
    fn no_device_is_a_clear_error() {
        let err = choose(vec![], None).unwrap_err();
        assert!(crate::gpu::is_no_device(&err));
        let err = err.to_string();
        assert!(
            err.contains("no usable Vulkan device") && err.contains("mesa-vulkan-drivers"),
            "{err}"
        );
    }
}
