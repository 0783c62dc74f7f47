//! Presenting to a window: the surface, the swapchain and its per-frame synchronisation.
//!
//! A frame reads as a recipe:
//!
//! ```text
//! let mut rec = Recorder::new(&device, "frame")?;
//! let Some(frame) = swapchain.acquire(&mut rec)? else { return Ok(()) }; // minimised / stale
//! renderer.record(&mut rec, &scene, frame.image(), &view)?;            // any drawing
//! swapchain.present(rec, frame)?;
//! ```
//!
//! Design:
//! - **Swapchain images are ordinary [`Image`]s** that do not own their VkImage
//!   ([`Image::borrowed`]), so a renderer draws into them exactly as into an offscreen target
//!   and the recorder's access tracking emits their barriers. [`Swapchain::acquire`] records
//!   the transition out of the presentation engine (from `COLOR_ATTACHMENT_OUTPUT`, the stage
//!   the acquire semaphore is waited at, so the layout change is ordered after the wait);
//!   [`Swapchain::present`] records the transition to `PRESENT_SRC_KHR`.
//! - **Frames in flight without stalls.** Each of `frames_in_flight` slots has its own
//!   acquire semaphore and remembers the timeline value of its last submission (the timeline
//!   semaphore is the per-frame fence); a slot is reused only after that submission
//!   completed, so the CPU records frame N+1 while the GPU draws frame N. The semaphore the
//!   present waits on belongs to the *image*, not the slot: a present has no fence, and an
//!   image is re-acquired only after its previous present let it go.
//! - **Resize and minimise.** An out-of-date or suboptimal swapchain marks itself
//!   [`Swapchain::is_stale`]; the owner calls [`Swapchain::resize`] with the window size.
//!   A zero extent (minimised) keeps no swapchain images and makes `acquire` return `None`.
//!   Recreation waits for the device to be idle: it happens once per resize, not per frame.

use super::adapter::AdapterInfo;
use super::commands::Recorder;
use super::device::{Device, SubmissionId};
use super::error::vk_error;
use super::image::{Format, Image, ImageDesc, ImageUsage};
use super::instance::Instance;
use super::sync::Access;
use anyhow::{bail, Context, Result};
use ash::{khr, vk};
use raw_window_handle::{HasDisplayHandle, HasWindowHandle};
use std::any::Any;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// How long `acquire` waits for a presentable image before calling it a hang.
const ACQUIRE_TIMEOUT_NS: u64 = 10_000_000_000;

impl Instance {
    /// Whether this instance presents (it was made with [`InstanceDesc::display`]) and the
    /// device `adapter` offers `VK_KHR_swapchain`.
    ///
    /// [`InstanceDesc::display`]: super::InstanceDesc::display
    pub(crate) fn has_swapchain(&self, adapter: &AdapterInfo) -> bool {
        // SAFETY: adapter.raw comes from this instance.
        let extensions = unsafe { self.raw.enumerate_device_extension_properties(adapter.raw) }
            .unwrap_or_default();
        extensions
            .iter()
            .any(|e| e.extension_name_as_c_str() == Ok(khr::swapchain::NAME))
    }
}

/// How to create a [`Swapchain`].
#[derive(Clone, Copy, Debug)]
pub struct SwapchainDesc {
    /// The window's inner size in pixels; the surface's own extent wins where it fixes one.
    pub extent: [u32; 2],
    /// `true`: FIFO (waits for vertical blank). `false`: MAILBOX, else IMMEDIATE, else FIFO,
    /// to measure frame rates. Default `true`.
    pub vsync: bool,
    /// Prefer an sRGB format (the hardware encodes linear shader output) over UNORM.
    /// Default `true`.
    pub srgb: bool,
    /// Frames the CPU may record ahead of the GPU. Default 2.
    pub frames_in_flight: usize,
}

impl SwapchainDesc {
    /// The defaults for a window of `extent`.
    pub fn new(extent: [u32; 2]) -> Self {
        Self {
            extent,
            vsync: true,
            srgb: true,
            frames_in_flight: 2,
        }
    }
}

/// An acquired swapchain image, to draw into and hand back to [`Swapchain::present`].
pub struct Frame<'a> {
    image: &'a Image,
    index: u32,
    slot: usize,
}

impl<'a> Frame<'a> {
    /// The image to draw into (colour attachment or transfer target).
    pub fn image(&self) -> &'a Image {
        self.image
    }
}

/// Which slot the next frame uses, and the submission each slot made last.
struct Slots {
    next: usize,
    submitted: Vec<Option<SubmissionId>>,
}

/// A window surface and its swapchain. Dropping it waits for the device to be idle.
pub struct Swapchain {
    device: Arc<Device>,
    surface: vk::SurfaceKHR,
    raw: vk::SwapchainKHR,
    desc: SwapchainDesc,
    format: Format,
    extent: [u32; 2],
    images: Vec<Image>,
    /// Per image: signalled by the frame's submission, waited by its present.
    rendered: Vec<vk::Semaphore>,
    /// Per slot: signalled by the acquire, waited by the frame's submission.
    acquired: Vec<vk::Semaphore>,
    slots: Mutex<Slots>,
    stale: AtomicBool,
    /// The window the surface draws to, kept alive as long as the surface.
    _window: Arc<dyn Any + Send + Sync>,
}

impl Swapchain {
    /// Creates a surface for `window` and a swapchain of `desc.extent` (none yet while that
    /// is zero). `device` must come from an instance made with `InstanceDesc::display` set to
    /// this window's display.
    pub fn new<W>(device: &Arc<Device>, window: Arc<W>, desc: SwapchainDesc) -> Result<Self>
    where
        W: HasWindowHandle + HasDisplayHandle + Send + Sync + 'static,
    {
        let instance = &device.instance;
        let (Some(surface_loader), Some(_)) = (&instance.surface, &device.swapchain) else {
            bail!(
                "device {:?} cannot present: create its instance with InstanceDesc::display \
                 (and a device with VK_KHR_swapchain)",
                device.adapter.name
            );
        };
        if desc.frames_in_flight == 0 {
            bail!("a swapchain needs at least one frame in flight");
        }
        // SAFETY: the swapchain keeps `window` alive until Drop destroys the surface.
        let surface = unsafe { create_surface(device, surface_loader, window.as_ref()) }?;
        let mut swapchain = Self {
            device: device.clone(),
            surface,
            raw: vk::SwapchainKHR::null(),
            desc,
            format: Format::Bgra8Srgb,
            extent: [0, 0],
            images: Vec::new(),
            rendered: Vec::new(),
            acquired: Vec::new(),
            slots: Mutex::new(Slots {
                next: 0,
                submitted: vec![None; desc.frames_in_flight],
            }),
            stale: AtomicBool::new(false),
            _window: window,
        };
        for i in 0..desc.frames_in_flight {
            let semaphore = swapchain.binary_semaphore(&format!("acquired {i}"))?;
            swapchain.acquired.push(semaphore);
        }
        swapchain.format = swapchain.choose_format()?;
        swapchain.resize(desc.extent)?;
        Ok(swapchain)
    }

    /// The images' format (pass it to the renderer).
    pub fn format(&self) -> Format {
        self.format
    }

    /// The images' size; `[0, 0]` while the window is minimised.
    pub fn extent(&self) -> [u32; 2] {
        self.extent
    }

    /// Swapchain images (the driver picks the count, at least its minimum + 1).
    pub fn image_count(&self) -> usize {
        self.images.len()
    }

    /// Whether the last acquire or present found the swapchain out of date or suboptimal:
    /// call [`Self::resize`] with the window's size before the next frame.
    pub fn is_stale(&self) -> bool {
        self.stale.load(Ordering::SeqCst)
    }

    /// Recreates the swapchain for a window of `extent` (a zero side: minimised, no images
    /// until the next resize). Waits for the device to be idle.
    pub fn resize(&mut self, extent: [u32; 2]) -> Result<()> {
        self.device.wait_device_idle()?;
        self.stale.store(false, Ordering::SeqCst);
        let extent = if extent.contains(&0) {
            [0, 0]
        } else {
            self.surface_extent(extent)?
        };
        let old = self.raw;
        self.raw = vk::SwapchainKHR::null();
        self.release_images()?;
        self.extent = extent;
        let created = if extent == [0, 0] {
            Ok(vk::SwapchainKHR::null())
        } else {
            self.create_raw(extent, old)
        };
        if old != vk::SwapchainKHR::null() {
            // SAFETY: the device is idle, the old images' views are freed, and the new
            // swapchain (if any) was created from it, so nothing uses it any more.
            unsafe { self.loader()?.destroy_swapchain(old, None) };
        }
        self.raw = created?;
        if self.raw != vk::SwapchainKHR::null() {
            self.wrap_images()?;
        }
        Ok(())
    }

    /// Acquires the next image and records its transition out of the presentation engine
    /// into `recorder`. `None` while minimised, or when the swapchain turned out stale (then
    /// [`Self::is_stale`] is true and `recorder` holds nothing of this frame).
    pub fn acquire<'a>(&'a self, recorder: &mut Recorder<'a>) -> Result<Option<Frame<'a>>> {
        if self.raw == vk::SwapchainKHR::null() || self.is_stale() {
            return Ok(None);
        }
        let slot = {
            let slots = self.slots()?;
            if let Some(previous) = slots.submitted[slots.next] {
                // The frame that used this slot `frames_in_flight` frames ago.
                self.device.wait(previous)?;
            }
            slots.next
        };
        // SAFETY: valid swapchain; the slot's semaphore is unsignalled (its last waiter, the
        // slot's previous submission, has completed).
        let acquired = unsafe {
            self.loader()?.acquire_next_image(
                self.raw,
                ACQUIRE_TIMEOUT_NS,
                self.acquired[slot],
                vk::Fence::null(),
            )
        };
        let index = match acquired {
            Ok((index, suboptimal)) => {
                if suboptimal {
                    self.stale.store(true, Ordering::SeqCst);
                }
                index
            }
            Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => {
                self.stale.store(true, Ordering::SeqCst);
                return Ok(None);
            }
            Err(vk::Result::TIMEOUT | vk::Result::NOT_READY) => bail!(
                "no swapchain image became available within {} s",
                ACQUIRE_TIMEOUT_NS / 1_000_000_000
            ),
            Err(e) => return Err(vk_error(e)).context("vkAcquireNextImageKHR"),
        };
        let image = self.images.get(index as usize).with_context(|| {
            format!(
                "the driver acquired swapchain image {index} of {}",
                self.images.len()
            )
        })?;
        let barrier = vk::ImageMemoryBarrier2::default()
            .src_stage_mask(vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT)
            .src_access_mask(vk::AccessFlags2::NONE)
            .dst_stage_mask(vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT)
            .dst_access_mask(Access::ColorAttachment.scope().access)
            .old_layout(vk::ImageLayout::UNDEFINED)
            .new_layout(Access::ColorAttachment.scope().layout);
        record_image_barrier(recorder, image, barrier)?;
        *lock(&image.last_access)? = Access::ColorAttachment;
        Ok(Some(Frame { image, index, slot }))
    }

    /// Records the transition to presentation, submits `recorder` (waiting for the acquire,
    /// signalling the image's present semaphore) and queues the present. A present that finds
    /// the swapchain out of date marks it stale; the frame's work was still submitted.
    pub fn present(&self, mut recorder: Recorder<'_>, frame: Frame<'_>) -> Result<SubmissionId> {
        let image = frame.image;
        let previous = *lock(&image.last_access)?;
        let scope = previous.scope();
        let barrier = vk::ImageMemoryBarrier2::default()
            .src_stage_mask(scope.stage)
            .src_access_mask(if previous.writes() {
                scope.access
            } else {
                vk::AccessFlags2::NONE
            })
            .dst_stage_mask(vk::PipelineStageFlags2::NONE)
            .dst_access_mask(vk::AccessFlags2::NONE)
            .old_layout(scope.layout)
            .new_layout(vk::ImageLayout::PRESENT_SRC_KHR);
        record_image_barrier(&mut recorder, image, barrier)?;
        // The presentation engine leaves the contents undefined for the next acquire.
        *lock(&image.last_access)? = Access::Nothing;
        let rendered = self.rendered[frame.index as usize];
        let id =
            self.device
                .submit_synced(recorder, Some(self.acquired[frame.slot]), Some(rendered))?;
        {
            let mut slots = self.slots()?;
            slots.submitted[frame.slot] = Some(id);
            slots.next = (frame.slot + 1) % slots.submitted.len();
        }
        let swapchains = [self.raw];
        let indices = [frame.index];
        let waits = [rendered];
        let info = vk::PresentInfoKHR::default()
            .wait_semaphores(&waits)
            .swapchains(&swapchains)
            .image_indices(&indices);
        match self.device.present(&info) {
            Ok(false) => {}
            Ok(true) | Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => {
                self.stale.store(true, Ordering::SeqCst)
            }
            Err(e) => return Err(vk_error(e)).context("vkQueuePresentKHR"),
        }
        Ok(id)
    }

    fn loader(&self) -> Result<&khr::swapchain::Device> {
        self.device
            .swapchain
            .as_ref()
            .context("the device has no VK_KHR_swapchain")
    }

    fn surface_loader(&self) -> Result<&khr::surface::Instance> {
        self.device
            .instance
            .surface
            .as_ref()
            .context("the instance has no VK_KHR_surface")
    }

    fn slots(&self) -> Result<std::sync::MutexGuard<'_, Slots>> {
        lock(&self.slots)
    }

    fn binary_semaphore(&self, name: &str) -> Result<vk::Semaphore> {
        // SAFETY: valid device and create info.
        let semaphore = unsafe {
            self.device
                .raw
                .create_semaphore(&vk::SemaphoreCreateInfo::default(), None)
        }
        .map_err(vk_error)
        .with_context(|| format!("creating semaphore {name:?}"))?;
        self.device.set_name(semaphore, name);
        Ok(semaphore)
    }

    /// The preferred surface format: sRGB or UNORM per the desc, BGRA before RGBA.
    fn choose_format(&self) -> Result<Format> {
        // SAFETY: valid physical device and surface.
        let formats = unsafe {
            self.surface_loader()?
                .get_physical_device_surface_formats(self.device.adapter.raw, self.surface)
        }
        .map_err(vk_error)
        .context("vkGetPhysicalDeviceSurfaceFormatsKHR")?;
        let srgb = [Format::Bgra8Srgb, Format::Rgba8Srgb];
        let unorm = [Format::Bgra8Unorm, Format::Rgba8Unorm];
        let preference = if self.desc.srgb {
            srgb.iter().chain(&unorm)
        } else {
            unorm.iter().chain(&srgb)
        };
        for &wanted in preference {
            if formats.iter().any(|f| {
                f.format == wanted.raw() && f.color_space == vk::ColorSpaceKHR::SRGB_NONLINEAR
            }) {
                return Ok(wanted);
            }
        }
        bail!(
            "the window surface offers none of the 8-bit BGRA/RGBA sRGB-colour-space formats: {:?}",
            formats.iter().map(|f| f.format).collect::<Vec<_>>()
        )
    }

    /// `wanted` within the surface's limits (its fixed extent when it has one); `[0, 0]`
    /// when the surface has no area (some platforms report a minimised window so).
    fn surface_extent(&self, wanted: [u32; 2]) -> Result<[u32; 2]> {
        let caps = self.capabilities()?;
        let extent = if caps.current_extent.width != u32::MAX {
            [caps.current_extent.width, caps.current_extent.height]
        } else {
            // max/min, not clamp: a driver reporting min > max must not panic.
            [
                wanted[0]
                    .max(caps.min_image_extent.width)
                    .min(caps.max_image_extent.width),
                wanted[1]
                    .max(caps.min_image_extent.height)
                    .min(caps.max_image_extent.height),
            ]
        };
        Ok(if extent.contains(&0) { [0, 0] } else { extent })
    }

    fn capabilities(&self) -> Result<vk::SurfaceCapabilitiesKHR> {
        // SAFETY: valid physical device and surface.
        unsafe {
            self.surface_loader()?
                .get_physical_device_surface_capabilities(self.device.adapter.raw, self.surface)
        }
        .map_err(vk_error)
        .context("vkGetPhysicalDeviceSurfaceCapabilitiesKHR")
    }

    fn present_mode(&self) -> Result<vk::PresentModeKHR> {
        if self.desc.vsync {
            return Ok(vk::PresentModeKHR::FIFO);
        }
        // SAFETY: valid physical device and surface.
        let modes = unsafe {
            self.surface_loader()?
                .get_physical_device_surface_present_modes(self.device.adapter.raw, self.surface)
        }
        .map_err(vk_error)
        .context("vkGetPhysicalDeviceSurfacePresentModesKHR")?;
        Ok([vk::PresentModeKHR::MAILBOX, vk::PresentModeKHR::IMMEDIATE]
            .into_iter()
            .find(|m| modes.contains(m))
            .unwrap_or(vk::PresentModeKHR::FIFO))
    }

    fn create_raw(&self, extent: [u32; 2], old: vk::SwapchainKHR) -> Result<vk::SwapchainKHR> {
        let caps = self.capabilities()?;
        let mut image_count = caps.min_image_count + 1;
        if caps.max_image_count > 0 {
            image_count = image_count.min(caps.max_image_count);
        }
        let transfer = vk::ImageUsageFlags::TRANSFER_SRC | vk::ImageUsageFlags::TRANSFER_DST;
        let usage = vk::ImageUsageFlags::COLOR_ATTACHMENT | (caps.supported_usage_flags & transfer);
        let composite = [
            vk::CompositeAlphaFlagsKHR::OPAQUE,
            vk::CompositeAlphaFlagsKHR::INHERIT,
            vk::CompositeAlphaFlagsKHR::PRE_MULTIPLIED,
            vk::CompositeAlphaFlagsKHR::POST_MULTIPLIED,
        ]
        .into_iter()
        .find(|c| caps.supported_composite_alpha.contains(*c))
        .unwrap_or(vk::CompositeAlphaFlagsKHR::OPAQUE);
        let info = vk::SwapchainCreateInfoKHR::default()
            .surface(self.surface)
            .min_image_count(image_count)
            .image_format(self.format.raw())
            .image_color_space(vk::ColorSpaceKHR::SRGB_NONLINEAR)
            .image_extent(vk::Extent2D {
                width: extent[0],
                height: extent[1],
            })
            .image_array_layers(1)
            .image_usage(usage)
            .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
            .pre_transform(caps.current_transform)
            .composite_alpha(composite)
            .present_mode(self.present_mode()?)
            .clipped(true)
            .old_swapchain(old);
        // SAFETY: valid surface; the old swapchain (or null) belongs to it.
        unsafe { self.loader()?.create_swapchain(&info, None) }
            .map_err(vk_error)
            .with_context(|| format!("creating a {extent:?} {:?} swapchain", self.format))
    }

    /// Wraps the new swapchain's images and makes one present semaphore per image.
    fn wrap_images(&mut self) -> Result<()> {
        // SAFETY: valid swapchain of this device.
        let raw_images = unsafe { self.loader()?.get_swapchain_images(self.raw) }
            .map_err(vk_error)
            .context("vkGetSwapchainImagesKHR")?;
        let desc = ImageDesc::new_2d(self.format, self.extent).usage(ImageUsage::COLOR_ATTACHMENT);
        for (i, raw) in raw_images.into_iter().enumerate() {
            // SAFETY: raw is an image of this swapchain, 2D with one level and layer, in
            // `format` and `extent`; release_images drops the wrapper before the swapchain.
            let image = unsafe {
                Image::borrowed(&self.device, raw, desc, &format!("swapchain image {i}"))
            }?;
            self.images.push(image);
            let semaphore = self.binary_semaphore(&format!("swapchain image {i} rendered"))?;
            self.rendered.push(semaphore);
        }
        Ok(())
    }

    /// Drops the image wrappers and present semaphores. The device must be idle.
    fn release_images(&mut self) -> Result<()> {
        self.images.clear();
        for semaphore in self.rendered.drain(..) {
            // SAFETY: the device is idle (callers wait), so no present waits on it.
            unsafe { self.device.raw.destroy_semaphore(semaphore, None) };
        }
        // Frees the retired views now, before their swapchain goes.
        self.device.wait_idle()
    }
}

impl Drop for Swapchain {
    fn drop(&mut self) {
        if let Err(e) = self.device.wait_device_idle() {
            log::error!("waiting for the device before destroying the swapchain: {e:#}");
        }
        if let Err(e) = self.release_images() {
            log::error!("releasing the swapchain images: {e:#}");
        }
        // SAFETY: the device is idle and the image views are freed; each handle is destroyed
        // once, the swapchain before its surface, while the window is still alive.
        unsafe {
            for semaphore in self.acquired.drain(..) {
                self.device.raw.destroy_semaphore(semaphore, None);
            }
            if let Some(loader) = &self.device.swapchain {
                loader.destroy_swapchain(self.raw, None);
            }
            if let Some(loader) = &self.device.instance.surface {
                loader.destroy_surface(self.surface, None);
            }
        }
    }
}

/// Records one image barrier for all of `image`.
fn record_image_barrier(
    recorder: &mut Recorder<'_>,
    image: &Image,
    barrier: vk::ImageMemoryBarrier2<'_>,
) -> Result<()> {
    recorder.outside_rendering("a swapchain image transition")?;
    let barrier = barrier
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .image(image.raw)
        .subresource_range(
            vk::ImageSubresourceRange::default()
                .aspect_mask(vk::ImageAspectFlags::COLOR)
                .level_count(1)
                .layer_count(1),
        );
    let barriers = [barrier];
    let info = vk::DependencyInfo::default().image_memory_barriers(&barriers);
    // SAFETY: the recorder is recording, outside a rendering scope (checked above), on the
    // image's device.
    unsafe { recorder.device.cmd_pipeline_barrier2(recorder.cmd, &info) };
    Ok(())
}

fn lock<T>(m: &Mutex<T>) -> Result<std::sync::MutexGuard<'_, T>> {
    m.lock()
        .map_err(|_| anyhow::anyhow!("swapchain state lock poisoned"))
}

/// A surface for `window`, checked to be presentable from the device's queue family (an
/// unpresentable one is destroyed again).
///
/// # Safety
/// The caller keeps `window` alive until the surface is destroyed.
unsafe fn create_surface<W>(
    device: &Device,
    surface_loader: &khr::surface::Instance,
    window: &W,
) -> Result<vk::SurfaceKHR>
where
    W: HasWindowHandle + HasDisplayHandle,
{
    let instance = &device.instance;
    let display = window
        .display_handle()
        .map_err(|e| anyhow::anyhow!("the window's display handle: {e}"))?
        .as_raw();
    let window_handle = window
        .window_handle()
        .map_err(|e| anyhow::anyhow!("the window handle: {e}"))?
        .as_raw();
    // SAFETY: both handles are valid for as long as `window` lives, and the caller keeps
    // `window` alive until the surface is destroyed.
    let surface = unsafe {
        ash_window::create_surface(&instance.entry, &instance.raw, display, window_handle, None)
    }
    .map_err(vk_error)
    .context("creating the window surface")?;
    // SAFETY: valid physical device, family and surface.
    let supported = unsafe {
        surface_loader.get_physical_device_surface_support(
            device.adapter.raw,
            device.adapter.queue_family,
            surface,
        )
    };
    if supported != Ok(true) {
        // SAFETY: the surface was created above and is not used by anything.
        unsafe { surface_loader.destroy_surface(surface, None) };
        bail!(
            "device {:?}: its queue family {} cannot present to this window",
            device.adapter.name,
            device.adapter.queue_family
        );
    }
    Ok(surface)
}
