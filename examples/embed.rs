//! A minimal host program that embeds slfvk as a renderer backend: it creates its own Vulkan
//! instance, device, queue, allocator, command buffers and offscreen target with `ash`, hands
//! them to `slfvk::embed`, draws the built-in scene's light field (baked at `draft` quality
//! first when no up-to-date `.slf` is cached) inside its own rendering scope with two frames in
//! flight, writes a PNG and prints the image size and mean colour.
//!
//! `cargo run --example embed -- [-o embed.png] [--width W] [--height H] [--frames N]`;
//! `SLFVK_VALIDATION` (`0`, `1`, `required`, `sync`) picks the host's validation layer.
//!
//! `tests/embed.rs` includes this file as a module and calls [`run`], so the test suite runs
//! exactly this host.

use anyhow::{bail, Context, Result};
use ash::vk;
use glam::Vec3;
use gpu_allocator::vulkan::{
    Allocation, AllocationCreateDesc, AllocationScheme, Allocator, AllocatorCreateDesc,
};
use gpu_allocator::MemoryLocation;
use slfvk::embed::{
    load_scene, Device, Diagnostics, DrawParams, Format, HostDeviceDesc, HostPass, HostScope,
    Instance, SlfRenderer, SlfRendererDesc, View,
};
use slfvk::render::image_file;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};

/// What [`run`] renders.
pub struct HostOptions {
    /// The `.slf` of the built-in scene (see [`draft_slf`]).
    pub slf: PathBuf,
    pub width: u32,
    pub height: u32,
    /// Frames rendered (all of the same view); the last one is returned.
    pub frames: usize,
    /// Frames the host keeps in flight (command buffer, fence and target each).
    pub frames_in_flight: usize,
    /// How many times the scene and renderer are created and dropped before the frames.
    pub recreate: usize,
    /// Hand the host's allocator to slfvk (else slfvk creates its own on the host's device).
    pub share_allocator: bool,
    /// Load the validation layer / add synchronization validation on the host's instance.
    pub validation: bool,
    pub sync_validation: bool,
}

/// The up-to-date draft `.slf` of the built-in scene in `cache`, baked and compressed there
/// through the library when missing.
pub fn draft_slf(cache: &Path) -> Result<PathBuf> {
    use slfvk::bake::plan::{plan, Quality};
    use slfvk::slf::settings::SettingsOverrides;
    let scene = slfvk::scene::builtin::builtin_scene();
    let plan = plan(
        &scene,
        Quality::Draft,
        &SettingsOverrides::default(),
        slfvk::embed::DEFAULT_SEED,
    )?;
    let source =
        slfvk::embed::find_or_build_slf(&scene, None, &plan, cache, &AtomicBool::new(false))?;
    Ok(source.path().to_path_buf())
}

/// Runs the host: returns the last frame (linear RGB from an RGBA16F target) and the
/// diagnostics slfvk counted on the host's instance, read after everything was destroyed.
pub fn run(options: &HostOptions) -> Result<(image_file::Image, Arc<Diagnostics>)> {
    let host = Host::new(options.validation, options.sync_validation)?;
    let slf_instance = host
        .slf_instance
        .clone()
        .context("slfvk instance wrapper")?;
    let diagnostics = slf_instance.diagnostics();
    let image = {
        // SAFETY: API 1.3 device with timeline semaphores, synchronization2 and dynamic
        // rendering; the queue is used by this thread only; the device outlives the wrapper.
        let device = unsafe {
            Device::from_host(
                slf_instance,
                HostDeviceDesc {
                    physical_device: host.physical_device,
                    device: host.device.clone(),
                    queue: host.queue,
                    queue_family: host.queue_family,
                    api_version: vk::API_VERSION_1_3,
                    allocator: options.share_allocator.then(|| Arc::clone(&host.allocator)),
                },
            )?
        };
        let scene = slfvk::scene::builtin::builtin_scene();
        let desc = SlfRendererDesc::new(Format::Rgba16Float, Some(Format::Depth32Float));
        for _ in 0..options.recreate {
            let gpu_scene = load_scene(&device, &scene, &options.slf)?;
            let renderer = SlfRenderer::new(&device, &desc)?;
            drop((renderer, gpu_scene));
        }
        let gpu_scene = load_scene(&device, &scene, &options.slf)?;
        let renderer = SlfRenderer::new(&device, &desc)?;
        let camera = scene.camera_or_default(None)?;
        let aspect = options.width as f32 / options.height as f32;
        let terms = 8;
        let params = DrawParams::from_view(&View::from_camera(&camera, aspect, terms, 0.0));
        let image = host.render(&device, options, |pass| {
            renderer.draw(pass, &gpu_scene, &params)
        })?;
        // The host's frames have completed (render waited for its fences): slfvk's objects
        // go first, then the Device wrapper; Host::drop then destroys the host's device.
        drop((renderer, gpu_scene));
        if Arc::strong_count(&device) != 1 {
            bail!(
                "a slfvk object still holds the device after the scene and renderer were dropped"
            );
        }
        drop(device);
        image
    };
    drop(host);
    Ok((image, diagnostics))
}

fn main() -> Result<()> {
    let mut output = PathBuf::from("embed.png");
    let (mut width, mut height, mut frames) = (320u32, 240u32, 4usize);
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = || args.next().with_context(|| format!("{arg} needs a value"));
        match arg.as_str() {
            "-o" | "--output" => output = PathBuf::from(value()?),
            "--width" => width = value()?.parse().context("--width")?,
            "--height" => height = value()?.parse().context("--height")?,
            "--frames" => frames = value()?.parse().context("--frames")?,
            other => bail!("unknown argument {other:?} (-o, --width, --height, --frames)"),
        }
    }
    let policy = slfvk::gpu::InstanceDesc::from_env()?;
    let options = HostOptions {
        slf: draft_slf(&slfvk::embed::cache_dir()?)?,
        width,
        height,
        frames: frames.max(1),
        frames_in_flight: 2,
        recreate: 0,
        share_allocator: true,
        validation: policy.validation != slfvk::gpu::Validation::Off,
        sync_validation: policy.sync_validation,
    };
    let (image, diagnostics) = run(&options)?;
    diagnostics.check_clean()?;
    image.write(&output, 0.0)?;
    let mean = image.pixels.iter().fold(Vec3::ZERO, |a, p| a + *p) / image.pixels.len() as f32;
    println!(
        "{}×{} mean colour ({:.4}, {:.4}, {:.4}) → {}",
        image.width,
        image.height,
        mean.x,
        mean.y,
        mean.z,
        output.display()
    );
    Ok(())
}

/// The host's own Vulkan objects.
struct Host {
    /// slfvk's wrapper of `instance` (its messenger counts validation messages); dropped
    /// after the device is destroyed, so the layer's leak report at vkDestroyDevice counts.
    slf_instance: Option<Arc<Instance>>,
    instance: ash::Instance,
    physical_device: vk::PhysicalDevice,
    device: ash::Device,
    queue: vk::Queue,
    queue_family: u32,
    allocator: std::mem::ManuallyDrop<Arc<Mutex<Allocator>>>,
    pool: vk::CommandPool,
    /// The loader: kept loaded until after `instance` is destroyed (a field drops after
    /// `Drop::drop` ran).
    _entry: ash::Entry,
}

/// One frame in flight: its command buffer, fence, targets and readback buffer.
struct FrameSlot {
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
    color: (vk::Image, vk::ImageView, Allocation),
    depth: (vk::Image, vk::ImageView, Allocation),
    readback: (vk::Buffer, Allocation),
}

impl Host {
    fn new(validation: bool, sync_validation: bool) -> Result<Self> {
        // SAFETY: loads the system Vulkan loader.
        let entry = unsafe { ash::Entry::load() }.context("loading libvulkan")?;
        let app = vk::ApplicationInfo::default()
            .application_name(c"slfvk embed example")
            .api_version(vk::API_VERSION_1_3);
        let layers = if validation {
            vec![c"VK_LAYER_KHRONOS_validation".as_ptr()]
        } else {
            vec![]
        };
        let extensions = [ash::ext::debug_utils::NAME.as_ptr()];
        let sync = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut features = vk::ValidationFeaturesEXT::default().enabled_validation_features(&sync);
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions);
        if validation && sync_validation {
            info = info.push_next(&mut features);
        }
        // SAFETY: the create info and its pointers outlive the call.
        let instance = unsafe { entry.create_instance(&info, None) }.context("vkCreateInstance")?;
        // SAFETY: valid instance.
        let physical_devices = unsafe { instance.enumerate_physical_devices() }?;
        let (physical_device, queue_family) = physical_devices
            .iter()
            .find_map(|&pd| {
                // SAFETY: pd comes from this instance.
                let props = unsafe { instance.get_physical_device_properties(pd) };
                // SAFETY: as above.
                let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
                let family = families.iter().position(|f| {
                    f.queue_flags
                        .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
                })?;
                (props.api_version >= vk::API_VERSION_1_3).then_some((pd, family as u32))
            })
            .context("no Vulkan 1.3 device with a graphics queue")?;
        let priorities = [1.0];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(queue_family)
            .queue_priorities(&priorities)];
        let mut v12 = vk::PhysicalDeviceVulkan12Features::default().timeline_semaphore(true);
        let mut v13 = vk::PhysicalDeviceVulkan13Features::default()
            .synchronization2(true)
            .dynamic_rendering(true);
        let device_info = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queues)
            .push_next(&mut v12)
            .push_next(&mut v13);
        // SAFETY: valid physical device; the features are core 1.3.
        let device = unsafe { instance.create_device(physical_device, &device_info, None) }
            .context("vkCreateDevice")?;
        // SAFETY: queue 0 of the family was requested.
        let queue = unsafe { device.get_device_queue(queue_family, 0) };
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.clone(),
            device: device.clone(),
            physical_device,
            debug_settings: Default::default(),
            buffer_device_address: false,
            allocation_sizes: Default::default(),
        })?;
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(queue_family)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        // SAFETY: valid device.
        let pool = unsafe { device.create_command_pool(&pool_info, None) }?;
        // SAFETY: the instance has debug utils and is destroyed only after the wrapper (and
        // every slfvk device, which holds it) is dropped, in Host::drop.
        let slf_instance =
            unsafe { Instance::from_host(entry.clone(), instance.clone(), true, validation)? };
        Ok(Self {
            slf_instance: Some(slf_instance),
            instance,
            physical_device,
            device,
            queue,
            queue_family,
            allocator: std::mem::ManuallyDrop::new(Arc::new(Mutex::new(allocator))),
            pool,
            _entry: entry,
        })
    }

    /// Renders `options.frames` frames, each recorded by the host with `draw` inside its
    /// rendering scope, `options.frames_in_flight` at a time; returns the last one.
    fn render<'s>(
        &self,
        device: &Arc<Device>,
        options: &HostOptions,
        draw: impl Fn(&mut HostPass<'s>) -> Result<()>,
    ) -> Result<image_file::Image> {
        let slots = (0..options.frames_in_flight.max(1))
            .map(|i| self.frame_slot(options, i))
            .collect::<Result<Vec<_>>>()?;
        let mut last = 0;
        for frame in 0..options.frames {
            last = frame % slots.len();
            let slot = &slots[last];
            // SAFETY: the fence, command buffer and images belong to this host's device; the
            // slot's previous frame is waited for before its command buffer is reused.
            unsafe {
                self.device.wait_for_fences(&[slot.fence], true, u64::MAX)?;
                self.device.reset_fences(&[slot.fence])?;
                self.device
                    .reset_command_buffer(slot.cmd, vk::CommandBufferResetFlags::empty())?;
                let begin = vk::CommandBufferBeginInfo::default()
                    .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
                self.device.begin_command_buffer(slot.cmd, &begin)?;
                self.record_frame(device, slot, options, &draw)?;
                self.device.end_command_buffer(slot.cmd)?;
                let cmds = [slot.cmd];
                let submit = vk::SubmitInfo::default().command_buffers(&cmds);
                self.device
                    .queue_submit(self.queue, &[submit], slot.fence)?;
            }
        }
        let fences: Vec<vk::Fence> = slots.iter().map(|s| s.fence).collect();
        // SAFETY: the fences belong to this device.
        unsafe { self.device.wait_for_fences(&fences, true, u64::MAX) }?;
        let bytes = slots[last]
            .readback
            .1
            .mapped_slice()
            .context("readback buffer not host-visible")?;
        let pixels = bytes
            .chunks_exact(8)
            .map(|t| {
                let c = |i: usize| half::f16::from_le_bytes([t[2 * i], t[2 * i + 1]]).to_f32();
                Vec3::new(c(0), c(1), c(2))
            })
            .collect();
        let image = image_file::Image {
            width: options.width,
            height: options.height,
            pixels,
        };
        for slot in slots {
            self.destroy_slot(slot);
        }
        Ok(image)
    }

    /// Records one frame: the host's barriers, its rendering scope with slfvk's draws, and
    /// the copy of the colour target into the slot's readback buffer.
    ///
    /// # Safety
    /// `slot.cmd` is recording.
    unsafe fn record_frame<'s>(
        &self,
        device: &Arc<Device>,
        slot: &FrameSlot,
        options: &HostOptions,
        draw: &impl Fn(&mut HostPass<'s>) -> Result<()>,
    ) -> Result<()> {
        let color_range = subresource(vk::ImageAspectFlags::COLOR);
        let depth_range = subresource(vk::ImageAspectFlags::DEPTH);
        let to_attachments = [
            vk::ImageMemoryBarrier2::default()
                .src_stage_mask(vk::PipelineStageFlags2::COPY)
                .dst_stage_mask(vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT)
                .dst_access_mask(vk::AccessFlags2::COLOR_ATTACHMENT_WRITE)
                .old_layout(vk::ImageLayout::UNDEFINED)
                .new_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
                .image(slot.color.0)
                .subresource_range(color_range),
            vk::ImageMemoryBarrier2::default()
                .src_stage_mask(vk::PipelineStageFlags2::LATE_FRAGMENT_TESTS)
                .src_access_mask(vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_WRITE)
                .dst_stage_mask(
                    vk::PipelineStageFlags2::EARLY_FRAGMENT_TESTS
                        | vk::PipelineStageFlags2::LATE_FRAGMENT_TESTS,
                )
                .dst_access_mask(
                    vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_READ
                        | vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_WRITE,
                )
                .old_layout(vk::ImageLayout::UNDEFINED)
                .new_layout(vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL)
                .image(slot.depth.0)
                .subresource_range(depth_range),
        ];
        let cmd = slot.cmd;
        // SAFETY: recording (the caller); the images belong to this device.
        unsafe {
            self.device.cmd_pipeline_barrier2(
                cmd,
                &vk::DependencyInfo::default().image_memory_barriers(&to_attachments),
            );
        }
        let color = [vk::RenderingAttachmentInfo::default()
            .image_view(slot.color.1)
            .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                color: vk::ClearColorValue {
                    float32: [0.0, 0.0, 0.0, 1.0],
                },
            })];
        let depth = vk::RenderingAttachmentInfo::default()
            .image_view(slot.depth.1)
            .image_layout(vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::DONT_CARE)
            .clear_value(vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue {
                    depth: 0.0,
                    stencil: 0,
                },
            });
        let extent = vk::Extent2D {
            width: options.width,
            height: options.height,
        };
        let rendering = vk::RenderingInfo::default()
            .render_area(vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent,
            })
            .layer_count(1)
            .color_attachments(&color)
            .depth_attachment(&depth);
        let scope = HostScope {
            color_formats: vec![Format::Rgba16Float],
            depth_format: Some(Format::Depth32Float),
            samples: 1,
            extent: [options.width, options.height],
        };
        // SAFETY: recording; attachments in the layouts set above.
        unsafe { self.device.cmd_begin_rendering(cmd, &rendering) };
        {
            // SAFETY: cmd records inside the scope just begun with exactly `scope`'s
            // attachments; the scene and renderer outlive the frame (run drops them after
            // render waited for every fence).
            let mut pass = unsafe { HostPass::new(device, cmd, &scope, "embed example frame")? };
            draw(&mut pass)?;
        }
        let to_copy = [vk::ImageMemoryBarrier2::default()
            .src_stage_mask(vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT)
            .src_access_mask(vk::AccessFlags2::COLOR_ATTACHMENT_WRITE)
            .dst_stage_mask(vk::PipelineStageFlags2::COPY)
            .dst_access_mask(vk::AccessFlags2::TRANSFER_READ)
            .old_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
            .new_layout(vk::ImageLayout::TRANSFER_SRC_OPTIMAL)
            .image(slot.color.0)
            .subresource_range(color_range)];
        let to_host = [vk::BufferMemoryBarrier2::default()
            .src_stage_mask(vk::PipelineStageFlags2::COPY)
            .src_access_mask(vk::AccessFlags2::TRANSFER_WRITE)
            .dst_stage_mask(vk::PipelineStageFlags2::HOST)
            .dst_access_mask(vk::AccessFlags2::HOST_READ)
            .buffer(slot.readback.0)
            .size(vk::WHOLE_SIZE)];
        let region = vk::BufferImageCopy::default()
            .image_subresource(
                vk::ImageSubresourceLayers::default()
                    .aspect_mask(vk::ImageAspectFlags::COLOR)
                    .layer_count(1),
            )
            .image_extent(vk::Extent3D {
                width: options.width,
                height: options.height,
                depth: 1,
            });
        // SAFETY: recording; the scope is closed before the barriers and the copy.
        unsafe {
            self.device.cmd_end_rendering(cmd);
            self.device.cmd_pipeline_barrier2(
                cmd,
                &vk::DependencyInfo::default().image_memory_barriers(&to_copy),
            );
            self.device.cmd_copy_image_to_buffer(
                cmd,
                slot.color.0,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                slot.readback.0,
                &[region],
            );
            self.device.cmd_pipeline_barrier2(
                cmd,
                &vk::DependencyInfo::default().buffer_memory_barriers(&to_host),
            );
        }
        Ok(())
    }

    fn frame_slot(&self, options: &HostOptions, index: usize) -> Result<FrameSlot> {
        let alloc_info = vk::CommandBufferAllocateInfo::default()
            .command_pool(self.pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: valid device and pool; the fence starts signalled so frame 0 need not wait.
        let (cmd, fence) = unsafe {
            (
                self.device.allocate_command_buffers(&alloc_info)?[0],
                self.device.create_fence(
                    &vk::FenceCreateInfo::default().flags(vk::FenceCreateFlags::SIGNALED),
                    None,
                )?,
            )
        };
        let extent = [options.width, options.height];
        let color = self.image(
            vk::Format::R16G16B16A16_SFLOAT,
            extent,
            vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC,
            vk::ImageAspectFlags::COLOR,
            &format!("host colour {index}"),
        )?;
        let depth = self.image(
            vk::Format::D32_SFLOAT,
            extent,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
            vk::ImageAspectFlags::DEPTH,
            &format!("host depth {index}"),
        )?;
        let size = u64::from(options.width) * u64::from(options.height) * 8;
        let buffer_info = vk::BufferCreateInfo::default()
            .size(size)
            .usage(vk::BufferUsageFlags::TRANSFER_DST);
        // SAFETY: valid device; the buffer gets memory bound once below.
        let buffer = unsafe { self.device.create_buffer(&buffer_info, None) }?;
        // SAFETY: as above.
        let requirements = unsafe { self.device.get_buffer_memory_requirements(buffer) };
        let allocation = self.allocate(
            &format!("host readback {index}"),
            requirements,
            MemoryLocation::GpuToCpu,
            true,
        )?;
        // SAFETY: the allocation fits the buffer's requirements.
        unsafe {
            self.device
                .bind_buffer_memory(buffer, allocation.memory(), allocation.offset())
        }?;
        Ok(FrameSlot {
            cmd,
            fence,
            color,
            depth,
            readback: (buffer, allocation),
        })
    }

    fn image(
        &self,
        format: vk::Format,
        [width, height]: [u32; 2],
        usage: vk::ImageUsageFlags,
        aspect: vk::ImageAspectFlags,
        name: &str,
    ) -> Result<(vk::Image, vk::ImageView, Allocation)> {
        let info = vk::ImageCreateInfo::default()
            .image_type(vk::ImageType::TYPE_2D)
            .format(format)
            .extent(vk::Extent3D {
                width,
                height,
                depth: 1,
            })
            .mip_levels(1)
            .array_layers(1)
            .samples(vk::SampleCountFlags::TYPE_1)
            .usage(usage);
        // SAFETY: valid device; memory is bound once below, the view made after.
        unsafe {
            let image = self.device.create_image(&info, None)?;
            let requirements = self.device.get_image_memory_requirements(image);
            let allocation = self.allocate(name, requirements, MemoryLocation::GpuOnly, false)?;
            self.device
                .bind_image_memory(image, allocation.memory(), allocation.offset())?;
            let view_info = vk::ImageViewCreateInfo::default()
                .image(image)
                .view_type(vk::ImageViewType::TYPE_2D)
                .format(format)
                .subresource_range(subresource(aspect));
            let view = self.device.create_image_view(&view_info, None)?;
            Ok((image, view, allocation))
        }
    }

    fn allocate(
        &self,
        name: &str,
        requirements: vk::MemoryRequirements,
        location: MemoryLocation,
        linear: bool,
    ) -> Result<Allocation> {
        let mut allocator = self
            .allocator
            .lock()
            .map_err(|_| anyhow::anyhow!("allocator lock"))?;
        Ok(allocator.allocate(&AllocationCreateDesc {
            name,
            requirements,
            location,
            linear,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        })?)
    }

    /// Frees a slot whose frame has completed.
    fn destroy_slot(&self, slot: FrameSlot) {
        let Ok(mut allocator) = self.allocator.lock() else {
            return;
        };
        // SAFETY: every fence was waited for, so nothing of the slot is in use.
        unsafe {
            self.device.destroy_fence(slot.fence, None);
            self.device.free_command_buffers(self.pool, &[slot.cmd]);
            for (image, view, allocation) in [slot.color, slot.depth] {
                self.device.destroy_image_view(view, None);
                self.device.destroy_image(image, None);
                let _ = allocator.free(allocation);
            }
            self.device.destroy_buffer(slot.readback.0, None);
            let _ = allocator.free(slot.readback.1);
        }
    }
}

impl Drop for Host {
    fn drop(&mut self) {
        // SAFETY: slfvk's scene, renderer and Device wrapper were dropped before (run's
        // order); the allocator's last Arc goes before the device it allocates from, the
        // device before slfvk's messenger, the messenger before the instance.
        unsafe {
            let _ = self.device.device_wait_idle();
            self.device.destroy_command_pool(self.pool, None);
            std::mem::ManuallyDrop::drop(&mut self.allocator);
            self.device.destroy_device(None);
            drop(self.slf_instance.take());
            self.instance.destroy_instance(None);
        }
    }
}

fn subresource(aspect: vk::ImageAspectFlags) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange::default()
        .aspect_mask(aspect)
        .level_count(1)
        .layer_count(1)
}
