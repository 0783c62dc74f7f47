//! The raster renderer: the background (the scene's environment, see [`super::background`]),
//! a geometry pass (the public [`SlfRenderer`], one draw per shape, depth-tested) into an
//! RGBA16F HDR target, then a fullscreen tone-mapping pass into the output image; GPU
//! timestamps around the background and geometry passes together and the tone-mapping pass.
//! The viewer, `slfvk render --gpu` and the benchmarks draw through it, so they record the
//! same geometry commands an embedding host does.
//!
//! Anti-aliasing is MSAA ([`Renderer::with_msaa`]): the HDR and depth targets have n samples
//! per pixel, the geometry pass's scope resolves (averages) the HDR samples into a one-sample
//! HDR image, and the tone mapping reads that. Resolving *before* the tone curve averages
//! linear radiance, as the CPU renderer's jittered rays do, so the two agree at edges; the
//! shading runs once per pixel and covered sample (no sample shading), so MSAA smooths
//! geometric edges, not texture detail.
#![forbid(unsafe_code)]

use super::background::{Background, BackgroundPass};
use super::scene::GpuScene;
use super::slf_renderer::{DrawParams, SlfRenderer, SlfRendererDesc};
use super::view::{Mode, View};
use crate::gpu::{
    Binding, BindingKind, ColorAttachment, DepthCompare, Device, Format, GraphicsPipeline,
    GraphicsPipelineDesc, Image, ImageDesc, ImageUsage, Recorder, RenderingDesc, TimestampQueries,
};
use crate::shaders::raster as shaders;
use anyhow::{bail, Context, Result};
use bytemuck::{Pod, Zeroable};
use std::sync::Arc;

/// The HDR target's format.
pub const HDR_FORMAT: Format = Format::Rgba16Float;
const DEPTH_FORMAT: Format = Format::Depth32Float;

/// The tone-mapping pass's push constants (`shaders_glsl/raster/tonemap.frag`).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct TonemapPush {
    exposure: f32,
    apply_curve: u32,
    encode_srgb: u32,
    unused: u32,
}
const _: () = assert!(std::mem::size_of::<TonemapPush>() == 16);

/// GPU time of each pass of the last frame read back, in milliseconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PassTimes {
    /// The background pass (an environment map only) and the geometry pass.
    pub geometry_ms: f64,
    pub tonemap_ms: f64,
}

/// The size-dependent targets.
struct Targets {
    extent: [u32; 2],
    /// The resolved (one-sample) HDR image the tone mapping reads; the draws' own target
    /// without MSAA.
    hdr: Image,
    /// The multisampled HDR target the draws write, `None` at one sample.
    hdr_samples: Option<Image>,
    depth: Image,
}

impl Targets {
    /// The HDR attachment the draws write.
    fn drawn(&self) -> &Image {
        self.hdr_samples.as_ref().unwrap_or(&self.hdr)
    }
}

/// The raster renderer for one output format.
pub struct Renderer {
    device: Arc<Device>,
    output_format: Format,
    geometry: SlfRenderer,
    background: BackgroundPass,
    tonemap: GraphicsPipeline,
    targets: Option<Targets>,
    /// Samples per pixel of the HDR and depth targets (1: no MSAA).
    samples: u32,
    /// Start, after the geometry pass, after the tone-mapping pass.
    timestamps: Option<TimestampQueries>,
}

impl Renderer {
    /// Pipelines for drawing into images of `output_format` (the HDR target is RGBA16F).
    /// `Rgba8Unorm` outputs get sRGB-encoded values from the shader, `Rgba8Srgb` outputs from
    /// the hardware; float outputs get the tone-mapped linear values.
    pub fn new(device: &Arc<Device>, output_format: Format) -> Result<Renderer> {
        Self::with_msaa(device, output_format, 1)
    }

    /// [`Self::new`] with `samples` samples per pixel (MSAA), which must be a count the
    /// device supports for a colour + depth pair ([`msaa_samples`] clamps a wish to one).
    pub fn with_msaa(
        device: &Arc<Device>,
        output_format: Format,
        samples: u32,
    ) -> Result<Renderer> {
        let supported = device.adapter().msaa_samples(samples);
        if supported != samples {
            bail!(
                "{samples}× MSAA is not supported by {:?} (the most it has up to {samples} is \
                 {supported}×)",
                device.adapter().name
            );
        }
        if matches!(output_format, Format::Depth32Float | Format::R32Uint) {
            bail!("the raster renderer draws colour; {output_format:?} is not an output format");
        }
        let geometry = SlfRenderer::new(
            device,
            &SlfRendererDesc::new(HDR_FORMAT, Some(DEPTH_FORMAT)).samples(samples),
        )?;
        let tonemap = GraphicsPipeline::new(
            device,
            &GraphicsPipelineDesc {
                vertex: &shaders::TONEMAP_VERT,
                fragment: &shaders::TONEMAP_FRAG,
                bindings: &[BindingKind::SampledImage],
                push_constant_bytes: std::mem::size_of::<TonemapPush>() as u32,
                vertex_layout: None,
                color_formats: &[output_format],
                depth_format: None,
                depth_compare: DepthCompare::Greater,
            },
            "raster tone mapping",
        )?;
        // Devices without timestamps still render; they just report no pass times.
        let timestamps = TimestampQueries::new(device, 3, "raster pass times").ok();
        Ok(Renderer {
            device: device.clone(),
            output_format,
            geometry,
            background: BackgroundPass::new(device, HDR_FORMAT, samples)?,
            tonemap,
            targets: None,
            samples,
            timestamps,
        })
    }

    /// (Re)creates the HDR and depth targets for `extent` (width, height) when it changed.
    /// Call it outside any recording that uses the old targets' borrows.
    pub fn prepare(&mut self, extent: [u32; 2]) -> Result<()> {
        if self.targets.as_ref().is_some_and(|t| t.extent == extent) {
            return Ok(());
        }
        let hdr = Image::new(
            &self.device,
            ImageDesc::new_2d(HDR_FORMAT, extent)
                .usage(ImageUsage::COLOR_ATTACHMENT | ImageUsage::SAMPLED),
            "raster HDR target",
        )
        .with_context(|| format!("the {extent:?} HDR target"))?;
        let hdr_samples = match self.samples {
            1 => None,
            samples => Some(
                Image::new(
                    &self.device,
                    ImageDesc::new_2d(HDR_FORMAT, extent)
                        .usage(ImageUsage::COLOR_ATTACHMENT)
                        .samples(samples),
                    "raster HDR samples",
                )
                .with_context(|| format!("the {extent:?} HDR target at {samples}× MSAA"))?,
            ),
        };
        let depth = Image::new(
            &self.device,
            ImageDesc::new_2d(DEPTH_FORMAT, extent)
                .usage(ImageUsage::DEPTH_ATTACHMENT)
                .samples(self.samples),
            "raster depth",
        )
        .with_context(|| format!("the {extent:?} depth target"))?;
        self.targets = Some(Targets {
            extent,
            hdr,
            hdr_samples,
            depth,
        });
        Ok(())
    }

    /// The output format this renderer draws into.
    pub fn output_format(&self) -> Format {
        self.output_format
    }

    /// Samples per pixel of the HDR and depth targets (1: no MSAA).
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// The HDR target of the last [`prepare`](Self::prepare) (linear radiance, RGBA16F; the
    /// resolved image under MSAA).
    pub fn hdr_target(&self) -> Option<&Image> {
        self.targets.as_ref().map(|t| &t.hdr)
    }

    /// Records the geometry pass into the HDR target and the tone-mapping pass into `output`
    /// (of the renderer's format and the prepared extent).
    pub fn record<'a>(
        &'a self,
        rec: &mut Recorder<'a>,
        scene: &'a GpuScene,
        output: &'a Image,
        view: &View,
    ) -> Result<()> {
        let targets = self.targets_for(output)?;
        if output.desc().format != self.output_format {
            bail!(
                "output {:?} is {:?}; this renderer draws {:?}",
                output.name(),
                output.desc().format,
                self.output_format
            );
        }
        if let Some(queries) = &self.timestamps {
            rec.reset_timestamps(queries)?;
            rec.timestamp(queries, 0)?;
        }
        self.record_geometry(rec, scene, targets, view)?;
        if let Some(queries) = &self.timestamps {
            rec.timestamp(queries, 1)?;
        }
        let push = TonemapPush {
            exposure: view.exposure,
            apply_curve: u32::from(view.mode == Mode::Radiance),
            encode_srgb: u32::from(shader_encodes_srgb(self.output_format)),
            unused: 0,
        };
        let reads = [Binding::sampled(&targets.hdr, &scene.nearest)];
        rec.begin_rendering(&RenderingDesc {
            color: &[ColorAttachment::new(output, None)],
            depth: None,
            reads: &reads,
            vertex_buffers: &[],
        })?;
        rec.draw(&self.tonemap, &reads, bytemuck::bytes_of(&push), None, 3)?;
        rec.end_rendering()?;
        if let Some(queries) = &self.timestamps {
            rec.timestamp(queries, 2)?;
        }
        Ok(())
    }

    /// Records only the geometry pass (into the HDR target).
    pub fn record_hdr<'a>(
        &'a self,
        rec: &mut Recorder<'a>,
        scene: &'a GpuScene,
        view: &View,
    ) -> Result<()> {
        let targets = self
            .targets
            .as_ref()
            .context("Renderer::record_hdr before Renderer::prepare")?;
        self.record_geometry(rec, scene, targets, view)
    }

    /// The GPU time of each pass of the last recorded frame; call after its submission
    /// completed. `None` on a device without timestamps. One query pool serves every frame: with
    /// several frames in flight, read it after waiting for the latest one.
    pub fn pass_times(&self) -> Result<Option<PassTimes>> {
        let Some(queries) = &self.timestamps else {
            return Ok(None);
        };
        let ns = queries.read_ns()?;
        Ok(Some(PassTimes {
            geometry_ms: (ns[1] - ns[0]) * 1e-6,
            tonemap_ms: (ns[2] - ns[1]) * 1e-6,
        }))
    }

    fn targets_for(&self, output: &Image) -> Result<&Targets> {
        let targets = self
            .targets
            .as_ref()
            .context("Renderer::record before Renderer::prepare")?;
        let [w, h, _] = output.desc().extent;
        if [w, h] != targets.extent {
            bail!(
                "output {:?} is {w}×{h}; the renderer was prepared for {:?}",
                output.name(),
                targets.extent
            );
        }
        Ok(targets)
    }

    fn record_geometry<'a>(
        &'a self,
        rec: &mut Recorder<'a>,
        scene: &'a GpuScene,
        targets: &'a Targets,
        view: &View,
    ) -> Result<()> {
        // The scene's textures and vertex buffers were prepared for draws at upload.
        let clear = match (&scene.background, view.mode) {
            (Background::Map { set, size }, Mode::Radiance) => {
                rec.begin_rendering(&RenderingDesc {
                    color: &[ColorAttachment::new(
                        targets.drawn(),
                        Some([0.0, 0.0, 0.0, 1.0]),
                    )],
                    depth: None,
                    reads: &[],
                    vertex_buffers: &[],
                })?;
                self.background
                    .draw(rec, set, *size, targets.extent, view.view_proj, view.eye)?;
                rec.end_rendering()?;
                None
            }
            (Background::Clear(colour), Mode::Radiance) => Some(*colour),
            _ => Some([0.0, 0.0, 0.0, 1.0]),
        };
        // The last scope of the HDR target resolves its samples (before any tone mapping).
        let color = match &targets.hdr_samples {
            Some(samples) => ColorAttachment::new(samples, clear).resolved_into(&targets.hdr),
            None => ColorAttachment::new(&targets.hdr, clear),
        };
        rec.begin_rendering(&RenderingDesc {
            color: &[color],
            depth: Some((&targets.depth, 0.0)),
            reads: &[],
            vertex_buffers: &[],
        })?;
        self.geometry
            .draw(rec, scene, &DrawParams::from_view(view))?;
        rec.end_rendering()
    }
}

/// The most samples per pixel up to `wanted` that `device` supports for the raster
/// renderer's targets, with a message when that is fewer than asked (the caller prints it).
pub fn msaa_samples(device: &Device, wanted: u32) -> (u32, Option<String>) {
    let samples = device.adapter().msaa_samples(wanted);
    let note = (samples != wanted).then(|| {
        format!(
            "--msaa {wanted}: {:?} supports at most {samples}× for a colour + depth target \
             (framebufferColorSampleCounts & framebufferDepthSampleCounts); using {samples}×",
            device.adapter().name
        )
    });
    (samples, note)
}

/// Whether the tone-mapping shader must sRGB-encode for `format`: UNORM colour outputs want
/// encoded values, sRGB formats encode in hardware, float outputs keep linear values. The match
/// is exhaustive on purpose: a new output format (a swapchain's BGRA) must decide here.
fn shader_encodes_srgb(format: Format) -> bool {
    match format {
        Format::Rgba8Unorm | Format::Bgra8Unorm => true,
        Format::Rgba8Srgb | Format::Bgra8Srgb | Format::Rgba16Float | Format::Rgba32Float => false,
        Format::R32Float | Format::R32Uint | Format::Depth32Float => false,
    }
}
