//! Buffers: GPU-only storage, vertex and uniform buffers, and host-visible staging.

use super::device::{Device, Retired};
use super::error::vk_error;
use super::sync::Access;
use anyhow::{bail, Context, Result};
use ash::vk;
use gpu_allocator::vulkan::Allocation;
use gpu_allocator::MemoryLocation;
use std::sync::{Arc, Mutex};

/// What a GPU buffer is bound as (combinable with `|`). Every buffer can also be a copy
/// source and destination.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BufferUsage(vk::BufferUsageFlags);

impl BufferUsage {
    pub const STORAGE: Self = Self(vk::BufferUsageFlags::STORAGE_BUFFER);
    pub const UNIFORM: Self = Self(vk::BufferUsageFlags::UNIFORM_BUFFER);
    pub const VERTEX: Self = Self(vk::BufferUsageFlags::VERTEX_BUFFER);
    pub const INDEX: Self = Self(vk::BufferUsageFlags::INDEX_BUFFER);
    /// Only a copy source/destination (staging).
    pub const TRANSFER: Self = Self(vk::BufferUsageFlags::empty());
}

impl std::ops::BitOr for BufferUsage {
    type Output = Self;
    fn bitor(self, rhs: Self) -> Self {
        Self(self.0 | rhs.0)
    }
}

/// Where a buffer's memory lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Memory {
    /// Device-local; reached only through copies (fastest for the GPU).
    Gpu,
    /// Host-visible, written by the CPU, read by the GPU (staging uploads).
    Upload,
    /// Host-visible and cached, written by the GPU, read by the CPU (readbacks).
    Readback,
}

/// How to create a [`Buffer`].
#[derive(Clone, Copy, Debug)]
pub struct BufferDesc {
    /// Size in bytes; must be > 0.
    pub size: u64,
    pub usage: BufferUsage,
    pub memory: Memory,
}

impl BufferDesc {
    /// A device-local storage buffer.
    pub fn storage(size: u64) -> Self {
        Self {
            size,
            usage: BufferUsage::STORAGE,
            memory: Memory::Gpu,
        }
    }
    /// A device-local vertex buffer.
    pub fn vertex(size: u64) -> Self {
        Self {
            size,
            usage: BufferUsage::VERTEX,
            memory: Memory::Gpu,
        }
    }
    /// A device-local uniform buffer.
    pub fn uniform(size: u64) -> Self {
        Self {
            size,
            usage: BufferUsage::UNIFORM,
            memory: Memory::Gpu,
        }
    }
    /// A host-visible staging buffer the CPU writes.
    pub fn upload(size: u64) -> Self {
        Self {
            size,
            usage: BufferUsage::TRANSFER,
            memory: Memory::Upload,
        }
    }
    /// A host-visible staging buffer the CPU reads.
    pub fn readback(size: u64) -> Self {
        Self {
            size,
            usage: BufferUsage::TRANSFER,
            memory: Memory::Readback,
        }
    }
}

/// A buffer and its memory. Dropping it retires both (see the module docs of `gpu`).
pub struct Buffer {
    pub(crate) raw: vk::Buffer,
    allocation: Option<Allocation>,
    desc: BufferDesc,
    name: String,
    /// The last access recorded, for the next barrier.
    pub(crate) last_access: Mutex<Access>,
    device: Arc<Device>,
}

impl Buffer {
    /// Creates a buffer; `name` labels the allocation and the Vulkan object.
    pub fn new(device: &Arc<Device>, desc: BufferDesc, name: &str) -> Result<Self> {
        if desc.size == 0 {
            bail!("buffer {name:?}: size 0 (Vulkan buffers must hold at least one byte)");
        }
        let usage =
            desc.usage.0 | vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::TRANSFER_DST;
        let info = vk::BufferCreateInfo::default()
            .size(desc.size)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: valid device and create info.
        let raw = unsafe { device.raw.create_buffer(&info, None) }
            .map_err(vk_error)
            .with_context(|| format!("creating buffer {name:?} of {} bytes", desc.size))?;
        // SAFETY: raw was just created on this device.
        let requirements = unsafe { device.raw.get_buffer_memory_requirements(raw) };
        let location = match desc.memory {
            Memory::Gpu => MemoryLocation::GpuOnly,
            Memory::Upload => MemoryLocation::CpuToGpu,
            Memory::Readback => MemoryLocation::GpuToCpu,
        };
        let allocation = match device.allocate(name, requirements, location, true) {
            Ok(a) => a,
            Err(e) => {
                // SAFETY: raw is unused and unbound.
                unsafe { device.raw.destroy_buffer(raw, None) };
                return Err(e);
            }
        };
        // SAFETY: the allocation satisfies the buffer's requirements and is bound once.
        let bound = unsafe {
            device
                .raw
                .bind_buffer_memory(raw, allocation.memory(), allocation.offset())
        };
        let buffer = Self {
            raw,
            allocation: Some(allocation),
            desc,
            name: name.to_string(),
            last_access: Mutex::new(Access::Nothing),
            device: device.clone(),
        };
        bound
            .map_err(vk_error)
            .with_context(|| format!("binding memory of buffer {name:?}"))?;
        device.set_name(raw, name);
        Ok(buffer)
    }

    /// Size in bytes.
    pub fn size(&self) -> u64 {
        self.desc.size
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Copies `bytes` to the start of a host-visible (upload) buffer.
    pub(crate) fn write_mapped(&self, bytes: &[u8]) -> Result<()> {
        let allocation = self.allocation.as_ref().context("buffer has no memory")?;
        let ptr = allocation
            .mapped_ptr()
            .with_context(|| format!("buffer {:?} is not host-visible", self.name))?;
        if bytes.len() as u64 > self.desc.size {
            bail!(
                "{} bytes do not fit buffer {:?} of {}",
                bytes.len(),
                self.name,
                self.desc.size
            );
        }
        // SAFETY: the mapping covers desc.size ≥ bytes.len() bytes; gpu-allocator's host
        // memory is coherent, and the GPU does not use this buffer until a later submission.
        unsafe {
            std::ptr::copy_nonoverlapping(bytes.as_ptr(), ptr.as_ptr().cast::<u8>(), bytes.len())
        };
        Ok(())
    }

    /// The contents of a host-visible (readback) buffer, once the GPU writes completed.
    pub(crate) fn read_mapped(&self) -> Result<&[u8]> {
        self.allocation
            .as_ref()
            .and_then(Allocation::mapped_slice)
            .map(|s| &s[..self.desc.size as usize])
            .with_context(|| format!("buffer {:?} is not host-visible", self.name))
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        if let Some(allocation) = self.allocation.take() {
            self.device.retire(Retired::Buffer(self.raw, allocation));
        }
    }
}
