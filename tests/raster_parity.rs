//! Parity of the GPU reconstruction (`shaders_glsl/raster/reconstruct.glsl`, the function the
//! fragment shader uses, evaluated here by `parity.comp`) with the Rust specification
//! `slf::lookup::interpolate` over a `CompressedTable`, on small compressed shapes: several
//! clusters with unused atlas tiles, f32 and f16 maps, fewer terms than k, all k, 1×1 grids
//! with and without U·V products, a 1-texel-wide shape, and every direction map (lat-long,
//! hemisphere, reflected: their borders wrap, clamp and fold through the atlas gutters)
//! placed by a normal per point.
//!
//! Tolerance, and why: everything but the direction filtering is f32 arithmetic on the same
//! values (f16 maps hold exactly the f16-rounded values the CPU reconstructs from), so it
//! agrees to ~1e-5 relative. The direction filtering is hardware bilinear filtering, whose
//! weights are quantised to `subTexelPrecisionBits` fractional bits b (8 on lavapipe and the
//! desktop GPUs; Vulkan's minimum is 4; read from the device): a weight may be off by up to
//! 2⁻ᵇ, so a texel's value may be off by 2⁻ᵇ · 2 · Σₜ |Uₜ| · (max − min of Vₜ over its 4
//! direction cells). The test computes that bound per point. Directions at cell centres and exactly between two
//! cells have weights 0, ½ or 1, which every precision represents; there only the GPU's
//! `atan`/`acos` moves the weights, by far less than 2⁻¹² (measured on lavapipe: ~2⁻¹⁴), so
//! the bound uses 2⁻¹² — sixteen times tighter, which checks the layout (tiles, gutters, wrap,
//! clamp) closely: a wrong tile or gutter is off by the whole V difference.

mod common;

use glam::{Vec2, Vec3};
use slfvk::gpu::{
    Binding, BindingKind, Buffer, BufferDesc, ComputePipeline, ComputePipelineDesc, Device, Filter,
    Format, Image, ImageDesc, Recorder, Sampler, SamplerDesc,
};
use slfvk::math::{DirectionGrid, DirectionMap};
use slfvk::render::raster::textures::{map_format, ShapeLayout, ShapeTextures};
use slfvk::slf::compressed::{quantize_f16, CompressedShapeInfo, Precision};
use slfvk::slf::lookup::{interpolate, CompressedTable};
use slfvk::slf::settings::{Compression, Grid, Sampling, ShapeSettings};
use slfvk::slf::Compressed;
use std::sync::Arc;

/// Workgroup size of `parity.comp`.
const LOCAL_SIZE: u32 = 64;
/// The weight error at directions whose weights are 0, ½ or 1: what the GPU's `atan`/`acos`
/// (a few ulp, more on lavapipe's approximations) moves the cell coordinate by, 2⁻¹².
const EXACT_WEIGHT_ERROR: f32 = 1.0 / 4096.0;

/// A small deterministic generator (SplitMix64) for the maps.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * ((self.next() >> 40) as f32 / (1u64 << 24) as f32)
    }
}

/// A shape of the given size with random maps; `products` false zeroes U (a diffuse bake).
struct Case {
    name: &'static str,
    spatial: [u32; 2],
    grid: [u32; 2],
    map: DirectionMap,
    k: usize,
    clusters: usize,
    terms: u32,
    precision: Precision,
    products: bool,
}

fn compressed(case: &Case, seed: u64) -> (CompressedShapeInfo, Compressed) {
    let mut rng = Rng(seed);
    let rows = (case.spatial[0] * case.spatial[1]) as usize;
    let columns = (case.grid[0] * case.grid[1]) as usize;
    let (k, clusters) = (case.k, case.clusters);
    let mean = (0..rows * 3).map(|_| rng.uniform(0.0, 2.0)).collect();
    // Neighbouring texels in different clusters: the seamless interpolation's hard case.
    let cluster_of = (0..rows)
        .map(|_| (rng.next() % clusters as u64) as u32)
        .collect();
    let surface = (0..rows * k * 3)
        .map(|_| {
            if case.products {
                rng.uniform(-1.0, 1.0)
            } else {
                0.0
            }
        })
        .collect();
    let view = (0..clusters * columns * k * 3)
        .map(|_| rng.uniform(-1.0, 1.0))
        .collect();
    let mut data = Compressed {
        rows,
        columns,
        terms: k,
        clusters,
        mean,
        cluster_of,
        surface,
        view,
    };
    if case.precision == Precision::F16 {
        data = quantize_f16(&data);
    }
    let info = CompressedShapeInfo {
        name: case.name.into(),
        settings: ShapeSettings {
            grid: Grid {
                x: case.spatial[0],
                y: case.spatial[1],
                z: case.grid[0],
                w: case.grid[1],
                map: case.map,
            },
            sampling: Sampling { s: 1, spp: 1 },
            compression: Compression {
                k: k as u32,
                clusters: clusters as u32,
            },
        },
    };
    (info, data)
}

/// A query: uv, direction, normal, and whether its direction weights are exactly 0, ½ or 1.
type Point = (Vec2, Vec3, Vec3, bool);

/// Query points: uv on a grid that includes the borders and beyond, times directions at cell
/// centres and cell boundaries (`exact` = true) and pseudo-random directions, each with a
/// pseudo-random normal (away from the hemisphere frame's pole −Z) the map places it by.
fn points(grid: DirectionGrid, rng: &mut Rng) -> Vec<Point> {
    let uvs: Vec<f32> = vec![-0.1, 0.0, 0.13, 0.37, 0.5, 0.71, 0.94, 1.0, 1.2];
    let mut directions = Vec::new();
    let (z, w) = (grid.z as f32, grid.w as f32);
    for v in 0..grid.w {
        for u in 0..grid.z {
            // Cell centre, and the boundaries with the next cell along each axis.
            let centre = ((u as f32 + 0.5) / z, (v as f32 + 0.5) / w);
            directions.push((centre, true));
            directions.push((((u as f32 + 1.0) / z, centre.1), true));
            if v + 1 < grid.w {
                directions.push(((centre.0, (v as f32 + 1.0) / w), true));
            }
        }
    }
    for _ in 0..24 {
        // Away from the exact poles, where atan2(0, ±0) is a convention.
        directions.push(((rng.uniform(0.0, 1.0), rng.uniform(0.002, 0.998)), false));
    }
    let mut out = Vec::new();
    for (i, &((f1, f2), exact)) in directions.iter().enumerate() {
        let normal = loop {
            let n = Vec3::new(
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
            );
            if (0.1..1.0).contains(&n.length()) && n.normalize().z > -0.9 {
                break n.normalize();
            }
        };
        let dir = grid.map.direction(Vec2::new(f1, f2), normal);
        // Each direction with a few uvs (all uvs for some), to keep the point count small.
        for (j, &a) in uvs.iter().enumerate() {
            let b = uvs[(j * 5 + i) % uvs.len()];
            if (i + j) % 3 == 0 || directions.len() < 12 {
                out.push((Vec2::new(a, b), dir, normal, exact));
            }
        }
    }
    out
}

/// Bilinear neighbours on `size` texels, clamped (as `slf::lookup`).
fn neighbours(c: f32, size: u32) -> [u32; 2] {
    let i = (c - 0.5).floor() as i64;
    let n = i64::from(size);
    [i.clamp(0, n - 1) as u32, (i + 1).clamp(0, n - 1) as u32]
}

/// The bound of the module docs for one point.
fn filtering_bound(
    info: &CompressedShapeInfo,
    data: &Compressed,
    uv: Vec2,
    dir: Vec3,
    normal: Vec3,
    terms: usize,
    weight_error: f32,
) -> f32 {
    let grid = info.settings.directions();
    if grid.len() == 1 {
        return 0.0;
    }
    let uv = uv.clamp(Vec2::ZERO, Vec2::ONE);
    let (cu, cv) = grid.cell_coords(dir, normal);
    let (i, j) = ((cu - 0.5).floor() as i64, (cv - 0.5).floor() as i64);
    // The 4 direction cells by the map's border rule.
    let cells: Vec<(u32, u32)> = [(0, 0), (1, 0), (0, 1), (1, 1)]
        .iter()
        .map(|&(di, dj)| grid.cell(i + di, j + dj))
        .collect();
    let (width, height) = (info.settings.grid.x, info.settings.grid.y);
    let xs = neighbours(uv.x * width as f32, width);
    let ys = neighbours(uv.y * height as f32, height);
    let k = data.terms;
    let mut bound: f32 = 0.0;
    for &y in &ys {
        for &x in &xs {
            let row = (y * width + x) as usize;
            let cluster = data.cluster_of[row] as usize;
            let mut texel = 0.0;
            for t in 0..terms.min(k) {
                for c in 0..3 {
                    let values = cells.iter().map(|&(u, v)| {
                        let column = grid.column(u, v);
                        data.view[((cluster * data.columns + column) * k + t) * 3 + c]
                    });
                    let (lo, hi) =
                        values.fold((f32::MAX, f32::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
                    texel += data.surface[(row * k + t) * 3 + c].abs() * (hi - lo);
                }
            }
            bound = bound.max(texel);
        }
    }
    2.0 * weight_error * bound
}

struct Kernel {
    pipeline: ComputePipeline,
    linear: Sampler,
    nearest: Sampler,
    placeholder: Image,
}

fn kernel(device: &Arc<Device>) -> Kernel {
    let mut bindings = vec![BindingKind::SampledImage; 5];
    bindings.extend([BindingKind::StorageBuffer; 2]);
    let pipeline = ComputePipeline::new(
        device,
        &ComputePipelineDesc {
            shader: &slfvk::shaders::raster::PARITY_COMP,
            bindings: &bindings,
            push_constant_bytes: 28,
        },
        "raster parity",
    )
    .unwrap();
    let placeholder = Image::new(
        device,
        ImageDesc::new_3d(Format::Rgba32Float, [1, 1, 1]),
        "placeholder",
    )
    .unwrap();
    device.write_image(&placeholder, &[0; 16]).unwrap();
    Kernel {
        pipeline,
        linear: Sampler::new(device, SamplerDesc::clamped(Filter::Linear), "linear").unwrap(),
        nearest: Sampler::new(device, SamplerDesc::clamped(Filter::Nearest), "nearest").unwrap(),
        placeholder,
    }
}

/// Evaluates the GLSL reconstruction of `textures` at `points`.
fn gpu_reconstruct(
    device: &Arc<Device>,
    kernel: &Kernel,
    textures: &ShapeTextures,
    terms: u32,
    points: &[Point],
) -> Vec<Vec3> {
    let packed: Vec<[f32; 4]> = points
        .iter()
        .flat_map(|(uv, d, n, _)| {
            [
                [uv.x, uv.y, 0.0, 0.0],
                [d.x, d.y, d.z, 0.0],
                [n.x, n.y, n.z, 0.0],
            ]
        })
        .collect();
    let input = Buffer::new(
        device,
        BufferDesc::storage(packed.len() as u64 * 16),
        "points",
    )
    .unwrap();
    device
        .write_buffer(&input, bytemuck::cast_slice(&packed))
        .unwrap();
    let output = Buffer::new(
        device,
        BufferDesc::storage(points.len() as u64 * 16),
        "radiance",
    )
    .unwrap();
    let info = textures.layout_info;
    let terms = if info.mean_only {
        0
    } else {
        terms.min(info.terms)
    };
    let push: [u32; 7] = [
        info.spatial[0],
        info.spatial[1],
        info.grid[0],
        info.grid[1],
        terms,
        points.len() as u32,
        info.map.id(),
    ];
    let volume = &kernel.placeholder;
    let mut rec = Recorder::new(device, "parity").unwrap();
    rec.dispatch(
        &kernel.pipeline,
        &[
            Binding::sampled(
                textures.surface.as_deref().unwrap_or(volume),
                &kernel.nearest,
            ),
            Binding::sampled(textures.atlas.as_deref().unwrap_or(volume), &kernel.linear),
            Binding::sampled(&textures.mean, &kernel.nearest),
            Binding::sampled(&textures.cluster_ids, &kernel.nearest),
            Binding::sampled(&textures.tile_corners, &kernel.nearest),
            Binding::storage_read(&input),
            Binding::storage_write(&output),
        ],
        bytemuck::cast_slice(&push),
        [(points.len() as u32).div_ceil(LOCAL_SIZE), 1, 1],
    )
    .unwrap();
    let readback = rec.readback_buffer(&output).unwrap();
    device.submit(rec).unwrap();
    let bytes = readback.bytes().unwrap();
    let values: &[[f32; 4]] = bytemuck::cast_slice(&bytes);
    values.iter().map(|v| Vec3::new(v[0], v[1], v[2])).collect()
}

fn check(device: &Arc<Device>, kernel: &Kernel, case: &Case, seed: u64) {
    let (info, data) = compressed(case, seed);
    let layout = ShapeLayout::new(&info, &data).unwrap();
    assert_eq!(
        layout.mean_only,
        !case.products && case.grid == [1, 1],
        "{}",
        case.name
    );
    let textures =
        ShapeTextures::upload(device, case.name, &layout, map_format(case.precision)).unwrap();
    let grid = info.settings.directions();
    // The filtering-weight error the device allows: 2^−subTexelPrecisionBits.
    let weight_error = 0.5f32.powi(device.adapter().sub_texel_precision_bits as i32);
    let mut rng = Rng(seed ^ 0x5eed);
    let points = points(grid, &mut rng);
    let gpu = gpu_reconstruct(device, kernel, &textures, case.terms, &points);
    let table = CompressedTable {
        settings: info.settings,
        data: &data,
        terms: case.terms as usize,
    };
    let mut worst: (f32, usize) = (0.0, 0);
    for (i, (&(uv, dir, normal, exact), got)) in points.iter().zip(&gpu).enumerate() {
        let want = interpolate(&table, uv, dir, normal);
        let weight_error = if exact {
            EXACT_WEIGHT_ERROR
        } else {
            weight_error
        };
        let filtering = filtering_bound(
            &info,
            &data,
            uv,
            dir,
            normal,
            case.terms as usize,
            weight_error,
        );
        let tolerance = 2e-5 * (1.0 + want.abs().max_element()) + filtering;
        let error = (*got - want).abs().max_element();
        assert!(
            error <= tolerance,
            "{}: point {i} uv {uv} dir {dir} (exact weights: {exact}): GPU {got}, CPU {want}, \
             error {error} > tolerance {tolerance}",
            case.name
        );
        if error / tolerance > worst.0 {
            worst = (error / tolerance, i);
        }
    }
    eprintln!(
        "{}: {} points, worst error/tolerance {:.3} (point {})",
        case.name,
        points.len(),
        worst.0,
        worst.1
    );
}

#[test]
fn glsl_reconstruction_equals_the_rust_lookup_on_compressed_shapes() {
    let Some(gpu) = common::gpu("glsl_reconstruction_equals_the_rust_lookup_on_compressed_shapes")
    else {
        return;
    };
    let kernel = kernel(&gpu.device);
    let glossy = |name, precision, terms| Case {
        name,
        spatial: [5, 4],
        grid: [8, 4],
        map: DirectionMap::LatLong,
        k: 4,
        clusters: 5,
        terms,
        precision,
        products: true,
    };
    let cases = [
        glossy("f32, 2 of 4 terms, 5 clusters", Precision::F32, 2),
        glossy("f16, 2 of 4 terms, 5 clusters", Precision::F16, 2),
        glossy("f32, all 4 terms", Precision::F32, 4),
        glossy("f16, terms beyond k", Precision::F16, 9),
        Case {
            name: "1-texel-wide strip, 3×2 grid, 1 cluster",
            spatial: [1, 6],
            grid: [3, 2],
            map: DirectionMap::LatLong,
            k: 2,
            clusters: 1,
            terms: 1,
            precision: Precision::F32,
            products: true,
        },
        Case {
            name: "1×1 grid with U·V products",
            spatial: [4, 4],
            grid: [1, 1],
            map: DirectionMap::LatLong,
            k: 2,
            clusters: 3,
            terms: 1,
            precision: Precision::F32,
            products: true,
        },
        Case {
            name: "1×1 grid, mean only",
            spatial: [6, 3],
            grid: [1, 1],
            map: DirectionMap::LatLong,
            k: 1,
            clusters: 1,
            terms: 1,
            precision: Precision::F16,
            products: false,
        },
        Case {
            name: "hemisphere map, 6×6, f32",
            spatial: [4, 3],
            grid: [6, 6],
            map: DirectionMap::Hemisphere,
            k: 3,
            clusters: 4,
            terms: 3,
            precision: Precision::F32,
            products: true,
        },
        Case {
            name: "reflected map, 7×7, f16",
            spatial: [3, 4],
            grid: [7, 7],
            map: DirectionMap::Reflected,
            k: 3,
            clusters: 5,
            terms: 2,
            precision: Precision::F16,
            products: true,
        },
        Case {
            name: "reflected map, 6×4, f32",
            spatial: [2, 2],
            grid: [6, 4],
            map: DirectionMap::Reflected,
            k: 2,
            clusters: 2,
            terms: 2,
            precision: Precision::F32,
            products: true,
        },
    ];
    for (i, case) in cases.iter().enumerate() {
        check(&gpu.device, &kernel, case, 1000 + i as u64);
    }
    drop(kernel);
    gpu.finish();
}
