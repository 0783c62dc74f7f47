//! The raster renderer offscreen on lavapipe under validation: an analytic quad whose `.slf`
//! the test writes (radiance linear in u; constant radiance per cluster), checked pixel by
//! pixel against `slf::lookup::interpolate` at the point and direction of `Camera::ray`
//! through each pixel centre; the cluster view's colours; the tone-mapping pass against
//! `image_file::tone_map` (shader-encoded for UNORM, hardware-encoded for sRGB outputs); a shape
//! outside the `.slf` drawn with its emission; a map larger than the device allows is an error
//! naming the shape; MSAA: the quad's edge pixels against the CPU ray caster's 8 jittered rays,
//! one sample per pixel against four.

mod common;

use glam::{Mat4, Vec2, Vec3, Vec4};
use slfvk::gpu::{Format, Image, ImageDesc, ImageUsage, Recorder};
use slfvk::render::image_file::tone_map;
use slfvk::render::offline::{FieldFormat, LightField, OfflineParams, OfflineRenderer};
use slfvk::render::raster::{
    cluster_color, msaa_samples, render_offscreen, render_offscreen_frame, render_offscreen_msaa,
    GpuScene, Mode, Renderer, View,
};
use slfvk::scene::{Camera, Material, Scene, Shape};
use slfvk::slf::compressed::{
    write_slf, CompressedShapeInfo, Precision, ShapeFigures, SlfReader, SlfShape,
};
use slfvk::slf::lookup::{interpolate, CompressedTable};
use slfvk::slf::settings::{Compression, Grid, Sampling, ShapeSettings};
use slfvk::slf::Compressed;
use std::path::{Path, PathBuf};

const SIZE: [u32; 2] = [48, 40];

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("slfvk-raster-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// The quad x, y ∈ [−1, 1] at z = 0 facing +z, uv = ((x + 1)/2, (1 − y)/2).
fn quad(name: &str, material: usize, offset: Vec3, scale: f32) -> Shape {
    let corners = [
        Vec2::new(-1.0, -1.0),
        Vec2::new(1.0, -1.0),
        Vec2::new(1.0, 1.0),
        Vec2::new(-1.0, 1.0),
    ];
    Shape {
        name: name.into(),
        material,
        positions: corners
            .iter()
            .map(|c| offset + Vec3::new(c.x, c.y, 0.0) * scale)
            .collect(),
        normals: vec![Vec3::Z; 4],
        uv0: corners
            .iter()
            .map(|c| Vec2::new((c.x + 1.0) / 2.0, (1.0 - c.y) / 2.0))
            .collect(),
        triangles: vec![[0, 1, 2], [0, 2, 3]],
        ..Default::default()
    }
}

/// The analytic scene: the SLF quad and a small emissive quad (not in the `.slf`) to its right.
fn scene() -> Scene {
    let lamp = Material {
        emissive: Vec3::new(2.0, 3.0, 4.0),
        ..Default::default()
    };
    Scene {
        name: "analytic quad".into(),
        shapes: vec![
            quad("quad", 0, Vec3::ZERO, 1.0),
            quad("lamp", 1, Vec3::new(1.45, 0.0, 0.0), 0.2),
        ],
        materials: vec![Material::default(), lamp],
        ..Default::default()
    }
}

fn camera() -> Camera {
    Camera {
        name: "front".into(),
        // Slightly off-axis, so directions vary over the quad.
        world_from_camera: Mat4::from_translation(Vec3::new(0.3, 0.2, 3.0))
            * Mat4::from_rotation_y(0.1)
            * Mat4::from_rotation_x(-0.06),
        yfov: 60f32.to_radians(),
        aspect: None,
        znear: 0.1,
        zfar: Some(10.0),
    }
}

fn figures() -> ShapeFigures {
    ShapeFigures {
        memory_bytes: 0,
        raw_bytes: 0,
        compression_ratio: 1.0,
        eq24_error: 0.0,
        relative_rmse: 0.0,
        psnr_db: 0.0,
        f16_relative_rmse: None,
        backend: "test".into(),
        stage_seconds: vec![],
    }
}

fn info(name: &str, spatial: [u32; 2], grid: [u32; 2], c: &Compressed) -> CompressedShapeInfo {
    CompressedShapeInfo {
        name: name.into(),
        settings: ShapeSettings {
            grid: Grid {
                x: spatial[0],
                y: spatial[1],
                z: grid[0],
                w: grid[1],
                map: slfvk::math::DirectionMap::LatLong,
            },
            sampling: Sampling { s: 1, spp: 1 },
            compression: Compression {
                k: c.terms as u32,
                clusters: c.clusters as u32,
            },
        },
    }
}

/// View independent, radiance (u, 0.5, 1 − u) at the texel centres: linear in u.
fn linear_in_u() -> (CompressedShapeInfo, Compressed) {
    let (x, y) = (8u32, 6u32);
    let rows = (x * y) as usize;
    let mean = (0..rows)
        .flat_map(|r| {
            let u = ((r as u32 % x) as f32 + 0.5) / x as f32;
            [u, 0.5, 1.0 - u]
        })
        .collect();
    let c = Compressed {
        rows,
        columns: 1,
        terms: 1,
        clusters: 1,
        mean,
        cluster_of: vec![0; rows],
        surface: vec![0.0; rows * 3],
        view: vec![0.0; 3],
    };
    (info("quad", [x, y], [1, 1], &c), c)
}

/// A 4×2 direction grid, two clusters (left and right half of the quad), each with a
/// constant radiance in every direction: mean 0.1, U = 1, V = the cluster's colour.
fn two_clusters() -> (CompressedShapeInfo, Compressed) {
    let (x, y, n) = (6u32, 4u32, 8usize);
    let rows = (x * y) as usize;
    let cluster_of: Vec<u32> = (0..rows)
        .map(|r| u32::from(r as u32 % x >= x / 2))
        .collect();
    let colours = [[0.9f32, 0.2, 0.1], [0.1, 0.3, 1.5]];
    let view = (0..2)
        .flat_map(|i| (0..n).flat_map(move |_| colours[i]))
        .collect();
    let c = Compressed {
        rows,
        columns: n,
        terms: 1,
        clusters: 2,
        mean: vec![0.1; rows * 3],
        cluster_of,
        surface: vec![1.0; rows * 3],
        view,
    };
    (info("quad", [x, y], [4, 2], &c), c)
}

/// Where the ray through pixel (px, py) hits the plane z = 0 of the quad: uv, the outgoing
/// direction, and whether it lies inside the quad away from its edges (coverage there may go
/// either way).
fn hit(camera: &Camera, px: u32, py: u32) -> Option<(Vec2, Vec3)> {
    let aspect = SIZE[0] as f32 / SIZE[1] as f32;
    let film = Vec2::new(
        (px as f32 + 0.5) / SIZE[0] as f32,
        (py as f32 + 0.5) / SIZE[1] as f32,
    );
    let ray = camera.ray(film, aspect);
    let t = -ray.origin.z / ray.dir.z;
    let p = ray.origin + ray.dir * t;
    let inside = p.x.abs() < 0.97 && p.y.abs() < 0.97;
    inside.then(|| (Vec2::new((p.x + 1.0) / 2.0, (1.0 - p.y) / 2.0), -ray.dir))
}

fn write(name: &str, precision: Precision, shape: (CompressedShapeInfo, Compressed)) -> PathBuf {
    let path = temp(name);
    let (info, data) = shape;
    write_slf(
        &path,
        1,
        2,
        precision,
        &[SlfShape {
            info,
            figures: figures(),
            data,
        }],
    )
    .unwrap();
    path
}

/// Renders the analytic scene with the `.slf` at `path` and compares every covered pixel of
/// the quad with the CPU lookup; returns the checked pixel count.
fn check_against_lookup(gpu: &common::GpuTest, path: &Path, terms: u32) -> usize {
    let reader = SlfReader::open(path).unwrap();
    let stored = reader.read_shape(0).unwrap();
    let scene = scene();
    let gpu_scene = GpuScene::upload(&gpu.device, &scene, &reader).unwrap();
    assert_eq!(gpu_scene.slf_shapes(), ["quad"]);
    assert_eq!(gpu_scene.plain_shapes(), ["lamp"]);
    let camera = camera();
    let view = View::from_camera(&camera, SIZE[0] as f32 / SIZE[1] as f32, terms, 0.0);
    let image = render_offscreen(&gpu.device, &gpu_scene, SIZE[0], SIZE[1], &view).unwrap();
    // Deterministic: a second render is bit-identical.
    let again = render_offscreen(&gpu.device, &gpu_scene, SIZE[0], SIZE[1], &view).unwrap();
    assert_eq!(image.pixels, again.pixels);
    let table = CompressedTable {
        settings: stored.info.settings,
        data: &stored.data,
        terms: terms as usize,
    };
    let mut checked = 0;
    for py in 0..SIZE[1] {
        for px in 0..SIZE[0] {
            let got = image.pixels[(py * SIZE[0] + px) as usize];
            let Some((uv, dir)) = hit(&camera, px, py) else {
                continue;
            };
            let want = interpolate(&table, uv, dir, Vec3::Z);
            // The HDR target is f16 (2⁻¹¹ relative); rasterised uvs differ from the ray's by
            // ~1e-5, times a gradient ≤ ~10 per unit uv.
            let tolerance = 2e-3 * want.abs().max_element() + 2e-4;
            assert!(
                (got - want).abs().max_element() <= tolerance,
                "pixel ({px}, {py}) uv {uv}: GPU {got}, CPU {want}"
            );
            checked += 1;
        }
    }
    // The lamp, drawn with its emission: the pixel through its centre.
    let lamp = pixel_of(&camera, Vec3::new(1.45, 0.0, 0.0));
    let got = image.pixels[(lamp[1] * SIZE[0] + lamp[0]) as usize];
    assert!(
        (got - Vec3::new(2.0, 3.0, 4.0)).abs().max_element() < 1e-2,
        "lamp pixel {lamp:?}: {got}"
    );
    // Nothing behind the quad: the background is black.
    assert_eq!(image.pixels[0], Vec3::ZERO);
    drop(gpu_scene);
    checked
}

/// The pixel whose centre is nearest to the projection of `p`.
fn pixel_of(camera: &Camera, p: Vec3) -> [u32; 2] {
    let view = View::from_camera(camera, SIZE[0] as f32 / SIZE[1] as f32, 1, 0.0);
    let clip = view.view_proj * Vec4::from((p, 1.0));
    let ndc = clip.truncate() / clip.w;
    [
        ((ndc.x + 1.0) / 2.0 * SIZE[0] as f32) as u32,
        ((ndc.y + 1.0) / 2.0 * SIZE[1] as f32) as u32,
    ]
}

#[test]
fn an_analytic_quad_renders_the_cpu_lookup_pixel_by_pixel() {
    let Some(gpu) = common::gpu("an_analytic_quad_renders_the_cpu_lookup_pixel_by_pixel") else {
        return;
    };
    let linear = write("linear.slf", Precision::F32, linear_in_u());
    let checked = check_against_lookup(&gpu, &linear, 4);
    assert!(checked > 400, "only {checked} pixels on the quad");
    let clusters = write("clusters.slf", Precision::F16, two_clusters());
    check_against_lookup(&gpu, &clusters, 1);
    // terms = 0: the mean alone.
    check_against_lookup(&gpu, &clusters, 0);
    gpu.finish();
}

/// The fraction of a 4×4 grid of film points in pixel (px, py) whose rays hit the SLF quad,
/// or `None` when one of them comes near the lamp (its edges are not the quad's).
fn quad_coverage(camera: &Camera, px: u32, py: u32) -> Option<f32> {
    let aspect = SIZE[0] as f32 / SIZE[1] as f32;
    let mut hits = 0;
    for sy in 0..4 {
        for sx in 0..4 {
            let film = Vec2::new(
                (px as f32 + (sx as f32 + 0.5) / 4.0) / SIZE[0] as f32,
                (py as f32 + (sy as f32 + 0.5) / 4.0) / SIZE[1] as f32,
            );
            let ray = camera.ray(film, aspect);
            let p = ray.origin + ray.dir * (-ray.origin.z / ray.dir.z);
            if p.x > 1.15 && p.y.abs() < 0.35 {
                return None;
            }
            hits += u32::from(p.x.abs() <= 1.0 && p.y.abs() <= 1.0);
        }
    }
    Some(hits as f32 / 16.0)
}

/// Mean |a − b| (averaged over RGB) over `pixels`.
fn mean_difference(a: &[Vec3], b: &[Vec3], pixels: &[usize]) -> f32 {
    let sum: f32 = pixels
        .iter()
        .map(|&i| (a[i] - b[i]).abs().element_sum() / 3.0)
        .sum();
    sum / pixels.len() as f32
}

#[test]
fn msaa_brings_the_quads_edges_to_the_cpu_renders_jittered_rays() {
    let Some(gpu) = common::gpu("msaa_brings_the_quads_edges_to_the_cpu_renders_jittered_rays")
    else {
        return;
    };
    let (samples, note) = msaa_samples(&gpu.device, 4);
    if samples < 4 {
        common::skip("msaa edges", &format!("{note:?}"), false);
        gpu.finish();
        return;
    }
    let path = write("edges.slf", Precision::F32, linear_in_u());
    let mut scene = scene();
    let camera = camera();
    scene.cameras = vec![camera.clone()];
    let reader = SlfReader::open(&path).unwrap();
    let gpu_scene = GpuScene::upload(&gpu.device, &scene, &reader).unwrap();
    let view = View::from_camera(&camera, SIZE[0] as f32 / SIZE[1] as f32, 1, 0.0);
    let render = |samples| {
        render_offscreen_msaa(&gpu.device, &gpu_scene, SIZE, &view, samples)
            .unwrap()
            .hdr
            .pixels
    };
    let (one, four) = (render(1), render(4));
    // The CPU ray caster: 8 rays per pixel jittered by a Sobol sequence (its default).
    // The test writes its `.slf` without the scene's hash: match its shape by name.
    let field = LightField::open(&path, FieldFormat::Compressed, &scene, true).unwrap();
    let cpu = OfflineRenderer::new(&scene, &field, None, 1)
        .unwrap()
        .render(&OfflineParams {
            width: SIZE[0],
            height: SIZE[1],
            spp: 8,
            camera: None,
            seed: 1,
            terms: None,
            max_bounces: 1,
            jitter: true,
        })
        .unwrap()
        .image
        .pixels;
    let (mut edges, mut inside) = (Vec::new(), Vec::new());
    for py in 0..SIZE[1] {
        for px in 0..SIZE[0] {
            let i = (py * SIZE[0] + px) as usize;
            match quad_coverage(&camera, px, py) {
                Some(c) if c > 0.0 && c < 1.0 => edges.push(i),
                Some(1.0) => inside.push(i),
                _ => {}
            }
        }
    }
    assert!(edges.len() > 60, "only {} edge pixels", edges.len());
    // Inside, MSAA changes nothing: every sample of a pixel has the pixel's one shade.
    let interior = mean_difference(&one, &four, &inside);
    assert!(interior < 1e-4, "MSAA changed the interior by {interior}");
    let level = inside
        .iter()
        .map(|&i| cpu[i].element_sum() / 3.0)
        .sum::<f32>()
        / inside.len() as f32;
    let before = mean_difference(&one, &cpu, &edges) / level;
    let after = mean_difference(&four, &cpu, &edges) / level;
    eprintln!(
        "{} edge pixels, mean |GPU − CPU| / interior radiance: {before:.3} at 1× MSAA, \
         {after:.3} at 4×",
        edges.len()
    );
    // One sample per pixel is off by the pixel's uncovered share, ~¼ of the radiance on
    // average; four samples against the CPU's eight stratified rays leave a coverage
    // quantisation of ±⅛ at worst. Measured on lavapipe: 0.295 → 0.067. The bound: under 40%
    // of the one-sample difference, and under 10% of the radiance.
    assert!(
        before > 0.1,
        "at 1× MSAA the edges already agree ({before:.3})"
    );
    assert!(
        after < 0.4 * before && after < 0.1,
        "4× MSAA edges: {after:.3} of the interior radiance against {before:.3} at 1×"
    );
    drop(gpu_scene);
    gpu.finish();
}

#[test]
fn the_cluster_view_shows_each_clusters_colour_and_tone_mapping_matches_the_cpu_curve() {
    let Some(gpu) = common::gpu("the_cluster_view_shows_each_clusters_colour") else {
        return;
    };
    let path = write("clusters-view.slf", Precision::F32, two_clusters());
    let reader = SlfReader::open(&path).unwrap();
    let gpu_scene = GpuScene::upload(&gpu.device, &scene(), &reader).unwrap();
    let camera = camera();
    let aspect = SIZE[0] as f32 / SIZE[1] as f32;
    let view = View::from_camera(&camera, aspect, 1, 0.0).with_mode(Mode::Clusters);
    let frame = render_offscreen_frame(&gpu.device, &gpu_scene, SIZE[0], SIZE[1], &view).unwrap();
    assert_ne!(cluster_color(0), cluster_color(1));
    let mut seen = [0usize; 2];
    for py in 0..SIZE[1] {
        for px in 0..SIZE[0] {
            let Some((uv, _)) = hit(&camera, px, py) else {
                continue;
            };
            // Nearest texel's cluster: the left three columns are cluster 0. Skip the border.
            let column = uv.x * 6.0;
            if (column - 3.0).abs() < 0.05 {
                continue;
            }
            let cluster = u32::from(column >= 3.0);
            let got = frame.hdr.pixels[(py * SIZE[0] + px) as usize];
            let want = cluster_color(cluster);
            assert!(
                (got - want).abs().max_element() < 2e-3,
                "pixel ({px}, {py}): {got}, cluster {cluster} is {want}"
            );
            seen[cluster as usize] += 1;
        }
    }
    assert!(seen[0] > 100 && seen[1] > 100, "{seen:?}");

    // Radiance mode at +1 stop: the RGBA8 output is the CPU tone curve of the HDR pixels.
    let view = View::from_camera(&camera, aspect, 1, 1.0);
    let frame = render_offscreen_frame(&gpu.device, &gpu_scene, SIZE[0], SIZE[1], &view).unwrap();
    for (i, (&hdr, display)) in frame.hdr.pixels.iter().zip(&frame.display).enumerate() {
        let want = tone_map(hdr, 1.0);
        for c in 0..3 {
            assert!(
                (i32::from(display[c]) - i32::from(want[c])).abs() <= 1,
                "pixel {i}: display {display:?}, tone_map({hdr}) = {want:?}"
            );
        }
    }
    // An sRGB output gets the same bytes from the hardware's encoding.
    let mut renderer = Renderer::new(&gpu.device, Format::Rgba8Srgb).unwrap();
    renderer.prepare(SIZE).unwrap();
    let output = Image::new(
        &gpu.device,
        ImageDesc::new_2d(Format::Rgba8Srgb, SIZE).usage(ImageUsage::COLOR_ATTACHMENT),
        "srgb output",
    )
    .unwrap();
    let mut rec = Recorder::new(&gpu.device, "srgb frame").unwrap();
    renderer
        .record(&mut rec, &gpu_scene, &output, &view)
        .unwrap();
    let readback = rec.readback_image(&output).unwrap();
    gpu.device.submit(rec).unwrap();
    let srgb = readback.bytes().unwrap();
    for (i, (hw, shader)) in srgb.chunks_exact(4).zip(&frame.display).enumerate() {
        for c in 0..3 {
            assert!(
                (i32::from(hw[c]) - i32::from(shader[c])).abs() <= 1,
                "pixel {i}: sRGB output {hw:?}, UNORM output {shader:?}"
            );
        }
    }
    assert!(renderer
        .pass_times()
        .unwrap()
        .is_some_and(|t| t.geometry_ms >= 0.0));
    drop((readback, renderer, output, gpu_scene));
    gpu.finish();
}

#[test]
fn a_view_atlas_beyond_the_device_limit_is_an_error_naming_the_shape() {
    let Some(gpu) = common::gpu("a_view_atlas_beyond_the_device_limit") else {
        return;
    };
    // t = 2 tiles of Z + 2 columns each: wider than maxImageDimension3D by a few texels.
    let limit = gpu.device.adapter().max_image_dimension_3d;
    let z = limit / 2;
    let rows = 4;
    let c = Compressed {
        rows,
        columns: z as usize,
        terms: 1,
        clusters: 2,
        mean: vec![0.0; rows * 3],
        cluster_of: vec![0, 1, 0, 1],
        surface: vec![1.0; rows * 3],
        view: vec![0.5; 2 * z as usize * 3],
    };
    let path = write(
        "huge.slf",
        Precision::F16,
        (info("quad", [2, 2], [z, 1], &c), c),
    );
    let reader = SlfReader::open(&path).unwrap();
    let error = match GpuScene::upload(&gpu.device, &scene(), &reader) {
        Ok(_) => panic!("an atlas of {} texels uploaded", 2 * (z + 2)),
        Err(e) => format!("{e:#}"),
    };
    assert!(
        error.contains("\"quad\"")
            && error.contains("view atlas")
            && error.contains("maxImageDimension3D"),
        "{error}"
    );
    gpu.finish();
}
