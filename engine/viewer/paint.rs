//! What one frame draws into its target, the same for the window, a screenshot and a
//! headless frame: the raster renderer (`render::raster`) over the scene's [`GpuScene`].

use super::{ViewState, ViewerInput};
use crate::gpu::{Device, Format, Image, Recorder};
use crate::render::raster::{msaa_samples, GpuScene, Renderer, View};
use crate::slf::compressed::SlfReader;
use crate::slf::raw::RawReader;
use anyhow::{Context, Result};
use std::sync::Arc;

/// The renderer and the scene it draws, for targets of one format.
pub(super) struct Painter {
    renderer: Renderer,
    scene: GpuScene,
}

impl Painter {
    /// Uploads `input`'s scene and light field (and its raw bake, for the error view, when
    /// there is one) and makes a renderer for targets of `format` at `msaa` samples per pixel
    /// (clamped to the device's, saying so on stderr).
    pub(super) fn new(
        device: &Arc<Device>,
        input: &ViewerInput<'_>,
        format: Format,
        msaa: u32,
    ) -> Result<Self> {
        let (samples, note) = msaa_samples(device, msaa);
        if let Some(note) = note {
            eprintln!("{note}");
        }
        let slf = SlfReader::open(input.slf)?;
        let mut scene = GpuScene::upload(device, input.scene, &slf)
            .with_context(|| format!("uploading {}", input.slf.display()))?;
        if let Some(raw) = input.raw {
            let raw = RawReader::open(raw)?;
            scene
                .attach_raw(&raw)
                .with_context(|| format!("uploading {}", raw.path().display()))?;
        }
        Ok(Self {
            renderer: Renderer::with_msaa(device, format, samples)?,
            scene,
        })
    }

    /// Samples per pixel the renderer draws with.
    pub(super) fn samples(&self) -> u32 {
        self.renderer.samples()
    }

    /// The targets' format.
    pub(super) fn format(&self) -> Format {
        self.renderer.output_format()
    }

    /// Sizes the renderer's intermediate targets for `extent` (a no-op when unchanged).
    pub(super) fn prepare(&mut self, extent: [u32; 2]) -> Result<()> {
        self.renderer.prepare(extent)
    }

    /// Records the frame of `view` into `target` (of the prepared extent).
    pub(super) fn record<'a>(
        &'a self,
        recorder: &mut Recorder<'a>,
        target: &'a Image,
        view: &ViewState,
    ) -> Result<()> {
        let [width, height, _] = target.desc().extent;
        let frame_view = View::from_camera(
            &view.camera.camera(),
            width as f32 / height.max(1) as f32,
            view.terms,
            view.exposure,
        )
        .with_mode(view.mode);
        self.renderer
            .record(recorder, &self.scene, target, &frame_view)
    }
}
