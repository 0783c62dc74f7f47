//! `slfvk bench fps`: frames per second of the raster renderer, offscreen, on a fixed camera
//! orbit (a ±10° yaw sway of the scene camera about the scene's centre), for a list of term
//! counts, at the MSAA sample count asked for. Per term count, two runs of `warmup` frames and
//! then `frames` measured ones:
//!
//! - **latency**: each frame recorded, submitted and waited for on its own (its wall time
//!   includes recording and the queue round trip, what a loop without frames in flight sees),
//!   with the GPU timestamps of the geometry and the tone-mapping pass;
//! - **throughput**: up to `in_flight` frames (2–3, the viewer's swapchain scheme) submitted
//!   before the oldest is waited for, so recording overlaps the GPU's work; frames per second
//!   is the measured frames over the time from the first submission to the last completion.
//!
//! And the bandwidth bound: the bytes one fragment of the reconstruction fetches, counted by
//! [`GpuScene::bytes_per_fragment`] from the formats of the maps it binds, times the pixels,
//! against the device's memory bandwidth measured by a buffer copy on the device
//! ([`copy_bandwidth`]): the bound FPS = bandwidth / bytes per frame, and the fraction of it
//! the geometry pass's GPU time reaches. The count assumes one SLF fragment per pixel (no
//! overdraw, no empty background) and every fetch from memory (no texture cache), the model of
//! the issue that asked for it; a cache serving neighbouring pixels' shared texels lets a
//! real GPU pass it (a fraction above 1).
//!
//! `--window` also runs the viewer's window loop (the swapchain path of `slfvk run`) without
//! vsync for the same number of frames and reports the frame rate it saw ([`FpsReport::window`];
//! the command line runs it, since the viewer sits above the benchmarks); with no display it
//! says so loudly and keeps the offscreen figures. `--json FILE` writes the figures
//! ([`FpsReport::to_json`]) atomically, with the device and its driver.
//!
//! On lavapipe the "GPU" is the CPU: say so when reporting.
#![forbid(unsafe_code)]

use crate::gpu::{
    Buffer, BufferDesc, Device, Format, Image, ImageDesc, ImageUsage, Recorder, SubmissionId,
    TimestampQueries,
};
use crate::math::DirectionMap;
use crate::render::raster::{msaa_samples, GpuScene, Renderer, View};
use crate::scene::{Camera, Scene};
use crate::slf::compressed::{
    write_slf, CompressedShapeInfo, Precision, ShapeFigures, SlfReader, SlfShape,
};
use crate::slf::settings::{Compression, Grid, Sampling, ShapeSettings};
use crate::slf::Compressed;
use anyhow::{bail, Context, Result};
use glam::{Mat4, Vec3};
use std::collections::VecDeque;
use std::fmt;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// Frames in flight of the throughput run when not given: the viewer's scheme.
pub const DEFAULT_IN_FLIGHT: u32 = 2;
/// MiB the bandwidth benchmark copies when not given (large enough to leave every cache).
pub const DEFAULT_COPY_MIB: u32 = 256;

/// What the benchmark renders.
#[derive(Clone, Debug)]
pub struct FpsParams {
    pub width: u32,
    pub height: u32,
    pub frames: u32,
    pub warmup: u32,
    pub terms: Vec<u32>,
    /// Samples per pixel asked for (clamped to the device's, with a note in the report).
    pub msaa: u32,
    /// Frames in flight of the throughput run, 1..=3 (0: no throughput run).
    pub in_flight: u32,
    /// MiB copied by the bandwidth benchmark (0: no bandwidth figures).
    pub copy_mib: u32,
}

impl FpsParams {
    /// The latency run alone, at one sample per pixel, without the bandwidth figures: what
    /// the other benchmarks time a frame with.
    pub fn latency(width: u32, height: u32, frames: u32, warmup: u32, terms: Vec<u32>) -> Self {
        Self {
            width,
            height,
            frames,
            warmup,
            terms,
            msaa: 1,
            in_flight: 0,
            copy_mib: 0,
        }
    }

    /// Refuses what no measurement can use: no frames, no term counts, a zero-sized frame
    /// (the device's image limits are checked when the targets are created).
    pub fn check(&self) -> Result<()> {
        if self.frames == 0 || self.terms.is_empty() {
            bail!("bench fps needs at least one frame and one term count");
        }
        if self.in_flight > 3 {
            bail!(
                "bench fps --in-flight {}: 1, 2 or 3 frames in flight (0: none)",
                self.in_flight
            );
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
    /// Throughput with frames in flight: wall time per frame in ms (its inverse is the FPS);
    /// `None` without a throughput run.
    pub pipelined_ms: Option<f64>,
    /// Bytes one reconstruction fragment fetches ([`GpuScene::bytes_per_fragment`]).
    pub bytes_per_pixel: u64,
}

impl FpsRow {
    /// Frames per second with frames in flight.
    pub fn throughput_fps(&self) -> Option<f64> {
        self.pipelined_ms.map(|ms| 1e3 / ms.max(1e-9))
    }

    /// The bandwidth bound in FPS at `pixels` per frame and `bandwidth_gbs` GB/s: each pixel
    /// fetching `bytes_per_pixel` from memory.
    pub fn bound_fps(&self, pixels: u64, bandwidth_gbs: f64) -> Option<f64> {
        let bytes = (self.bytes_per_pixel * pixels) as f64;
        (bytes > 0.0).then(|| bandwidth_gbs * 1e9 / bytes)
    }

    /// The fraction of the bandwidth bound the geometry pass reaches: its fetched bytes over
    /// its GPU time, over the bandwidth.
    pub fn bandwidth_fraction(&self, pixels: u64, bandwidth_gbs: f64) -> Option<f64> {
        let geometry_s = self.geometry_ms? * 1e-3;
        let bytes = (self.bytes_per_pixel * pixels) as f64;
        (geometry_s > 0.0 && bytes > 0.0 && bandwidth_gbs > 0.0)
            .then(|| bytes / geometry_s / (bandwidth_gbs * 1e9))
    }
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
    /// Samples per pixel drawn with, and the note when fewer than asked.
    pub msaa: u32,
    pub msaa_note: Option<String>,
    /// Frames in flight of the throughput run.
    pub in_flight: u32,
    /// The device's copy bandwidth in GB/s (read + write), when measured.
    pub bandwidth_gbs: Option<f64>,
    pub rows: Vec<FpsRow>,
}

impl FpsReport {
    fn pixels(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }
}

impl fmt::Display for FpsReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "raster FPS on {} (driver {}) at {}×{}, {}× MSAA, {} frames per row, offscreen \
             (latency: each frame waited for; throughput: {} frames in flight)",
            self.device,
            self.driver,
            self.width,
            self.height,
            self.msaa,
            self.frames,
            self.in_flight
        )?;
        if let Some(note) = &self.msaa_note {
            writeln!(f, "{note}")?;
        }
        match self.bandwidth_gbs {
            Some(gbs) => writeln!(
                f,
                "device memory bandwidth (buffer copy, read + write): {gbs:.1} GB/s"
            )?,
            None => writeln!(f, "device memory bandwidth: not measured")?,
        }
        writeln!(
            f,
            "terms  mean ms  median ms  p1 ms  p99 ms  latency FPS  throughput FPS  geometry ms  \
             tonemap ms  B/pixel  bound FPS  of bound"
        )?;
        let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
        let (pixels, gbs) = (self.pixels(), self.bandwidth_gbs.unwrap_or(0.0));
        for r in &self.rows {
            let bound = r.bound_fps(pixels, gbs).filter(|_| gbs > 0.0);
            let fraction = r.bandwidth_fraction(pixels, gbs);
            writeln!(
                f,
                "{:>5}  {:>7.2}  {:>9.2}  {:>5.2}  {:>6.2}  {:>11.1}  {:>14}  {:>11}  {:>10}  \
                 {:>7}  {:>9}  {:>8}",
                r.terms,
                r.mean_ms,
                r.median_ms,
                r.p1_ms,
                r.p99_ms,
                1e3 / r.mean_ms,
                r.throughput_fps().map_or("-".into(), |v| format!("{v:.1}")),
                ms(r.geometry_ms),
                ms(r.tonemap_ms),
                r.bytes_per_pixel,
                bound.map_or("-".into(), |b| format!("{b:.0}")),
                fraction.map_or("-".into(), |x| format!("{:.0}%", x * 100.0)),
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
        let (pixels, gbs) = (self.pixels(), self.bandwidth_gbs.unwrap_or(0.0));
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
                    "latency_ms": r.mean_ms,
                    "latency_fps": 1e3 / r.mean_ms,
                    "throughput_ms": r.pipelined_ms,
                    "throughput_fps": r.throughput_fps(),
                    "geometry_ms": r.geometry_ms,
                    "tonemap_ms": r.tonemap_ms,
                    "bytes_per_pixel": r.bytes_per_pixel,
                    "bandwidth_bound_fps": r.bound_fps(pixels, gbs).filter(|_| gbs > 0.0),
                    "bandwidth_fraction": r.bandwidth_fraction(pixels, gbs),
                })
            })
            .collect();
        serde_json::json!({
            "device": self.device,
            "driver": self.driver,
            "width": self.width,
            "height": self.height,
            "frames": self.frames,
            "msaa": self.msaa,
            "msaa_note": self.msaa_note,
            "in_flight": self.in_flight,
            "bandwidth_gbs": self.bandwidth_gbs,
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
    let (msaa, msaa_note) = msaa_samples(device, params.msaa);
    let mut renderer = Renderer::with_msaa(device, Format::Rgba8Unorm, msaa)?;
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
    let bandwidth_gbs = match params.copy_mib {
        0 => None,
        mib => Some(copy_bandwidth(device, u64::from(mib) << 20)?),
    };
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
        msaa,
        msaa_note,
        in_flight: params.in_flight,
        bandwidth_gbs,
        rows,
    })
}

/// The device's memory bandwidth in GB/s (10⁹ bytes per second, read + write): the fastest of
/// five GPU-timed copies of `bytes` between two device-local buffers (a device without
/// timestamps times them by the wall clock around submission and wait).
pub fn copy_bandwidth(device: &Arc<Device>, bytes: u64) -> Result<f64> {
    let src = Buffer::new(device, BufferDesc::storage(bytes), "bandwidth source")?;
    let dst = Buffer::new(device, BufferDesc::storage(bytes), "bandwidth destination")?;
    let queries = TimestampQueries::new(device, 2, "bandwidth copy").ok();
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let mut rec = Recorder::new(device, "bandwidth copy")?;
        if let Some(q) = &queries {
            rec.reset_timestamps(q)?;
            rec.timestamp(q, 0)?;
        }
        rec.copy_buffer(&src, &dst)?;
        if let Some(q) = &queries {
            rec.timestamp(q, 1)?;
        }
        let start = Instant::now();
        let id = device.submit(rec)?;
        device.wait(id)?;
        let seconds = match &queries {
            Some(q) => {
                let ns = q.read_ns()?;
                (ns[1] - ns[0]) * 1e-9
            }
            None => start.elapsed().as_secs_f64(),
        };
        best = best.min(seconds);
    }
    if best <= 0.0 || !best.is_finite() {
        bail!("the bandwidth copy of {bytes} bytes took no measurable time");
    }
    Ok(2.0 * bytes as f64 / best / 1e9)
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
        let pipelined_ms = match params.in_flight {
            0 => None,
            _ => Some(self.throughput(path, terms, params)?),
        };
        Ok(FpsRow {
            terms,
            mean_ms: mean(&frame_ms).unwrap_or(0.0),
            median_ms: percentile(&frame_ms, 50.0),
            p1_ms: percentile(&frame_ms, 1.0),
            p99_ms: percentile(&frame_ms, 99.0),
            geometry_ms: mean(&geometry),
            tonemap_ms: mean(&tonemap),
            pipelined_ms,
            bytes_per_pixel: self.gpu_scene.bytes_per_fragment(terms),
        })
    }

    /// The same camera path with up to `params.in_flight` frames submitted before the oldest
    /// is waited for: wall ms per measured frame, from the first measured submission (the
    /// warm-up frames drained) to the last completion. The frames share the renderer's
    /// targets; the barriers each frame records order them on the one queue.
    fn throughput(&self, path: &Orbit, terms: u32, params: &FpsParams) -> Result<f64> {
        let in_flight = params.in_flight as usize;
        let mut pending: VecDeque<SubmissionId> = VecDeque::new();
        let mut start = Instant::now();
        for i in 0..params.warmup + params.frames {
            if i == params.warmup {
                while let Some(id) = pending.pop_front() {
                    self.device.wait(id)?;
                }
                start = Instant::now();
            }
            if pending.len() >= in_flight {
                if let Some(id) = pending.pop_front() {
                    self.device.wait(id)?;
                }
            }
            let phase = i as f32 / params.frames as f32 * std::f32::consts::TAU;
            let camera = orbit(path.camera, path.centre, phase);
            let view = View::from_camera(&camera, path.aspect, terms, 0.0);
            let mut rec = Recorder::new(self.device, "bench fps pipelined frame")?;
            self.renderer
                .record(&mut rec, self.gpu_scene, self.output, &view)?;
            pending.push_back(self.device.submit(rec)?);
        }
        while let Some(id) = pending.pop_front() {
            self.device.wait(id)?;
        }
        Ok(start.elapsed().as_secs_f64() * 1e3 / f64::from(params.frames))
    }
}

/// The sizes of synthetic maps ([`write_synthetic_slf`]): every shape gets the same grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SyntheticMaps {
    /// Spatial samples X×Y.
    pub spatial: [u32; 2],
    /// Direction samples Z×W (lat-long).
    pub directions: [u32; 2],
    /// PCA terms k.
    pub terms: u32,
    /// Clusters η.
    pub clusters: u32,
}

impl SyntheticMaps {
    /// The seed's Table 3.1 for every shape (the `paper` preset's glossy settings): X×Y 256²,
    /// Z×W 64×32 lat-long, k 8, η 256 — what its 120 FPS headline rendered.
    pub const PAPER: SyntheticMaps = SyntheticMaps {
        spatial: [256, 256],
        directions: [64, 32],
        terms: 8,
        clusters: 256,
    };
    /// A small grid for lavapipe (the script's smoke test): X×Y 32², Z×W 16×8, k 8, η 16.
    pub const SMALL: SyntheticMaps = SyntheticMaps {
        spatial: [32, 32],
        directions: [16, 8],
        terms: 8,
        clusters: 16,
    };
}

/// Writes a `.slf` at `path` for every shape of `scene` with maps of `maps`' sizes at
/// `precision`, filled with deterministic pseudo-random values (a mean near 0.5, terms of
/// ±0.1, cluster ids spread over η): a stand-in with the bytes and the fetch pattern of a
/// real bake, for timing the renderer at sizes no quick bake reaches. Not a light field of
/// the scene: its images are noise.
pub fn write_synthetic_slf(
    scene: &Scene,
    path: &Path,
    maps: SyntheticMaps,
    precision: Precision,
) -> Result<()> {
    let rows = (maps.spatial[0] * maps.spatial[1]) as usize;
    let columns = (maps.directions[0] * maps.directions[1]) as usize;
    let (k, clusters) = (maps.terms as usize, maps.clusters as usize);
    if rows == 0 || columns == 0 || k == 0 || clusters == 0 || clusters > rows {
        bail!("synthetic maps {maps:?}: every size at least 1 and η ≤ X·Y");
    }
    let shapes: Vec<SlfShape> = scene
        .shapes
        .iter()
        .enumerate()
        .map(|(index, shape)| {
            let mut noise = Noise(0x5eed_0000 + index as u64);
            let mut fill = |n: usize, centre: f32, spread: f32| -> Vec<f32> {
                (0..n).map(|_| centre + spread * noise.signed()).collect()
            };
            let data = Compressed {
                rows,
                columns,
                terms: k,
                clusters,
                mean: fill(rows * 3, 0.5, 0.2),
                surface: fill(rows * k * 3, 0.0, 0.1),
                view: fill(clusters * columns * k * 3, 0.0, 0.1),
                cluster_of: (0..rows).map(|r| (r % clusters) as u32).collect(),
            };
            SlfShape {
                info: CompressedShapeInfo {
                    name: shape.name.clone(),
                    settings: ShapeSettings {
                        grid: Grid {
                            x: maps.spatial[0],
                            y: maps.spatial[1],
                            z: maps.directions[0],
                            w: maps.directions[1],
                            map: DirectionMap::LatLong,
                        },
                        sampling: Sampling { s: 1, spp: 1 },
                        compression: Compression {
                            k: maps.terms,
                            clusters: maps.clusters,
                        },
                    },
                },
                figures: synthetic_figures(&data, precision),
                data,
            }
        })
        .collect();
    write_slf(path, 0, 0, precision, &shapes)
        .with_context(|| format!("writing the synthetic maps {}", path.display()))
}

/// The figures of synthetic maps: their memory, nothing measured.
fn synthetic_figures(data: &Compressed, precision: Precision) -> ShapeFigures {
    let memory = data.memory_bytes(precision.bytes_per_value()) as u64;
    let raw = (data.rows * data.columns * 3 * 4) as u64;
    ShapeFigures {
        memory_bytes: memory,
        raw_bytes: raw,
        compression_ratio: raw as f64 / memory.max(1) as f64,
        eq24_error: 0.0,
        relative_rmse: 0.0,
        psnr_db: 0.0,
        f16_relative_rmse: None,
        backend: "synthetic".into(),
        stage_seconds: vec![],
    }
}

/// SplitMix64: the synthetic maps' deterministic values.
struct Noise(u64);

impl Noise {
    /// Uniform in [−1, 1).
    fn signed(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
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
