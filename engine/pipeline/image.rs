//! The image `slfvk render` makes of a scene: path-traced (the ground truth), ray-cast on the
//! CPU from a light field (`.slf` compressed or `.slfraw` raw; shapes it lacks path-traced), or
//! drawn by the GPU raster renderer offscreen from a `.slf`.
//!
//! The result says how it was made as data ([`Made`]); the command line words it. The CPU
//! renders stop before their next pixel once the cancel flag is set (an error then); a GPU
//! render is one short offscreen frame and finishes. A lost GPU device is reported as such.
#![forbid(unsafe_code)]

use crate::gpu::{explain_device_lost, Device};
use crate::render::image_file::Image;
use crate::render::offline::{FieldFormat, LightField, OfflineParams, OfflineRenderer};
use crate::render::raster::{msaa_samples, render_offscreen_msaa, GpuScene, View};
use crate::render::reference::{render_reference_until, ReferenceParams};
use crate::scene::Scene;
use crate::slf::compressed::SlfReader;
use crate::trace::integrator::PathParams;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// Paths per pixel of a reference render unless the request says otherwise.
pub const REFERENCE_SPP: u32 = 64;
/// Primary rays per pixel from a light field unless the request says otherwise: they only
/// antialias, the light field already holds the converged radiance.
pub const FIELD_SPP: u32 = 8;

/// What to render.
#[derive(Clone, Copy, Debug)]
pub struct ImageRequest<'a> {
    /// The light field and its format; `None`: path-trace every pixel.
    pub field: Option<(&'a Path, FieldFormat)>,
    /// Use a light field baked from another scene, matching shapes by name.
    pub force: bool,
    /// Draw a `.slf` with the GPU raster renderer.
    pub gpu: bool,
    /// The GPU renderer's samples per pixel (MSAA, resolved before tone mapping; clamped to
    /// the device's with a message on stderr); 1 samples each pixel centre once.
    pub msaa: u32,
    pub width: u32,
    pub height: u32,
    /// Samples per pixel; `None`: [`REFERENCE_SPP`] paths, or [`FIELD_SPP`] primary rays.
    pub spp: Option<u32>,
    /// glTF camera index; `None`: the first camera, else one framing the scene.
    pub camera: Option<usize>,
    /// PCA terms used from a `.slf` (each shape at most its own k); `None`: all.
    pub terms: Option<u32>,
    /// Exposure in stops (the GPU renderer tone-maps with it).
    pub exposure: f32,
    pub seed: u64,
}

/// How an image was made.
#[derive(Clone, Debug, PartialEq)]
pub enum Made {
    /// Path-traced.
    PathTraced,
    /// Ray-cast on the CPU from the light field at `path`.
    CpuField {
        path: PathBuf,
        /// Scene shapes the field covers.
        covered: usize,
        /// Terms used, for a compressed field.
        terms: Option<usize>,
        /// Share of the samples the light field answered (the rest path-traced), 0..=1.
        field_fraction: f64,
    },
    /// Drawn by the raster renderer on `device` from the `.slf` at `path`.
    GpuField {
        path: PathBuf,
        device: String,
        covered: usize,
        terms: u32,
        /// Samples per pixel (MSAA).
        samples: u32,
    },
}

/// A rendered image and how.
pub struct RenderedImage {
    /// Linear RGB.
    pub image: Image,
    /// Samples per pixel used.
    pub spp: u32,
    pub made: Made,
}

/// Renders `scene` as `request` asks; an error once `cancel` stops a CPU render.
pub fn render_image(
    scene: &Scene,
    request: &ImageRequest,
    cancel: &AtomicBool,
) -> Result<RenderedImage> {
    let max_bounces = PathParams::default().max_bounces;
    let Some((path, format)) = request.field else {
        let spp = request.spp.unwrap_or(REFERENCE_SPP);
        let params = ReferenceParams {
            width: request.width,
            height: request.height,
            spp,
            camera: request.camera,
            seed: request.seed,
            max_bounces,
        };
        let image = render_reference_until(scene, &params, cancel)?;
        return Ok(RenderedImage {
            image,
            spp,
            made: Made::PathTraced,
        });
    };
    let field = LightField::open(path, format, scene, request.force)?;
    if request.gpu {
        render_gpu(scene, &field, request)
            .context("rendering on the GPU")
            .map_err(explain_device_lost)
    } else {
        render_cpu(scene, &field, request, max_bounces, cancel)
    }
}

/// The CPU ray caster's image of `field`, shapes it lacks path-traced.
fn render_cpu(
    scene: &Scene,
    field: &LightField,
    request: &ImageRequest,
    max_bounces: u32,
    cancel: &AtomicBool,
) -> Result<RenderedImage> {
    let spp = request.spp.unwrap_or(FIELD_SPP);
    let params = OfflineParams {
        width: request.width,
        height: request.height,
        spp,
        camera: request.camera,
        seed: request.seed,
        terms: request.terms.map(|t| t as usize),
        max_bounces,
        jitter: true,
    };
    let renderer = OfflineRenderer::new(scene, field, params.terms, max_bounces)?;
    let render = renderer.render_until(&params, cancel)?;
    let total = (render.field_samples + render.traced_samples).max(1);
    let terms = match field.format() {
        FieldFormat::Compressed => Some(renderer.terms()),
        FieldFormat::Raw => None,
    };
    Ok(RenderedImage {
        image: render.image,
        spp,
        made: Made::CpuField {
            path: field.path().to_path_buf(),
            covered: field.covered_shapes(),
            terms,
            field_fraction: render.field_samples as f64 / total as f64,
        },
    })
}

/// The raster renderer's offscreen image of the `.slf` `field` (already checked against the
/// scene), at most the terms it stores.
fn render_gpu(scene: &Scene, field: &LightField, request: &ImageRequest) -> Result<RenderedImage> {
    let terms = match request.terms {
        Some(t) if t as usize > field.max_terms() => bail!(
            "terms {t} exceeds k = {}, the most terms a shape of {} stores",
            field.max_terms(),
            field.path().display()
        ),
        Some(t) => t,
        None => field.max_terms() as u32,
    };
    let device = Device::open_default()?;
    let slf = SlfReader::open(field.path())?;
    let gpu_scene = GpuScene::upload(&device, scene, &slf)?;
    let camera = scene.camera_or_default(request.camera)?;
    let (width, height) = (request.width, request.height);
    let view = View::from_camera(
        &camera,
        width as f32 / height as f32,
        terms,
        request.exposure,
    );
    let (samples, note) = msaa_samples(&device, request.msaa);
    if let Some(note) = note {
        eprintln!("{note}");
    }
    let image = render_offscreen_msaa(&device, &gpu_scene, [width, height], &view, samples)?.hdr;
    Ok(RenderedImage {
        image,
        spp: 1,
        made: Made::GpuField {
            path: field.path().to_path_buf(),
            device: device.adapter().name.clone(),
            covered: field.covered_shapes(),
            terms,
            samples,
        },
    })
}
