//! slfvk as a renderer backend inside a host program's own Vulkan frame loop: the front door.
//!
//! A host (game engine, viewer, DCC plug-in) keeps its instance, device, queues, swapchain and
//! frame loop; slfvk borrows them:
//!
//! 1. [`Instance::from_host`] and [`Device::from_host`] wrap the host's `ash` handles without
//!    taking ownership (dropping the wrappers destroys only what slfvk created: its debug
//!    messenger, its timeline semaphore, its resources, its allocator if the host passed none
//!    in [`HostDeviceDesc::allocator`]).
//! 2. [`find_or_build_slf`] gives the up-to-date `.slf` of a scene and its plan (from beside the
//!    scene or the [`cache_dir`], else baked and compressed there first: the pipeline of
//!    [`crate::pipeline`], the same as `slfvk run`'s); [`load_scene`] reads it and uploads its
//!    maps with the scene's triangles, staging through the queue named in
//!    [`HostDeviceDesc::queue`] and waiting for it there.
//! 3. [`SlfRenderer::new`] makes the pipeline for the host's colour and depth formats and
//!    sample count (dynamic rendering; no render pass of slfvk's). **Anti-aliasing is the
//!    host's choice:** a host drawing into multisampled attachments sets
//!    [`SlfRendererDesc::samples`] to their count (and [`HostScope::samples`] alike) and
//!    resolves them itself, before its tone mapping if it wants slfvk's result (linear
//!    radiance averaged, as `slfvk run` and `render --gpu` do at 4×); [`msaa_samples`] clamps
//!    a wish to what the device supports for a colour + depth pair.
//! 4. Each frame the host opens its rendering scope, wraps its command buffer in a
//!    [`HostPass`] and calls [`SlfRenderer::draw`] with its view/projection, per-object
//!    transforms and a runtime number of terms ([`DrawParams`]).
//!
//! # Synchronisation contract
//! - After [`load_scene`] returns, every texture of the scene is in SHADER_READ_ONLY_OPTIMAL
//!   and every vertex buffer ready for vertex input; slfvk's upload submissions have
//!   completed. Draws only read them, so the host owes no barrier for them, ever.
//! - The host's attachments must be in COLOR_ATTACHMENT_OPTIMAL / DEPTH_ATTACHMENT_OPTIMAL
//!   inside its scope (its own barriers, as for its own draws). slfvk writes the colour
//!   attachment (linear radiance, alpha 1) and tests and writes depth with
//!   [`SlfRendererDesc::depth_compare`].
//! - [`SlfRenderer::draw`] records no barrier and no submission, and changes the bound
//!   graphics pipeline, descriptor set 0, push constants, vertex buffer 0, viewport and
//!   scissor.
//! - **Frames in flight:** nothing is allocated or written per frame (the descriptor sets are
//!   written once at upload; camera, transform and terms are push constants inside the host's
//!   command buffer), so any number of frames may be in flight, sharing the scene and the
//!   renderer, with no stall and no per-frame ring to size.
//! - **Lifetimes:** slfvk cannot see the host's submissions, so drop the scene and the
//!   renderer only after the host's command buffers that drew them completed (the host's
//!   frame fences or `vkDeviceWaitIdle`), then the `Device` wrapper, then the host's device.
//! - slfvk submits to the named queue only inside [`load_scene`], `GpuScene::attach_raw`,
//!   [`Device::wait_idle`] and the wrappers' drops; the host must not use that queue from
//!   another thread meanwhile.
//!
//! `examples/embed.rs` is a complete host (its own instance, device, queue, allocator and
//! offscreen target, two frames in flight).
//!
//! ```no_run
//! # fn host(
//! #     entry: ash::Entry,
//! #     instance: ash::Instance,
//! #     physical_device: ash::vk::PhysicalDevice,
//! #     device: ash::Device,
//! #     queue: ash::vk::Queue,
//! #     cmd: ash::vk::CommandBuffer,
//! # ) -> anyhow::Result<()> {
//! use slfvk::embed::*;
//! // SAFETY: the host created these handles (API 1.3, debug utils enabled, the features
//! // Device::from_host lists) and destroys them only after the wrappers are dropped.
//! let slf_instance = unsafe { Instance::from_host(entry, instance, true, true)? };
//! let slf_device = unsafe {
//!     Device::from_host(
//!         slf_instance,
//!         HostDeviceDesc {
//!             physical_device,
//!             device,
//!             queue,
//!             queue_family: 0,
//!             api_version: ash::vk::API_VERSION_1_3,
//!             allocator: None,
//!         },
//!     )?
//! };
//! let scene = slfvk::scene::builtin::builtin_scene();
//! let gpu_scene = load_scene(&slf_device, &scene, "scene.slf".as_ref())?;
//! let desc = SlfRendererDesc::new(Format::Rgba16Float, Some(Format::Depth32Float));
//! let renderer = SlfRenderer::new(&slf_device, &desc)?;
//! let camera = scene.camera_or_default(None)?;
//! let view = View::from_camera(&camera, 16.0 / 9.0, 8, 0.0);
//! // … the host begins its command buffer and its rendering scope (1280×720) …
//! let scope = HostScope {
//!     color_formats: vec![Format::Rgba16Float],
//!     depth_format: Some(Format::Depth32Float),
//!     samples: 1,
//!     extent: [1280, 720],
//! };
//! // SAFETY: cmd records inside that scope; the host keeps everything alive until it completes.
//! let mut pass = unsafe { HostPass::new(&slf_device, cmd, &scope, "host frame")? };
//! renderer.draw(&mut pass, &gpu_scene, &DrawParams::from_view(&view))?;
//! // … the host ends its scope, submits, and later waits for its fence …
//! # Ok(())
//! # }
//! ```
#![forbid(unsafe_code)]

pub use crate::gpu::{
    DepthCompare, Device, Diagnostics, DrawTarget, Format, HostDeviceDesc, HostPass, HostScope,
    Instance,
};
pub use crate::pipeline::{cache_dir, find_or_build_slf, SlfSource, DEFAULT_SEED};
pub use crate::render::raster::{
    msaa_samples, reversed_z_perspective, DrawParams, GpuScene, Mode, SlfRenderer, SlfRendererDesc,
    View,
};

use crate::scene::Scene;
use crate::slf::compressed::SlfReader;
use anyhow::{Context, Result};
use std::path::Path;
use std::sync::Arc;

/// Opens the `.slf` at `slf` and uploads `scene`'s triangles and the maps of every shape the
/// file holds (shapes it lacks get the raster fallback: emission, or the base colour lit by
/// the scene environment's irradiance, under a headlight without one). The scene's
/// environment background is drawn by slfvk's own `Renderer`, not by [`SlfRenderer::draw`]:
/// a host draws its own background. Returns once the upload has completed on the device's queue, with the
/// textures in SHADER_READ_ONLY_OPTIMAL.
pub fn load_scene(device: &Arc<Device>, scene: &Scene, slf: &Path) -> Result<GpuScene> {
    let reader = SlfReader::open(slf)?;
    GpuScene::upload(device, scene, &reader)
        .with_context(|| format!("uploading {} for scene {:?}", slf.display(), scene.name))
}
