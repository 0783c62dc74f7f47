//! Copies between buffers and images, each with the barriers that move its resources to the
//! transfer states first.

use anyhow::{bail, Result};
use ash::vk;

use super::Recorder;
use crate::gpu::sync::Access;
use crate::gpu::{Buffer, Image};

impl<'a> Recorder<'a> {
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
}

/// The copy region covering all of `image` (mip 0, layer 0), tightly packed.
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
