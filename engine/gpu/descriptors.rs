//! Persistent descriptor sets: written once, bound by every draw that reads the same
//! resources. They let a draw be recorded into a command buffer slfvk does not own (a host's,
//! see `host.rs`) without per-frame descriptor pools: what changes per frame travels as push
//! constants, which the command buffer itself carries, so frames in flight share nothing that
//! a later frame could overwrite.
//!
//! A set keeps the images and samplers it references alive (`Arc`), so it can never point at
//! a destroyed view; its layout is created from the same [`BindingKind`]s and stages as a
//! graphics pipeline's, which makes it compatible with that pipeline's layout (Vulkan's
//! "identically defined" rule).

use super::device::{Device, Retired};
use super::error::vk_error;
use super::image::{Image, Sampler};
use super::pipeline::{create_set_layout, BindingKind};
use anyhow::{Context, Result};
use ash::vk;
use std::sync::Arc;

/// One binding of a [`DescriptorSet`]; its position in the list is its binding index.
#[derive(Clone)]
pub enum SetEntry {
    /// A combined image sampler (`sampler2D`/`sampler3D`) read in SHADER_READ_ONLY_OPTIMAL.
    Sampled(Arc<Image>, Arc<Sampler>),
}

/// A descriptor set for graphics pipelines (vertex + fragment stages), written once.
/// Dropping it retires its pool and layout behind the work submitted so far.
pub struct DescriptorSet {
    pub(crate) raw: vk::DescriptorSet,
    pool: vk::DescriptorPool,
    layout: vk::DescriptorSetLayout,
    pub(crate) kinds: Vec<BindingKind>,
    /// What the set references, kept alive as long as the set.
    pub(crate) entries: Vec<SetEntry>,
    name: String,
    device: Arc<Device>,
}

impl DescriptorSet {
    /// Creates and writes a set of `entries` for graphics pipelines declaring the matching
    /// [`BindingKind`]s; `name` labels the set, its pool and layout.
    pub fn graphics(device: &Arc<Device>, entries: Vec<SetEntry>, name: &str) -> Result<Self> {
        let kinds: Vec<BindingKind> = entries
            .iter()
            .map(|e| match e {
                SetEntry::Sampled(..) => BindingKind::SampledImage,
            })
            .collect();
        let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
        let layout = create_set_layout(device, &kinds, stages, name)?;
        let pool = match create_pool(device, entries.len() as u32) {
            Ok(pool) => pool,
            Err(e) => {
                device.retire(Retired::DescriptorSet(vk::DescriptorPool::null(), layout));
                return Err(e).with_context(|| format!("descriptor pool of {name:?}"));
            }
        };
        // From here on Drop retires both.
        let mut set = Self {
            raw: vk::DescriptorSet::null(),
            pool,
            layout,
            kinds,
            entries,
            name: name.to_string(),
            device: device.clone(),
        };
        let layouts = [layout];
        let info = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(pool)
            .set_layouts(&layouts);
        // SAFETY: a fresh pool sized for this one set of this layout.
        set.raw = unsafe { device.raw.allocate_descriptor_sets(&info) }
            .map_err(vk_error)
            .with_context(|| format!("allocating descriptor set {name:?}"))?[0];
        set.write();
        device.set_name(set.raw, name);
        device.set_name(pool, &format!("{name} pool"));
        device.set_name(layout, &format!("{name} layout"));
        Ok(set)
    }

    /// Writes every entry into the freshly allocated set.
    fn write(&self) {
        let image_infos: Vec<[vk::DescriptorImageInfo; 1]> = self
            .entries
            .iter()
            .map(|e| match e {
                SetEntry::Sampled(image, sampler) => [vk::DescriptorImageInfo {
                    sampler: sampler.raw,
                    image_view: image.view,
                    image_layout: vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
                }],
            })
            .collect();
        let writes: Vec<vk::WriteDescriptorSet> = self
            .kinds
            .iter()
            .enumerate()
            .map(|(i, kind)| {
                vk::WriteDescriptorSet::default()
                    .dst_set(self.raw)
                    .dst_binding(i as u32)
                    .descriptor_type(kind.raw())
                    .image_info(&image_infos[i])
            })
            .collect();
        // SAFETY: the set was allocated with a layout these writes match; the views and
        // samplers are kept alive by `entries` for as long as the set.
        unsafe { self.device.raw.update_descriptor_sets(&writes, &[]) };
    }

    /// The set's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The images the set references (for transitions before draws).
    pub(crate) fn images(&self) -> impl Iterator<Item = &Image> {
        self.entries.iter().map(|e| match e {
            SetEntry::Sampled(image, _) => image.as_ref(),
        })
    }
}

impl Drop for DescriptorSet {
    fn drop(&mut self) {
        self.device
            .retire(Retired::DescriptorSet(self.pool, self.layout));
    }
}

/// A pool for one set of `samplers` combined image samplers (at least one descriptor).
fn create_pool(device: &Device, samplers: u32) -> Result<vk::DescriptorPool> {
    let sizes = [vk::DescriptorPoolSize {
        ty: vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        descriptor_count: samplers.max(1),
    }];
    let pool_info = vk::DescriptorPoolCreateInfo::default()
        .max_sets(1)
        .pool_sizes(&sizes);
    // SAFETY: valid device and create info.
    unsafe { device.raw.create_descriptor_pool(&pool_info, None) }.map_err(vk_error)
}
