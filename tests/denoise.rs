//! The texture-space denoiser (`bake::denoise`): charts never bleed into each other, gutter
//! and empty texels follow their rules, denoising a furnace bake lowers its error against the
//! known answer, checker texture detail survives, a firefly is flattened without losing its
//! chart's energy, the bake's error estimate steers the filter, the result is bit-identical on
//! one or two threads, and a denoised bake or `.slf` names itself by its settings hash.

mod common;

use common::shapes::{inward_sphere, lambert};
use common::{Rng, TempDir};
use glam::{Vec2, Vec3, Vec4};
use slfvk::bake::denoise::{
    bake_guides, denoise_raw_file, denoise_shape, denoised_settings_hash, DenoiseParams, ShapeGuide,
};
use slfvk::bake::plan::{plan, BakePlan, Quality};
use slfvk::bake::position_map::{rasterize, PositionMap, PositionMapParams, TexelKind};
use slfvk::bake::run::{bake, BakeOptions};
use slfvk::math::{DirectionGrid, DirectionMap};
use slfvk::pipeline::{
    compress_file, find_or_build_slf, find_or_build_slf_denoised, Backend, CompressOptions,
    Denoise, SlfKey, SlfSource,
};
use slfvk::scene::{Material, Scene, Shape, Texture, TextureRef, Wrap};
use slfvk::slf::compressed::SlfReader;
use slfvk::slf::raw::RawReader;
use slfvk::slf::settings::SettingsOverrides;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// A quad facing +z over UV rectangle `uv0..uv1`, placed in the world at (2u, v, 0): world
/// distances follow UV distances, so only the chart guard can keep two such quads apart.
fn quad(uv0: Vec2, uv1: Vec2, first_vertex: u32) -> (Vec<Vec3>, Vec<Vec2>, Vec<[u32; 3]>) {
    let uvs = vec![uv0, Vec2::new(uv1.x, uv0.y), Vec2::new(uv0.x, uv1.y), uv1];
    let positions = uvs
        .iter()
        .map(|uv| Vec3::new(2.0 * uv.x, uv.y, 0.0))
        .collect();
    let v = first_vertex;
    (
        positions,
        uvs,
        vec![[v, v + 1, v + 2], [v + 1, v + 3, v + 2]],
    )
}

/// One shape made of the quads over `rects`, each its own chart.
fn quads(rects: &[(Vec2, Vec2)]) -> Shape {
    let mut shape = Shape {
        name: "quads".into(),
        ..Default::default()
    };
    for &(uv0, uv1) in rects {
        let (positions, uvs, triangles) = quad(uv0, uv1, shape.positions.len() as u32);
        shape.positions.extend(positions);
        shape.normals.extend(uvs.iter().map(|_| Vec3::Z));
        shape.uv0.extend(uvs);
        shape.triangles.extend(triangles);
    }
    shape
}

fn scene_of(shape: Shape, material: Material, textures: Vec<Texture>) -> Scene {
    Scene {
        name: "denoise-test".into(),
        shapes: vec![shape],
        materials: vec![material],
        textures,
        ..Default::default()
    }
}

fn map_of(scene: &Scene, x: u32, y: u32) -> PositionMap {
    rasterize(&scene.shapes[0], x, y, &PositionMapParams::default()).unwrap()
}

fn one_direction() -> DirectionGrid {
    DirectionGrid {
        z: 1,
        w: 1,
        s: 1,
        map: DirectionMap::LatLong,
    }
}

/// Unit-variance noise: uniform in [−√3, √3].
fn noise(rng: &mut Rng) -> f32 {
    rng.float(-3f32.sqrt(), 3f32.sqrt())
}

fn mean(values: impl Iterator<Item = f32>) -> f32 {
    let values: Vec<f32> = values.collect();
    values.iter().sum::<f32>() / values.len() as f32
}

#[test]
fn two_charts_side_by_side_never_bleed_and_gutter_and_empty_texels_follow_their_chart() {
    // 32×32 texels: covered columns 0..=13 (left chart) and 18..=31 (right), rows 0..=15; the
    // gutter is columns 14, 15 (left's) and 16, 17 (right's), rows 16, 17; rows 18.. are empty.
    // Radiance 1 and 100 ± 10%, world positions, normals and albedo continuous across the gap,
    // and the luminance weight switched off (σ_ℓ huge), so nothing but the chart guard keeps
    // the charts apart: removing it fails this test.
    let left = (Vec2::ZERO, Vec2::new(14.0 / 32.0, 0.5));
    let right = (Vec2::new(18.0 / 32.0, 0.0), Vec2::new(1.0, 0.5));
    let scene = scene_of(quads(&[left, right]), lambert(0.5, 0.0), Vec::new());
    let map = map_of(&scene, 32, 32);
    let params = DenoiseParams {
        sigma_luminance: 1e9,
        ..DenoiseParams::default()
    };
    let guide = ShapeGuide::new(&scene, &scene.shapes[0], &map, one_direction(), &params).unwrap();
    let level = |x: u32| if x < 16 { 1.0 } else { 100.0 };
    let mut rng = Rng(11);
    let mut data = Vec::new();
    for t in 0..32 * 32u32 {
        let (x, kind) = (t % 32, map.kinds[t as usize]);
        let value = match kind {
            TexelKind::Empty => 7.0,
            _ => level(x) * (1.0 + 0.1 * noise(&mut rng)),
        };
        data.extend([value; 3]);
    }
    let out = denoise_shape(&guide, &data, None, &params).unwrap();
    let at = |x: u32, y: u32| out[((y * 32 + x) * 3) as usize];
    let rows = 0..16u32;
    for (x, want) in [(12, 1.0), (13, 1.0), (18, 100.0), (19, 100.0)] {
        let got = mean(rows.clone().map(|y| at(x, y)));
        assert!(
            (got / want - 1.0).abs() < 0.02,
            "column {x} next to the other chart: mean {got:.3}, its chart's level {want}"
        );
    }
    for (x, want) in [(14, 1.0), (15, 1.0), (16, 100.0), (17, 100.0)] {
        assert_eq!(map.kinds[(16 * 32 + x) as usize], TexelKind::Gutter);
        let got = mean(rows.clone().map(|y| at(x, y)));
        assert!(
            (got / want - 1.0).abs() < 0.02,
            "gutter column {x}: mean {got:.3}, its own chart's level {want}"
        );
    }
    assert_eq!(map.kinds[18 * 32], TexelKind::Empty);
    for t in 0..32 * 32usize {
        if map.kinds[t] == TexelKind::Empty {
            assert_eq!(out[t * 3], 7.0, "empty texel {t} changed");
        }
    }
}

/// The closed emissive Lambertian sphere (L = Le / (1 − a) everywhere) and its 32² plan at
/// `spp`.
fn furnace(spp: u32) -> (Scene, BakePlan) {
    let scene = Scene {
        name: "furnace".into(),
        shapes: vec![inward_sphere(1.0, 64, 32)],
        materials: vec![lambert(0.5, 1.0)],
        ..Default::default()
    };
    let overrides = SettingsOverrides {
        x: Some(32),
        y: Some(32),
        spp: Some(spp),
        ..Default::default()
    };
    let p = plan(&scene, Quality::Draft, &overrides, 3).unwrap();
    (scene, p)
}

/// [`furnace`] baked.
fn furnace_bake(dir: &TempDir, spp: u32) -> (Scene, RawReader) {
    let (scene, p) = furnace(spp);
    let raw = dir.file("furnace.slfraw");
    let options = BakeOptions {
        output: raw.clone(),
        fresh: true,
        progress: false,
        shard: None,
    };
    let report = bake(&scene, &p, &options, &AtomicBool::new(false)).unwrap();
    assert!(!report.cancelled);
    let reader = RawReader::open(&raw).unwrap();
    (scene, reader)
}

/// RMSE of the covered texels' red channel against `truth`.
fn covered_rmse(map: &PositionMap, data: &[f32], truth: f32) -> f32 {
    let errors: Vec<f32> = (0..map.kinds.len())
        .filter(|&t| map.kinds[t] == TexelKind::Covered)
        .map(|t| (data[t * 3] - truth).powi(2))
        .collect();
    mean(errors.into_iter()).sqrt()
}

#[test]
fn denoising_a_furnace_bake_lowers_its_error_against_the_known_radiance() {
    let dir = TempDir::new("denoise-furnace");
    let (scene, reader) = furnace_bake(&dir, 4);
    let params = DenoiseParams::default();
    let guides = bake_guides(&scene, reader.header(), &params).unwrap();
    let data = reader.read_shape(0).unwrap();
    let denoised = denoise_shape(&guides[0], &data, None, &params).unwrap();
    let map = map_of(&scene, 32, 32);
    let truth = 1.0 / (1.0 - 0.5);
    let (before, after) = (
        covered_rmse(&map, &data, truth),
        covered_rmse(&map, &denoised, truth),
    );
    eprintln!("furnace 32², 4 spp: RMSE {before:.4} raw, {after:.4} denoised (L = {truth})");
    assert!(before > 0.05, "the raw bake should be noisy: RMSE {before}");
    assert!(
        after < 0.4 * before,
        "denoised RMSE {after:.4} is not below 0.4 × the raw {before:.4}"
    );
    let bias = mean(
        (0..map.kinds.len())
            .filter(|&t| map.kinds[t] == TexelKind::Covered)
            .map(|t| denoised[t * 3]),
    ) - truth;
    assert!(bias.abs() < 0.02 * truth, "denoised mean off by {bias:.4}");
}

/// An 8×8 checker of albedo 0.8 and 0.1 (linear), nearest filtering.
fn checker() -> Texture {
    let texels = (0..64)
        .map(|i| {
            let a = if (i % 8 + i / 8) % 2 == 0 { 0.8 } else { 0.1 };
            Vec4::new(a, a, a, 1.0)
        })
        .collect();
    Texture {
        name: "checker".into(),
        width: 8,
        height: 8,
        texels,
        wrap: [Wrap::Repeat; 2],
        linear: false,
    }
}

#[test]
fn checker_texture_detail_survives_denoising() {
    let mut material = lambert(1.0, 0.0);
    material.base_color_texture = Some(TextureRef {
        texture: 0,
        texcoord: 0,
        transform: glam::Affine2::IDENTITY,
    });
    let shape = quads(&[(Vec2::ZERO, Vec2::ONE)]);
    let scene = scene_of(shape, material, vec![checker()]);
    let map = map_of(&scene, 32, 32);
    let params = DenoiseParams::default();
    let guide = ShapeGuide::new(&scene, &scene.shapes[0], &map, one_direction(), &params).unwrap();
    let albedo = |t: usize| {
        let (x, y) = (t % 32 / 4, t / 32 / 4);
        if (x + y) % 2 == 0 {
            0.8
        } else {
            0.1
        }
    };
    let mut rng = Rng(5);
    let data: Vec<f32> = (0..32 * 32)
        .flat_map(|t| [albedo(t) * (1.0 + 0.3 * noise(&mut rng)); 3])
        .collect();
    let out = denoise_shape(&guide, &data, None, &params).unwrap();
    let relative_error =
        |d: &[f32]| mean((0..32 * 32).map(|t| ((d[t * 3] - albedo(t)) / albedo(t)).powi(2))).sqrt();
    let (before, after) = (relative_error(&data), relative_error(&out));
    eprintln!("checker: relative RMSE {before:.4} raw, {after:.4} denoised");
    assert!(after < 0.4 * before, "{after} vs {before}");
    for t in 0..32 * 32 {
        let ratio = out[t * 3] / albedo(t);
        assert!(
            (0.8..1.25).contains(&ratio),
            "texel {t}: denoised {} for a checker square of {}",
            out[t * 3],
            albedo(t)
        );
    }
}

/// The fraction of cell `column`'s sub-directions above a surface facing +z.
fn coverage_of(grid: DirectionGrid, column: usize) -> f32 {
    let (u, v) = (
        (column % grid.z as usize) as u32,
        (column / grid.z as usize) as u32,
    );
    let above = (0..grid.s * grid.s)
        .filter(|i| {
            grid.sub_direction(u, v, i % grid.s, i / grid.s, grid.s, Vec3::Z)
                .z
                > 0.0
        })
        .count();
    above as f32 / (grid.s * grid.s) as f32
}

/// A quad facing +z with an 8×4 direction grid (s = 2), radiance 1 ± 30% over the part of
/// each cell above the surface, zero below as the bake has it.
fn directional_case() -> (Scene, PositionMap, DirectionGrid, Vec<f32>) {
    let scene = scene_of(
        quads(&[(Vec2::ZERO, Vec2::ONE)]),
        lambert(0.5, 0.0),
        Vec::new(),
    );
    let map = map_of(&scene, 24, 24);
    let grid = DirectionGrid {
        z: 8,
        w: 4,
        s: 2,
        map: DirectionMap::LatLong,
    };
    let mut rng = Rng(9);
    let data = (0..24 * 24 * grid.len())
        .flat_map(|i| {
            let coverage = coverage_of(grid, i % grid.len());
            [coverage * (1.0 + 0.3 * noise(&mut rng)); 3]
        })
        .collect();
    (scene, map, grid, data)
}

#[test]
fn denoising_is_bit_identical_on_one_or_two_threads() {
    let (scene, map, grid, data) = directional_case();
    let params = DenoiseParams {
        view_dependent: true,
        ..DenoiseParams::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let guide = ShapeGuide::new(&scene, &scene.shapes[0], &map, grid, &params).unwrap();
            denoise_shape(&guide, &data, None, &params).unwrap()
        })
    };
    let (one, two) = (run(1), run(2));
    let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
    // One cell: the filter is parallel over texels instead.
    let wall = scene_of(
        quads(&[(Vec2::ZERO, Vec2::ONE)]),
        lambert(0.5, 0.0),
        Vec::new(),
    );
    let wall_map = map_of(&wall, 40, 40);
    let mut rng = Rng(4);
    let wall_data: Vec<f32> = (0..40 * 40 * 3)
        .map(|_| 1.0 + 0.3 * noise(&mut rng))
        .collect();
    let run_wall = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let guide =
                ShapeGuide::new(&wall, &wall.shapes[0], &wall_map, one_direction(), &params)
                    .unwrap();
            denoise_shape(&guide, &wall_data, None, &params).unwrap()
        })
    };
    assert_eq!(bits(&run_wall(1)), bits(&run_wall(2)));
    assert_eq!(bits(&one), bits(&two));
    assert_ne!(bits(&one), bits(&data), "the filter changed nothing");
    for (i, (&d, &o)) in data.iter().zip(&one).enumerate() {
        if d == 0.0 {
            assert_eq!(o, 0.0, "float {i}: a cell below the surface became {o}");
        }
    }
}

#[test]
fn the_bakes_error_estimate_steers_the_filter() {
    let (scene, map, grid, data) = directional_case();
    let params = DenoiseParams {
        view_dependent: true,
        ..DenoiseParams::default()
    };
    let guide = ShapeGuide::new(&scene, &scene.shapes[0], &map, grid, &params).unwrap();
    let plain = denoise_shape(&guide, &data, None, &DenoiseParams::default()).unwrap();
    assert_eq!(
        plain, data,
        "a view-dependent shape was filtered by default"
    );
    let cells = 24 * 24 * grid.len();
    let exact = denoise_shape(&guide, &data, Some(&vec![0.0; cells]), &params).unwrap();
    let noisy = denoise_shape(&guide, &data, Some(&vec![0.3; cells]), &params).unwrap();
    let estimated = denoise_shape(&guide, &data, None, &params).unwrap();
    let change = |out: &[f32]| {
        mean(data.iter().zip(out).map(|(a, b)| (a - b).abs())) / mean(data.iter().copied())
    };
    let (exact, noisy, estimated) = (change(&exact), change(&noisy), change(&estimated));
    eprintln!(
        "mean change: {exact:.4} (error 0), {noisy:.4} (error 30%), {estimated:.4} (estimated)"
    );
    assert!(
        exact < 0.01,
        "a bake said to be exact was changed by {exact}"
    );
    assert!(
        noisy > 0.15,
        "a bake said to be 30% noisy was changed by only {noisy}"
    );
    assert!(
        (estimated / noisy - 1.0).abs() < 0.25,
        "the estimate from the data ({estimated}) should match the true 30% ({noisy})"
    );
    let wrong = denoise_shape(&guide, &data, Some(&[0.0; 3]), &params);
    assert!(wrong.is_err_and(|e| e.to_string().contains("3 relative errors")));
}

#[test]
fn a_firefly_is_flattened_and_its_chart_keeps_its_energy() {
    let scene = scene_of(
        quads(&[(Vec2::ZERO, Vec2::ONE)]),
        lambert(0.5, 0.0),
        Vec::new(),
    );
    let map = map_of(&scene, 16, 16);
    let params = DenoiseParams::default();
    let guide = ShapeGuide::new(&scene, &scene.shapes[0], &map, one_direction(), &params).unwrap();
    let mut rng = Rng(21);
    let mut data: Vec<f32> = (0..16 * 16)
        .flat_map(|_| [1.0 + 0.3 * noise(&mut rng); 3])
        .collect();
    // A path tracer's firefly on a wall of 30% noise: σ_ℓ·σ_rel > 1, so it reads as noise.
    let firefly = 8 * 16 + 7;
    data[firefly * 3..][..3].copy_from_slice(&[50.0; 3]);
    let out = denoise_shape(&guide, &data, None, &params).unwrap();
    let peak = out.iter().copied().fold(0.0, f32::max);
    assert!(peak < 0.1 * 50.0, "the firefly is still {peak}");
    let total = |d: &[f32]| d.iter().map(|&v| f64::from(v)).sum::<f64>();
    let (before, after) = (total(&data), total(&out));
    assert!(
        (after / before - 1.0).abs() < 1e-4,
        "the chart's energy changed from {before} to {after}"
    );
}

#[test]
fn a_denoised_bake_and_its_slf_name_themselves_and_a_foreign_scene_is_refused() {
    let dir = TempDir::new("denoise-files");
    let (scene, reader) = furnace_bake(&dir, 2);
    let params = DenoiseParams::default();
    let raw = reader.path().to_path_buf();
    let out = dir.file("denoised.slfraw");
    let cancel = AtomicBool::new(false);
    denoise_raw_file(&scene, &raw, &out, &params, &cancel).unwrap();
    let denoised = RawReader::open(&out).unwrap();
    let expected_hash = denoised_settings_hash(reader.header().settings_hash, &params);
    assert_eq!(denoised.header().settings_hash, expected_hash);
    assert_ne!(expected_hash, reader.header().settings_hash);
    assert_eq!(denoised.header().shapes, reader.header().shapes);
    let guides = bake_guides(&scene, reader.header(), &params).unwrap();
    let want = denoise_shape(&guides[0], &reader.read_shape(0).unwrap(), None, &params).unwrap();
    assert_eq!(denoised.read_shape(0).unwrap(), want);

    let slf = dir.file("denoised.slf");
    let options = CompressOptions {
        denoise: Some(Denoise {
            scene: Arc::new(scene.clone()),
            params,
        }),
        ..CompressOptions::new(Backend::Cpu)
    };
    compress_file(&raw, &slf, &options, &cancel).unwrap();
    let header = SlfReader::open(&slf).unwrap().header().clone();
    assert_eq!(header.settings_hash, expected_hash);

    let mut other = scene.clone();
    other.materials[0].base_color = Vec4::new(0.4, 0.4, 0.4, 1.0);
    let refused = denoise_raw_file(&other, &raw, &dir.file("x.slfraw"), &params, &cancel);
    let message = format!("{:#}", refused.unwrap_err());
    assert!(
        message.contains("baked from another scene") && message.contains("furnace.slfraw"),
        "{message}"
    );
    let refused = compress_file(
        &raw,
        &dir.file("x.slf"),
        &CompressOptions {
            denoise: Some(Denoise {
                scene: Arc::new(other),
                params,
            }),
            ..CompressOptions::new(Backend::Cpu)
        },
        &cancel,
    );
    assert!(format!("{:#}", refused.unwrap_err()).contains("baked from another scene"));
}

#[test]
fn the_denoised_and_the_plain_slf_have_their_own_cache_keys_and_share_one_raw_bake() {
    let cache = TempDir::new("denoise-cache");
    let (scene, p) = furnace(2);
    let params = DenoiseParams::default();
    let cancel = AtomicBool::new(false);
    let denoised =
        find_or_build_slf_denoised(&scene, None, &p, &cache.0, Some(&params), &cancel).unwrap();
    let key = SlfKey::new(&scene, &p);
    assert!(matches!(denoised, SlfSource::Built(_)), "{denoised:?}");
    assert!(key.denoised(&params).matches(denoised.path()));
    assert!(!key.matches(denoised.path()));
    let raw_bake = cache
        .file(&key.cache_name("builtin"))
        .with_extension("slfraw");
    let baked_at = std::fs::metadata(&raw_bake).unwrap().modified().unwrap();
    let plain = find_or_build_slf(&scene, None, &p, &cache.0, &cancel).unwrap();
    assert!(matches!(plain, SlfSource::Built(_)) && key.matches(plain.path()));
    assert_ne!(plain.path(), denoised.path());
    let raws: Vec<String> = cache
        .entries()
        .into_iter()
        .filter(|e| e.ends_with(".slfraw"))
        .collect();
    assert_eq!(raws.len(), 1, "{:?}", cache.entries());
    assert_eq!(
        std::fs::metadata(&raw_bake).unwrap().modified().unwrap(),
        baked_at,
        "baked again"
    );
    let again =
        find_or_build_slf_denoised(&scene, None, &p, &cache.0, Some(&params), &cancel).unwrap();
    assert_eq!(again, SlfSource::Found(denoised.path().to_path_buf()));
}
