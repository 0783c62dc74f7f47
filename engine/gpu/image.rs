//! 2D and 3D images with one full view each, and samplers.
//!
//! Creation checks the device's support for the format, dimension, usage and extent first and
//! names what is missing, so an oversized light-field volume fails with the limit, not with a
//! bare `ERROR_FORMAT_NOT_SUPPORTED`.

use super::device::{Device, Retired};
use super::error::vk_error;
use super::sync::Access;
use anyhow::{bail, Context, Result};
use ash::vk;
use gpu_allocator::vulkan::Allocation;
use gpu_allocator::MemoryLocation;
use std::sync::{Arc, Mutex};

/// Texel formats slfvk uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Rgba8Unorm,
    Rgba8Srgb,
    /// The usual swapchain formats (B, G, R, A byte order).
    Bgra8Unorm,
    Bgra8Srgb,
    Rgba16Float,
    Rgba32Float,
    R32Float,
    R32Uint,
    Depth32Float,
}

impl Format {
    pub(crate) fn raw(self) -> vk::Format {
        match self {
            Format::Rgba8Unorm => vk::Format::R8G8B8A8_UNORM,
            Format::Rgba8Srgb => vk::Format::R8G8B8A8_SRGB,
            Format::Bgra8Unorm => vk::Format::B8G8R8A8_UNORM,
            Format::Bgra8Srgb => vk::Format::B8G8R8A8_SRGB,
            Format::Rgba16Float => vk::Format::R16G16B16A16_SFLOAT,
            Format::Rgba32Float => vk::Format::R32G32B32A32_SFLOAT,
            Format::R32Float => vk::Format::R32_SFLOAT,
            Format::R32Uint => vk::Format::R32_UINT,
            Format::Depth32Float => vk::Format::D32_SFLOAT,
        }
    }

    /// The format of a host's `vk::Format`, `None` for one slfvk does not know (its error
    /// should name the host's format).
    pub fn from_vk(format: vk::Format) -> Option<Format> {
        const ALL: [Format; 9] = [
            Format::Rgba8Unorm,
            Format::Rgba8Srgb,
            Format::Bgra8Unorm,
            Format::Bgra8Srgb,
            Format::Rgba16Float,
            Format::Rgba32Float,
            Format::R32Float,
            Format::R32Uint,
            Format::Depth32Float,
        ];
        ALL.into_iter().find(|f| f.raw() == format)
    }

    /// Bytes per texel.
    pub fn texel_bytes(self) -> u64 {
        match self {
            Format::Rgba8Unorm | Format::Rgba8Srgb | Format::R32Float | Format::R32Uint => 4,
            Format::Bgra8Unorm | Format::Bgra8Srgb => 4,
            Format::Depth32Float => 4,
            Format::Rgba16Float => 8,
            Format::Rgba32Float => 16,
        }
    }

    pub(crate) fn aspect(self) -> vk::ImageAspectFlags {
        match self {
            Format::Depth32Float => vk::ImageAspectFlags::DEPTH,
            _ => vk::ImageAspectFlags::COLOR,
        }
    }
}

/// 2D or 3D.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageDimension {
    D2,
    D3,
}

/// What an image is used as (combinable with `|`). Every image can also be a copy source and
/// destination (uploads, readbacks).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageUsage(vk::ImageUsageFlags);

impl ImageUsage {
    pub const SAMPLED: Self = Self(vk::ImageUsageFlags::SAMPLED);
    pub const STORAGE: Self = Self(vk::ImageUsageFlags::STORAGE);
    pub const COLOR_ATTACHMENT: Self = Self(vk::ImageUsageFlags::COLOR_ATTACHMENT);
    pub const DEPTH_ATTACHMENT: Self = Self(vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT);
}

impl std::ops::BitOr for ImageUsage {
    type Output = Self;
    fn bitor(self, rhs: Self) -> Self {
        Self(self.0 | rhs.0)
    }
}

/// How to create an [`Image`] (one mip level, one layer).
#[derive(Clone, Copy, Debug)]
pub struct ImageDesc {
    pub dimension: ImageDimension,
    pub format: Format,
    /// Width, height, depth in texels (depth 1 for 2D).
    pub extent: [u32; 3],
    pub usage: ImageUsage,
    /// Samples per texel: 1, or 2, 4, 8 … for a multisampled 2D attachment (MSAA), which is
    /// resolved into a one-sample image (`ColorAttachment::resolve`) and never copied.
    pub samples: u32,
}

impl ImageDesc {
    /// A 2D image of `width × height`, sampled by default.
    pub fn new_2d(format: Format, [width, height]: [u32; 2]) -> Self {
        Self {
            dimension: ImageDimension::D2,
            format,
            extent: [width, height, 1],
            usage: ImageUsage::SAMPLED,
            samples: 1,
        }
    }

    /// A 3D image of `width × height × depth`, sampled by default.
    pub fn new_3d(format: Format, extent: [u32; 3]) -> Self {
        Self {
            dimension: ImageDimension::D3,
            format,
            extent,
            usage: ImageUsage::SAMPLED,
            samples: 1,
        }
    }

    /// The same image with `usage` instead.
    pub fn usage(self, usage: ImageUsage) -> Self {
        Self { usage, ..self }
    }

    /// The same image with `samples` samples per texel (MSAA attachments).
    pub fn samples(self, samples: u32) -> Self {
        Self { samples, ..self }
    }

    /// Texels in the image.
    pub fn texel_count(&self) -> u64 {
        self.extent.iter().map(|&e| u64::from(e)).product()
    }

    /// Bytes of a tightly packed copy of the whole image.
    pub fn byte_size(&self) -> u64 {
        self.texel_count() * self.format.texel_bytes()
    }

    fn raw_extent(&self) -> vk::Extent3D {
        vk::Extent3D {
            width: self.extent[0],
            height: self.extent[1],
            depth: self.extent[2],
        }
    }
}

/// An image, its memory and a view of the whole image. Dropping it retires all three; an
/// image it does not own (a swapchain image, see `Image::borrowed`) retires only the view.
pub struct Image {
    pub(crate) raw: vk::Image,
    pub(crate) view: vk::ImageView,
    /// `None` only for a borrowed image, whose VkImage belongs to someone else.
    allocation: Option<Allocation>,
    desc: ImageDesc,
    name: String,
    /// The last access recorded, for the next barrier and layout transition.
    pub(crate) last_access: Mutex<Access>,
    device: Arc<Device>,
}

impl Image {
    /// Creates an image; `name` labels the allocation, the image and its view.
    pub fn new(device: &Arc<Device>, desc: ImageDesc, name: &str) -> Result<Self> {
        let usage =
            desc.usage.0 | vk::ImageUsageFlags::TRANSFER_SRC | vk::ImageUsageFlags::TRANSFER_DST;
        let image_type = match desc.dimension {
            ImageDimension::D2 => vk::ImageType::TYPE_2D,
            ImageDimension::D3 => vk::ImageType::TYPE_3D,
        };
        check_support(device, &desc, image_type, usage, name)?;
        let raw = create_raw_image(device, &desc, image_type, usage, name)?;
        let allocation = allocate_image_memory(device, raw, name)?;
        let mut image = Self {
            raw,
            view: vk::ImageView::null(),
            allocation: Some(allocation),
            desc,
            name: name.to_string(),
            last_access: Mutex::new(Access::Nothing),
            device: device.clone(),
        };
        let allocation = image.allocation.as_ref().context("image memory")?;
        // SAFETY: the allocation satisfies the image's requirements and is bound once.
        unsafe {
            device
                .raw
                .bind_image_memory(raw, allocation.memory(), allocation.offset())
        }
        .map_err(vk_error)
        .with_context(|| format!("binding memory of image {name:?}"))?;
        let view_type = match desc.dimension {
            ImageDimension::D2 => vk::ImageViewType::TYPE_2D,
            ImageDimension::D3 => vk::ImageViewType::TYPE_3D,
        };
        let view_info = whole_view_info(raw, view_type, desc.format);
        // SAFETY: the image is bound to memory; the view covers its only subresource.
        image.view = unsafe { device.raw.create_image_view(&view_info, None) }
            .map_err(vk_error)
            .with_context(|| format!("creating the view of image {name:?}"))?;
        device.set_name(raw, name);
        device.set_name(image.view, &format!("{name} view"));
        Ok(image)
    }

    /// Wraps `raw`, a 2D colour image owned elsewhere (a swapchain's), with a view of its own,
    /// so recorders draw into it like into any image. Its contents start undefined.
    ///
    /// # Safety
    /// `raw` is an image of `device` matching `desc` (2D, one level, one layer) and outlives
    /// the returned value and every submission that uses it.
    pub(crate) unsafe fn borrowed(
        device: &Arc<Device>,
        raw: vk::Image,
        desc: ImageDesc,
        name: &str,
    ) -> Result<Self> {
        let view_info = whole_view_info(raw, vk::ImageViewType::TYPE_2D, desc.format);
        // SAFETY: the caller guarantees raw is a live image of this device matching desc.
        let view = unsafe { device.raw.create_image_view(&view_info, None) }
            .map_err(vk_error)
            .with_context(|| format!("creating the view of image {name:?}"))?;
        device.set_name(raw, name);
        device.set_name(view, &format!("{name} view"));
        Ok(Self {
            raw,
            view,
            allocation: None,
            desc,
            name: name.to_string(),
            last_access: Mutex::new(Access::Nothing),
            device: device.clone(),
        })
    }

    pub fn desc(&self) -> &ImageDesc {
        &self.desc
    }

    pub fn name(&self) -> &str {
        &self.name
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        match self.allocation.take() {
            Some(allocation) => self
                .device
                .retire(Retired::Image(self.raw, self.view, allocation)),
            None => self.device.retire(Retired::ImageView(self.view)),
        }
    }
}

/// A single-level, single-layer, optimally tiled image of `desc`, not yet bound to memory.
fn create_raw_image(
    device: &Device,
    desc: &ImageDesc,
    image_type: vk::ImageType,
    usage: vk::ImageUsageFlags,
    name: &str,
) -> Result<vk::Image> {
    let samples = sample_count_flag(desc.samples)
        .with_context(|| format!("image {name:?}: {} samples", desc.samples))?;
    let info = vk::ImageCreateInfo::default()
        .image_type(image_type)
        .format(desc.format.raw())
        .extent(desc.raw_extent())
        .mip_levels(1)
        .array_layers(1)
        .samples(samples)
        .tiling(vk::ImageTiling::OPTIMAL)
        .usage(usage)
        .sharing_mode(vk::SharingMode::EXCLUSIVE)
        .initial_layout(vk::ImageLayout::UNDEFINED);
    // SAFETY: valid device; support checked by the caller.
    unsafe { device.raw.create_image(&info, None) }
        .map_err(vk_error)
        .with_context(|| format!("creating image {name:?} {:?}", desc.extent))
}

/// The sample count flag for `samples` per texel (a power of two up to 64).
pub(crate) fn sample_count_flag(samples: u32) -> Result<vk::SampleCountFlags> {
    Ok(match samples {
        1 => vk::SampleCountFlags::TYPE_1,
        2 => vk::SampleCountFlags::TYPE_2,
        4 => vk::SampleCountFlags::TYPE_4,
        8 => vk::SampleCountFlags::TYPE_8,
        16 => vk::SampleCountFlags::TYPE_16,
        32 => vk::SampleCountFlags::TYPE_32,
        64 => vk::SampleCountFlags::TYPE_64,
        other => bail!("{other} samples per pixel is not a power of two ≤ 64"),
    })
}

/// Device-local memory for `raw`; on failure `raw` is destroyed (it was never used).
fn allocate_image_memory(device: &Device, raw: vk::Image, name: &str) -> Result<Allocation> {
    // SAFETY: raw was just created on this device.
    let requirements = unsafe { device.raw.get_image_memory_requirements(raw) };
    match device.allocate(name, requirements, MemoryLocation::GpuOnly, false) {
        Ok(a) => Ok(a),
        Err(e) => {
            // SAFETY: raw is unused and unbound.
            unsafe { device.raw.destroy_image(raw, None) };
            Err(e)
        }
    }
}

/// A view of `raw`'s only level and layer, in `format`'s aspect.
fn whole_view_info(
    raw: vk::Image,
    view_type: vk::ImageViewType,
    format: Format,
) -> vk::ImageViewCreateInfo<'static> {
    vk::ImageViewCreateInfo::default()
        .image(raw)
        .view_type(view_type)
        .format(format.raw())
        .subresource_range(
            vk::ImageSubresourceRange::default()
                .aspect_mask(format.aspect())
                .level_count(1)
                .layer_count(1),
        )
}

/// Fails with a message naming the image, the format and the limit when the device cannot
/// create `desc`.
fn check_support(
    device: &Device,
    desc: &ImageDesc,
    image_type: vk::ImageType,
    usage: vk::ImageUsageFlags,
    name: &str,
) -> Result<()> {
    check_extent(device, desc, name)?;
    let properties = format_properties(device, desc, image_type, usage, name)?;
    check_format_limits(device, desc, &properties, name)
}

/// No side is zero, a 2D image has depth 1, and no side exceeds the device's dimension limit.
fn check_extent(device: &Device, desc: &ImageDesc, name: &str) -> Result<()> {
    if desc.extent.contains(&0) {
        bail!("image {name:?}: extent {:?} has a zero side", desc.extent);
    }
    if desc.dimension == ImageDimension::D2 && desc.extent[2] != 1 {
        bail!(
            "image {name:?}: a 2D image has depth 1, not {}",
            desc.extent[2]
        );
    }
    let (limit, limit_name) = match desc.dimension {
        ImageDimension::D2 => (device.adapter.max_image_dimension_2d, "maxImageDimension2D"),
        ImageDimension::D3 => (device.adapter.max_image_dimension_3d, "maxImageDimension3D"),
    };
    if let Some(side) = desc.extent.iter().find(|&&e| e > limit) {
        bail!(
            "image {name:?}: extent {:?} exceeds the device limit {limit_name} = {limit} \
             (side {side}) on {:?}",
            desc.extent,
            device.adapter.name
        );
    }
    Ok(())
}

/// The device's limits for images of `desc`'s format, type and usage; an error naming them
/// when the combination is not supported at all.
fn format_properties(
    device: &Device,
    desc: &ImageDesc,
    image_type: vk::ImageType,
    usage: vk::ImageUsageFlags,
    name: &str,
) -> Result<vk::ImageFormatProperties> {
    // SAFETY: plain query on this device's physical device.
    let properties = unsafe {
        device
            .instance
            .raw
            .get_physical_device_image_format_properties(
                device.adapter.raw,
                desc.format.raw(),
                image_type,
                vk::ImageTiling::OPTIMAL,
                usage,
                vk::ImageCreateFlags::empty(),
            )
    };
    match properties {
        Ok(p) => Ok(p),
        Err(vk::Result::ERROR_FORMAT_NOT_SUPPORTED) => bail!(
            "image {name:?}: {:?} {:?} images with usage {:?} are not supported by {:?}",
            desc.dimension,
            desc.format,
            usage,
            device.adapter.name
        ),
        Err(e) => Err(vk_error(e)).context("vkGetPhysicalDeviceImageFormatProperties"),
    }
}

/// `desc` fits the format's maximum extent and the maximum resource size.
fn check_format_limits(
    device: &Device,
    desc: &ImageDesc,
    properties: &vk::ImageFormatProperties,
    name: &str,
) -> Result<()> {
    let max = properties.max_extent;
    let max = [max.width, max.height, max.depth];
    if desc.extent.iter().zip(max).any(|(&e, m)| e > m) {
        bail!(
            "image {name:?}: extent {:?} exceeds the device limit {max:?} for {:?} {:?} on {:?}",
            desc.extent,
            desc.dimension,
            desc.format,
            device.adapter.name
        );
    }
    if desc.byte_size() > properties.max_resource_size {
        bail!(
            "image {name:?}: {} bytes exceed the device's maximum resource size {} on {:?}",
            desc.byte_size(),
            properties.max_resource_size,
            device.adapter.name
        );
    }
    let samples = sample_count_flag(desc.samples)
        .with_context(|| format!("image {name:?}: {} samples", desc.samples))?;
    if !properties.sample_counts.contains(samples) {
        bail!(
            "image {name:?}: {} samples per texel of {:?} are not supported by {:?} \
             (sampleCounts {:?})",
            desc.samples,
            desc.format,
            device.adapter.name,
            properties.sample_counts
        );
    }
    Ok(())
}

/// Texture filtering.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Filter {
    Nearest,
    Linear,
}

/// How to create a [`Sampler`]: one filter for magnification and minification, no mips.
#[derive(Clone, Copy, Debug)]
pub struct SamplerDesc {
    pub filter: Filter,
    /// Per axis (u, v, w): repeat (`true`) or clamp to edge (`false`).
    pub repeat: [bool; 3],
}

impl SamplerDesc {
    /// Clamp-to-edge on every axis.
    pub fn clamped(filter: Filter) -> Self {
        Self {
            filter,
            repeat: [false; 3],
        }
    }
}

/// A sampler. Dropping it retires it.
pub struct Sampler {
    pub(crate) raw: vk::Sampler,
    device: Arc<Device>,
}

impl Sampler {
    pub fn new(device: &Arc<Device>, desc: SamplerDesc, name: &str) -> Result<Self> {
        let filter = match desc.filter {
            Filter::Nearest => vk::Filter::NEAREST,
            Filter::Linear => vk::Filter::LINEAR,
        };
        let address = |repeat: bool| {
            if repeat {
                vk::SamplerAddressMode::REPEAT
            } else {
                vk::SamplerAddressMode::CLAMP_TO_EDGE
            }
        };
        let info = vk::SamplerCreateInfo::default()
            .mag_filter(filter)
            .min_filter(filter)
            .mipmap_mode(vk::SamplerMipmapMode::NEAREST)
            .address_mode_u(address(desc.repeat[0]))
            .address_mode_v(address(desc.repeat[1]))
            .address_mode_w(address(desc.repeat[2]))
            .max_lod(0.0);
        // SAFETY: valid device and create info.
        let raw = unsafe { device.raw.create_sampler(&info, None) }
            .map_err(vk_error)
            .with_context(|| format!("creating sampler {name:?}"))?;
        device.set_name(raw, name);
        Ok(Self {
            raw,
            device: device.clone(),
        })
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        self.device.retire(Retired::Sampler(self.raw));
    }
}
