//! Command recording: dispatches, draws inside dynamic rendering, copies, timestamps, each
//! with the barriers its resources need.
//!
//! A [`Recorder<'a>`] borrows every resource it records for `'a`, so none can be dropped
//! before [`Device::submit`](super::Device::submit) consumes the recorder. Each recorder has
//! its own command pool and descriptor pools, retired behind its submission.

use super::buffer::Buffer;
use super::descriptors::DescriptorSet;
use super::device::{Device, Retired};
use super::error::vk_error;
use super::image::{Format, Image, Sampler};
use super::pipeline::{BindingKind, ComputePipeline, GraphicsPipeline, PipelineCore};
use super::query::TimestampQueries;
use super::sync::{buffer_barrier, image_barrier, Access};
use super::transfer::PendingReadback;
use anyhow::{bail, Context, Result};
use ash::vk;
use std::marker::PhantomData;
use std::sync::{Arc, Mutex};

/// Descriptor sets per descriptor pool; a recorder adds pools as it needs them.
const SETS_PER_POOL: u32 = 64;

/// How a shader uses a bound resource.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Use {
    Read,
    Write,
    ReadWrite,
}

/// The resource of a [`Binding`].
#[derive(Clone, Copy)]
enum Resource<'a> {
    Buffer(&'a Buffer, BindingKind),
    /// A storage image (no sampler) or a sampled image.
    Image(&'a Image, Option<&'a Sampler>),
}

/// One resource bound to a dispatch or draw; its position in the slice is its binding index.
#[derive(Clone, Copy)]
pub struct Binding<'a> {
    resource: Resource<'a>,
    use_: Use,
}

impl<'a> Binding<'a> {
    fn buffer(buffer: &'a Buffer, kind: BindingKind, use_: Use) -> Self {
        Self {
            resource: Resource::Buffer(buffer, kind),
            use_,
        }
    }
    fn image(image: &'a Image, sampler: Option<&'a Sampler>, use_: Use) -> Self {
        Self {
            resource: Resource::Image(image, sampler),
            use_,
        }
    }
    /// A storage buffer the shader only reads.
    pub fn storage_read(buffer: &'a Buffer) -> Self {
        Self::buffer(buffer, BindingKind::StorageBuffer, Use::Read)
    }
    /// A storage buffer the shader only writes.
    pub fn storage_write(buffer: &'a Buffer) -> Self {
        Self::buffer(buffer, BindingKind::StorageBuffer, Use::Write)
    }
    /// A storage buffer the shader reads and writes.
    pub fn storage_read_write(buffer: &'a Buffer) -> Self {
        Self::buffer(buffer, BindingKind::StorageBuffer, Use::ReadWrite)
    }
    /// A uniform buffer.
    pub fn uniform(buffer: &'a Buffer) -> Self {
        Self::buffer(buffer, BindingKind::UniformBuffer, Use::Read)
    }
    /// A storage image the shader only reads.
    pub fn image_read(image: &'a Image) -> Self {
        Self::image(image, None, Use::Read)
    }
    /// A storage image the shader only writes.
    pub fn image_write(image: &'a Image) -> Self {
        Self::image(image, None, Use::Write)
    }
    /// A storage image the shader reads and writes.
    pub fn image_read_write(image: &'a Image) -> Self {
        Self::image(image, None, Use::ReadWrite)
    }
    /// A sampled image with its sampler (`sampler2D`/`sampler3D`).
    pub fn sampled(image: &'a Image, sampler: &'a Sampler) -> Self {
        Self::image(image, Some(sampler), Use::Read)
    }

    fn kind(&self) -> BindingKind {
        match self.resource {
            Resource::Buffer(_, kind) => kind,
            Resource::Image(_, Some(_)) => BindingKind::SampledImage,
            Resource::Image(_, None) => BindingKind::StorageImage,
        }
    }

    fn name(&self) -> &str {
        match self.resource {
            Resource::Buffer(b, _) => b.name(),
            Resource::Image(i, _) => i.name(),
        }
    }

    /// The access this binding makes from a compute or a graphics pipeline.
    fn access(&self, graphics: bool) -> Result<Access> {
        let access = match (self.kind(), self.use_, graphics) {
            (BindingKind::UniformBuffer, _, false) => Access::ComputeUniform,
            (BindingKind::UniformBuffer, _, true) => Access::GraphicsUniform,
            (BindingKind::SampledImage, _, false) => Access::ComputeSampled,
            (_, Use::Read, true) => Access::GraphicsShaderRead,
            (_, Use::Read, false) => Access::ComputeStorageRead,
            (_, Use::Write, false) => Access::ComputeStorageWrite,
            (_, Use::ReadWrite, false) => Access::ComputeStorageReadWrite,
            (_, _, true) => bail!(
                "{:?}: graphics pipelines only read their bindings (no storage writes)",
                self.name()
            ),
        };
        Ok(access)
    }
}

/// A colour attachment: cleared to `clear`, or loaded when `None`; always stored.
#[derive(Clone, Copy)]
pub struct ColorAttachment<'a> {
    pub image: &'a Image,
    pub clear: Option<[f32; 4]>,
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
    let SetDraw {
        pipeline,
        set,
        push,
        vertex_buffer,
        vertex_count,
    } = draw;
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
    if pipeline.has_vertex_buffer != vertex_buffer.is_some() {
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
    if push.len() != pipeline.core.push_constant_bytes as usize {
        bail!(
            "{context:?}: pipeline {name:?} takes {} push-constant bytes, got {}",
            pipeline.core.push_constant_bytes,
            push.len()
        );
    }
    for image in set.images() {
        let state = *lock(&image.last_access)?;
        if state != Access::GraphicsShaderRead {
            bail!(
                "{context:?}: image {:?} of set {:?} is in state {state:?}, not prepared for \
                 draws (Recorder::prepare_reads)",
                image.name(),
                set.name()
            );
        }
    }
    if let Some(vb) = vertex_buffer {
        if *lock(&vb.last_access)? != Access::VertexBuffer {
            bail!(
                "{context:?}: vertex buffer {:?} not prepared for draws (Recorder::prepare_reads)",
                vb.name()
            );
        }
    }
    let raw = &device.raw;
    // SAFETY: forwarded from the caller (recording inside a matching scope); the set, its
    // resources, the pipeline and the vertex buffer are borrowed for the recording's
    // lifetime and in the states checked above; the push size matches the layout.
    unsafe {
        raw.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.core.raw);
        raw.cmd_bind_descriptor_sets(
            cmd,
            vk::PipelineBindPoint::GRAPHICS,
            pipeline.core.layout,
            0,
            &[set.raw],
            &[],
        );
        if !push.is_empty() {
            raw.cmd_push_constants(
                cmd,
                pipeline.core.layout,
                pipeline.core.push_stages,
                0,
                push,
            );
        }
        if let Some(vb) = vertex_buffer {
            raw.cmd_bind_vertex_buffers(cmd, 0, &[vb.raw], &[0]);
        }
        raw.cmd_draw(cmd, vertex_count, 1, 0, 0);
    }
    Ok(())
}

/// The arguments of one [`DrawTarget::draw_set`].
pub(crate) struct SetDraw<'r> {
    pub pipeline: &'r GraphicsPipeline,
    pub set: &'r DescriptorSet,
    pub push: &'r [u8],
    pub vertex_buffer: Option<&'r Buffer>,
    pub vertex_count: u32,
}

/// What a finished recorder hands to the queue.
pub(crate) struct RecordedParts {
    pub name: String,
    pub command_buffer: vk::CommandBuffer,
    pub pool: vk::CommandPool,
    pub descriptor_pools: Vec<vk::DescriptorPool>,
    /// Staging buffers that must live until the submission completes.
    pub owned: Vec<Arc<Buffer>>,
    pub readbacks: Vec<PendingReadback>,
}

/// Records one command buffer. Submit it with [`Device::submit`](super::Device::submit).
pub struct Recorder<'a> {
    pub(crate) device: Arc<Device>,
    name: String,
    pool: vk::CommandPool,
    pub(crate) cmd: vk::CommandBuffer,
    descriptor_pools: Vec<vk::DescriptorPool>,
    pub(crate) owned: Vec<Arc<Buffer>>,
    pub(crate) readbacks: Vec<PendingReadback>,
    rendering: Option<OpenRendering>,
    finished: bool,
    _borrows: PhantomData<&'a ()>,
}

impl<'a> Recorder<'a> {
    /// Starts a one-time-submit command buffer called `name`.
    pub fn new(device: &Arc<Device>, name: &str) -> Result<Self> {
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(device.adapter.queue_family)
            .flags(vk::CommandPoolCreateFlags::TRANSIENT);
        // SAFETY: valid device and create info.
        let pool = unsafe { device.raw.create_command_pool(&pool_info, None) }
            .map_err(vk_error)
            .with_context(|| format!("command pool for {name:?}"))?;
        let mut recorder = Self {
            device: device.clone(),
            name: name.to_string(),
            pool,
            cmd: vk::CommandBuffer::null(),
            descriptor_pools: Vec::new(),
            owned: Vec::new(),
            readbacks: Vec::new(),
            rendering: None,
            finished: false,
            _borrows: PhantomData,
        };
        let alloc_info = vk::CommandBufferAllocateInfo::default()
            .command_pool(pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: the pool was created above on this device.
        recorder.cmd = unsafe { device.raw.allocate_command_buffers(&alloc_info) }
            .map_err(vk_error)
            .with_context(|| format!("command buffer for {name:?}"))?[0];
        let begin = vk::CommandBufferBeginInfo::default()
            .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
        // SAFETY: a fresh command buffer in the initial state.
        unsafe { device.raw.begin_command_buffer(recorder.cmd, &begin) }
            .map_err(vk_error)
            .with_context(|| format!("beginning {name:?}"))?;
        device.set_name(pool, &format!("{name} pool"));
        device.set_name(recorder.cmd, name);
        Ok(recorder)
    }

    /// Records `pipeline` over `groups` workgroups with `bindings` (binding i = entry i) and
    /// push constants `push` (exactly the pipeline's declared size).
    pub fn dispatch(
        &mut self,
        pipeline: &'a ComputePipeline,
        bindings: &[Binding<'a>],
        push: &[u8],
        groups: [u32; 3],
    ) -> Result<()> {
        if self.rendering.is_some() {
            bail!(
                "{:?}: dispatch of {:?} inside a rendering scope",
                self.name,
                pipeline.core.name
            );
        }
        self.check_bindings(&pipeline.core, bindings, push)?;
        let accesses = bindings
            .iter()
            .map(|b| Ok((*b, b.access(false)?)))
            .collect::<Result<Vec<_>>>()?;
        self.transition(&accesses, &[], &[])?;
        let set = self.descriptor_set(&pipeline.core, bindings)?;
        let raw = &self.device.raw;
        // SAFETY: recording; the pipeline, set and bound resources outlive the submission
        // (borrowed for 'a or retired behind it); push size checked above.
        unsafe {
            raw.cmd_bind_pipeline(self.cmd, vk::PipelineBindPoint::COMPUTE, pipeline.core.raw);
            raw.cmd_bind_descriptor_sets(
                self.cmd,
                vk::PipelineBindPoint::COMPUTE,
                pipeline.core.layout,
                0,
                &[set],
                &[],
            );
            if !push.is_empty() {
                raw.cmd_push_constants(
                    self.cmd,
                    pipeline.core.layout,
                    pipeline.core.push_stages,
                    0,
                    push,
                );
            }
            raw.cmd_dispatch(self.cmd, groups[0], groups[1], groups[2]);
        }
        Ok(())
    }

    /// Opens a rendering scope over `desc`'s attachments (all of one extent), with viewport
    /// and scissor covering them.
    pub fn begin_rendering(&mut self, desc: &RenderingDesc<'_, 'a>) -> Result<()> {
        if self.rendering.is_some() {
            bail!("{:?}: rendering scope already open", self.name);
        }
        let first = desc
            .color
            .first()
            .map(|c| c.image)
            .or(desc.depth.map(|d| d.0))
            .with_context(|| format!("{:?}: rendering without attachments", self.name))?;
        let [width, height, _] = first.desc().extent;
        let attachments = desc
            .color
            .iter()
            .map(|c| c.image)
            .chain(desc.depth.map(|d| d.0));
        for image in attachments.clone() {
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
        let reads = desc
            .reads
            .iter()
            .map(|b| Ok((*b, b.access(true)?)))
            .collect::<Result<Vec<_>>>()?;
        let mut targets: Vec<(&Image, Access)> = desc
            .color
            .iter()
            .map(|c| (c.image, Access::ColorAttachment))
            .collect();
        if let Some((depth, _)) = desc.depth {
            targets.push((depth, Access::DepthAttachment));
        }
        let vertex: Vec<(&Buffer, Access)> = desc
            .vertex_buffers
            .iter()
            .map(|b| (*b, Access::VertexBuffer))
            .collect();
        self.transition(&reads, &targets, &vertex)?;

        let colors: Vec<vk::RenderingAttachmentInfo> = desc
            .color
            .iter()
            .map(|c| {
                vk::RenderingAttachmentInfo::default()
                    .image_view(c.image.view)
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
            })
            .collect();
        let depth = desc.depth.map(|(image, clear)| {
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
        });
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
        let viewport = vk::Viewport {
            x: 0.0,
            y: 0.0,
            width: width as f32,
            height: height as f32,
            min_depth: 0.0,
            max_depth: 1.0,
        };
        // SAFETY: recording outside a scope; attachments transitioned above.
        unsafe {
            self.device.cmd_begin_rendering(self.cmd, &info);
            self.device.raw.cmd_set_viewport(self.cmd, 0, &[viewport]);
            self.device.raw.cmd_set_scissor(self.cmd, 0, &[area]);
        }
        self.rendering = Some(OpenRendering {
            color_formats: desc.color.iter().map(|c| c.image.desc().format).collect(),
            depth_format: desc.depth.map(|d| d.0.desc().format),
            samples: 1,
        });
        Ok(())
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
        let name = &pipeline.core.name;
        let Some(open) = &self.rendering else {
            bail!(
                "{:?}: draw of {name:?} outside a rendering scope",
                self.name
            );
        };
        if open.color_formats != pipeline.color_formats
            || open.depth_format != pipeline.depth_format
        {
            bail!(
                "{:?}: pipeline {name:?} renders to {:?}/{:?}, the scope has {:?}/{:?}",
                self.name,
                pipeline.color_formats,
                pipeline.depth_format,
                open.color_formats,
                open.depth_format
            );
        }
        if pipeline.has_vertex_buffer != vertex_buffer.is_some() {
            bail!("{:?}: pipeline {name:?} vertex buffer mismatch", self.name);
        }
        self.check_bindings(&pipeline.core, bindings, push)?;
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
        let set = self.descriptor_set(&pipeline.core, bindings)?;
        let raw = &self.device.raw;
        // SAFETY: recording inside a scope whose formats match the pipeline; resources are
        // in the states checked above and outlive the submission.
        unsafe {
            raw.cmd_bind_pipeline(self.cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.core.raw);
            raw.cmd_bind_descriptor_sets(
                self.cmd,
                vk::PipelineBindPoint::GRAPHICS,
                pipeline.core.layout,
                0,
                &[set],
                &[],
            );
            if !push.is_empty() {
                raw.cmd_push_constants(
                    self.cmd,
                    pipeline.core.layout,
                    pipeline.core.push_stages,
                    0,
                    push,
                );
            }
            if let Some(vb) = vertex_buffer {
                raw.cmd_bind_vertex_buffers(self.cmd, 0, &[vb.raw], &[0]);
            }
            raw.cmd_draw(self.cmd, vertex_count, 1, 0, 0);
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

    /// Resets every query of `queries` (before writing them again).
    pub fn reset_timestamps(&mut self, queries: &'a TimestampQueries) -> Result<()> {
        self.outside_rendering("reset_timestamps")?;
        // SAFETY: recording outside a scope; the pool belongs to this device.
        unsafe {
            self.device
                .raw
                .cmd_reset_query_pool(self.cmd, queries.raw, 0, queries.count)
        };
        Ok(())
    }

    /// Writes timestamp `index` of `queries` once all earlier commands have completed.
    pub fn timestamp(&mut self, queries: &'a TimestampQueries, index: u32) -> Result<()> {
        if index >= queries.count {
            bail!(
                "timestamp {index} out of range: the pool has {}",
                queries.count
            );
        }
        // SAFETY: recording; the index is in range; the caller reset the pool.
        unsafe {
            self.device
                .cmd_write_timestamp2(self.cmd, queries.raw, index)
        };
        Ok(())
    }

    /// Copies all of `src` into `dst` (same size).
    pub fn copy_buffer(&mut self, src: &'a Buffer, dst: &'a Buffer) -> Result<()> {
        if src.size() != dst.size() {
            bail!(
                "copy {:?} ({} B) → {:?} ({} B): sizes differ",
                src.name(),
                src.size(),
                dst.name(),
                dst.size()
            );
        }
        self.transfer_buffers(src, dst)
    }

    pub(crate) fn transfer_buffers(&mut self, src: &Buffer, dst: &Buffer) -> Result<()> {
        self.outside_rendering("copy")?;
        self.transition(
            &[],
            &[],
            &[(src, Access::TransferRead), (dst, Access::TransferWrite)],
        )?;
        let region = vk::BufferCopy {
            src_offset: 0,
            dst_offset: 0,
            size: src.size().min(dst.size()),
        };
        // SAFETY: recording; both buffers are in transfer states and large enough.
        unsafe {
            self.device
                .raw
                .cmd_copy_buffer(self.cmd, src.raw, dst.raw, &[region])
        };
        Ok(())
    }

    /// Copies tightly packed texels from `src` into all of `dst`.
    pub(crate) fn copy_buffer_to_image(&mut self, src: &Buffer, dst: &Image) -> Result<()> {
        self.outside_rendering("copy")?;
        self.transition(
            &[],
            &[(dst, Access::TransferWrite)],
            &[(src, Access::TransferRead)],
        )?;
        let region = image_region(dst);
        // SAFETY: recording; src holds desc.byte_size() bytes (checked by the caller).
        unsafe {
            self.device.raw.cmd_copy_buffer_to_image(
                self.cmd,
                src.raw,
                dst.raw,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[region],
            )
        };
        Ok(())
    }

    /// Copies all of `src` into `dst`, tightly packed.
    pub(crate) fn copy_image_to_buffer(&mut self, src: &Image, dst: &Buffer) -> Result<()> {
        self.outside_rendering("copy")?;
        self.transition(
            &[],
            &[(src, Access::TransferRead)],
            &[(dst, Access::TransferWrite)],
        )?;
        let region = image_region(src);
        // SAFETY: recording; dst holds desc.byte_size() bytes (checked by the caller).
        unsafe {
            self.device.raw.cmd_copy_image_to_buffer(
                self.cmd,
                src.raw,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                dst.raw,
                &[region],
            )
        };
        Ok(())
    }

    /// Emits one barrier batch moving every resource to its next access.
    pub(crate) fn transition(
        &mut self,
        bindings: &[(Binding<'_>, Access)],
        images: &[(&Image, Access)],
        buffers: &[(&Buffer, Access)],
    ) -> Result<()> {
        let mut buffer_barriers = Vec::new();
        let mut image_barriers = Vec::new();
        let mut move_buffer = |b: &Buffer, next: Access| -> Result<()> {
            let mut state = lock(&b.last_access)?;
            buffer_barriers.extend(buffer_barrier(b.raw, *state, next));
            *state = next;
            Ok(())
        };
        let mut pending_images: Vec<(&Image, Access)> = images.to_vec();
        for (binding, access) in bindings {
            match binding.resource {
                Resource::Buffer(b, _) => move_buffer(b, *access)?,
                Resource::Image(i, _) => pending_images.push((i, *access)),
            }
        }
        for (b, access) in buffers {
            move_buffer(b, *access)?;
        }
        for (image, next) in pending_images {
            let mut state = lock(&image.last_access)?;
            image_barriers.extend(image_barrier(
                image.raw,
                image.desc().format.aspect(),
                *state,
                next,
            ));
            *state = next;
        }
        if buffer_barriers.is_empty() && image_barriers.is_empty() {
            return Ok(());
        }
        let info = vk::DependencyInfo::default()
            .buffer_memory_barriers(&buffer_barriers)
            .image_memory_barriers(&image_barriers);
        // SAFETY: recording outside a rendering scope (callers check).
        unsafe { self.device.cmd_pipeline_barrier2(self.cmd, &info) };
        Ok(())
    }

    pub(crate) fn outside_rendering(&self, what: &str) -> Result<()> {
        if self.rendering.is_some() {
            bail!("{:?}: {what} inside a rendering scope", self.name);
        }
        Ok(())
    }

    fn check_bindings(
        &self,
        core: &PipelineCore,
        bindings: &[Binding<'_>],
        push: &[u8],
    ) -> Result<()> {
        let kinds: Vec<BindingKind> = bindings.iter().map(Binding::kind).collect();
        if kinds != core.bindings {
            bail!(
                "{:?}: pipeline {:?} declares bindings {:?}, got {:?}",
                self.name,
                core.name,
                core.bindings,
                kinds
            );
        }
        if push.len() != core.push_constant_bytes as usize {
            bail!(
                "{:?}: pipeline {:?} takes {} push-constant bytes, got {}",
                self.name,
                core.name,
                core.push_constant_bytes,
                push.len()
            );
        }
        Ok(())
    }

    /// Allocates and writes the descriptor set of one dispatch or draw.
    fn descriptor_set(
        &mut self,
        core: &PipelineCore,
        bindings: &[Binding<'_>],
    ) -> Result<vk::DescriptorSet> {
        let set = self.allocate_set(core.set_layout)?;
        let buffer_infos: Vec<[vk::DescriptorBufferInfo; 1]> = bindings
            .iter()
            .map(|b| match b.resource {
                Resource::Buffer(buffer, _) => [vk::DescriptorBufferInfo {
                    buffer: buffer.raw,
                    offset: 0,
                    range: vk::WHOLE_SIZE,
                }],
                Resource::Image(..) => [vk::DescriptorBufferInfo::default()],
            })
            .collect();
        let image_infos: Vec<[vk::DescriptorImageInfo; 1]> = bindings
            .iter()
            .map(|b| match b.resource {
                Resource::Image(image, sampler) => [vk::DescriptorImageInfo {
                    sampler: sampler.map_or(vk::Sampler::null(), |s| s.raw),
                    image_view: image.view,
                    image_layout: if sampler.is_some() {
                        vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL
                    } else {
                        vk::ImageLayout::GENERAL
                    },
                }],
                Resource::Buffer(..) => [vk::DescriptorImageInfo::default()],
            })
            .collect();
        let writes: Vec<vk::WriteDescriptorSet> = bindings
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let write = vk::WriteDescriptorSet::default()
                    .dst_set(set)
                    .dst_binding(i as u32)
                    .descriptor_type(b.kind().raw());
                match b.resource {
                    Resource::Buffer(..) => write.buffer_info(&buffer_infos[i]),
                    Resource::Image(..) => write.image_info(&image_infos[i]),
                }
            })
            .collect();
        // SAFETY: the set was just allocated with the pipeline's layout; the writes match it.
        unsafe { self.device.raw.update_descriptor_sets(&writes, &[]) };
        Ok(set)
    }

    fn allocate_set(&mut self, layout: vk::DescriptorSetLayout) -> Result<vk::DescriptorSet> {
        let layouts = [layout];
        if let Some(&pool) = self.descriptor_pools.last() {
            let info = vk::DescriptorSetAllocateInfo::default()
                .descriptor_pool(pool)
                .set_layouts(&layouts);
            // SAFETY: pool and layout belong to this device.
            match unsafe { self.device.raw.allocate_descriptor_sets(&info) } {
                Ok(sets) => return Ok(sets[0]),
                Err(vk::Result::ERROR_OUT_OF_POOL_MEMORY | vk::Result::ERROR_FRAGMENTED_POOL) => {}
                Err(e) => return Err(vk_error(e)).context("allocating a descriptor set"),
            }
        }
        let sizes = [
            vk::DescriptorType::STORAGE_BUFFER,
            vk::DescriptorType::UNIFORM_BUFFER,
            vk::DescriptorType::STORAGE_IMAGE,
            vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        ]
        .map(|ty| vk::DescriptorPoolSize {
            ty,
            descriptor_count: SETS_PER_POOL * 4,
        });
        let pool_info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(SETS_PER_POOL)
            .pool_sizes(&sizes);
        // SAFETY: valid device and create info.
        let pool = unsafe { self.device.raw.create_descriptor_pool(&pool_info, None) }
            .map_err(vk_error)
            .context("creating a descriptor pool")?;
        self.descriptor_pools.push(pool);
        self.device
            .set_name(pool, &format!("{} descriptors", self.name));
        let info = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(pool)
            .set_layouts(&layouts);
        // SAFETY: a fresh pool sized for far more than one set.
        let sets = unsafe { self.device.raw.allocate_descriptor_sets(&info) }
            .map_err(vk_error)
            .context("allocating a descriptor set")?;
        Ok(sets[0])
    }

    /// Ends recording and hands the pieces to `Device::submit`.
    pub(crate) fn finish(mut self) -> Result<RecordedParts> {
        if self.rendering.is_some() {
            bail!(
                "{:?}: submitted with a rendering scope still open",
                self.name
            );
        }
        // SAFETY: recording, outside a scope.
        unsafe { self.device.raw.end_command_buffer(self.cmd) }
            .map_err(vk_error)
            .with_context(|| format!("ending {:?}", self.name))?;
        self.finished = true;
        Ok(RecordedParts {
            name: std::mem::take(&mut self.name),
            command_buffer: self.cmd,
            pool: self.pool,
            descriptor_pools: std::mem::take(&mut self.descriptor_pools),
            owned: std::mem::take(&mut self.owned),
            readbacks: std::mem::take(&mut self.readbacks),
        })
    }
}

impl Drop for Recorder<'_> {
    fn drop(&mut self) {
        if !self.finished {
            // Never submitted: nothing of it can be in flight.
            let pools = std::mem::take(&mut self.descriptor_pools);
            self.device.retire(Retired::Commands(self.pool, pools));
        }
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

fn image_region(image: &Image) -> vk::BufferImageCopy {
    let [width, height, depth] = image.desc().extent;
    vk::BufferImageCopy::default()
        .image_subresource(
            vk::ImageSubresourceLayers::default()
                .aspect_mask(image.desc().format.aspect())
                .mip_level(0)
                .base_array_layer(0)
                .layer_count(1),
        )
        .image_extent(vk::Extent3D {
            width,
            height,
            depth,
        })
}

fn lock<T>(m: &Mutex<T>) -> Result<std::sync::MutexGuard<'_, T>> {
    m.lock()
        .map_err(|_| anyhow::anyhow!("resource state lock poisoned"))
}
