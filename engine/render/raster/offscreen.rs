//! Offscreen rendering: one frame into images of its own, read back to the host.
//!
//! Deterministic: the same scene, size and view give the same pixels on the same device and
//! driver (no accumulation, no time dependence, the HDR target cleared every frame).
#![forbid(unsafe_code)]

use super::renderer::Renderer;
use super::scene::GpuScene;
use super::view::View;
use crate::gpu::{Device, Format, Image, ImageDesc, ImageUsage, Recorder};
use crate::render::image_file;
use anyhow::{bail, Context, Result};
use glam::Vec3;
use half::f16;
use std::sync::Arc;

/// A frame read back: the linear HDR pixels and the tone-mapped RGBA8 (sRGB-encoded) output.
pub struct OffscreenFrame {
    pub hdr: image_file::Image,
    /// Row-major RGBA, top row first.
    pub display: Vec<[u8; 4]>,
}

/// Renders `view` of `scene` at `width × height` and returns the linear HDR pixels (what
/// `slfvk render --gpu` writes and the tests compare).
pub fn render_offscreen(
    device: &Arc<Device>,
    scene: &GpuScene,
    width: u32,
    height: u32,
    view: &View,
) -> Result<image_file::Image> {
    Ok(render_offscreen_frame(device, scene, width, height, view)?.hdr)
}

/// Renders `view` of `scene` at `width × height` into an RGBA8 UNORM output and returns both
/// the HDR target and the output (one sample per pixel).
pub fn render_offscreen_frame(
    device: &Arc<Device>,
    scene: &GpuScene,
    width: u32,
    height: u32,
    view: &View,
) -> Result<OffscreenFrame> {
    render_offscreen_msaa(device, scene, [width, height], view, 1)
}

/// [`render_offscreen_frame`] with `samples` samples per pixel (MSAA, resolved before the tone
/// mapping; a count the device supports, see [`msaa_samples`](super::msaa_samples)).
pub fn render_offscreen_msaa(
    device: &Arc<Device>,
    scene: &GpuScene,
    [width, height]: [u32; 2],
    view: &View,
    samples: u32,
) -> Result<OffscreenFrame> {
    if width == 0 || height == 0 {
        bail!("offscreen render of {width}×{height}: both sides must be at least 1");
    }
    let mut renderer = Renderer::with_msaa(device, Format::Rgba8Unorm, samples)?;
    renderer.prepare([width, height])?;
    let output = Image::new(
        device,
        ImageDesc::new_2d(Format::Rgba8Unorm, [width, height]).usage(ImageUsage::COLOR_ATTACHMENT),
        "offscreen output",
    )
    .with_context(|| format!("the {width}×{height} offscreen output"))?;
    let hdr_target = renderer.hdr_target().context("prepared renderer")?;
    let mut rec = Recorder::new(device, "offscreen frame")?;
    renderer.record(&mut rec, scene, &output, view)?;
    let hdr = rec.readback_image(hdr_target)?;
    let display = rec.readback_image(&output)?;
    device.submit(rec)?;
    let hdr_bytes = hdr.bytes()?;
    let display_bytes = display.bytes()?;
    let pixels = hdr_bytes
        .chunks_exact(8)
        .map(|texel| {
            let channel = |i: usize| f16::from_le_bytes([texel[2 * i], texel[2 * i + 1]]).to_f32();
            Vec3::new(channel(0), channel(1), channel(2))
        })
        .collect();
    Ok(OffscreenFrame {
        hdr: image_file::Image {
            width,
            height,
            pixels,
        },
        display: display_bytes
            .chunks_exact(4)
            .map(|p| [p[0], p[1], p[2], p[3]])
            .collect(),
    })
}
