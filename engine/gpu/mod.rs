//! The Vulkan layer: the only module with `unsafe` and raw `ash`.
//!
//! Everything above it (compression, rendering, benchmarks) describes GPU work as small
//! values (`BufferDesc`, `ImageDesc`, `ComputePipelineDesc`, `Binding`) and records it through a
//! [`Recorder`]; nothing else touches a raw handle or a pipeline stage mask. This module knows
//! nothing about light fields.
//!
//! Invariants:
//! - **One owner per object.** Buffers, images, samplers, pipelines and query pools hold an
//!   `Arc<Device>`; dropping one *retires* its handles and allocation to the device, which
//!   frees them once every submission made before the drop has completed (a timeline
//!   semaphore counts submissions). A [`Recorder`] borrows what it records, so nothing it uses
//!   can be dropped before it is submitted.
//! - **Teardown order.** `Device::drop` waits idle, frees everything retired, checks the
//!   allocator's report for leaks, drops the allocator, destroys the device; the instance goes
//!   last. Leaks and validation messages are counted in [`Diagnostics`], which outlives both.
//! - **Barriers as access transitions.** Each buffer and image remembers its last [`Access`]
//!   at record time; stating the next access emits the barrier (synchronization2). This
//!   assumes recorders are submitted in the order they are recorded, on the one queue.
//! - **Presenting is opt-in.** Surface extensions are enabled only for an instance made with
//!   `InstanceDesc::display`, and `VK_KHR_swapchain` only on devices of such an instance, so
//!   the headless paths (compression, offscreen rendering, tests) need no display. Swapchain
//!   images are [`Image`]s that do not own their VkImage (see `swapchain.rs`).
//! - **Host handles are borrowed.** [`Instance::from_host`] and [`Device::from_host`] wrap
//!   a host program's instance and device (and optionally its allocator): their `Drop`
//!   destroys only what slfvk created. [`HostPass`] records draws into a host's command
//!   buffer inside the host's rendering scope; only persistent [`DescriptorSet`]s and push
//!   constants are used there, so no per-frame resource can be overwritten by a later frame.
//! - **Written for discrete GPUs.** lavapipe's single host-visible device-local memory type
//!   would forgive a missing staging copy; uploads and readbacks always go through staging.
#![warn(clippy::undocumented_unsafe_blocks)]

mod adapter;
mod buffer;
mod commands;
mod descriptors;
mod device;
mod error;
mod host;
mod image;
mod instance;
mod pipeline;
mod query;
mod swapchain;
mod sync;
mod transfer;
#[cfg(test)]
mod validation_canary;

pub use adapter::{AdapterInfo, DeviceType};
pub use buffer::{Buffer, BufferDesc, BufferUsage, Memory};
pub use commands::{Binding, ColorAttachment, DrawTarget, Recorder, RenderingDesc};
pub use descriptors::{DescriptorSet, SetEntry};
pub use device::{Device, HostDeviceDesc, SubmissionId};
pub use error::{explain_device_lost, is_device_lost, is_no_device, DeviceLost, NoDevice};
pub use host::{HostPass, HostScope};
pub use image::{
    Filter, Format, Image, ImageDesc, ImageDimension, ImageUsage, Sampler, SamplerDesc,
};
pub use instance::{Diagnostics, Instance, InstanceDesc, Validation};
pub use pipeline::{
    BindingKind, ComputePipeline, ComputePipelineDesc, DepthCompare, GraphicsPipeline,
    GraphicsPipelineDesc, ShaderCode, ShaderStage, VertexAttribute, VertexFormat, VertexLayout,
};
pub use query::TimestampQueries;
pub use swapchain::{Frame, Swapchain, SwapchainDesc};
pub use sync::Access;
pub use transfer::Readback;
