//! The background: what the HDR target shows where no surface is drawn — the scene's
//! environment, as escaping rays see it in the tracer (`scene::Environment::radiance`).
//!
//! - No environment: black, today's clear colour (the tracer's escaping rays see black too).
//! - `Environment::Uniform(L)`: the HDR target is cleared to L; no pass.
//! - `Environment::Map`: its own pass before the geometry pass, since the geometry pass's push
//!   constants are full. A fullscreen triangle (`tonemap.vert`) into the HDR target, no depth;
//!   `background.frag` turns each pixel centre into the ray direction with the inverse of the
//!   view-projection taken relative to the eye, and fetches the map's texel with
//!   `environment.glsl`, the twin of `EnvironmentMap::texel_of` (nearest texel, the map *is*
//!   piecewise constant). The map is uploaded once as RGBA32F, so values are the CPU's bit for
//!   bit; only the direction arithmetic (GPU `atan`/`acos`) may put a pixel whose ray lies
//!   within rounding of a texel border into the neighbouring texel.
//!
//! The background is drawn in [`Mode::Radiance`](super::Mode::Radiance) only; the cluster and
//! error views keep black. An embedding host (`SlfRenderer` in its own scope) draws its own
//! background.
#![forbid(unsafe_code)]

use crate::gpu::{
    BindingKind, DepthCompare, DescriptorSet, Device, DrawTarget, Filter, Format, GraphicsPipeline,
    GraphicsPipelineDesc, Image, ImageDesc, Sampler, SamplerDesc, SetEntry,
};
use crate::scene::Environment;
use crate::shaders::raster as shaders;
use anyhow::{Context, Result};
use bytemuck::{Pod, Zeroable};
use glam::Mat4;
use std::sync::Arc;

/// How a [`GpuScene`](super::GpuScene)'s background is drawn.
pub(crate) enum Background {
    /// Black (no environment) or a uniform environment's radiance: the clear colour.
    Clear([f32; 4]),
    /// An equirectangular map, drawn by the [`BackgroundPass`].
    Map { set: DescriptorSet, size: [u32; 2] },
}

impl Background {
    /// The background of a scene with `environment`, the map uploaded to `device`.
    pub fn upload(device: &Arc<Device>, environment: Option<&Environment>) -> Result<Self> {
        let map = match environment {
            None => return Ok(Background::Clear([0.0, 0.0, 0.0, 1.0])),
            Some(Environment::Uniform(l)) => return Ok(Background::Clear([l.x, l.y, l.z, 1.0])),
            Some(Environment::Map(map)) => map,
        };
        let texels: Vec<[f32; 4]> = map.texels.iter().map(|t| [t.x, t.y, t.z, 1.0]).collect();
        let context = || {
            format!(
                "uploading environment map {} ({}×{}) as the background",
                map.source, map.width, map.height
            )
        };
        let image = Image::new(
            device,
            ImageDesc::new_2d(Format::Rgba32Float, [map.width, map.height]),
            "environment map",
        )
        .with_context(context)?;
        device
            .write_image(&image, bytemuck::cast_slice(&texels))
            .with_context(context)?;
        let sampler = Sampler::new(
            device,
            SamplerDesc::clamped(Filter::Nearest),
            "environment map",
        )?;
        let set = DescriptorSet::graphics(
            device,
            vec![SetEntry::Sampled(Arc::new(image), Arc::new(sampler))],
            "environment map set",
        )?;
        Ok(Background::Map {
            set,
            size: [map.width, map.height],
        })
    }

    /// The descriptor set the pass reads, if any (to move its image to the read state).
    pub fn set(&self) -> Option<&DescriptorSet> {
        match self {
            Background::Clear(_) => None,
            Background::Map { set, .. } => Some(set),
        }
    }
}

/// The background pass's push constants (`shaders_glsl/raster/background.frag`).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct BackgroundPush {
    dir_from_clip: [f32; 16],
    map_size: [u32; 4],
    target: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<BackgroundPush>() == 96);

/// The pipeline drawing an environment map behind the scene, into colour attachments of one
/// format and sample count without depth.
pub(crate) struct BackgroundPass {
    pipeline: GraphicsPipeline,
}

impl BackgroundPass {
    pub fn new(device: &Arc<Device>, color_format: Format, samples: u32) -> Result<Self> {
        let pipeline = GraphicsPipeline::multisampled(
            device,
            &GraphicsPipelineDesc {
                vertex: &shaders::TONEMAP_VERT,
                fragment: &shaders::BACKGROUND_FRAG,
                bindings: &[BindingKind::SampledImage],
                push_constant_bytes: std::mem::size_of::<BackgroundPush>() as u32,
                vertex_layout: None,
                color_formats: &[color_format],
                depth_format: None,
                depth_compare: DepthCompare::Greater,
            },
            samples,
            "raster background",
        )?;
        Ok(Self { pipeline })
    }

    /// Draws the map of `set` (`size` texels) into `target`'s open scope of `extent` pixels,
    /// seen from the camera of `view_proj` at `eye`.
    pub fn draw<'a, T: DrawTarget<'a>>(
        &'a self,
        target: &mut T,
        set: &'a DescriptorSet,
        size: [u32; 2],
        extent: [u32; 2],
        view_proj: Mat4,
        eye: glam::Vec3,
    ) -> Result<()> {
        let push = BackgroundPush {
            dir_from_clip: (view_proj * Mat4::from_translation(eye))
                .inverse()
                .to_cols_array(),
            map_size: [size[0], size[1], 0, 0],
            target: [1.0 / extent[0] as f32, 1.0 / extent[1] as f32, 0.0, 0.0],
        };
        target
            .draw_set(&self.pipeline, set, bytemuck::bytes_of(&push), None, 3)
            .context("drawing the environment background")
    }
}
