//! Adaptive bakes (`--target-error`, `bake::adaptive`): byte-identical for 1 or 2 threads,
//! resumed and sharded; black cells stop at the minimum batches; and the per-cell error
//! estimate is calibrated on a furnace, whose radiance is known.

mod common;

use common::bake::bake_on_threads;
use common::shapes::{floor_tile_panel, inward_sphere, quad};
use glam::{Vec2, Vec3, Vec4};
use slfvk::bake::adaptive::{
    batch_of, estimate_cell, estimates_per_batch, Adaptive, AdaptiveSummary, DEFAULT_MIN_BATCHES,
    DEFAULT_MIN_BATCH_PATHS,
};
use slfvk::bake::plan::{plan, BakePlan, Quality};
use slfvk::bake::run::{bake, bake_adaptive, raw_header, raw_header_with, BakeOptions, BakeReport};
use slfvk::bake::shard::{assign, Shard};
use slfvk::math::hash_words;
use slfvk::pipeline::inspect::{inspect, FileInfo};
use slfvk::scene::{Material, Scene};
use slfvk::slf::raw::RawReader;
use slfvk::slf::settings::SettingsOverrides;
use slfvk::trace::integrator::Integrator;
use slfvk::trace::sampler::Sampler;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

fn material(albedo: f32, metallic: f32, roughness: f32, emissive: f32) -> Material {
    Material {
        base_color: Vec4::new(albedo, albedo, albedo, 1.0),
        metallic,
        roughness,
        specular: if metallic > 0.0 { 0.5 } else { 0.0 },
        emissive: Vec3::splat(emissive),
        ..Default::default()
    }
}

/// A diffuse floor and a glossy tile (several directions per point) under a small emissive
/// panel facing down: cells of very different noise.
fn small_scene() -> Scene {
    Scene {
        name: "small".into(),
        shapes: floor_tile_panel(0.4),
        materials: vec![
            material(0.7, 0.0, 1.0, 0.0),
            material(0.8, 1.0, 0.4, 0.0),
            material(0.0, 0.0, 1.0, 20.0),
        ],
        ..Default::default()
    }
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("slfvk-adaptive-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("out.slfraw")
}

/// The plan of these tests, on the seed's lat-long map (half of each glossy row below the
/// surface: the shard test's costs rely on it).
fn small_plan(scene: &Scene, x: u32) -> BakePlan {
    let overrides = SettingsOverrides {
        x: Some(x),
        y: Some(x),
        spp: Some(2),
        map: Some(slfvk::math::DirectionMap::LatLong),
        ..Default::default()
    };
    plan(scene, Quality::Draft, &overrides, 7).unwrap()
}

fn options(output: &Path, shard: Option<Shard>) -> BakeOptions {
    BakeOptions {
        output: output.to_path_buf(),
        fresh: true,
        progress: false,
        shard,
    }
}

/// The adaptive settings of these tests: target 10%, batches of at least 4 paths (two
/// estimates of the plans' 2 spp for a one-direction cell: the grouping of estimates into
/// batches is exercised, at an eighth of the default's cost).
fn test_adaptive(scene: &Scene) -> Adaptive {
    Adaptive {
        min_batch_paths: 4,
        ..Adaptive::for_scene(scene, 10.0).unwrap()
    }
}

/// Bakes `plan` adaptively ([`test_adaptive`]) on `threads` threads.
fn bake_on(scene: &Scene, p: &BakePlan, threads: usize, opts: &BakeOptions) -> BakeReport {
    bake_on_threads(scene, p, Some(test_adaptive(scene)), threads, opts)
}

#[test]
fn adaptive_bakes_are_byte_identical_with_one_or_two_threads_and_adapt() {
    let scene = small_scene();
    let p = small_plan(&scene, 8);
    let (one, two, fixed) = (temp("t1"), temp("t2"), temp("fixed"));
    let report = bake_on(&scene, &p, 1, &options(&one, None));
    bake_on(&scene, &p, 2, &options(&two, None));
    assert!(
        std::fs::read(&one).unwrap() == std::fs::read(&two).unwrap(),
        "files differ"
    );
    // Cells took different numbers of batches: some stopped at the minimum, some went on.
    let summary = report.adaptive.expect("an adaptive summary");
    let min = f64::from(DEFAULT_MIN_BATCHES);
    assert!(summary.mean_batches() > min, "{summary:?}");
    assert!(summary.max_batches > DEFAULT_MIN_BATCHES, "{summary:?}");
    assert!(report.paths == summary.paths && summary.paths > 0);
    // The file (format version 2) holds every cell's statistics, which add up to the summary.
    let reader = RawReader::open(&one).unwrap();
    let (mut cells, mut batches) = (0u64, 0u64);
    for shape in 0..reader.header().shapes.len() {
        let stats = reader.cell_stats(shape).unwrap().expect("cell statistics");
        let info = &reader.header().shapes[shape];
        assert_eq!(stats.len(), info.rows() * info.columns());
        cells += stats.batches.iter().filter(|&&b| b > 0).count() as u64;
        batches += stats.batches.iter().map(|&b| u64::from(b)).sum::<u64>();
        assert!(stats
            .relative_error
            .iter()
            .all(|e| e.is_finite() && *e >= 0.0));
    }
    assert_eq!((cells, batches), (summary.cells, summary.batches));
    let record = reader.header().adaptive.expect("the stop rule");
    assert_eq!(record.target, 0.1);
    // `slfvk info`'s per-shape statistics add up to what the bake reported.
    let Ok(FileInfo::Raw(info)) = inspect(&one) else {
        panic!("inspecting {}", one.display());
    };
    let mut all = AdaptiveSummary::default();
    info.stats.iter().for_each(|shape| all.merge(shape));
    let counts = |s: &AdaptiveSummary| (s.cells, s.batches, s.max_batches, s.capped);
    assert_eq!(counts(&all), counts(&summary));
    for q in [0.5, 0.95] {
        let (stored, baked) = (all.error_quantile(q), summary.error_quantile(q));
        // Stored errors are f16 (rounded by ≤ 0.05%): at most one 0.9% bin apart.
        assert!(
            (stored / baked - 1.0).abs() < 0.01,
            "{q}: {stored} vs {baked}"
        );
    }
    // And the adaptive bake is not the fixed one under another name (the settings hash too).
    bake(&scene, &p, &options(&fixed, None), &AtomicBool::new(false)).unwrap();
    assert!(std::fs::read(&one).unwrap() != std::fs::read(&fixed).unwrap());
}

#[test]
fn a_resumed_adaptive_bake_equals_an_uninterrupted_one() {
    let scene = small_scene();
    let p = small_plan(&scene, 32);
    let (whole, resumed) = (temp("whole"), temp("resumed"));
    bake_on(&scene, &p, 2, &options(&whole, None));
    let adaptive = test_adaptive(&scene);
    let cancel = AtomicBool::new(false);
    let partial = slfvk::slf::raw::partial_path(&resumed);
    // Stop once the floor's chunk (1024 rows of 12 bytes, each with 4 bytes of cell
    // statistics) is on disk, then resume.
    let first = std::thread::scope(|scope| {
        scope.spawn(|| {
            while !cancel.load(Ordering::SeqCst) {
                if std::fs::metadata(&partial).map(|m| m.len()).unwrap_or(0) > 16 * 1024 + 64 {
                    cancel.store(true, Ordering::SeqCst);
                }
                std::thread::yield_now();
            }
        });
        let report = bake_adaptive(
            &scene,
            &p,
            &options(&resumed, None),
            Some(adaptive),
            &cancel,
        )
        .unwrap();
        cancel.store(true, Ordering::SeqCst);
        report
    });
    let resume = BakeOptions {
        fresh: false,
        ..options(&resumed, None)
    };
    let second =
        bake_adaptive(&scene, &p, &resume, Some(adaptive), &AtomicBool::new(false)).unwrap();
    assert!(!second.cancelled);
    if first.cancelled && first.rows_computed >= 1024 {
        assert_eq!(second.rows_resumed, 1024, "{first:?} / {second:?}");
    }
    assert!(
        std::fs::read(&whole).unwrap() == std::fs::read(&resumed).unwrap(),
        "resumed file differs"
    );
}

#[test]
fn sharded_adaptive_bakes_merge_into_the_whole_one() {
    let scene = small_scene();
    // The plan carries the rule, so the shards are cut by the adaptive cost, differently
    // than a fixed bake's.
    let fixed = small_plan(&scene, 8);
    let p = BakePlan {
        adaptive: Some(test_adaptive(&scene)),
        ..fixed.clone()
    };
    let cuts = |plan: &BakePlan| {
        (0..3)
            .map(|index| assign(&scene, plan, Shard { index, count: 3 }).unwrap())
            .collect::<Vec<_>>()
    };
    assert_ne!(cuts(&p), cuts(&fixed));
    let whole = temp("shard-whole");
    bake_on(&scene, &p, 2, &options(&whole, None));
    let parts: Vec<PathBuf> = (0..3)
        .map(|index| {
            let part = temp(&format!("shard-{index}"));
            bake_on(
                &scene,
                &p,
                1,
                &options(&part, Some(Shard { index, count: 3 })),
            );
            part
        })
        .collect();
    let merged = temp("shard-merged");
    slfvk::slf::merge::merge(&parts, &merged, &AtomicBool::new(false)).unwrap();
    assert!(
        std::fs::read(&whole).unwrap() == std::fs::read(&merged).unwrap(),
        "the merged shards differ from the whole bake"
    );
}

#[test]
fn black_cells_stop_at_the_minimum_batches() {
    // A floor above a panel that shines down, away from it: the floor sees nothing, every
    // cell is black (the panel's own cells are pure emission, noiseless, and stop at the
    // minimum too).
    let mut scene = small_scene();
    scene.shapes.remove(1);
    scene.shapes[1] = quad(
        "panel",
        1,
        Vec3::new(-0.2, -1.5, -0.2),
        Vec3::X * 0.4,
        Vec3::Z * 0.4,
    );
    scene.materials.remove(1);
    let p = small_plan(&scene, 8);
    let out = temp("black");
    let report = bake_on(&scene, &p, 2, &options(&out, None));
    let summary = report.adaptive.expect("an adaptive summary");
    assert!(summary.cells > 0);
    assert_eq!(summary.max_batches, DEFAULT_MIN_BATCHES, "{summary:?}");
    assert_eq!(summary.error_quantile(1.0), 0.0, "{summary:?}");
}

/// Coverage of the furnace: the fraction of `cells` cells whose error against the known
/// answer is within their estimated 1σ, and the mean batches, when one estimate traces `spp`
/// paths and a batch holds at least `min_batch_paths` (the bake's grouping, `batch_of`).
fn furnace_coverage(spp: u32, min_batch_paths: u32, cells: u32) -> (f64, f64) {
    // Closed emissive Lambertian sphere: L = Le / (1 − a) at every point, in every direction.
    let (albedo, le) = (0.3f32, 1.0f32);
    let truth = le / (1.0 - albedo);
    let scene = Scene {
        name: "furnace".into(),
        shapes: vec![inward_sphere(1.0, 64, 32)],
        materials: vec![material(albedo, 0.0, 1.0, le)],
        ..Default::default()
    };
    let integrator = Integrator::with_max_bounces(&scene, 64);
    let settings = Adaptive {
        min_batch_paths,
        ..Adaptive::for_scene(&scene, 0.7).unwrap()
    };
    let per_batch = estimates_per_batch(&settings, u64::from(spp));
    let (mut within, mut batches) = (0u32, 0u64);
    for cell in 0..cells {
        let triangle = (cell * 7919) % scene.shapes[0].triangles.len() as u32;
        let hit = integrator.tracer.surface(0, triangle, Vec2::new(0.3, 0.3));
        let seed = hash_words(&[3, u64::from(cell)]);
        // As the bake does it: an estimate = spp paths of the cell's one direction from its
        // own scramble, a batch = the mean of `per_batch` of them.
        let estimate = estimate_cell(&settings, |k| {
            batch_of(seed, k, per_batch, |s| {
                let mut sampler = Sampler::new(s);
                let mut sum = Vec3::ZERO;
                for i in 0..spp {
                    sampler.start(i);
                    sum += integrator.radiance_from(&hit, hit.shading_normal, &mut sampler);
                }
                sum / spp as f32
            })
        });
        let error = (estimate.radiance.x - truth).abs() / truth;
        within += u32::from(error <= estimate.relative_error);
        batches += u64::from(estimate.batches);
    }
    let coverage = f64::from(within) / f64::from(cells);
    (coverage, batches as f64 / f64::from(cells))
}

#[test]
fn the_error_estimate_is_calibrated_on_a_furnace() {
    // 1σ covers 68% of a normal mean, 65% of a t with 7 degrees of freedom (the minimum
    // batches); stopping when the spread happens to be small lowers it a little. The binomial
    // spread over 1600 cells is √(0.65·0.35/1600) = 1.2%: ±3 of those around 0.65 gives
    // 0.61..0.69. Cells of 16 spp (a draft wall's) and of 4 spp (a draft glossy cell's)
    // must both be calibrated. Measured over these 1600 cells (coverage, mean batches): with
    // batches of ≥ 32 paths (the default) 0.647, 8.9 at 16 spp and 0.623, 9.9 at 4 spp; with
    // ≥ 16 paths 0.610, 11.9 and 0.565, 14.5; with one 4-path estimate per batch 0.372, 35.1
    // (400 cells): Russian roulette's heavy tail skews small batches' means.
    for spp in [16, 4] {
        let (coverage, mean_batches) = furnace_coverage(spp, DEFAULT_MIN_BATCH_PATHS, 1600);
        eprintln!("furnace, spp {spp}: coverage {coverage:.3}, mean batches {mean_batches:.1}");
        assert!(
            (0.61..=0.69).contains(&coverage),
            "spp {spp}: coverage {coverage:.3} of 1600 cells within their estimated 1σ, mean \
             batches {mean_batches:.1}"
        );
    }
}

#[test]
fn the_plan_carries_the_target_into_the_header_and_the_bake() {
    let scene = small_scene();
    let fixed = small_plan(&scene, 8);
    let planned = fixed.clone().with_target_error(&scene, Some(2.5)).unwrap();
    let text = planned.to_string();
    assert!(
        text.contains("adaptive sampling: target error 2.50% per cell"),
        "{text}"
    );
    assert!(!fixed.to_string().contains("adaptive sampling"));
    // The header's settings hash records the rule; without one it is what it always was.
    let rule = planned.adaptive.expect("a stop rule");
    assert_eq!(
        raw_header(&scene, &planned),
        raw_header_with(&scene, &fixed, Some(&rule))
    );
    assert_eq!(
        raw_header(&scene, &fixed),
        raw_header_with(&scene, &fixed, None)
    );
    assert_ne!(
        raw_header(&scene, &planned).settings_hash,
        raw_header(&scene, &fixed).settings_hash
    );
    assert!(fixed.clone().with_target_error(&scene, Some(0.0)).is_err());
    let none = planned.clone().with_target_error(&scene, None).unwrap();
    assert!(none.adaptive.is_none());
    // `bake` bakes the plan's rule: the same file as `bake_adaptive` given it.
    let cheap = BakePlan {
        adaptive: Some(test_adaptive(&scene)),
        ..fixed
    };
    let (by_plan, explicit) = (temp("by-plan"), temp("explicit"));
    bake(
        &scene,
        &cheap,
        &options(&by_plan, None),
        &AtomicBool::new(false),
    )
    .unwrap();
    bake_on(&scene, &cheap, 2, &options(&explicit, None));
    assert!(std::fs::read(&by_plan).unwrap() == std::fs::read(&explicit).unwrap());
    let header = RawReader::open(&by_plan).unwrap().header().clone();
    assert_eq!(header.adaptive, cheap.adaptive.map(|a| a.record()));
}
