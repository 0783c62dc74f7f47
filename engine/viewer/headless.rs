//! Headless mode: the camera path rendered offscreen, one PNG per frame, and the frame rate.

use super::paint::Painter;
use super::{start_view, validation_line, write_png, ViewerDesc, ViewerInput};
use crate::gpu::{Device, Format, Image, ImageDesc, ImageUsage, Recorder};
use anyhow::{bail, Context, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Frames rendered when `--frames` is not given.
pub(super) const DEFAULT_FRAMES: usize = 60;
/// Output directory when `--out` is not given.
const DEFAULT_OUT: &str = "slfvk-frames";

/// Renders `desc.frames` frames of the camera path into `desc.out`, saying why it is
/// headless (`reason`) first.
pub(super) fn run(input: &ViewerInput<'_>, desc: &ViewerDesc, reason: &str) -> Result<String> {
    eprintln!("{reason}: running headless");
    let (width, height) = (desc.width, desc.height);
    if width == 0 || height == 0 {
        bail!("frame size {width}×{height}: both sides must be positive");
    }
    let frames = desc.frames.unwrap_or(DEFAULT_FRAMES);
    let out = desc
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_OUT));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;

    let device = Device::open_default().context("headless rendering needs a Vulkan device")?;
    let diagnostics = device.diagnostics();
    let validation = device.instance_validation_enabled();
    let started = Instant::now();
    let run = FramePath {
        input,
        device: &device,
        size: [width, height],
        frames,
        msaa: desc.msaa,
        out: &out,
    }
    .render()?;
    let total = started.elapsed();
    drop(device);
    let rate = |d: Duration| run.written as f64 / d.as_secs_f64().max(1e-9);
    let mut report = String::new();
    writeln!(
        report,
        "headless: {} frames of {width}×{height} at {}× MSAA → {}",
        run.written,
        run.samples,
        out.display()
    )?;
    writeln!(
        report,
        "{:.1} FPS rendering + readback, {:.1} FPS with PNG writing",
        rate(run.render_time),
        rate(total)
    )?;
    report.push_str(&validation_line(validation, &diagnostics));
    Ok(report)
}

/// The camera path to render: `frames` frames of `size` into PNGs in `out`.
struct FramePath<'a> {
    input: &'a ViewerInput<'a>,
    device: &'a Arc<Device>,
    size: [u32; 2],
    frames: usize,
    /// Samples per pixel asked for (clamped to the device's).
    msaa: u32,
    out: &'a Path,
}

/// What rendering the path did.
struct Rendered {
    /// Frames written.
    written: usize,
    /// Samples per pixel drawn with.
    samples: u32,
    /// Time spent rendering and reading back (PNG writing excluded).
    render_time: Duration,
}

impl FramePath<'_> {
    /// Renders the frames in order, each read back and written as `frame-NNNN.png`; stops
    /// early when the input's stop flag is set.
    fn render(&self) -> Result<Rendered> {
        let device = self.device;
        let [width, height] = self.size;
        let start = start_view(self.input)?;
        let mut done = Rendered {
            written: 0,
            samples: 1,
            render_time: Duration::ZERO,
        };
        // The same format as an sRGB swapchain, so headless frames equal screenshots.
        let mut painter = Painter::new(device, self.input, Format::Rgba8Srgb, self.msaa)?;
        done.samples = painter.samples();
        painter.prepare(self.size)?;
        let target = Image::new(
            device,
            ImageDesc::new_2d(painter.format(), self.size).usage(ImageUsage::COLOR_ATTACHMENT),
            "headless frame",
        )?;
        for index in 0..self.frames {
            if self.input.stop.load(Ordering::SeqCst) {
                eprintln!("stopped after {index} frames");
                break;
            }
            let mut view = start.clone();
            view.camera = start.camera.path_frame(index, self.frames);
            let frame_started = Instant::now();
            let mut recorder = Recorder::new(device, "headless frame")?;
            painter.record(&mut recorder, &target, &view)?;
            let readback = recorder.readback_image(&target)?;
            device.submit(recorder)?;
            let rgba = readback.bytes()?;
            done.render_time += frame_started.elapsed();
            let path = self.out.join(format!("frame-{index:04}.png"));
            write_png(&path, width, height, &rgba)?;
            done.written += 1;
        }
        Ok(done)
    }
}
