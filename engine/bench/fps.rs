//! `slfvk bench fps`: frames per second of the raster renderer, offscreen, on a fixed camera
//! orbit (a ±10° yaw sway of the scene camera about the scene's centre), for a list of term
//! counts. Per term count: `warmup` frames, then `frames` measured ones, each recorded,
//! submitted and waited for on its own (so a frame's wall time includes recording and the
//! queue round trip, what an interactive loop without frames in flight sees), plus the GPU
//! timestamps of the geometry and the tone-mapping pass.
//!
//! `--window` also runs the viewer's window loop (the swapchain path of `slfvk run`) without
//! vsync for the same number of frames and reports the frame rate it saw ([`FpsReport::window`];
//! the command line runs it, since the viewer sits above the benchmarks); with no display it
//! says so loudly and keeps the offscreen figures. `--json FILE` writes the figures
//! ([`FpsReport::to_json`]) atomically, with the device and its driver.
//!
//! On lavapipe the "GPU" is the CPU: say so when reporting.
#![forbid(unsafe_code)]

use crate::gpu::{Device, Format, Image, ImageDesc, ImageUsage, Recorder};
use crate::render::raster::{GpuScene, Renderer, View};
use crate::scene::{Camera, Scene};
use crate::slf::compressed::SlfReader;
use anyhow::{bail, Context, Result};
use glam::{Mat4, Vec3};
use std::fmt;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// What the benchmark renders.
#[derive(Clone, Debug)]
pub struct FpsParams {
    pub width: u32,
    pub height: u32,
    pub frames: u32,
    pub warmup: u32,
    pub terms: Vec<u32>,
}

impl FpsParams {
    /// Refuses what no measurement can use: no frames, no term counts, a zero-sized frame
    /// (the device's image limits are checked when the targets are created).
    pub fn check(&self) -> Result<()> {
        if self.frames == 0 || self.terms.is_empty() {
            bail!("bench fps needs at least one frame and one term count");
        }
        if self.width == 0 || self.height == 0 {
            bail!(
                "bench fps frame --width {} × --height {}: both sides must be at least 1",
                self.width,
                self.height
            );
        }
        Ok(())
    }
}

/// Figures of one term count.
#[derive(Clone, Debug)]
pub struct FpsRow {
    pub terms: u32,
    /// Wall time per frame in ms: mean, median, 1st and 99th percentile.
    pub mean_ms: f64,
    pub median_ms: f64,
    pub p1_ms: f64,
    pub p99_ms: f64,
    /// GPU time per pass in ms (means), when the device has timestamps.
    pub geometry_ms: Option<f64>,
    pub tonemap_ms: Option<f64>,
}

/// The report `slfvk bench fps` prints.
#[derive(Clone, Debug)]
pub struct FpsReport {
    pub device: String,
    /// Driver name and version text.
    pub driver: String,
    /// The window run's report, or why it was skipped (`None`: not asked for).
    pub window: Option<String>,
    pub width: u32,
    pub height: u32,
    pub frames: u32,
    pub rows: Vec<FpsRow>,
}

impl fmt::Display for FpsReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "raster FPS on {} (driver {}) at {}×{}, {} frames per row (wall time per frame, \
             waited, offscreen)",
            self.device, self.driver, self.width, self.height, self.frames
        )?;
        writeln!(
            f,
            "terms  mean ms  median ms  p1 ms  p99 ms     FPS  geometry ms  tonemap ms"
        )?;
        let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
        for r in &self.rows {
            writeln!(
                f,
                "{:>5}  {:>7.2}  {:>9.2}  {:>5.2}  {:>6.2}  {:>6.1}  {:>11}  {:>10}",
                r.terms,
                r.mean_ms,
                r.median_ms,
                r.p1_ms,
                r.p99_ms,
                1e3 / r.mean_ms,
                ms(r.geometry_ms),
                ms(r.tonemap_ms)
            )?;
        }
        if let Some(window) = &self.window {
            writeln!(f, "window: {}", window.trim_end())?;
        }
        Ok(())
    }
}

impl FpsReport {
    /// The figures as JSON.
    pub fn to_json(&self) -> serde_json::Value {
        let rows: Vec<serde_json::Value> = self
            .rows
            .iter()
            .map(|r| {
                serde_json::json!({
                    "terms": r.terms,
                    "mean_ms": r.mean_ms,
                    "median_ms": r.median_ms,
                    "p1_ms": r.p1_ms,
                    "p99_ms": r.p99_ms,
                    "fps": 1e3 / r.mean_ms,
                    "geometry_ms": r.geometry_ms,
                    "tonemap_ms": r.tonemap_ms,
                })
            })
            .collect();
        serde_json::json!({
            "device": self.device,
            "driver": self.driver,
            "width": self.width,
            "height": self.height,
            "frames": self.frames,
            "rows": rows,
            "window": self.window,
        })
    }
}

/// The figures of the `.slf` at `slf` for `scene`, seen from glTF camera `camera` (`None`:
/// the first, else one framing the scene), on the default Vulkan device.
pub fn fps_of_slf(
    scene: &Scene,
    slf: &Path,
    camera: Option<usize>,
    params: &FpsParams,
) -> Result<FpsReport> {
    let camera = scene.camera_or_default(camera)?;
    let slf = SlfReader::open(slf)?;
    let device = Device::open_default().context("bench fps needs a Vulkan device")?;
    let gpu_scene = GpuScene::upload(&device, scene, &slf)?;
    fps_benchmark(&device, scene, &gpu_scene, &camera, params)
}

/// Renders `params.frames` frames per term count and measures them.
pub fn fps_benchmark(
    device: &Arc<Device>,
    scene: &Scene,
    gpu_scene: &GpuScene,
    camera: &Camera,
    params: &FpsParams,
) -> Result<FpsReport> {
    params.check()?;
    let (width, height) = (params.width, params.height);
    let mut renderer = Renderer::new(device, Format::Rgba8Unorm)?;
    renderer.prepare([width, height])?;
    let output = Image::new(
        device,
        ImageDesc::new_2d(Format::Rgba8Unorm, [width, height]).usage(ImageUsage::COLOR_ATTACHMENT),
        "bench fps output",
    )?;
    let orbit = Orbit {
        camera,
        centre: scene_centre(scene),
        aspect: width as f32 / height as f32,
    };
    let rows = params
        .terms
        .iter()
        .map(|&terms| {
            let frames = FrameLoop {
                device,
                renderer: &mut renderer,
                gpu_scene,
                output: &output,
            };
            frames.measure(&orbit, terms, params)
        })
        .collect::<Result<Vec<FpsRow>>>()?;
    let adapter = device.adapter();
    Ok(FpsReport {
        device: format!("{} ({:?})", adapter.name, adapter.device_type),
        driver: format!("{} {}", adapter.driver_name, adapter.driver_info)
            .trim()
            .to_string(),
        window: None,
        width,
        height,
        frames: params.frames,
        rows,
    })
}

/// The camera path: `camera` swaying about the scene's `centre`, frames of aspect `aspect`.
struct Orbit<'a> {
    camera: &'a Camera,
    centre: Vec3,
    aspect: f32,
}

/// What draws the measured frames.
struct FrameLoop<'a> {
    device: &'a Arc<Device>,
    renderer: &'a mut Renderer,
    gpu_scene: &'a GpuScene,
    output: &'a Image,
}

impl FrameLoop<'_> {
    /// `warmup` then `frames` frames at `terms` along `path`, each submitted and waited for;
    /// the measured ones' wall times and pass times summarised.
    fn measure(self, path: &Orbit, terms: u32, params: &FpsParams) -> Result<FpsRow> {
        let mut frame_ms = Vec::new();
        let (mut geometry, mut tonemap) = (Vec::new(), Vec::new());
        for i in 0..params.warmup + params.frames {
            let phase = i as f32 / params.frames as f32 * std::f32::consts::TAU;
            let camera = orbit(path.camera, path.centre, phase);
            let view = View::from_camera(&camera, path.aspect, terms, 0.0);
            let start = Instant::now();
            let mut rec = Recorder::new(self.device, "bench fps frame")?;
            self.renderer
                .record(&mut rec, self.gpu_scene, self.output, &view)?;
            let id = self.device.submit(rec)?;
            self.device.wait(id)?;
            let elapsed = start.elapsed().as_secs_f64() * 1e3;
            if i >= params.warmup {
                frame_ms.push(elapsed);
                if let Some(times) = self.renderer.pass_times()? {
                    geometry.push(times.geometry_ms);
                    tonemap.push(times.tonemap_ms);
                }
            }
        }
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        frame_ms.sort_by(f64::total_cmp);
        Ok(FpsRow {
            terms,
            mean_ms: mean(&frame_ms).unwrap_or(0.0),
            median_ms: percentile(&frame_ms, 50.0),
            p1_ms: percentile(&frame_ms, 1.0),
            p99_ms: percentile(&frame_ms, 99.0),
            geometry_ms: mean(&geometry),
            tonemap_ms: mean(&tonemap),
        })
    }
}

/// The `p`-th percentile of sorted values (nearest rank).
fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = (p / 100.0 * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// The centre of the scene's bounding box.
fn scene_centre(scene: &Scene) -> Vec3 {
    match scene.bounds() {
        Some((lo, hi)) => (lo + hi) * 0.5,
        None => Vec3::ZERO,
    }
}

/// `camera` yawed by ±10° (sin of `phase`) about the vertical axis through `centre`.
fn orbit(camera: &Camera, centre: Vec3, phase: f32) -> Camera {
    let yaw = 10f32.to_radians() * phase.sin();
    let about = Mat4::from_translation(centre)
        * Mat4::from_rotation_y(yaw)
        * Mat4::from_translation(-centre);
    Camera {
        world_from_camera: about * camera.world_from_camera,
        ..camera.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_take_the_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 1.0), 1.0);
        assert_eq!(percentile(&v, 50.0), 50.0);
        assert_eq!(percentile(&v, 99.0), 99.0);
        assert_eq!(percentile(&[3.0], 99.0), 3.0);
    }
}
