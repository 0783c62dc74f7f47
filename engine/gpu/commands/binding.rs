//! What a dispatch or draw binds: a buffer or image with how the shader uses it, which fixes
//! its descriptor type and the access its barrier moves it to.

use anyhow::{bail, Result};

use crate::gpu::pipeline::BindingKind;
use crate::gpu::sync::Access;
use crate::gpu::{Buffer, Image, Sampler};

/// How a shader uses a bound resource.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Use {
    Read,
    Write,
    ReadWrite,
}

/// The resource of a [`Binding`].
#[derive(Clone, Copy)]
pub(super) enum Resource<'a> {
    Buffer(&'a Buffer, BindingKind),
    /// A storage image (no sampler) or a sampled image.
    Image(&'a Image, Option<&'a Sampler>),
}

/// One resource bound to a dispatch or draw; its position in the slice is its binding index.
#[derive(Clone, Copy)]
pub struct Binding<'a> {
    pub(super) resource: Resource<'a>,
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

    pub(super) fn kind(&self) -> BindingKind {
        match self.resource {
            Resource::Buffer(_, kind) => kind,
            Resource::Image(_, Some(_)) => BindingKind::SampledImage,
            Resource::Image(_, None) => BindingKind::StorageImage,
        }
    }

    pub(super) fn name(&self) -> &str {
        match self.resource {
            Resource::Buffer(b, _) => b.name(),
            Resource::Image(i, _) => i.name(),
        }
    }

    /// The access this binding makes from a compute or a graphics pipeline.
    pub(super) fn access(&self, graphics: bool) -> Result<Access> {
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
