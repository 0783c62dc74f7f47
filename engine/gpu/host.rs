//! Recording into a host's command buffer: [`HostPass`], the [`DrawTarget`] for a rendering
//! scope that a host program (its own instance, device, queue and frame loop) opened with
//! dynamic rendering. slfvk only binds, pushes and draws there: no barrier, no render pass,
//! no submission, no per-frame descriptor allocation (draws bind persistent
//! [`DescriptorSet`]s and carry per-frame values as push constants).
//!
//! The one `unsafe` step is [`HostPass::new`]: the host vouches for a raw command buffer
//! slfvk cannot check. Everything recorded through the pass is then checked like a
//! [`Recorder`](super::Recorder)'s draws (formats, samples, bindings, resource states).

use super::buffer::Buffer;
use super::commands::{record_set_draw, DrawTarget, OpenRendering, SetDraw};
use super::descriptors::DescriptorSet;
use super::device::Device;
use super::image::Format;
use super::pipeline::GraphicsPipeline;
use anyhow::{bail, Result};
use ash::vk;
use std::marker::PhantomData;
use std::sync::Arc;

/// The host's open rendering scope, as its `vkCmdBeginRendering` declared it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HostScope {
    /// The colour attachments' formats, in attachment order.
    pub color_formats: Vec<Format>,
    /// The depth attachment's format, if the scope has one.
    pub depth_format: Option<Format>,
    /// Samples per pixel of the attachments (1 without MSAA).
    pub samples: u32,
    /// The render area's size in pixels (width, height): the pass sets viewport and scissor
    /// to it.
    pub extent: [u32; 2],
}

/// Draws recorded into a host's command buffer inside the host's rendering scope.
pub struct HostPass<'a> {
    device: Arc<Device>,
    cmd: vk::CommandBuffer,
    open: OpenRendering,
    name: String,
    _borrows: PhantomData<&'a ()>,
}

impl<'a> HostPass<'a> {
    /// Starts drawing into `cmd`, inside the host's scope `scope`; sets the dynamic viewport
    /// (depth range 0..1) and scissor to `scope.extent` (the host sets its own again if it
    /// draws more after slfvk with other values). `name` labels errors.
    ///
    /// # Safety
    /// - `cmd` is a primary command buffer of `device`'s VkDevice, in the recording state,
    ///   inside a dynamic-rendering scope (`vkCmdBeginRendering`) whose attachments have
    ///   exactly `scope`'s formats and samples, and whose render area covers `scope.extent`;
    /// - the host submits `cmd` to a queue of `device`'s queue family only after every slfvk
    ///   call that uploaded what the draws read has returned (those calls wait for their own
    ///   submissions), and keeps everything drawn (pipelines, sets, scenes) alive until `cmd`
    ///   has completed execution: slfvk's retirement cannot see the host's submissions.
    pub unsafe fn new(
        device: &Arc<Device>,
        cmd: vk::CommandBuffer,
        scope: &HostScope,
        name: &str,
    ) -> Result<Self> {
        let [width, height] = scope.extent;
        if width == 0 || height == 0 {
            bail!("{name:?}: host scope of {width}×{height} pixels");
        }
        let viewport = vk::Viewport {
            x: 0.0,
            y: 0.0,
            width: width as f32,
            height: height as f32,
            min_depth: 0.0,
            max_depth: 1.0,
        };
        let area = vk::Rect2D {
            offset: vk::Offset2D { x: 0, y: 0 },
            extent: vk::Extent2D { width, height },
        };
        // SAFETY: the caller guarantees cmd is recording on this device.
        unsafe {
            device.raw.cmd_set_viewport(cmd, 0, &[viewport]);
            device.raw.cmd_set_scissor(cmd, 0, &[area]);
        }
        Ok(Self {
            device: device.clone(),
            cmd,
            open: OpenRendering {
                color_formats: scope.color_formats.clone(),
                depth_format: scope.depth_format,
                samples: scope.samples,
            },
            name: name.to_string(),
            _borrows: PhantomData,
        })
    }
}

impl<'a> DrawTarget<'a> for HostPass<'a> {
    fn draw_set(
        &mut self,
        pipeline: &'a GraphicsPipeline,
        set: &'a DescriptorSet,
        push: &[u8],
        vertex_buffer: Option<&'a Buffer>,
        vertex_count: u32,
    ) -> Result<()> {
        let draw = SetDraw {
            pipeline,
            set,
            push,
            vertex_buffer,
            vertex_count,
        };
        // SAFETY: HostPass::new's contract: cmd records inside a scope matching `open`, with
        // viewport and scissor set there.
        unsafe { record_set_draw(&self.device, self.cmd, &self.name, &self.open, draw) }
    }
}
