//! Command recording: dispatches, draws inside dynamic rendering, copies, timestamps, each
//! with the barriers its resources need.
//!
//! A [`Recorder<'a>`] borrows every resource it records for `'a`, so none can be dropped
//! before [`Device::submit`](super::Device::submit) consumes the recorder. Each recorder has
//! its own command pool and descriptor pools, retired behind its submission.
//!
//! This file holds the recorder, its dispatches, timestamps and barriers; `binding` what a
//! dispatch or draw binds, `rendering` the rendering scope and its draws, `copy` the copies,
//! `sets` the per-recording descriptor sets.

use super::device::{Device, Retired};
use super::error::vk_error;
use super::pipeline::{BindingKind, ComputePipeline, PipelineCore};
use super::query::TimestampQueries;
use super::sync::{buffer_barrier, image_barrier, Access};
use super::transfer::PendingReadback;
use super::{Buffer, Image};
use anyhow::{bail, Context, Result};
use ash::vk;
use std::marker::PhantomData;
use std::sync::{Arc, Mutex};

mod binding;
mod copy;
mod rendering;
mod sets;

pub use binding::Binding;
use binding::Resource;
pub(crate) use rendering::{record_set_draw, OpenRendering, SetDraw};
pub use rendering::{ColorAttachment, DrawTarget, RenderingDesc};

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
        let point = vk::PipelineBindPoint::COMPUTE;
        // SAFETY: recording; the pipeline, set and bound resources outlive the submission
        // (borrowed for 'a or retired behind it); push size checked above.
        unsafe {
            bind_pipeline(&self.device, self.cmd, point, &pipeline.core, set, push);
            self.device
                .raw
                .cmd_dispatch(self.cmd, groups[0], groups[1], groups[2]);
        }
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

/// Binds `core` at `point` with `set` and, when there are any, the push constants `push`.
///
/// # Safety
/// `cmd` is a command buffer of `device` in the recording state; `set` was written for
/// `core`'s layout; `push` has `core`'s push-constant size; the pipeline and everything the
/// set refers to outlive the submission.
unsafe fn bind_pipeline(
    device: &Device,
    cmd: vk::CommandBuffer,
    point: vk::PipelineBindPoint,
    core: &PipelineCore,
    set: vk::DescriptorSet,
    push: &[u8],
) {
    let raw = &device.raw;
    // SAFETY: forwarded from the caller.
    unsafe {
        raw.cmd_bind_pipeline(cmd, point, core.raw);
        raw.cmd_bind_descriptor_sets(cmd, point, core.layout, 0, &[set], &[]);
        if !push.is_empty() {
            raw.cmd_push_constants(cmd, core.layout, core.push_stages, 0, push);
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> Result<std::sync::MutexGuard<'_, T>> {
    m.lock()
        .map_err(|_| anyhow::anyhow!("resource state lock poisoned"))
}
