//! Dynamic rendering: a scope over colour and depth attachments ([`RenderingDesc`]) and the
//! draws inside it, with per-draw bindings ([`Recorder::draw`]) or a persistent set
//! ([`DrawTarget::draw_set`], also recorded into a host's scope by `HostPass`). No barrier
//! may be recorded inside a scope, so every draw is checked against the states its resources
//! were moved to before the scope began, and its pipeline against the scope's formats.

use anyhow::{bail, Context, Result};
use ash::vk;

use super::binding::Resource;
use super::{bind_pipeline, lock, Binding, Recorder};
use crate::gpu::device::Device;
use crate::gpu::image::Format;
use crate::gpu::sync::Access;
use crate::gpu::{Buffer, DescriptorSet, GraphicsPipeline, Image};

/// A colour attachment: cleared to `clear`, or loaded when `None`; always stored. A
/// multisampled `image` may be averaged into `resolve` (one sample, same format and extent)
/// at the end of the scope.
#[derive(Clone, Copy)]
pub struct ColorAttachment<'a> {
    pub image: &'a Image,
    pub clear: Option<[f32; 4]>,
    pub resolve: Option<&'a Image>,
}

impl<'a> ColorAttachment<'a> {
    /// `image`, cleared to `clear` (or loaded when `None`), not resolved.
    pub fn new(image: &'a Image, clear: Option<[f32; 4]>) -> Self {
        Self {
            image,
            clear,
            resolve: None,
        }
    }

    /// The same, resolved into `target` at the end of the scope.
    pub fn resolved_into(self, target: &'a Image) -> Self {
        Self {
            resolve: Some(target),
            ..self
        }
    }
}

/// What a rendering scope draws into and what its draws read. Reads and vertex buffers are
/// transitioned before the scope begins (barriers are not allowed inside it).
#[derive(Clone, Copy)]
pub struct RenderingDesc<'r, 'a> {
    pub color: &'r [ColorAttachment<'a>],
    /// Depth attachment, cleared to the given depth.
    pub depth: Option<(&'a Image, f32)>,
    /// Every binding the draws of this scope will use.
    pub reads: &'r [Binding<'a>],
    pub vertex_buffers: &'r [&'a Buffer],
}

/// The formats of the open rendering scope, checked against each draw's pipeline.
pub(crate) struct OpenRendering {
    pub color_formats: Vec<Format>,
    pub depth_format: Option<Format>,
    pub samples: u32,
}

/// Where draws with a persistent [`DescriptorSet`] are recorded: inside a [`Recorder`]'s
/// rendering scope, or inside a host's (`HostPass`). Code that draws through this trait
/// records the same commands into either.
pub trait DrawTarget<'a> {
    /// Draws `vertex_count` vertices of `pipeline` with `set` bound and push constants
    /// `push` (exactly the pipeline's size). The set's images must be in the graphics read
    /// state already ([`Recorder::prepare_reads`]) and the vertex buffer in the vertex-input
    /// state: no barrier can be recorded inside a rendering scope.
    fn draw_set(
        &mut self,
        pipeline: &'a GraphicsPipeline,
        set: &'a DescriptorSet,
        push: &[u8],
        vertex_buffer: Option<&'a Buffer>,
        vertex_count: u32,
    ) -> Result<()>;
}

/// The arguments of one [`DrawTarget::draw_set`].
pub(crate) struct SetDraw<'r> {
    pub pipeline: &'r GraphicsPipeline,
    pub set: &'r DescriptorSet,
    pub push: &'r [u8],
    pub vertex_buffer: Option<&'r Buffer>,
    pub vertex_count: u32,
}

/// Checks and records one draw with a persistent set into `cmd`, inside the scope `open`.
///
/// # Safety
/// `cmd` is a command buffer of `device` in the recording state inside a rendering scope
/// whose attachments have the formats and samples of `open`, with viewport and scissor set.
pub(crate) unsafe fn record_set_draw(
    device: &Device,
    cmd: vk::CommandBuffer,
    context: &str,
    open: &OpenRendering,
    draw: SetDraw<'_>,
) -> Result<()> {
    check_set_draw(context, open, &draw)?;
    check_set_draw_states(context, &draw)?;
    let SetDraw {
        pipeline,
        set,
        push,
        vertex_buffer,
        vertex_count,
    } = draw;
    // SAFETY: forwarded from the caller (recording inside a matching scope); the set, its
    // resources, the pipeline and the vertex buffer are borrowed for the recording's
    // lifetime and in the states checked above; the push size matches the layout.
    unsafe {
        record_draw(
            device,
            cmd,
            pipeline,
            set.raw,
            push,
            vertex_buffer,
            vertex_count,
        )
    };
    Ok(())
}

/// The set draw's pipeline matches the scope (formats and samples), its vertex buffer, its
/// set's binding kinds and its push-constant size.
fn check_set_draw(context: &str, open: &OpenRendering, draw: &SetDraw<'_>) -> Result<()> {
    let SetDraw { pipeline, set, .. } = draw;
    let name = &pipeline.core.name;
    if open.color_formats != pipeline.color_formats
        || open.depth_format != pipeline.depth_format
        || open.samples != pipeline.samples
    {
        bail!(
            "{context:?}: pipeline {name:?} renders to {:?}/{:?} at {} sample(s), the scope has \
             {:?}/{:?} at {}",
            pipeline.color_formats,
            pipeline.depth_format,
            pipeline.samples,
            open.color_formats,
            open.depth_format,
            open.samples
        );
    }
    if pipeline.has_vertex_buffer != draw.vertex_buffer.is_some() {
        bail!("{context:?}: pipeline {name:?} vertex buffer mismatch");
    }
    if set.kinds != pipeline.core.bindings {
        bail!(
            "{context:?}: pipeline {name:?} declares bindings {:?}, set {:?} has {:?}",
            pipeline.core.bindings,
            set.name(),
            set.kinds
        );
    }
    if draw.push.len() != pipeline.core.push_constant_bytes as usize {
        bail!(
            "{context:?}: pipeline {name:?} takes {} push-constant bytes, got {}",
            pipeline.core.push_constant_bytes,
            draw.push.len()
        );
    }
    Ok(())
}

/// The set's images are in the graphics read state and the vertex buffer in the vertex-input
/// state ([`Recorder::prepare_reads`]).
fn check_set_draw_states(context: &str, draw: &SetDraw<'_>) -> Result<()> {
    for image in draw.set.images() {
        let state = *lock(&image.last_access)?;
        if state != Access::GraphicsShaderRead {
            bail!(
                "{context:?}: image {:?} of set {:?} is in state {state:?}, not prepared for \
                 draws (Recorder::prepare_reads)",
                image.name(),
                draw.set.name()
            );
        }
    }
    if let Some(vb) = draw.vertex_buffer {
        if *lock(&vb.last_access)? != Access::VertexBuffer {
            bail!(
                "{context:?}: vertex buffer {:?} not prepared for draws (Recorder::prepare_reads)",
                vb.name()
            );
        }
    }
    Ok(())
}

/// Binds `pipeline` with `set` and `push`, binds the vertex buffer if any, and draws.
///
/// # Safety
/// `cmd` is a command buffer of `device` recording inside a rendering scope that matches
/// `pipeline`; `set` was written for the pipeline's layout; `push` has the pipeline's
/// push-constant size; the pipeline, the set's resources and `vertex_buffer` outlive the
/// submission and are in the states the draw reads them in.
unsafe fn record_draw(
    device: &Device,
    cmd: vk::CommandBuffer,
    pipeline: &GraphicsPipeline,
    set: vk::DescriptorSet,
    push: &[u8],
    vertex_buffer: Option<&Buffer>,
    vertex_count: u32,
) {
    let point = vk::PipelineBindPoint::GRAPHICS;
    // SAFETY: forwarded from the caller.
    unsafe {
        bind_pipeline(device, cmd, point, &pipeline.core, set, push);
        if let Some(vb) = vertex_buffer {
            device.raw.cmd_bind_vertex_buffers(cmd, 0, &[vb.raw], &[0]);
        }
        device.raw.cmd_draw(cmd, vertex_count, 1, 0, 0);
    }
}

impl<'a> Recorder<'a> {
    /// Opens a rendering scope over `desc`'s attachments (all of one extent), with viewport
    /// and scissor covering them.
    pub fn begin_rendering(&mut self, desc: &RenderingDesc<'_, 'a>) -> Result<()> {
        if self.rendering.is_some() {
            bail!("{:?}: rendering scope already open", self.name);
        }
        let [width, height, _] = self.attachment_extent(desc)?;
        let samples = self.attachment_samples(desc)?;
        self.transition_for_rendering(desc)?;
        let colors: Vec<vk::RenderingAttachmentInfo> =
            desc.color.iter().map(color_attachment_info).collect();
        let depth = desc
            .depth
            .map(|(image, clear)| depth_attachment_info(image, clear));
        let area = vk::Rect2D {
            offset: vk::Offset2D { x: 0, y: 0 },
            extent: vk::Extent2D { width, height },
        };
        let mut info = vk::RenderingInfo::default()
            .render_area(area)
            .layer_count(1)
            .color_attachments(&colors);
        if let Some(depth) = depth.as_ref() {
            info = info.depth_attachment(depth);
        }
        let viewport = full_viewport(width, height);
        // SAFETY: recording outside a scope; attachments transitioned above.
        unsafe {
            self.device.cmd_begin_rendering(self.cmd, &info);
            self.device.raw.cmd_set_viewport(self.cmd, 0, &[viewport]);
            self.device.raw.cmd_set_scissor(self.cmd, 0, &[area]);
        }
        self.rendering = Some(OpenRendering {
            color_formats: desc.color.iter().map(|c| c.image.desc().format).collect(),
            depth_format: desc.depth.map(|d| d.0.desc().format),
            samples,
        });
        Ok(())
    }

    /// The extent every attachment of `desc` shares (an error when there is none or they
    /// differ).
    fn attachment_extent(&self, desc: &RenderingDesc<'_, 'a>) -> Result<[u32; 3]> {
        let first = desc
            .color
            .first()
            .map(|c| c.image)
            .or(desc.depth.map(|d| d.0))
            .with_context(|| format!("{:?}: rendering without attachments", self.name))?;
        let attachments = desc
            .color
            .iter()
            .flat_map(|c| std::iter::once(c.image).chain(c.resolve))
            .chain(desc.depth.map(|d| d.0));
        for image in attachments {
            if image.desc().extent != first.desc().extent {
                bail!(
                    "{:?}: attachment {:?} is {:?}, {:?} is {:?}",
                    self.name,
                    image.name(),
                    image.desc().extent,
                    first.name(),
                    first.desc().extent
                );
            }
        }
        Ok(first.desc().extent)
    }

    /// The samples per pixel every attachment of `desc` shares; each resolve target has one
    /// sample and its attachment's format (an error naming them otherwise).
    fn attachment_samples(&self, desc: &RenderingDesc<'_, 'a>) -> Result<u32> {
        let mut images = desc
            .color
            .iter()
            .map(|c| c.image)
            .chain(desc.depth.map(|d| d.0));
        let samples = images.next().map_or(1, |i| i.desc().samples);
        for image in images {
            if image.desc().samples != samples {
                bail!(
                    "{:?}: attachment {:?} has {} samples, the others {samples}",
                    self.name,
                    image.name(),
                    image.desc().samples
                );
            }
        }
        for c in desc.color {
            let Some(target) = c.resolve else { continue };
            let (from, to) = (c.image.desc(), target.desc());
            if samples == 1 || to.samples != 1 || from.format != to.format {
                bail!(
                    "{:?}: {:?} ({:?}, {samples} samples) cannot resolve into {:?} ({:?}, {} \
                     samples): a multisampled attachment resolves into one sample of its format",
                    self.name,
                    c.image.name(),
                    from.format,
                    target.name(),
                    to.format,
                    to.samples
                );
            }
        }
        Ok(samples)
    }

    /// One barrier batch before the scope: the reads to the graphics read states, the
    /// attachments to their attachment states, the vertex buffers to vertex input.
    fn transition_for_rendering(&mut self, desc: &RenderingDesc<'_, 'a>) -> Result<()> {
        let reads = desc
            .reads
            .iter()
            .map(|b| Ok((*b, b.access(true)?)))
            .collect::<Result<Vec<_>>>()?;
        // A resolve target is written as a colour attachment (same stage, access and layout).
        let mut targets: Vec<(&Image, Access)> = desc
            .color
            .iter()
            .flat_map(|c| std::iter::once(c.image).chain(c.resolve))
            .map(|image| (image, Access::ColorAttachment))
            .collect();
        if let Some((depth, _)) = desc.depth {
            targets.push((depth, Access::DepthAttachment));
        }
        let vertex: Vec<(&Buffer, Access)> = desc
            .vertex_buffers
            .iter()
            .map(|b| (*b, Access::VertexBuffer))
            .collect();
        self.transition(&reads, &targets, &vertex)
    }

    /// Draws `vertex_count` vertices of `pipeline` in the open rendering scope. `bindings` and
    /// `vertex_buffer` must be listed in that scope's [`RenderingDesc`].
    pub fn draw(
        &mut self,
        pipeline: &'a GraphicsPipeline,
        bindings: &[Binding<'a>],
        push: &[u8],
        vertex_buffer: Option<&'a Buffer>,
        vertex_count: u32,
    ) -> Result<()> {
        self.check_draw_pipeline(pipeline, vertex_buffer)?;
        self.check_bindings(&pipeline.core, bindings, push)?;
        self.check_draw_states(bindings, vertex_buffer)?;
        let set = self.descriptor_set(&pipeline.core, bindings)?;
        // SAFETY: recording inside a scope whose formats match the pipeline; resources are
        // in the states checked above and outlive the submission.
        unsafe {
            record_draw(
                &self.device,
                self.cmd,
                pipeline,
                set,
                push,
                vertex_buffer,
                vertex_count,
            )
        };
        Ok(())
    }

    /// A rendering scope is open, its formats are the pipeline's, and a vertex buffer is given
    /// exactly when the pipeline reads one.
    fn check_draw_pipeline(
        &self,
        pipeline: &GraphicsPipeline,
        vertex_buffer: Option<&Buffer>,
    ) -> Result<()> {
        let name = &pipeline.core.name;
        let Some(open) = &self.rendering else {
            bail!(
                "{:?}: draw of {name:?} outside a rendering scope",
                self.name
            );
        };
        if open.color_formats != pipeline.color_formats
            || open.depth_format != pipeline.depth_format
            || open.samples != pipeline.samples
        {
            bail!(
                "{:?}: pipeline {name:?} renders to {:?}/{:?} at {} sample(s), the scope has \
                 {:?}/{:?} at {}",
                self.name,
                pipeline.color_formats,
                pipeline.depth_format,
                pipeline.samples,
                open.color_formats,
                open.depth_format,
                open.samples
            );
        }
        if pipeline.has_vertex_buffer != vertex_buffer.is_some() {
            bail!("{:?}: pipeline {name:?} vertex buffer mismatch", self.name);
        }
        Ok(())
    }

    /// Every binding and the vertex buffer are in the states the scope's
    /// [`RenderingDesc`] moved them to.
    fn check_draw_states(
        &self,
        bindings: &[Binding<'_>],
        vertex_buffer: Option<&Buffer>,
    ) -> Result<()> {
        for binding in bindings {
            let state = match binding.resource {
                Resource::Buffer(b, _) => *lock(&b.last_access)?,
                Resource::Image(i, _) => *lock(&i.last_access)?,
            };
            let wanted = binding.access(true)?;
            if state != wanted {
                bail!(
                    "{:?}: draw binding {:?} is in state {state:?}; list it in RenderingDesc::reads",
                    self.name,
                    binding.name()
                );
            }
        }
        if let Some(vb) = vertex_buffer {
            if *lock(&vb.last_access)? != Access::VertexBuffer {
                bail!(
                    "{:?}: vertex buffer {:?} not listed in RenderingDesc::vertex_buffers",
                    self.name,
                    vb.name()
                );
            }
        }
        Ok(())
    }

    /// Moves the images of `sets` to the graphics read state (SHADER_READ_ONLY_OPTIMAL) and
    /// `vertex_buffers` to the vertex-input state, outside any rendering scope, so that draws
    /// with those sets need no barrier later — also draws into a host's rendering scope.
    pub fn prepare_reads(
        &mut self,
        sets: &[&'a DescriptorSet],
        vertex_buffers: &[&'a Buffer],
    ) -> Result<()> {
        self.outside_rendering("prepare_reads")?;
        let images: Vec<(&Image, Access)> = sets
            .iter()
            .flat_map(|set| set.images())
            .map(|image| (image, Access::GraphicsShaderRead))
            .collect();
        let buffers: Vec<(&Buffer, Access)> = vertex_buffers
            .iter()
            .map(|b| (*b, Access::VertexBuffer))
            .collect();
        self.transition(&[], &images, &buffers)
    }

    /// Closes the rendering scope.
    pub fn end_rendering(&mut self) -> Result<()> {
        if self.rendering.take().is_none() {
            bail!("{:?}: end_rendering without begin_rendering", self.name);
        }
        // SAFETY: recording inside a scope opened by begin_rendering.
        unsafe { self.device.cmd_end_rendering(self.cmd) };
        Ok(())
    }
}

impl<'a> DrawTarget<'a> for Recorder<'a> {
    fn draw_set(
        &mut self,
        pipeline: &'a GraphicsPipeline,
        set: &'a DescriptorSet,
        push: &[u8],
        vertex_buffer: Option<&'a Buffer>,
        vertex_count: u32,
    ) -> Result<()> {
        let Some(open) = &self.rendering else {
            bail!(
                "{:?}: draw of {:?} outside a rendering scope",
                self.name,
                pipeline.core.name
            );
        };
        let draw = SetDraw {
            pipeline,
            set,
            push,
            vertex_buffer,
            vertex_count,
        };
        // SAFETY: this recorder's command buffer is recording inside the scope `open`
        // describes (begin_rendering set viewport and scissor); everything drawn is borrowed
        // for 'a, until the recorder is submitted.
        unsafe { record_set_draw(&self.device, self.cmd, &self.name, open, draw) }
    }
}

/// A colour attachment cleared to its clear value, or loaded; always stored.
fn color_attachment_info(c: &ColorAttachment<'_>) -> vk::RenderingAttachmentInfo<'static> {
    let info = match c.resolve {
        // The average of the samples: what a box filter over the pixel gives (float targets
        // support it by the spec).
        Some(target) => vk::RenderingAttachmentInfo::default()
            .resolve_mode(vk::ResolveModeFlags::AVERAGE)
            .resolve_image_view(target.view)
            .resolve_image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL),
        None => vk::RenderingAttachmentInfo::default(),
    };
    info.image_view(c.image.view)
        .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
        .load_op(if c.clear.is_some() {
            vk::AttachmentLoadOp::CLEAR
        } else {
            vk::AttachmentLoadOp::LOAD
        })
        .store_op(vk::AttachmentStoreOp::STORE)
        .clear_value(vk::ClearValue {
            color: vk::ClearColorValue {
                float32: c.clear.unwrap_or_default(),
            },
        })
}

/// A depth attachment cleared to `clear` and stored.
fn depth_attachment_info(image: &Image, clear: f32) -> vk::RenderingAttachmentInfo<'static> {
    vk::RenderingAttachmentInfo::default()
        .image_view(image.view)
        .image_layout(vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL)
        .load_op(vk::AttachmentLoadOp::CLEAR)
        .store_op(vk::AttachmentStoreOp::STORE)
        .clear_value(vk::ClearValue {
            depth_stencil: vk::ClearDepthStencilValue {
                depth: clear,
                stencil: 0,
            },
        })
}

/// The viewport over a whole `width`×`height` attachment, depth 0..1.
fn full_viewport(width: u32, height: u32) -> vk::Viewport {
    vk::Viewport {
        x: 0.0,
        y: 0.0,
        width: width as f32,
        height: height as f32,
        min_depth: 0.0,
        max_depth: 1.0,
    }
}
