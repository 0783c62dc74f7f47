//! What one frame draws into its target, the same for the window, a screenshot and a
//! headless frame.
//!
//! Until the raster renderer (`render::raster`, issue 5) is merged, a frame is the cleared
//! background: it exercises the whole path (acquire, record into a swapchain or offscreen
//! image, readback, present) with a known colour that the tests check.

use super::ViewState;
use crate::gpu::{ColorAttachment, Format, Image, Recorder, RenderingDesc};
use anyhow::Result;

/// The background, linear RGBA (an sRGB target stores it encoded).
pub(super) const BACKGROUND: [f32; 4] = [0.02, 0.03, 0.05, 1.0];

/// Records frames into targets of one format.
pub(super) struct Painter {
    format: Format,
}

impl Painter {
    /// A painter for targets of `format` (the swapchain's, or the offscreen frame's).
    pub(super) fn new(format: Format) -> Self {
        Self { format }
    }

    /// The targets' format.
    pub(super) fn format(&self) -> Format {
        self.format
    }

    /// Records the frame of `view` into `target` (the view is not drawn before the raster
    /// renderer is merged; see the module docs).
    pub(super) fn record<'a>(
        &'a self,
        recorder: &mut Recorder<'a>,
        target: &'a Image,
        _view: &ViewState,
    ) -> Result<()> {
        recorder.begin_rendering(&RenderingDesc {
            color: &[ColorAttachment {
                image: target,
                clear: Some(BACKGROUND),
            }],
            depth: None,
            reads: &[],
            vertex_buffers: &[],
        })?;
        recorder.end_rendering()
    }
}
