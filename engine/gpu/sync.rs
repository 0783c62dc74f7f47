//! Accesses and the barriers between them (synchronization2).
//!
//! A resource's next use is stated as an [`Access`]; the recorder compares it with the
//! resource's previous access and emits the barrier that orders them (and the image layout
//! transition). Read-after-read in the same layout needs nothing, which is the common case of
//! many dispatches sampling one texture.

use ash::vk;

/// One way a command uses a buffer or an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// Not used yet (images start here; their contents are undefined).
    Nothing,
    TransferRead,
    TransferWrite,
    ComputeStorageRead,
    ComputeStorageWrite,
    ComputeStorageReadWrite,
    ComputeSampled,
    ComputeUniform,
    /// Storage-buffer or sampled-image read in the vertex or fragment shader.
    GraphicsShaderRead,
    GraphicsUniform,
    VertexBuffer,
    IndexBuffer,
    ColorAttachment,
    DepthAttachment,
    HostRead,
    HostWrite,
}

/// The synchronization scope of an access.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Scope {
    pub stage: vk::PipelineStageFlags2,
    pub access: vk::AccessFlags2,
    pub layout: vk::ImageLayout,
}

impl Access {
    pub(crate) fn scope(self) -> Scope {
        use vk::{AccessFlags2 as A, ImageLayout as L, PipelineStageFlags2 as S};
        let (stage, access, layout) = match self {
            Access::Nothing => (S::NONE, A::NONE, L::UNDEFINED),
            Access::TransferRead => (S::ALL_TRANSFER, A::TRANSFER_READ, L::TRANSFER_SRC_OPTIMAL),
            Access::TransferWrite => (S::ALL_TRANSFER, A::TRANSFER_WRITE, L::TRANSFER_DST_OPTIMAL),
            Access::ComputeStorageRead => (S::COMPUTE_SHADER, A::SHADER_STORAGE_READ, L::GENERAL),
            Access::ComputeStorageWrite => (S::COMPUTE_SHADER, A::SHADER_STORAGE_WRITE, L::GENERAL),
            Access::ComputeStorageReadWrite => (
                S::COMPUTE_SHADER,
                A::SHADER_STORAGE_READ | A::SHADER_STORAGE_WRITE,
                L::GENERAL,
            ),
            Access::ComputeSampled => (
                S::COMPUTE_SHADER,
                A::SHADER_SAMPLED_READ,
                L::SHADER_READ_ONLY_OPTIMAL,
            ),
            Access::ComputeUniform => (S::COMPUTE_SHADER, A::UNIFORM_READ, L::UNDEFINED),
            Access::GraphicsShaderRead => (
                S::VERTEX_SHADER | S::FRAGMENT_SHADER,
                A::SHADER_SAMPLED_READ | A::SHADER_STORAGE_READ,
                L::SHADER_READ_ONLY_OPTIMAL,
            ),
            Access::GraphicsUniform => (
                S::VERTEX_SHADER | S::FRAGMENT_SHADER,
                A::UNIFORM_READ,
                L::UNDEFINED,
            ),
            Access::VertexBuffer => (
                S::VERTEX_ATTRIBUTE_INPUT,
                A::VERTEX_ATTRIBUTE_READ,
                L::UNDEFINED,
            ),
            Access::IndexBuffer => (S::INDEX_INPUT, A::INDEX_READ, L::UNDEFINED),
            Access::ColorAttachment => (
                S::COLOR_ATTACHMENT_OUTPUT,
                A::COLOR_ATTACHMENT_READ | A::COLOR_ATTACHMENT_WRITE,
                L::COLOR_ATTACHMENT_OPTIMAL,
            ),
            Access::DepthAttachment => (
                S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS,
                A::DEPTH_STENCIL_ATTACHMENT_READ | A::DEPTH_STENCIL_ATTACHMENT_WRITE,
                L::DEPTH_ATTACHMENT_OPTIMAL,
            ),
            Access::HostRead => (S::HOST, A::HOST_READ, L::GENERAL),
            Access::HostWrite => (S::HOST, A::HOST_WRITE, L::GENERAL),
        };
        Scope {
            stage,
            access,
            layout,
        }
    }

    /// Whether this access writes (a write must be ordered against every later access).
    pub(crate) fn writes(self) -> bool {
        matches!(
            self,
            Access::TransferWrite
                | Access::ComputeStorageWrite
                | Access::ComputeStorageReadWrite
                | Access::ColorAttachment
                | Access::DepthAttachment
                | Access::HostWrite
        )
    }
}

/// The barrier from `prev` to `next` for a buffer, or `None` when the same read follows
/// itself. A read by a different stage still gets one (no source access): the barrier that
/// made the last write visible covered only the earlier reader's stage, and this one chains
/// onto it so the write becomes visible to the new reader too (compute write → compute read
/// → transfer read is the case sync validation caught).
pub(crate) fn buffer_barrier(
    buffer: vk::Buffer,
    prev: Access,
    next: Access,
) -> Option<vk::BufferMemoryBarrier2<'static>> {
    if !prev.writes() && !next.writes() && (prev == next || prev == Access::Nothing) {
        return None;
    }
    let (src, dst) = (prev.scope(), next.scope());
    Some(
        vk::BufferMemoryBarrier2::default()
            .src_stage_mask(src.stage)
            .src_access_mask(if prev.writes() {
                src.access
            } else {
                vk::AccessFlags2::NONE
            })
            .dst_stage_mask(dst.stage)
            .dst_access_mask(dst.access)
            .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .buffer(buffer)
            .offset(0)
            .size(vk::WHOLE_SIZE),
    )
}

/// The barrier (and layout transition) from `prev` to `next` for a whole colour or depth
/// image, or `None` when read follows read in the same layout.
pub(crate) fn image_barrier(
    image: vk::Image,
    aspect: vk::ImageAspectFlags,
    prev: Access,
    next: Access,
) -> Option<vk::ImageMemoryBarrier2<'static>> {
    let (src, dst) = (prev.scope(), next.scope());
    if !prev.writes() && !next.writes() && src.layout == dst.layout {
        return None;
    }
    Some(
        vk::ImageMemoryBarrier2::default()
            .src_stage_mask(src.stage)
            .src_access_mask(if prev.writes() {
                src.access
            } else {
                vk::AccessFlags2::NONE
            })
            .dst_stage_mask(dst.stage)
            .dst_access_mask(dst.access)
            .old_layout(src.layout)
            .new_layout(dst.layout)
            .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .image(image)
            .subresource_range(
                vk::ImageSubresourceRange::default()
                    .aspect_mask(aspect)
                    .base_mip_level(0)
                    .level_count(vk::REMAINING_MIP_LEVELS)
                    .base_array_layer(0)
                    .layer_count(vk::REMAINING_ARRAY_LAYERS),
            ),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_read_again_needs_no_buffer_barrier_another_reader_does() {
        let b = vk::Buffer::null();
        assert!(
            buffer_barrier(b, Access::ComputeStorageRead, Access::ComputeStorageRead).is_none()
        );
        // A new reader stage chains onto the barrier that made the last write visible.
        let chained = buffer_barrier(b, Access::ComputeStorageRead, Access::TransferRead).unwrap();
        assert_eq!(chained.src_access_mask, vk::AccessFlags2::NONE);
        assert!(
            buffer_barrier(b, Access::ComputeStorageWrite, Access::ComputeStorageRead).is_some()
        );
        assert!(
            buffer_barrier(b, Access::ComputeStorageRead, Access::ComputeStorageWrite).is_some()
        );
    }

    #[test]
    fn layout_change_needs_an_image_barrier_even_between_reads() {
        let i = vk::Image::null();
        let color = vk::ImageAspectFlags::COLOR;
        assert!(image_barrier(i, color, Access::ComputeSampled, Access::ComputeSampled).is_none());
        let b = image_barrier(i, color, Access::TransferRead, Access::ComputeSampled).unwrap();
        assert_eq!(b.old_layout, vk::ImageLayout::TRANSFER_SRC_OPTIMAL);
        assert_eq!(b.new_layout, vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL);
        // A read-only source contributes no access to make available.
        assert_eq!(b.src_access_mask, vk::AccessFlags2::NONE);
    }

    #[test]
    fn every_write_access_is_ordered_before_the_next_use() {
        let writes = [
            Access::TransferWrite,
            Access::ComputeStorageWrite,
            Access::ComputeStorageReadWrite,
            Access::ColorAttachment,
            Access::HostWrite,
        ];
        for w in writes {
            let b = buffer_barrier(vk::Buffer::null(), w, Access::TransferRead).unwrap();
            assert_ne!(b.src_access_mask, vk::AccessFlags2::NONE, "{w:?}");
        }
    }
}
