//! The bake end to end on a small scene: determinism across thread counts, a Lambertian
//! shape's radiance equal in every direction above it, and resuming after a stop.

mod common;

use common::bake::bake_on_threads;
use common::shapes::floor_tile_panel;
use glam::{Vec3, Vec4};
use slfvk::bake::plan::{plan, Quality};
use slfvk::bake::run::{bake, BakeOptions};
use slfvk::scene::{Material, Scene};
use slfvk::slf::raw::RawReader;
use slfvk::slf::settings::SettingsOverrides;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// A diffuse floor and a glossy tile under an emissive panel facing down.
fn small_scene() -> Scene {
    let lambert = Material {
        base_color: Vec4::splat(0.7),
        metallic: 0.0,
        roughness: 1.0,
        specular: 0.0,
        ..Default::default()
    };
    let glossy = Material {
        base_color: Vec4::new(0.9, 0.6, 0.3, 1.0),
        metallic: 1.0,
        roughness: 0.4,
        ..Default::default()
    };
    let light = Material {
        emissive: Vec3::splat(4.0),
        base_color: Vec4::ZERO,
        metallic: 0.0,
        specular: 0.0,
        ..Default::default()
    };
    Scene {
        name: "small".into(),
        shapes: floor_tile_panel(1.0),
        materials: vec![lambert, glossy, light],
        ..Default::default()
    }
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("slfvk-bake-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("out.slfraw")
}

fn bake_with(scene: &Scene, overrides: &SettingsOverrides, threads: usize, output: &Path) {
    let p = plan(scene, Quality::Draft, overrides, 7).unwrap();
    let options = BakeOptions {
        output: output.to_path_buf(),
        fresh: true,
        progress: false,
        shard: None,
    };
    bake_on_threads(scene, &p, None, threads, &options);
}

#[test]
fn the_bake_is_bit_identical_with_one_or_two_threads() {
    let scene = small_scene();
    let overrides = SettingsOverrides {
        x: Some(8),
        y: Some(8),
        spp: Some(2),
        ..Default::default()
    };
    let (one, two) = (temp("t1"), temp("t2"));
    bake_with(&scene, &overrides, 1, &one);
    bake_with(&scene, &overrides, 2, &two);
    assert!(
        std::fs::read(&one).unwrap() == std::fs::read(&two).unwrap(),
        "files differ"
    );
}

#[test]
fn a_lambertian_shape_has_the_same_radiance_in_every_direction_above_it() {
    // Without the tile, which would shadow some floor points to a noisy sliver of light.
    let mut scene = small_scene();
    scene.shapes.remove(1);
    scene.shapes[1].material = 2;
    let (single, many) = (temp("single"), temp("many"));
    let base = SettingsOverrides {
        x: Some(4),
        y: Some(4),
        ..Default::default()
    };
    bake_with(
        &scene,
        &SettingsOverrides {
            spp: Some(4096),
            ..base
        },
        2,
        &single,
    );
    bake_with(
        &scene,
        &SettingsOverrides {
            z: Some(8),
            w: Some(4),
            s: Some(1),
            spp: Some(1024),
            ..base
        },
        2,
        &many,
    );
    let one = RawReader::open(&single).unwrap().read_shape(0).unwrap();
    let all = RawReader::open(&many).unwrap().read_shape(0).unwrap();
    let grid = slfvk::math::DirectionGrid {
        z: 8,
        w: 4,
        s: 1,
        map: slfvk::math::DirectionMap::LatLong,
    };
    let mut compared = 0;
    for point in 0..16 {
        let reference = one[point * 3];
        for v in 0..grid.w {
            for u in 0..grid.z {
                if grid.direction(u, v, Vec3::Y).y <= 0.05 {
                    continue; // below (or grazing) the floor, which faces +Y
                }
                let c = grid.column(u, v);
                let got = all[(point * grid.len() + c) * 3];
                assert!(
                    (got - reference).abs() <= 0.1 * reference,
                    "point {point}, direction ({u},{v}): {got} vs {reference}"
                );
                compared += 1;
            }
        }
    }
    assert!(compared > 100);
}

#[test]
fn a_stopped_bake_resumes_to_the_same_file_as_an_uninterrupted_one() {
    let scene = small_scene();
    let overrides = SettingsOverrides {
        x: Some(32),
        y: Some(32),
        spp: Some(2),
        ..Default::default()
    };
    // The same plan (seed 7) as bake_with.
    let p = plan(&scene, Quality::Draft, &overrides, 7).unwrap();
    let (whole, resumed) = (temp("whole"), temp("resumed"));
    bake_with(&scene, &overrides, 2, &whole);
    // Stop the second bake once its partial file holds the floor's chunk (1024 rows of 12
    // bytes: one chunk, the unit the file keeps), then resume it.
    let options = BakeOptions {
        output: resumed.clone(),
        fresh: true,
        progress: false,
        shard: None,
    };
    let cancel = AtomicBool::new(false);
    let partial = slfvk::slf::raw::partial_path(&resumed);
    let first = std::thread::scope(|scope| {
        scope.spawn(|| {
            while !cancel.load(std::sync::atomic::Ordering::SeqCst) {
                if std::fs::metadata(&partial).map(|m| m.len()).unwrap_or(0) > 12 * 1024 + 64 {
                    cancel.store(true, std::sync::atomic::Ordering::SeqCst);
                }
                std::thread::yield_now();
            }
        });
        let report = bake(&scene, &p, &options, &cancel).unwrap();
        cancel.store(true, std::sync::atomic::Ordering::SeqCst);
        report
    });
    let resume = BakeOptions {
        fresh: false,
        ..options
    };
    let second = bake(&scene, &p, &resume, &AtomicBool::new(false)).unwrap();
    assert!(!second.cancelled);
    // Resumption keeps whole chunks: here the floor, when the stop came after it.
    if first.cancelled && first.rows_computed >= 1024 {
        assert_eq!(second.rows_resumed, 1024, "{first:?} / {second:?}");
    }
    assert!(
        std::fs::read(&whole).unwrap() == std::fs::read(&resumed).unwrap(),
        "resumed file differs"
    );
}
