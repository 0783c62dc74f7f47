//! The raster renderer's background, alpha modes and fallback on lavapipe under validation
//! (`render::raster::background`, `surface.frag`):
//!
//! - an equirectangular environment behind a quad: every background pixel of `render --gpu`
//!   equals the CPU lookup `Environment::radiance` along `Camera::ray` through the pixel
//!   centre, which is also what the offline renderer (`render --slf`, unjittered) shows there;
//!   a pixel may take a neighbouring texel only where its ray lies within rounding of a texel
//!   border (at most 2% of the background pixels);
//! - a uniform environment is the clear colour, exactly; no environment stays black;
//! - alphaMode MASK: a checker alpha texture (through a KHR_texture_transform, times the
//!   factor's alpha) against the cutoff cuts exactly the holes the CPU's `Texture::sample`
//!   predicts at each pixel's ray hit, nearest and bilinear, with each wrap mode (pixels
//!   within 5% of a texel of a check border, or bilinear α within 0.02 of the cutoff, skipped);
//! - alphaMode BLEND: the hashed alpha test covers a fraction α of the pixels (0.5 ± 0.1 over
//!   hundreds of pixels), all at α = 1, none at α = 0, and the same pixels every frame;
//! - a shape the `.slf` lacks is its base colour × the environment's irradiance / π: exactly
//!   base × L under a uniform environment, the CPU twin `fallback_irradiance` under a map.
//!
//! `SLFVK_TEST_FRAMES=DIR` writes every frame as a PNG into DIR, to look at.

mod common;

use glam::{Affine2, Mat4, Vec2, Vec3, Vec4};
use slfvk::render::offline::{FieldFormat, LightField, OfflineParams, OfflineRenderer};
use slfvk::render::raster::{
    fallback_irradiance, irradiance_coefficients, render_offscreen, GpuScene, View,
};
use slfvk::scene::{
    AlphaMode, Camera, Environment, EnvironmentMap, Material, Scene, Shape, Texture, TextureRef,
    Wrap,
};
use slfvk::slf::compressed::{
    write_slf, CompressedShapeInfo, Precision, ShapeFigures, SlfReader, SlfShape,
};
use slfvk::slf::settings::{Compression, Grid, Sampling, ShapeSettings};
use slfvk::slf::Compressed;
use std::path::{Path, PathBuf};

const SIZE: [u32; 2] = [48, 40];

/// The quad x, y ∈ [−1, 1] at z = 0 facing +z, uv = ((x + 1)/2, (1 − y)/2), moved by `offset`.
fn quad(name: &str, material: usize, offset: Vec3) -> Shape {
    let corners = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]].map(Vec2::from);
    Shape {
        name: name.into(),
        material,
        positions: corners
            .iter()
            .map(|c| offset + Vec3::new(c.x, c.y, 0.0))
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

/// The quad in the lower left of the view, the rest sky; the camera looks a little up and to
/// the side, so rows and columns of the map pass through the image.
fn scene(environment: Option<Environment>) -> Scene {
    Scene {
        name: "quad under a sky".into(),
        shapes: vec![quad("quad", 0, Vec3::new(-1.2, -1.0, 0.0))],
        materials: vec![Material::default()],
        environment,
        cameras: vec![camera()],
        ..Default::default()
    }
}

fn camera() -> Camera {
    Camera {
        name: "front".into(),
        world_from_camera: Mat4::from_translation(Vec3::new(0.0, 0.0, 3.0))
            * Mat4::from_rotation_y(0.7)
            * Mat4::from_rotation_x(0.35),
        yfov: 70f32.to_radians(),
        aspect: None,
        znear: 0.1,
        zfar: None,
    }
}

/// A 24×12 map whose texel (x, y) has radiance ((x + 1)/32, (y + 1)/16, 0.5): every texel
/// differs and every value is exact in the f16 HDR target.
fn sky() -> Environment {
    let (w, h) = (24u32, 12u32);
    let texels = (0..w * h)
        .map(|i| Vec3::new((i % w + 1) as f32 / 32.0, (i / w + 1) as f32 / 16.0, 0.5))
        .collect();
    Environment::Map(EnvironmentMap::new("test sky".into(), w, h, texels, 1.0).unwrap())
}

/// A one-texel, view-independent `.slf` for the quad (radiance 0.25).
fn write_slf_file(dir: &common::TempDir) -> PathBuf {
    let c = Compressed {
        rows: 1,
        columns: 1,
        terms: 1,
        clusters: 1,
        mean: vec![0.25; 3],
        cluster_of: vec![0],
        surface: vec![0.0; 3],
        view: vec![0.0; 3],
    };
    let info = CompressedShapeInfo {
        name: "quad".into(),
        settings: ShapeSettings {
            grid: Grid {
                x: 1,
                y: 1,
                z: 1,
                w: 1,
                map: slfvk::math::DirectionMap::LatLong,
            },
            sampling: Sampling { s: 1, spp: 1 },
            compression: Compression { k: 1, clusters: 1 },
        },
    };
    let figures = ShapeFigures {
        memory_bytes: 0,
        raw_bytes: 0,
        compression_ratio: 1.0,
        eq24_error: 0.0,
        relative_rmse: 0.0,
        psnr_db: 0.0,
        f16_relative_rmse: None,
        backend: "test".into(),
        stage_seconds: vec![],
    };
    let path = dir.file("quad.slf");
    let shape = SlfShape {
        info,
        figures,
        data: c,
    };
    write_slf(&path, 1, 2, Precision::F32, &[shape]).unwrap();
    path
}

/// The ray through the centre of pixel (px, py), and whether it misses the quad by a margin
/// (pixels at the quad's edge may be covered either way).
fn background_ray(camera: &Camera, px: u32, py: u32) -> Option<Vec3> {
    let aspect = SIZE[0] as f32 / SIZE[1] as f32;
    let film = Vec2::new(
        (px as f32 + 0.5) / SIZE[0] as f32,
        (py as f32 + 0.5) / SIZE[1] as f32,
    );
    let ray = camera.ray(film, aspect);
    let t = -ray.origin.z / ray.dir.z;
    let p = ray.origin + ray.dir * t - Vec3::new(-1.2, -1.0, 0.0);
    let near_quad = t > 0.0 && p.x.abs() < 1.1 && p.y.abs() < 1.1;
    (!near_quad).then_some(ray.dir)
}

/// Writes `pixels` as `name.png` into `$SLFVK_TEST_FRAMES` when it is set, to look at.
fn keep(name: &str, pixels: &[Vec3]) {
    if let Some(dir) = std::env::var_os("SLFVK_TEST_FRAMES") {
        let image = slfvk::render::image_file::Image {
            width: SIZE[0],
            height: SIZE[1],
            pixels: pixels.to_vec(),
        };
        image
            .write(&Path::new(&dir).join(format!("{name}.png")), 0.0)
            .unwrap();
    }
}

fn gpu_render(gpu: &common::GpuTest, scene: &Scene, slf: &Path) -> Vec<Vec3> {
    let reader = SlfReader::open(slf).unwrap();
    let gpu_scene = GpuScene::upload(&gpu.device, scene, &reader).unwrap();
    let view = View::from_camera(&camera(), SIZE[0] as f32 / SIZE[1] as f32, 1, 0.0);
    let image = render_offscreen(&gpu.device, &gpu_scene, SIZE[0], SIZE[1], &view).unwrap();
    image.pixels
}

#[test]
fn the_background_is_the_environment_as_the_cpu_sees_it() {
    let Some(gpu) = common::gpu("the_background_is_the_environment_as_the_cpu_sees_it") else {
        return;
    };
    let dir = common::TempDir::new("raster-env");
    let slf = write_slf_file(&dir);
    let scene = scene(Some(sky()));
    let Some(Environment::Map(map)) = &scene.environment else {
        unreachable!()
    };
    let gpu_pixels = gpu_render(&gpu, &scene, &slf);
    keep("background-gpu", &gpu_pixels);
    let field = LightField::open(&slf, FieldFormat::Compressed, &scene, true).unwrap();
    let offline = OfflineRenderer::new(&scene, &field, None, 1)
        .unwrap()
        .render(&OfflineParams {
            width: SIZE[0],
            height: SIZE[1],
            spp: 1,
            camera: None,
            seed: 1,
            terms: None,
            max_bounces: 1,
            jitter: false,
        })
        .unwrap();
    keep("background-offline", &offline.image.pixels);
    let camera = camera();
    let (mut checked, mut neighbours) = (0, 0);
    for py in 0..SIZE[1] {
        for px in 0..SIZE[0] {
            let Some(dir) = background_ray(&camera, px, py) else {
                continue;
            };
            let i = (py * SIZE[0] + px) as usize;
            let want = scene.environment.as_ref().unwrap().radiance(dir);
            assert_eq!(offline.image.pixels[i], want, "offline pixel ({px}, {py})");
            let got = gpu_pixels[i];
            checked += 1;
            if got == want {
                continue;
            }
            // Only a neighbouring texel of the CPU's, on a ray within rounding of a border.
            let (x, y) = map.texel_of(dir);
            let near = (0..map.height as usize)
                .flat_map(|ny| (0..map.width as usize).map(move |nx| (nx, ny)))
                .filter(|&(nx, ny)| nx.abs_diff(x) <= 1 && ny.abs_diff(y) <= 1)
                .any(|(nx, ny)| map.texels[ny * map.width as usize + nx] == got);
            assert!(near, "pixel ({px}, {py}) dir {dir}: GPU {got}, CPU {want}");
            neighbours += 1;
        }
    }
    assert!(checked > 1000, "only {checked} background pixels");
    assert!(
        neighbours * 50 <= checked,
        "{neighbours} of {checked} background pixels took a neighbouring texel"
    );
    eprintln!("{checked} background pixels, {neighbours} on a neighbouring texel");
    gpu.finish();
}

#[test]
fn a_uniform_environment_is_the_clear_colour_and_none_stays_black() {
    let Some(gpu) = common::gpu("a_uniform_environment_is_the_clear_colour") else {
        return;
    };
    let dir = common::TempDir::new("raster-uniform");
    let slf = write_slf_file(&dir);
    let camera = camera();
    for (environment, want) in [
        (
            Some(Environment::Uniform(Vec3::new(0.75, 1.5, 3.0))),
            Vec3::new(0.75, 1.5, 3.0),
        ),
        (None, Vec3::ZERO),
    ] {
        let pixels = gpu_render(&gpu, &scene(environment), &slf);
        let background = (0..SIZE[0] * SIZE[1])
            .filter(|i| background_ray(&camera, i % SIZE[0], i / SIZE[0]).is_some())
            .map(|i| pixels[i as usize]);
        let mut count = 0;
        for got in background {
            assert_eq!(got, want);
            count += 1;
        }
        assert!(count > 1000, "{count} background pixels");
    }
    gpu.finish();
}

const SKY: Vec3 = Vec3::new(0.75, 1.5, 3.0);

/// The quad at the origin seen straight on, under a uniform sky, with `material`.
fn alpha_scene(material: Material, textures: Vec<Texture>) -> (Scene, Camera) {
    let camera = Camera {
        name: "front".into(),
        world_from_camera: Mat4::from_translation(Vec3::new(0.1, -0.05, 2.2)),
        yfov: 60f32.to_radians(),
        aspect: None,
        znear: 0.1,
        zfar: Some(10.0),
    };
    let scene = Scene {
        name: "alpha quad".into(),
        shapes: vec![quad("quad", 0, Vec3::ZERO)],
        materials: vec![material],
        textures,
        environment: Some(Environment::Uniform(SKY)),
        cameras: vec![camera.clone()],
        ..Default::default()
    };
    (scene, camera)
}

/// The quad's uv where the ray through the centre of pixel (px, py) meets it, inside by a
/// margin.
fn quad_uv(camera: &Camera, px: u32, py: u32) -> Option<Vec2> {
    let aspect = SIZE[0] as f32 / SIZE[1] as f32;
    let film = Vec2::new(
        (px as f32 + 0.5) / SIZE[0] as f32,
        (py as f32 + 0.5) / SIZE[1] as f32,
    );
    let ray = camera.ray(film, aspect);
    let p = ray.origin + ray.dir * (-ray.origin.z / ray.dir.z);
    (p.x.abs() < 0.97 && p.y.abs() < 0.97).then(|| Vec2::new((p.x + 1.0) / 2.0, (1.0 - p.y) / 2.0))
}

fn render_alpha(gpu: &common::GpuTest, slf: &Path, scene: &Scene, camera: &Camera) -> Vec<Vec3> {
    let reader = SlfReader::open(slf).unwrap();
    let gpu_scene = GpuScene::upload(&gpu.device, scene, &reader).unwrap();
    let view = View::from_camera(camera, SIZE[0] as f32 / SIZE[1] as f32, 1, 0.0);
    let image = render_offscreen(&gpu.device, &gpu_scene, SIZE[0], SIZE[1], &view).unwrap();
    let again = render_offscreen(&gpu.device, &gpu_scene, SIZE[0], SIZE[1], &view).unwrap();
    assert_eq!(image.pixels, again.pixels, "the same frame twice");
    image.pixels
}

#[test]
fn alpha_mask_cuts_the_holes_the_cpu_texture_lookup_predicts() {
    let Some(gpu) = common::gpu("alpha_mask_cuts_the_holes_the_cpu_texture_lookup_predicts") else {
        return;
    };
    let dir = common::TempDir::new("raster-mask");
    let slf = write_slf_file(&dir);
    // Nearest (repeat × mirrored repeat) and bilinear (clamp × repeat) lookups.
    for (linear, wrap) in [
        (false, [Wrap::Repeat, Wrap::MirroredRepeat]),
        (true, [Wrap::ClampToEdge, Wrap::Repeat]),
    ] {
        let (holes, covered) = check_mask(&gpu, &slf, linear, wrap);
        assert!(
            holes > 200 && covered > 200,
            "linear {linear}: {holes} holes, {covered} covered pixels"
        );
    }
    gpu.finish();
}

/// Renders the quad with a checker alpha texture and the cutoff 0.6, asserts every pixel the
/// CPU lookup decides clearly, and returns the (hole, covered) pixel counts.
fn check_mask(gpu: &common::GpuTest, slf: &Path, linear: bool, wrap: [Wrap; 2]) -> (u32, u32) {
    // 4×4 checks of alpha 1 and 0.5; × factor 0.8 → 0.8 (covered) or 0.4 (< 0.6: a hole).
    let texels = (0..16)
        .map(|i| {
            let alpha = if (i % 4 + i / 4) % 2 == 0 { 1.0 } else { 0.5 };
            Vec4::new(1.0, 1.0, 1.0, alpha)
        })
        .collect();
    let checker = Texture {
        name: "checker".into(),
        width: 4,
        height: 4,
        texels,
        wrap,
        linear,
    };
    let reference = TextureRef {
        texture: 0,
        texcoord: 0,
        transform: Affine2::from_scale_angle_translation(
            Vec2::new(1.5, 1.25),
            0.3,
            Vec2::new(0.1, -0.2),
        ),
    };
    let material = Material {
        base_color: Vec4::new(1.0, 1.0, 1.0, 0.8),
        base_color_texture: Some(reference),
        alpha_mode: AlphaMode::Mask(0.6),
        ..Default::default()
    };
    let (scene, camera) = alpha_scene(material, vec![checker.clone()]);
    let pixels = render_alpha(gpu, slf, &scene, &camera);
    keep(&format!("alpha-mask-linear-{linear}"), &pixels);
    let (mut holes, mut covered) = (0, 0);
    for py in 0..SIZE[1] {
        for px in 0..SIZE[0] {
            let Some(uv) = quad_uv(&camera, px, py) else {
                continue;
            };
            let alpha = 0.8 * checker.sample(reference.uv(uv, uv)).w;
            // Skip what rounding may decide either way: a check border (nearest), an α
            // within 0.02 of the cutoff (bilinear).
            let t = reference.uv(uv, uv) * 4.0;
            let border = |c: f32| (c - c.round()).abs() < 0.05;
            let unclear = if linear {
                (alpha - 0.6).abs() < 0.02
            } else {
                border(t.x) || border(t.y)
            };
            if unclear {
                continue;
            }
            let want = if alpha >= 0.6 { Vec3::splat(0.25) } else { SKY };
            let got = pixels[(py * SIZE[0] + px) as usize];
            assert_eq!(
                got, want,
                "linear {linear}: pixel ({px}, {py}) uv {uv}: α {alpha}"
            );
            if alpha >= 0.6 {
                covered += 1;
            } else {
                holes += 1;
            }
        }
    }
    (holes, covered)
}

#[test]
fn alpha_blend_covers_a_fraction_alpha_of_the_pixels_the_same_every_frame() {
    let Some(gpu) = common::gpu("alpha_blend_covers_a_fraction_alpha_of_the_pixels") else {
        return;
    };
    let dir = common::TempDir::new("raster-blend");
    let slf = write_slf_file(&dir);
    for (alpha, low, high) in [(0.5, 0.4, 0.6), (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)] {
        let material = Material {
            base_color: Vec4::new(1.0, 1.0, 1.0, alpha),
            alpha_mode: AlphaMode::Blend,
            ..Default::default()
        };
        let (scene, camera) = alpha_scene(material, vec![]);
        let pixels = render_alpha(&gpu, &slf, &scene, &camera);
        keep(&format!("alpha-blend-{alpha}"), &pixels);
        let (mut on_quad, mut covered) = (0, 0);
        for py in 0..SIZE[1] {
            for px in 0..SIZE[0] {
                if quad_uv(&camera, px, py).is_none() {
                    continue;
                }
                let got = pixels[(py * SIZE[0] + px) as usize];
                assert!(
                    got == Vec3::splat(0.25) || got == SKY,
                    "pixel ({px}, {py}): {got}"
                );
                on_quad += 1;
                covered += usize::from(got == Vec3::splat(0.25));
            }
        }
        let fraction = covered as f32 / on_quad as f32;
        assert!(on_quad > 500, "{on_quad} pixels on the quad");
        assert!(
            (low..=high).contains(&fraction),
            "α {alpha}: {covered} of {on_quad} pixels covered"
        );
        eprintln!("α {alpha}: {covered} of {on_quad} pixels covered");
    }
    gpu.finish();
}

#[test]
fn a_shape_the_slf_lacks_is_its_base_colour_lit_by_the_environment() {
    let Some(gpu) = common::gpu("a_shape_the_slf_lacks_is_its_base_colour_lit_by_the_environment")
    else {
        return;
    };
    let dir = common::TempDir::new("raster-fallback");
    let slf = write_slf_file(&dir);
    let base = Vec3::new(0.5, 0.25, 1.0);
    // A 2×2 colour checker, nearest: the base colour is factor × texture.
    let checks = [
        Vec4::ONE,
        Vec4::new(0.5, 1.0, 0.25, 1.0),
        Vec4::new(0.25, 0.5, 1.0, 1.0),
        Vec4::new(1.0, 0.125, 0.5, 1.0),
    ];
    let texture = Texture {
        name: "colours".into(),
        width: 2,
        height: 2,
        texels: checks.to_vec(),
        wrap: [Wrap::Repeat; 2],
        linear: false,
    };
    let reference = TextureRef {
        texture: 0,
        texcoord: 0,
        transform: Affine2::IDENTITY,
    };
    let material = Material {
        base_color: Vec4::from((base, 1.0)),
        base_color_texture: Some(reference),
        ..Default::default()
    };
    for environment in [Environment::Uniform(SKY), sky()] {
        let (mut scene, camera) = alpha_scene(material.clone(), vec![texture.clone()]);
        scene.shapes[0].name = "not baked".into();
        scene.environment = Some(environment.clone());
        let reader = SlfReader::open(&slf).unwrap();
        let gpu_scene = GpuScene::upload(&gpu.device, &scene, &reader).unwrap();
        assert_eq!(gpu_scene.plain_shapes(), ["not baked"]);
        drop(gpu_scene);
        let pixels = render_alpha(&gpu, &slf, &scene, &camera);
        let kind = match environment {
            Environment::Uniform(_) => "uniform",
            Environment::Map(_) => "map",
        };
        keep(&format!("fallback-{kind}"), &pixels);
        // The quad faces +z, towards the camera.
        let light = fallback_irradiance(&irradiance_coefficients(&environment), Vec3::Z);
        if matches!(environment, Environment::Uniform(_)) {
            assert!((light - SKY).abs().max_element() < 1e-5, "{light}");
        }
        let mut checked = 0;
        for py in 0..SIZE[1] {
            for px in 0..SIZE[0] {
                let Some(uv) = quad_uv(&camera, px, py) else {
                    continue;
                };
                if ((uv - Vec2::splat(0.5)).abs()).min_element() < 0.03 {
                    continue; // at a check border
                }
                let want = base * texture.sample(reference.uv(uv, uv)).truncate() * light;
                let got = pixels[(py * SIZE[0] + px) as usize];
                // f16 HDR target: 2⁻¹¹ relative.
                let tolerance = 1e-3 * want.max_element();
                assert!(
                    (got - want).abs().max_element() <= tolerance,
                    "{kind}: pixel ({px}, {py}) uv {uv}: GPU {got}, CPU {want}"
                );
                checked += 1;
            }
        }
        assert!(checked > 500, "{checked} pixels");
    }
    gpu.finish();
}
