//! GPU jobs with known answers: a compute shader filling 3D images (RGBA32F, RGBA16F,
//! R32UI), linear filtering of a sampled 3D image, a bit-exact buffer round trip through a
//! shader, and a rasterised triangle with depth testing. Each compares every texel or word
//! with the value computed here and reports the mismatches and the GPU time.

use crate::gpu::{
    Binding, BindingKind, Buffer, BufferDesc, ColorAttachment, ComputePipeline,
    ComputePipelineDesc, DepthCompare, Device, Filter, Format, GraphicsPipeline,
    GraphicsPipelineDesc, Image, ImageDesc, ImageUsage, Recorder, RenderingDesc, Sampler,
    SamplerDesc, ShaderCode, TimestampQueries, VertexAttribute, VertexFormat, VertexLayout,
};
use crate::shader_constants::{SELFCHECK_LOCAL_SIZE_1D, SELFCHECK_LOCAL_SIZE_3D};
use crate::shaders::selfcheck as shaders;
use anyhow::{bail, Result};
use bytemuck::{Pod, Zeroable};
use std::fmt::Write as _;
use std::sync::Arc;

/// The outcome of one check.
#[derive(Clone, Debug)]
pub struct CheckReport {
    pub name: String,
    /// Values compared.
    pub checked: u64,
    pub mismatches: u64,
    /// The first mismatch, described (position, expected, got).
    pub first_mismatch: Option<String>,
    /// GPU time of the job itself, from timestamp queries.
    pub gpu_ns: Option<f64>,
}

impl CheckReport {
    pub fn passed(&self) -> bool {
        self.mismatches == 0 && self.checked > 0
    }
}

/// Collects mismatches while a check compares values.
struct Comparison {
    report: CheckReport,
}

impl Comparison {
    fn new(name: String) -> Self {
        Self {
            report: CheckReport {
                name,
                checked: 0,
                mismatches: 0,
                first_mismatch: None,
                gpu_ns: None,
            },
        }
    }

    fn compare(&mut self, ok: bool, describe: impl FnOnce() -> String) {
        self.report.checked += 1;
        if !ok {
            self.report.mismatches += 1;
            if self.report.first_mismatch.is_none() {
                self.report.first_mismatch = Some(describe());
            }
        }
    }

    fn finish(mut self, gpu_ns: Option<f64>) -> CheckReport {
        self.report.gpu_ns = gpu_ns;
        self.report
    }
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct FillPush {
    extent: [u32; 3],
    seed: u32,
}
const _: () = assert!(std::mem::size_of::<FillPush>() == 16);

/// What `fill_3d_*.comp` writes at texel `p` (see `shaders_glsl/selfcheck/fill_3d_*.comp`).
fn expected_texel(format: Format, [x, y, z]: [u32; 3], seed: u32) -> [f64; 4] {
    match format {
        Format::R32Uint => [
            f64::from(x + 1000 * y + 1_000_000 * z + seed),
            0.0,
            0.0,
            0.0,
        ],
        _ => {
            let (x, y, z) = (f64::from(x), f64::from(y), f64::from(z));
            [x + f64::from(seed), y, z, 0.5 * x + 0.25 * y + 0.125 * z]
        }
    }
}

/// Decodes tightly packed texels of `format` into f64 channels.
fn decode_texels(format: Format, bytes: &[u8]) -> Result<Vec<[f64; 4]>> {
    let texels = match format {
        Format::Rgba32Float => bytemuck::pod_collect_to_vec::<u8, [f32; 4]>(bytes)
            .into_iter()
            .map(|t| t.map(f64::from))
            .collect(),
        Format::Rgba16Float => bytemuck::pod_collect_to_vec::<u8, [half::f16; 4]>(bytes)
            .into_iter()
            .map(|t| t.map(f64::from))
            .collect(),
        Format::R32Uint => bytemuck::pod_collect_to_vec::<u8, u32>(bytes)
            .into_iter()
            .map(|v| [f64::from(v), 0.0, 0.0, 0.0])
            .collect(),
        other => bail!("the self-check does not decode {other:?}"),
    };
    Ok(texels)
}

fn fill_shader(format: Format) -> Result<&'static ShaderCode> {
    Ok(match format {
        Format::Rgba32Float => &shaders::FILL_3D_RGBA32F_COMP,
        Format::Rgba16Float => &shaders::FILL_3D_RGBA16F_COMP,
        Format::R32Uint => &shaders::FILL_3D_R32UI_COMP,
        other => bail!("no fill shader for {other:?}"),
    })
}

fn groups_3d(extent: [u32; 3]) -> [u32; 3] {
    extent.map(|e| e.div_ceil(SELFCHECK_LOCAL_SIZE_3D))
}

/// GPU time between timestamps 0 and 1.
fn elapsed_ns(queries: &TimestampQueries) -> Result<f64> {
    let t = queries.read_ns()?;
    Ok(t[1] - t[0])
}

/// Fills a 3D storage image of `format` and `extent` in a compute shader and compares every
/// texel (exactly: the values are representable in every format checked).
pub fn check_image_3d(
    device: &Arc<Device>,
    format: Format,
    extent: [u32; 3],
) -> Result<CheckReport> {
    let name = format!(
        "compute writes 3D {format:?} {}x{}x{}",
        extent[0], extent[1], extent[2]
    );
    let image = Image::new(
        device,
        ImageDesc::new_3d(format, extent).usage(ImageUsage::STORAGE),
        "selfcheck volume",
    )?;
    let pipeline = ComputePipeline::new(
        device,
        &ComputePipelineDesc {
            shader: fill_shader(format)?,
            bindings: &[BindingKind::StorageImage],
            push_constant_bytes: std::mem::size_of::<FillPush>() as u32,
        },
        "selfcheck fill 3d",
    )?;
    let queries = TimestampQueries::new(device, 2, "selfcheck fill 3d")?;
    let seed = 7;
    let mut rec = Recorder::new(device, "selfcheck fill 3d")?;
    rec.reset_timestamps(&queries)?;
    rec.timestamp(&queries, 0)?;
    rec.dispatch(
        &pipeline,
        &[Binding::image_write(&image)],
        bytemuck::bytes_of(&FillPush { extent, seed }),
        groups_3d(extent),
    )?;
    rec.timestamp(&queries, 1)?;
    let readback = rec.readback_image(&image)?;
    device.submit(rec)?;
    let texels = decode_texels(format, &readback.bytes()?)?;

    let mut cmp = Comparison::new(name);
    let [w, h, _] = extent;
    for (i, got) in texels.iter().enumerate() {
        let i = i as u32;
        let p = [i % w, (i / w) % h, i / (w * h)];
        let want = expected_texel(format, p, seed);
        cmp.compare(*got == want, || {
            format!("texel {p:?}: expected {want:?}, got {got:?}")
        });
    }
    Ok(cmp.finish(Some(elapsed_ns(&queries)?)))
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct SamplePush {
    extent: [u32; 3],
    pad: u32,
}
const _: () = assert!(std::mem::size_of::<SamplePush>() == 16);

/// Uploads the RGBA32F fill pattern to a sampled 3D image and samples it with linear filtering
/// halfway between texel centres; the pattern is linear in x, y, z, so trilinear filtering
/// must return the pattern at the half-integer point (within filtering precision).
pub fn check_sampled_3d(device: &Arc<Device>, extent: [u32; 3]) -> Result<CheckReport> {
    if extent.iter().any(|&e| e < 2) {
        bail!("sampled 3D check needs every side ≥ 2, got {extent:?}");
    }
    let name = format!(
        "linear sampling of 3D Rgba32Float {}x{}x{}",
        extent[0], extent[1], extent[2]
    );
    let seed = 3;
    let texels = rgba32f_pattern(extent, seed);
    let image = Image::new(
        device,
        ImageDesc::new_3d(Format::Rgba32Float, extent),
        "selfcheck texture",
    )?;
    let sampler = Sampler::new(
        device,
        SamplerDesc::clamped(Filter::Linear),
        "selfcheck linear",
    )?;
    let grid = extent.map(|e| e - 1);
    let samples = Buffer::new(
        device,
        BufferDesc::storage(u64::from(grid[0] * grid[1] * grid[2]) * 16),
        "selfcheck samples",
    )?;
    let pipeline = ComputePipeline::new(
        device,
        &ComputePipelineDesc {
            shader: &shaders::SAMPLE_3D_COMP,
            bindings: &[BindingKind::SampledImage, BindingKind::StorageBuffer],
            push_constant_bytes: std::mem::size_of::<SamplePush>() as u32,
        },
        "selfcheck sample 3d",
    )?;
    let queries = TimestampQueries::new(device, 2, "selfcheck sample 3d")?;
    let mut rec = Recorder::new(device, "selfcheck sample 3d")?;
    rec.upload_image(&image, bytemuck::cast_slice(&texels))?;
    rec.reset_timestamps(&queries)?;
    rec.timestamp(&queries, 0)?;
    rec.dispatch(
        &pipeline,
        &[
            Binding::sampled(&image, &sampler),
            Binding::storage_write(&samples),
        ],
        bytemuck::bytes_of(&SamplePush { extent, pad: 0 }),
        groups_3d(grid),
    )?;
    rec.timestamp(&queries, 1)?;
    let readback = rec.readback_buffer(&samples)?;
    device.submit(rec)?;
    let got: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&readback.bytes()?);
    let mut cmp = Comparison::new(name);
    compare_midpoint_samples(&mut cmp, extent, seed, &got);
    Ok(cmp.finish(Some(elapsed_ns(&queries)?)))
}

/// The RGBA32F fill pattern of `extent`, x fastest.
fn rgba32f_pattern([w, h, d]: [u32; 3], seed: u32) -> Vec<[f32; 4]> {
    let mut texels = Vec::with_capacity((w * h * d) as usize);
    for z in 0..d {
        for y in 0..h {
            for x in 0..w {
                texels.push(expected_texel(Format::Rgba32Float, [x, y, z], seed).map(|v| v as f32));
            }
        }
    }
    texels
}

/// Compares each sample halfway between texel `p` and `p + (1, 1, 1)` with the mean of the
/// pattern at both (the pattern is linear, so trilinear filtering gives exactly that).
fn compare_midpoint_samples(cmp: &mut Comparison, extent: [u32; 3], seed: u32, got: &[[f32; 4]]) {
    let [w, h, d] = extent;
    let grid = extent.map(|e| e - 1);
    // Filtering weights carry ≥ 8 fractional bits (Vulkan's minimum subTexelPrecisionBits is 4,
    // but 0.5 is exact in any); the tolerance covers f32 rounding of the weighted sum.
    let tolerance = 1e-4 * f64::from(w.max(h).max(d));
    for (i, got) in got.iter().enumerate() {
        let i = i as u32;
        let p = [
            i % grid[0],
            (i / grid[0]) % grid[1],
            i / (grid[0] * grid[1]),
        ];
        let lo = expected_texel(Format::Rgba32Float, p, seed);
        let hi = expected_texel(Format::Rgba32Float, p.map(|c| c + 1), seed);
        let want: Vec<f64> = lo.iter().zip(hi).map(|(a, b)| 0.5 * (a + b)).collect();
        let ok = got
            .iter()
            .zip(&want)
            .all(|(g, w)| (f64::from(*g) - w).abs() <= tolerance);
        cmp.compare(ok, || {
            format!("sample {p:?}: expected {want:?}, got {got:?}")
        });
    }
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct XorPush {
    count: u32,
    key: u32,
}
const _: () = assert!(std::mem::size_of::<XorPush>() == 8);

/// SplitMix64: deterministic test words from a seed (every bit pattern, NaN payloads
/// included, must survive the round trip).
fn test_words(count: usize, seed: u64) -> Vec<u32> {
    let mut state = seed;
    (0..count)
        .map(|_| {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            (z ^ (z >> 31)) as u32
        })
        .collect()
}

/// Uploads `count` seeded words, XORs them with a key in a compute shader, reads them back
/// and compares bit for bit.
pub fn check_buffer_roundtrip(
    device: &Arc<Device>,
    count: usize,
    seed: u64,
) -> Result<CheckReport> {
    let name = format!("buffer upload → shader → readback, {count} words");
    let words = test_words(count, seed);
    let key = 0xA5A5_5A5A;
    let bytes = (count * 4) as u64;
    let input = Buffer::new(device, BufferDesc::storage(bytes), "selfcheck words in")?;
    let output = Buffer::new(device, BufferDesc::storage(bytes), "selfcheck words out")?;
    let pipeline = ComputePipeline::new(
        device,
        &ComputePipelineDesc {
            shader: &shaders::XOR_WORDS_COMP,
            bindings: &[BindingKind::StorageBuffer, BindingKind::StorageBuffer],
            push_constant_bytes: std::mem::size_of::<XorPush>() as u32,
        },
        "selfcheck xor words",
    )?;
    let queries = TimestampQueries::new(device, 2, "selfcheck xor words")?;
    let mut rec = Recorder::new(device, "selfcheck xor words")?;
    rec.upload_buffer(&input, bytemuck::cast_slice(&words))?;
    rec.reset_timestamps(&queries)?;
    rec.timestamp(&queries, 0)?;
    rec.dispatch(
        &pipeline,
        &[
            Binding::storage_read(&input),
            Binding::storage_write(&output),
        ],
        bytemuck::bytes_of(&XorPush {
            count: count as u32,
            key,
        }),
        [(count as u32).div_ceil(SELFCHECK_LOCAL_SIZE_1D), 1, 1],
    )?;
    rec.timestamp(&queries, 1)?;
    let readback = rec.readback_buffer(&output)?;
    device.submit(rec)?;
    let got: Vec<u32> = bytemuck::pod_collect_to_vec(&readback.bytes()?);

    let mut cmp = Comparison::new(name);
    for (i, (&w, &g)) in words.iter().zip(&got).enumerate() {
        cmp.compare(g ^ key == w, || {
            format!("word {i}: expected {:#010x}, got {:#010x}", w ^ key, g)
        });
    }
    Ok(cmp.finish(Some(elapsed_ns(&queries)?)))
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Vertex {
    position: [f32; 3],
    color: [f32; 3],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct TrianglePush {
    tint: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<TrianglePush>() == 16);

/// The raster check's scene: a coloured triangle at depth 0.5, then a screen-covering
/// triangle of one colour at depth 0.75 that the depth test must reject where the first is.
const TRIANGLE: [Vertex; 3] = [
    Vertex {
        position: [-0.8, -0.9, 0.5],
        color: [1.0, 0.0, 0.0],
    },
    Vertex {
        position: [0.9, -0.3, 0.5],
        color: [0.0, 1.0, 0.0],
    },
    Vertex {
        position: [-0.2, 0.85, 0.5],
        color: [0.0, 0.0, 1.0],
    },
];
const BACKGROUND: [f32; 3] = [0.1, 0.2, 0.3];
const TINT: [f32; 4] = [0.5, 1.0, 2.0, 1.0];

/// Draws a coloured triangle over a background into an offscreen RGBA32F image with a depth
/// buffer and compares every pixel whose centre is not within 0.01 px of an edge with the
/// exactly interpolated colour (inside) or the background (outside).
pub fn check_raster(device: &Arc<Device>, [width, height]: [u32; 2]) -> Result<CheckReport> {
    let name = format!("raster triangle with depth test {width}x{height}");
    let cover = [[-1.0, -1.0], [3.0, -1.0], [-1.0, 3.0]].map(|[x, y]| Vertex {
        position: [x, y, 0.75],
        color: BACKGROUND,
    });
    let vertices: Vec<Vertex> = TRIANGLE.iter().chain(&cover).copied().collect();
    let vertex_buffer = Buffer::new(
        device,
        BufferDesc::vertex(std::mem::size_of_val(vertices.as_slice()) as u64),
        "selfcheck vertices",
    )?;
    let color = Image::new(
        device,
        ImageDesc::new_2d(Format::Rgba32Float, [width, height]).usage(ImageUsage::COLOR_ATTACHMENT),
        "selfcheck colour target",
    )?;
    let depth = Image::new(
        device,
        ImageDesc::new_2d(Format::Depth32Float, [width, height])
            .usage(ImageUsage::DEPTH_ATTACHMENT),
        "selfcheck depth target",
    )?;
    let pipeline = triangle_pipeline(device)?;
    let queries = TimestampQueries::new(device, 2, "selfcheck triangle")?;
    let mut rec = Recorder::new(device, "selfcheck triangle")?;
    rec.upload_buffer(&vertex_buffer, bytemuck::cast_slice(&vertices))?;
    rec.reset_timestamps(&queries)?;
    rec.timestamp(&queries, 0)?;
    rec.begin_rendering(&RenderingDesc {
        color: &[ColorAttachment::new(&color, Some([0.0; 4]))],
        depth: Some((&depth, 1.0)),
        reads: &[],
        vertex_buffers: &[&vertex_buffer],
    })?;
    rec.draw(
        &pipeline,
        &[],
        bytemuck::bytes_of(&TrianglePush { tint: TINT }),
        Some(&vertex_buffer),
        vertices.len() as u32,
    )?;
    rec.end_rendering()?;
    rec.timestamp(&queries, 1)?;
    let readback = rec.readback_image(&color)?;
    device.submit(rec)?;
    let pixels: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&readback.bytes()?);
    let mut cmp = Comparison::new(name);
    compare_raster(&mut cmp, [width, height], &pixels);
    Ok(cmp.finish(Some(elapsed_ns(&queries)?)))
}

/// The raster check's pipeline: position and colour per vertex, the tint as push constants,
/// one RGBA32F target with a `Less` depth test.
fn triangle_pipeline(device: &Arc<Device>) -> Result<GraphicsPipeline> {
    GraphicsPipeline::new(
        device,
        &GraphicsPipelineDesc {
            vertex: &shaders::TRIANGLE_VERT,
            fragment: &shaders::TRIANGLE_FRAG,
            bindings: &[],
            push_constant_bytes: std::mem::size_of::<TrianglePush>() as u32,
            vertex_layout: Some(VertexLayout {
                stride: std::mem::size_of::<Vertex>() as u32,
                attributes: &[
                    VertexAttribute {
                        location: 0,
                        format: VertexFormat::Float3,
                        offset: 0,
                    },
                    VertexAttribute {
                        location: 1,
                        format: VertexFormat::Float3,
                        offset: 12,
                    },
                ],
            }),
            color_formats: &[Format::Rgba32Float],
            depth_compare: DepthCompare::Less,
            depth_format: Some(Format::Depth32Float),
        },
        "selfcheck triangle",
    )
}

/// Compares every pixel whose centre is not within 0.01 px of an edge with the exactly
/// interpolated, tinted colour inside the triangle or the tinted background outside.
fn compare_raster(cmp: &mut Comparison, [width, height]: [u32; 2], pixels: &[[f32; 4]]) {
    let corners = TRIANGLE.map(|v| {
        // Vulkan viewport: x right, y down, NDC [-1, 1] → [0, size].
        [
            (f64::from(v.position[0]) + 1.0) * 0.5 * f64::from(width),
            (f64::from(v.position[1]) + 1.0) * 0.5 * f64::from(height),
        ]
    });
    for (i, got) in pixels.iter().enumerate() {
        let (px, py) = (
            (i as u32 % width) as f64 + 0.5,
            (i as u32 / width) as f64 + 0.5,
        );
        let (lambda, edge_distance) = barycentric(&corners, [px, py]);
        if edge_distance.abs() < 0.01 {
            continue; // the rasterisation rules decide; both answers are right
        }
        let rgb: [f64; 3] = if edge_distance > 0.0 {
            std::array::from_fn(|c| {
                (0..3)
                    .map(|k| lambda[k] * f64::from(TRIANGLE[k].color[c]))
                    .sum::<f64>()
            })
        } else {
            BACKGROUND.map(f64::from)
        };
        let want: [f64; 4] = [rgb[0], rgb[1], rgb[2], 1.0];
        let want: [f64; 4] = std::array::from_fn(|c| want[c] * f64::from(TINT[c]));
        let ok = got
            .iter()
            .zip(want)
            .all(|(g, w)| (f64::from(*g) - w).abs() <= 1e-3);
        cmp.compare(ok, || {
            format!("pixel ({px}, {py}): expected {want:?}, got {got:?}")
        });
    }
}

/// Barycentric coordinates of `p` in triangle `t`, and the signed distance in pixels from `p`
/// to the nearest edge (positive inside).
fn barycentric(t: &[[f64; 2]; 3], p: [f64; 2]) -> ([f64; 3], f64) {
    let cross = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    };
    let area = cross(t[0], t[1], t[2]);
    let mut lambda = [0.0; 3];
    let mut distance = f64::INFINITY;
    for k in 0..3 {
        let (a, b) = (t[(k + 1) % 3], t[(k + 2) % 3]);
        let e = cross(a, b, p);
        lambda[k] = e / area;
        let length = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        distance = distance.min(e * area.signum() / length);
    }
    (lambda, distance)
}

/// Every check at the sizes `slfvk selfcheck` uses (small enough for lavapipe).
pub fn run_selfcheck(device: &Arc<Device>) -> Result<Vec<CheckReport>> {
    Ok(vec![
        check_image_3d(device, Format::Rgba32Float, [13, 7, 5])?,
        check_image_3d(device, Format::Rgba16Float, [9, 6, 4])?,
        check_image_3d(device, Format::R32Uint, [17, 3, 9])?,
        check_sampled_3d(device, [8, 5, 6])?,
        check_buffer_roundtrip(device, 100_003, 42)?,
        check_raster(device, [96, 64])?,
    ])
}

/// Opens the default device, runs every check and describes the outcome; an error when a
/// check fails or the validation layer reported anything.
pub fn selfcheck_report() -> Result<String> {
    let device = Device::open_default()?;
    let diagnostics = device.diagnostics();
    let mut out = String::new();
    let adapter = device.adapter();
    writeln!(
        out,
        "device: {} ({}, {} {}, Vulkan {})",
        adapter.name,
        adapter.device_type,
        adapter.driver_name,
        adapter.driver_info,
        adapter.api_version
    )?;
    writeln!(
        out,
        "validation layer: {}",
        if device.instance_validation_enabled() {
            "on"
        } else {
            "off"
        }
    )?;
    let reports = run_selfcheck(&device)?;
    drop(device);
    let mut failed = 0;
    for r in &reports {
        let time = r
            .gpu_ns
            .map(|ns| format!("{:.3} ms GPU", ns * 1e-6))
            .unwrap_or_default();
        let status = if r.passed() { "ok  " } else { "FAIL" };
        writeln!(
            out,
            "{status} {:<48} {:>8} values  {time}",
            r.name, r.checked
        )?;
        if let Some(m) = &r.first_mismatch {
            writeln!(out, "     {} mismatches; first: {m}", r.mismatches)?;
        }
        failed += usize::from(!r.passed());
    }
    if failed > 0 {
        bail!("{out}{failed} self-check(s) failed");
    }
    diagnostics
        .check_clean()
        .map_err(|e| anyhow::anyhow!("{out}{e}"))?;
    writeln!(
        out,
        "all {} checks passed; no validation messages, no leaks",
        reports.len()
    )?;
    Ok(out)
}
