//! The logical device: one queue, the allocator, submissions counted by a timeline
//! semaphore, and the retirement list that frees objects only once the GPU is done with them.

use super::adapter::AdapterInfo;
use super::commands::Recorder;
use super::error::vk_error;
use super::instance::{Diagnostics, Instance, InstanceDesc};
use anyhow::{bail, Context, Result};
use ash::{ext, khr, vk};
use gpu_allocator::vulkan::{
    Allocation, AllocationCreateDesc, AllocationScheme, Allocator, AllocatorCreateDesc,
};
use gpu_allocator::MemoryLocation;
use std::ffi::CString;
use std::mem::ManuallyDrop;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

/// How long [`Device::wait`] waits before calling the GPU hung. `SLFVK_GPU_TIMEOUT_S`
/// overrides it (lavapipe on a loaded 2-core machine is slow, never this slow).
const DEFAULT_WAIT_TIMEOUT: Duration = Duration::from_secs(600);

/// Fault injection for the lost-device tests: with `SLFVK_TEST_DEVICE_LOST=1` every
/// [`Device::wait`] reports `ERROR_DEVICE_LOST` once the work it waited for has really
/// completed, so the error paths run on any driver and teardown still finds an idle device.
const INJECT_DEVICE_LOST_VAR: &str = "SLFVK_TEST_DEVICE_LOST";

/// The timeline value a submission signals when it completes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct SubmissionId(pub(crate) u64);

/// An object the GPU may still use, freed once `retired_after` has completed.
pub(crate) enum Retired {
    Buffer(vk::Buffer, Allocation),
    Image(vk::Image, vk::ImageView, Allocation),
    /// The view of an image the device does not own (a swapchain image).
    ImageView(vk::ImageView),
    Sampler(vk::Sampler),
    Pipeline(vk::Pipeline, vk::PipelineLayout, vk::DescriptorSetLayout),
    QueryPool(vk::QueryPool),
    Commands(vk::CommandPool, Vec<vk::DescriptorPool>),
    /// A persistent descriptor set's pool (which frees the set) and its layout.
    DescriptorSet(vk::DescriptorPool, vk::DescriptorSetLayout),
}

/// The functions of synchronization2 and dynamic rendering: core on 1.3, KHR on 1.2.
enum Promoted {
    Core,
    Khr(
        khr::synchronization2::Device,
        khr::dynamic_rendering::Device,
    ),
}

/// The handles a host hands to [`Device::from_host`]. slfvk borrows every one of them.
pub struct HostDeviceDesc {
    /// The physical device the host's device was created on.
    pub physical_device: vk::PhysicalDevice,
    /// The host's logical device (a clone of its `ash::Device`: the function table, not a new
    /// VkDevice).
    pub device: ash::Device,
    /// The queue slfvk submits its uploads and readbacks to: the host's graphics queue, or
    /// another queue of a graphics+compute family the host names for slfvk's transfers.
    pub queue: vk::Queue,
    /// That queue's family.
    pub queue_family: u32,
    /// The `apiVersion` the host's instance was created with (`vk::API_VERSION_1_3` …):
    /// below 1.3 slfvk calls the KHR entry points of synchronization2 and dynamic rendering.
    pub api_version: u32,
    /// The host's allocator, shared; `None` makes slfvk create one of its own on the host's
    /// device (dropped before the `Device` wrapper is).
    pub allocator: Option<Arc<Mutex<Allocator>>>,
}

/// A logical device with one graphics+compute queue. Shared as `Arc<Device>`.
pub struct Device {
    pub(crate) raw: ash::Device,
    pub(crate) adapter: AdapterInfo,
    pub(crate) instance: Arc<Instance>,
    queue: Mutex<vk::Queue>,
    allocator: ManuallyDrop<Arc<Mutex<Allocator>>>,
    /// Whether the allocator is a host's ([`HostDeviceDesc::allocator`]): its report then
    /// lists the host's allocations too, so leaks are counted by `live_allocations` instead.
    shared_allocator: bool,
    /// Allocations slfvk made and has not freed yet.
    live_allocations: AtomicU64,
    /// Whether slfvk created the VkDevice (and so destroys it); `false` for
    /// [`Device::from_host`].
    owns_device: bool,
    debug_utils: Option<ext::debug_utils::Device>,
    /// `VK_KHR_swapchain`, enabled when the instance was made for a window and the device
    /// has it.
    pub(crate) swapchain: Option<khr::swapchain::Device>,
    promoted: Promoted,
    timeline: vk::Semaphore,
    last_submitted: AtomicU64,
    retired: Mutex<Vec<(u64, Retired)>>,
    wait_timeout: Duration,
    /// [`INJECT_DEVICE_LOST_VAR`] is set.
    inject_device_lost: bool,
}

impl Device {
    /// Instance from the environment (`SLFVK_VALIDATION`), device from `SLFVK_DEVICE` or the
    /// best suitable one.
    pub fn open_default() -> Result<Arc<Self>> {
        let instance = Instance::new(&InstanceDesc::from_env()?)?;
        let adapter = instance.choose_adapter()?;
        Self::new(instance, &adapter)
    }

    /// Creates the logical device on `adapter` (from [`Instance::adapters`] of `instance`).
    pub fn new(instance: Arc<Instance>, adapter: &AdapterInfo) -> Result<Arc<Self>> {
        if let Some(reason) = &adapter.unsuitable {
            bail!("device {:?} cannot run slfvk: {reason}", adapter.name);
        }
        let priorities = [1.0];
        let queue_info = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(adapter.queue_family)
            .queue_priorities(&priorities)];
        let mut extensions = if adapter.is_vulkan_1_3() {
            vec![]
        } else {
            vec![
                khr::synchronization2::NAME.as_ptr(),
                khr::dynamic_rendering::NAME.as_ptr(),
            ]
        };
        let presents = instance.surface.is_some() && instance.has_swapchain(adapter);
        if presents {
            extensions.push(khr::swapchain::NAME.as_ptr());
        }
        let mut v12 = vk::PhysicalDeviceVulkan12Features::default().timeline_semaphore(true);
        let mut sync2 =
            vk::PhysicalDeviceSynchronization2Features::default().synchronization2(true);
        let mut dynamic =
            vk::PhysicalDeviceDynamicRenderingFeatures::default().dynamic_rendering(true);
        let create_info = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queue_info)
            .enabled_extension_names(&extensions)
            .push_next(&mut v12)
            .push_next(&mut sync2)
            .push_next(&mut dynamic);
        // SAFETY: adapter.raw belongs to instance; the features were checked by the adapter.
        let raw = unsafe { instance.raw.create_device(adapter.raw, &create_info, None) }
            .map_err(vk_error)
            .with_context(|| format!("vkCreateDevice on {:?}", adapter.name))?;
        // SAFETY: the family and index were requested above.
        let queue = unsafe { raw.get_device_queue(adapter.queue_family, 0) };
        Self::assemble(instance, adapter.clone(), raw, queue, None, true)
    }

    /// Wraps a device a host created (see [`HostDeviceDesc`]) without taking ownership:
    /// dropping the result destroys only what slfvk created on it (its timeline semaphore,
    /// its resources, its allocator when it made one), never the VkDevice, the queue, the
    /// host's allocator or the instance. slfvk submits its own work (uploads, readbacks) to
    /// `desc.queue` and waits on its own timeline semaphore, never on the host's fences.
    ///
    /// # Safety
    /// - `desc.device` was created from `instance`'s `desc.physical_device` with API 1.3
    ///   (or 1.2 plus `VK_KHR_synchronization2` and `VK_KHR_dynamic_rendering`) and the
    ///   features `timelineSemaphore`, `synchronization2` and `dynamicRendering` enabled;
    /// - `desc.queue` is queue `desc.queue_family`'s, of a family with graphics and compute,
    ///   and the host does not use it from another thread while a slfvk call submits to it
    ///   (uploads, [`Device::wait_idle`], drops of slfvk objects);
    /// - the device (and `instance`) stay valid until the returned `Device` is dropped, which
    ///   happens only after every slfvk object made on it is dropped.
    pub unsafe fn from_host(instance: Arc<Instance>, desc: HostDeviceDesc) -> Result<Arc<Self>> {
        let mut adapter = instance.describe(desc.physical_device);
        if let Some(reason) = &adapter.unsuitable {
            bail!("host device {:?} cannot run slfvk: {reason}", adapter.name);
        }
        // SAFETY: the physical device belongs to `instance` (the caller's promise).
        let families = unsafe {
            instance
                .raw
                .get_physical_device_queue_family_properties(desc.physical_device)
        };
        let wanted = vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE;
        match families.get(desc.queue_family as usize) {
            Some(family) if family.queue_flags.contains(wanted) => {}
            Some(family) => bail!(
                "host queue family {} of {:?} has {:?}; slfvk needs graphics and compute",
                desc.queue_family,
                adapter.name,
                family.queue_flags
            ),
            None => bail!(
                "host queue family {} does not exist on {:?} ({} families)",
                desc.queue_family,
                adapter.name,
                families.len()
            ),
        }
        adapter.queue_family = desc.queue_family;
        adapter.api = adapter.api.min(desc.api_version);
        Self::assemble(
            instance,
            adapter,
            desc.device,
            desc.queue,
            desc.allocator,
            false,
        )
    }

    /// The parts every device has, around a VkDevice made by slfvk (`owns_device`) or a host.
    fn assemble(
        instance: Arc<Instance>,
        adapter: AdapterInfo,
        raw: ash::Device,
        queue: vk::Queue,
        host_allocator: Option<Arc<Mutex<Allocator>>>,
        owns_device: bool,
    ) -> Result<Arc<Self>> {
        let presents =
            owns_device && instance.surface.is_some() && instance.has_swapchain(&adapter);
        let promoted = if adapter.is_vulkan_1_3() {
            Promoted::Core
        } else {
            Promoted::Khr(
                khr::synchronization2::Device::new(&instance.raw, &raw),
                khr::dynamic_rendering::Device::new(&instance.raw, &raw),
            )
        };
        let shared_allocator = host_allocator.is_some();
        let allocator = match host_allocator {
            Some(allocator) => allocator,
            None => create_allocator(&instance, &raw, &adapter)?,
        };
        let timeline = create_timeline(&raw)?;
        let debug_utils = instance
            .debug_utils
            .as_ref()
            .map(|_| ext::debug_utils::Device::new(&instance.raw, &raw));
        let swapchain = presents.then(|| khr::swapchain::Device::new(&instance.raw, &raw));
        let device = Arc::new(Self {
            raw,
            adapter,
            instance,
            queue: Mutex::new(queue),
            allocator: ManuallyDrop::new(allocator),
            shared_allocator,
            live_allocations: AtomicU64::new(0),
            owns_device,
            debug_utils,
            swapchain,
            promoted,
            timeline,
            last_submitted: AtomicU64::new(0),
            retired: Mutex::new(Vec::new()),
            wait_timeout: wait_timeout_from_env(),
            inject_device_lost: std::env::var(INJECT_DEVICE_LOST_VAR).as_deref() == Ok("1"),
        });
        device.set_name(timeline, "submission timeline");
        device.set_name(queue, "main queue");
        Ok(device)
    }

    /// The physical device this runs on.
    pub fn adapter(&self) -> &AdapterInfo {
        &self.adapter
    }

    /// Whether the instance loaded the validation layer.
    pub fn instance_validation_enabled(&self) -> bool {
        self.instance.validation_enabled()
    }

    /// Validation and leak counters (shared with the instance; outlive the device).
    pub fn diagnostics(&self) -> Arc<Diagnostics> {
        self.instance.diagnostics()
    }

    /// Ends `recorder`'s command buffer and submits it. Objects the recorder owns (staging
    /// buffers) and its pools are retired behind this submission.
    pub fn submit(&self, recorder: Recorder<'_>) -> Result<SubmissionId> {
        self.submit_synced(recorder, None, None)
    }

    /// [`Self::submit`] for a presented frame: the commands from `COLOR_ATTACHMENT_OUTPUT`
    /// on wait for `wait` (the swapchain image's acquire semaphore) and, besides the
    /// timeline, the submission signals the binary semaphore `signal` (what the present
    /// waits for).
    pub(crate) fn submit_synced(
        &self,
        recorder: Recorder<'_>,
        wait: Option<vk::Semaphore>,
        signal: Option<vk::Semaphore>,
    ) -> Result<SubmissionId> {
        let parts = recorder.finish()?;
        let id = {
            let queue = self.queue()?;
            let value = self.last_submitted.load(Ordering::SeqCst) + 1;
            // A binary semaphore's value is ignored, but the arrays must match in length.
            let values: Vec<u64> = std::iter::once(value).chain(signal.map(|_| 0)).collect();
            let wait_values: Vec<u64> = wait.iter().map(|_| 0).collect();
            let mut timeline = vk::TimelineSemaphoreSubmitInfo::default()
                .signal_semaphore_values(&values)
                .wait_semaphore_values(&wait_values);
            let command_buffers = [parts.command_buffer];
            let semaphores: Vec<vk::Semaphore> =
                std::iter::once(self.timeline).chain(signal).collect();
            let wait_semaphores: Vec<vk::Semaphore> = wait.into_iter().collect();
            let wait_stages: Vec<vk::PipelineStageFlags> = wait_semaphores
                .iter()
                .map(|_| vk::PipelineStageFlags::COLOR_ATTACHMENT_OUTPUT)
                .collect();
            let submit = vk::SubmitInfo::default()
                .command_buffers(&command_buffers)
                .wait_semaphores(&wait_semaphores)
                .wait_dst_stage_mask(&wait_stages)
                .signal_semaphores(&semaphores)
                .push_next(&mut timeline);
            // SAFETY: the command buffer is fully recorded and every object it references is
            // borrowed by the recorder or owned below until retirement; the queue is locked.
            unsafe { self.raw.queue_submit(*queue, &[submit], vk::Fence::null()) }
                .map_err(vk_error)
                .with_context(|| format!("submitting {:?}", parts.name))?;
            self.last_submitted.store(value, Ordering::SeqCst);
            SubmissionId(value)
        };
        for readback in &parts.readbacks {
            // Each recorder is submitted once, so the cell is still empty.
            let _ = readback.submitted.set(id);
        }
        // Dropped after the store: their retirement tag is this submission.
        drop(parts.owned);
        self.retire(Retired::Commands(parts.pool, parts.descriptor_pools));
        self.collect_retired()?;
        Ok(id)
    }

    /// Blocks until submission `id` has completed, then frees what it released.
    pub fn wait(&self, id: SubmissionId) -> Result<()> {
        let semaphores = [self.timeline];
        let values = [id.0];
        let info = vk::SemaphoreWaitInfo::default()
            .semaphores(&semaphores)
            .values(&values);
        let timeout = u64::try_from(self.wait_timeout.as_nanos()).unwrap_or(u64::MAX);
        // SAFETY: valid timeline semaphore owned by this device.
        match unsafe { self.raw.wait_semaphores(&info, timeout) } {
            Ok(()) => {}
            Err(vk::Result::TIMEOUT) => bail!(
                "GPU work did not finish within {} s (a hang?); set SLFVK_GPU_TIMEOUT_S to wait longer",
                self.wait_timeout.as_secs()
            ),
            Err(e) => return Err(vk_error(e)).context("waiting for GPU work"),
        }
        if self.inject_device_lost {
            return Err(vk_error(vk::Result::ERROR_DEVICE_LOST))
                .context(format!("waiting for GPU work ({INJECT_DEVICE_LOST_VAR}=1)"));
        }
        self.collect_retired()
    }

    /// Blocks until everything submitted so far has completed.
    pub fn wait_idle(&self) -> Result<()> {
        self.wait(SubmissionId(self.last_submitted.load(Ordering::SeqCst)))
    }

    /// `vkDeviceWaitIdle` (the queue locked): unlike [`Self::wait_idle`] it also waits for
    /// presentation, so a swapchain and its semaphores can be destroyed afterwards.
    pub(crate) fn wait_device_idle(&self) -> Result<()> {
        {
            let _queue = self.queue()?;
            // SAFETY: valid device; the queue lock gives the external synchronization it needs.
            unsafe { self.raw.device_wait_idle() }
                .map_err(vk_error)
                .context("vkDeviceWaitIdle")?;
        }
        self.collect_retired()
    }

    /// `vkQueuePresentKHR` on the device's queue. `Ok(true)` when the swapchain no longer
    /// matches the surface (suboptimal) and should be recreated.
    pub(crate) fn present(&self, info: &vk::PresentInfoKHR<'_>) -> ash::prelude::VkResult<bool> {
        let loader = self
            .swapchain
            .as_ref()
            .ok_or(vk::Result::ERROR_EXTENSION_NOT_PRESENT)?;
        let queue = self.queue().map_err(|_| vk::Result::ERROR_UNKNOWN)?;
        // SAFETY: the caller passes a swapchain of this device with an acquired image and a
        // semaphore signalled by a submission on this queue; the queue is locked.
        unsafe { loader.queue_present(*queue, info) }
    }

    /// Gives a Vulkan object a debug name (shown by validation messages and GPU debuggers).
    pub(crate) fn set_name<H: vk::Handle>(&self, handle: H, name: &str) {
        let Some(utils) = &self.debug_utils else {
            return;
        };
        let Ok(name) = CString::new(name.replace('\0', " ")) else {
            return;
        };
        let info = vk::DebugUtilsObjectNameInfoEXT::default()
            .object_handle(handle)
            .object_name(&name);
        // SAFETY: the handle belongs to this device; naming is advisory, so a failure is ignored.
        let _ = unsafe { utils.set_debug_utils_object_name(&info) };
    }

    /// Sub-allocates memory for a resource called `name`.
    pub(crate) fn allocate(
        &self,
        name: &str,
        requirements: vk::MemoryRequirements,
        location: MemoryLocation,
        linear: bool,
    ) -> Result<Allocation> {
        let mut allocator = self.allocator()?;
        let allocation = allocator
            .allocate(&AllocationCreateDesc {
                name,
                requirements,
                location,
                linear,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
            .with_context(|| {
                format!(
                    "allocating {} bytes of {location:?} memory for {name:?} on {:?}",
                    requirements.size, self.adapter.name
                )
            })?;
        self.live_allocations.fetch_add(1, Ordering::SeqCst);
        Ok(allocation)
    }

    /// Hands an object over for freeing once all work submitted so far has completed.
    pub(crate) fn retire(&self, item: Retired) {
        let after = self.last_submitted.load(Ordering::SeqCst);
        if let Ok(mut retired) = self.retired.lock() {
            retired.push((after, item));
        } else {
            log::error!("retirement list poisoned; leaking a Vulkan object");
        }
    }

    /// Frees every retired object whose submission has completed.
    fn collect_retired(&self) -> Result<()> {
        // SAFETY: valid timeline semaphore owned by this device.
        let completed = unsafe { self.raw.get_semaphore_counter_value(self.timeline) }
            .map_err(vk_error)
            .context("reading the submission timeline")?;
        let ready: Vec<Retired> = {
            let mut retired = self
                .retired
                .lock()
                .map_err(|_| anyhow::anyhow!("retirement list poisoned"))?;
            let (ready, waiting) = std::mem::take(&mut *retired)
                .into_iter()
                .partition(|(after, _)| *after <= completed);
            *retired = waiting;
            ready.into_iter().map(|(_, item)| item).collect()
        };
        for item in ready {
            self.free(item);
        }
        Ok(())
    }

    fn free(&self, item: Retired) {
        let free_memory = |allocation: Allocation| match self.allocator() {
            Ok(mut allocator) => {
                if let Err(e) = allocator.free(allocation) {
                    log::error!("freeing GPU memory: {e}");
                }
                self.live_allocations.fetch_sub(1, Ordering::SeqCst);
            }
            Err(e) => log::error!("{e:#}"),
        };
        // SAFETY: the object was retired after its last use and that submission completed
        // (or the device is idle, in Drop); each handle is destroyed exactly once.
        unsafe {
            match item {
                Retired::Buffer(buffer, allocation) => {
                    self.raw.destroy_buffer(buffer, None);
                    free_memory(allocation);
                }
                Retired::Image(image, view, allocation) => {
                    self.raw.destroy_image_view(view, None);
                    self.raw.destroy_image(image, None);
                    free_memory(allocation);
                }
                Retired::ImageView(view) => self.raw.destroy_image_view(view, None),
                Retired::Sampler(sampler) => self.raw.destroy_sampler(sampler, None),
                Retired::Pipeline(pipeline, layout, set_layout) => {
                    self.raw.destroy_pipeline(pipeline, None);
                    self.raw.destroy_pipeline_layout(layout, None);
                    self.raw.destroy_descriptor_set_layout(set_layout, None);
                }
                Retired::QueryPool(pool) => self.raw.destroy_query_pool(pool, None),
                Retired::DescriptorSet(pool, layout) => {
                    self.raw.destroy_descriptor_pool(pool, None);
                    self.raw.destroy_descriptor_set_layout(layout, None);
                }
                Retired::Commands(pool, descriptor_pools) => {
                    for descriptor_pool in descriptor_pools {
                        self.raw.destroy_descriptor_pool(descriptor_pool, None);
                    }
                    self.raw.destroy_command_pool(pool, None);
                }
            }
        }
    }

    fn allocator(&self) -> Result<MutexGuard<'_, Allocator>> {
        self.allocator
            .lock()
            .map_err(|_| anyhow::anyhow!("GPU allocator lock poisoned"))
    }

    fn queue(&self) -> Result<MutexGuard<'_, vk::Queue>> {
        self.queue
            .lock()
            .map_err(|_| anyhow::anyhow!("queue lock poisoned"))
    }

    /// `vkCmdPipelineBarrier2`, core or KHR.
    ///
    /// # Safety
    /// `cmd` is a command buffer of this device in the recording state.
    pub(crate) unsafe fn cmd_pipeline_barrier2(
        &self,
        cmd: vk::CommandBuffer,
        info: &vk::DependencyInfo<'_>,
    ) {
        // SAFETY: forwarded from the caller.
        unsafe {
            match &self.promoted {
                Promoted::Core => self.raw.cmd_pipeline_barrier2(cmd, info),
                Promoted::Khr(sync2, _) => sync2.cmd_pipeline_barrier2(cmd, info),
            }
        }
    }

    /// `vkCmdWriteTimestamp2`, core or KHR.
    ///
    /// # Safety
    /// `cmd` is recording; `pool` is a timestamp pool of this device, `query` in range and reset.
    pub(crate) unsafe fn cmd_write_timestamp2(
        &self,
        cmd: vk::CommandBuffer,
        pool: vk::QueryPool,
        query: u32,
    ) {
        let stage = vk::PipelineStageFlags2::ALL_COMMANDS;
        // SAFETY: forwarded from the caller.
        unsafe {
            match &self.promoted {
                Promoted::Core => self.raw.cmd_write_timestamp2(cmd, stage, pool, query),
                Promoted::Khr(sync2, _) => sync2.cmd_write_timestamp2(cmd, stage, pool, query),
            }
        }
    }

    /// `vkCmdBeginRendering`, core or KHR.
    ///
    /// # Safety
    /// `cmd` is recording outside a rendering scope; the attachments are in the stated layouts.
    pub(crate) unsafe fn cmd_begin_rendering(
        &self,
        cmd: vk::CommandBuffer,
        info: &vk::RenderingInfo<'_>,
    ) {
        // SAFETY: forwarded from the caller.
        unsafe {
            match &self.promoted {
                Promoted::Core => self.raw.cmd_begin_rendering(cmd, info),
                Promoted::Khr(_, dynamic) => dynamic.cmd_begin_rendering(cmd, info),
            }
        }
    }

    /// `vkCmdEndRendering`, core or KHR.
    ///
    /// # Safety
    /// `cmd` is recording inside a rendering scope begun by [`Self::cmd_begin_rendering`].
    pub(crate) unsafe fn cmd_end_rendering(&self, cmd: vk::CommandBuffer) {
        // SAFETY: forwarded from the caller.
        unsafe {
            match &self.promoted {
                Promoted::Core => self.raw.cmd_end_rendering(cmd),
                Promoted::Khr(_, dynamic) => dynamic.cmd_end_rendering(cmd),
            }
        }
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // A hung GPU must not hang the process on its way out (after the error that reported
        // the hang): wait for slfvk's own work with the timeout first; if it never finishes,
        // leak the device's objects rather than block in vkDeviceWaitIdle or free what the GPU
        // may still use. A lost device answers at once (nothing completes any more), and
        // everything may then be destroyed.
        if !self.own_work_finished_at_teardown() {
            return;
        }
        // SAFETY: valid device; waiting has no other precondition.
        if let Err(e) = unsafe { self.raw.device_wait_idle() } {
            log::error!("vkDeviceWaitIdle at teardown: {e}");
        }
        // No Arc<Device> is left, so no resource of this device exists any more except what
        // is retired; after wait-idle nothing is in flight (on a host's device the host
        // promised to drop slfvk objects only after its submissions using them completed).
        // Order: retired objects → leak check → allocator → semaphore → device (the instance
        // Arc goes after).
        let retired = self
            .retired
            .get_mut()
            .map(std::mem::take)
            .unwrap_or_default();
        for (_, item) in retired {
            self.free(item);
        }
        self.record_leaks_at_teardown();
        // SAFETY: as above, nothing is in flight and nothing allocated from the allocator is
        // left, so it can go before the device it allocates from; a host's allocator lives on
        // with the host's Arc. The semaphore and (when slfvk made it) the device are unused.
        unsafe {
            ManuallyDrop::drop(&mut self.allocator);
            self.raw.destroy_semaphore(self.timeline, None);
            if self.owns_device {
                self.raw.destroy_device(None);
            }
        }
    }
}

impl Device {
    /// Waits, up to the wait timeout, for every submission slfvk made; `false` (with an error
    /// logged) when it is still running then.
    fn own_work_finished_at_teardown(&self) -> bool {
        let semaphores = [self.timeline];
        let values = [self.last_submitted.load(Ordering::SeqCst)];
        let info = vk::SemaphoreWaitInfo::default()
            .semaphores(&semaphores)
            .values(&values);
        let timeout = u64::try_from(self.wait_timeout.as_nanos()).unwrap_or(u64::MAX);
        // SAFETY: valid timeline semaphore owned by this device.
        if let Err(vk::Result::TIMEOUT) = unsafe { self.raw.wait_semaphores(&info, timeout) } {
            log::error!(
                "GPU work on {:?} still running {} s into teardown (a hang?): leaking the \
                 device's objects instead of waiting for it",
                self.adapter.name,
                self.wait_timeout.as_secs()
            );
            return false;
        }
        true
    }

    /// Records in [`Diagnostics`] every allocation of slfvk still live: from the allocator's
    /// report for its own, from the live count in a host's.
    fn record_leaks_at_teardown(&self) {
        let live = self.live_allocations.load(Ordering::SeqCst);
        if self.shared_allocator {
            if live > 0 {
                self.instance.diagnostics().record_leak(format!(
                    "GPU memory leak on {:?}: {live} allocation(s) of slfvk still live in \
                     the host's allocator at teardown",
                    self.adapter.name
                ));
            }
        } else if let Ok(allocator) = self.allocator.lock() {
            for leak in allocator.generate_report().allocations {
                self.instance.diagnostics().record_leak(format!(
                    "GPU memory leak on {:?}: {:?} ({} bytes) still allocated at teardown",
                    self.adapter.name, leak.name, leak.size
                ));
            }
        }
    }
}

/// slfvk's own GPU memory allocator on `raw`.
fn create_allocator(
    instance: &Instance,
    raw: &ash::Device,
    adapter: &AdapterInfo,
) -> Result<Arc<Mutex<Allocator>>> {
    let allocator = Allocator::new(&AllocatorCreateDesc {
        instance: instance.raw.clone(),
        device: raw.clone(),
        physical_device: adapter.raw,
        debug_settings: Default::default(),
        buffer_device_address: false,
        allocation_sizes: Default::default(),
    })
    .context("creating the GPU memory allocator")?;
    Ok(Arc::new(Mutex::new(allocator)))
}

/// The timeline semaphore that counts submissions, at 0.
fn create_timeline(raw: &ash::Device) -> Result<vk::Semaphore> {
    let mut timeline_info = vk::SemaphoreTypeCreateInfo::default()
        .semaphore_type(vk::SemaphoreType::TIMELINE)
        .initial_value(0);
    let semaphore_info = vk::SemaphoreCreateInfo::default().push_next(&mut timeline_info);
    // SAFETY: valid device.
    unsafe { raw.create_semaphore(&semaphore_info, None) }
        .map_err(vk_error)
        .context("creating the submission timeline semaphore")
}

/// How long a wait for the GPU may take: `SLFVK_GPU_TIMEOUT_S` seconds, else the default.
fn wait_timeout_from_env() -> Duration {
    std::env::var("SLFVK_GPU_TIMEOUT_S")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .map(Duration::from_secs)
        .unwrap_or(DEFAULT_WAIT_TIMEOUT)
}
