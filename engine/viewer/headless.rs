//! Headless mode: the camera path rendered offscreen, one PNG per frame, and the frame rate.

use super::paint::Painter;
use super::{start_view, validation_line, write_png, ViewerDesc, ViewerInput};
use crate::gpu::{Device, Format, Image, ImageDesc, ImageUsage, Recorder};
use anyhow::{bail, Context, Result};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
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
    let start = start_view(input)?;
    let mut render_time = Duration::ZERO;
    let mut written = 0usize;
    let started = Instant::now();
    {
        // The same format as an sRGB swapchain, so headless frames equal screenshots.
        let mut painter = Painter::new(&device, input, Format::Rgba8Srgb)?;
        painter.prepare([width, height])?;
        let target = Image::new(
            &device,
            ImageDesc::new_2d(painter.format(), [width, height])
                .usage(ImageUsage::COLOR_ATTACHMENT),
            "headless frame",
        )?;
        for index in 0..frames {
            if input.stop.load(Ordering::SeqCst) {
                eprintln!("stopped after {index} frames");
                break;
            }
            let mut view = start.clone();
            view.camera = start.camera.path_frame(index, frames);
            let frame_started = Instant::now();
            let mut recorder = Recorder::new(&device, "headless frame")?;
            painter.record(&mut recorder, &target, &view)?;
            let readback = recorder.readback_image(&target)?;
            device.submit(recorder)?;
            let rgba = readback.bytes()?;
            render_time += frame_started.elapsed();
            let path = out.join(format!("frame-{index:04}.png"));
            write_png(&path, width, height, &rgba)?;
            written += 1;
        }
    }
    let total = started.elapsed();
    drop(device);
    let rate = |d: Duration| written as f64 / d.as_secs_f64().max(1e-9);
    let mut report = String::new();
    writeln!(
        report,
        "headless: {written} frames of {width}×{height} → {}",
        out.display()
    )?;
    writeln!(
        report,
        "{:.1} FPS rendering + readback, {:.1} FPS with PNG writing",
        rate(render_time),
        rate(total)
    )?;
    report.push_str(&validation_line(validation, &diagnostics));
    Ok(report)
}
