//! The descriptor sets of a recording: one per dispatch or draw, written from its bindings,
//! allocated from pools the recorder adds as it needs them and retires behind its submission.

use anyhow::{Context, Result};
use ash::vk;

use super::binding::Resource;
use super::{Binding, Recorder};
use crate::gpu::error::vk_error;
use crate::gpu::pipeline::PipelineCore;

/// Descriptor sets per descriptor pool; a recorder adds pools as it needs them.
const SETS_PER_POOL: u32 = 64;

impl Recorder<'_> {
    /// Allocates and writes the descriptor set of one dispatch or draw.
    pub(super) fn descriptor_set(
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
}
