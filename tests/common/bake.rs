//! Baking in a test: on a thread pool of a chosen size, so determinism tests can compare 1 and
//! 2 threads; and the small real bake of the built-in scene that the backend, raster and
//! render tests share.

use slfvk::bake::adaptive::Adaptive;
use slfvk::bake::plan::{plan, BakePlan, Quality};
use slfvk::bake::run::{bake, bake_adaptive, BakeOptions, BakeReport};
use slfvk::scene::builtin::builtin_scene;
use slfvk::scene::Scene;
use slfvk::slf::settings::SettingsOverrides;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// The built-in scene baked at draft into `raw` with `xy`² texels per shape and 1 spp (a few
/// seconds); returns the scene.
pub fn small_builtin_bake(raw: &Path, xy: u32) -> Scene {
    let scene = builtin_scene();
    let overrides = SettingsOverrides {
        x: Some(xy),
        y: Some(xy),
        spp: Some(1),
        ..Default::default()
    };
    let plan = plan(&scene, Quality::Draft, &overrides, 7).unwrap();
    let options = BakeOptions {
        output: raw.to_path_buf(),
        fresh: true,
        progress: false,
        shard: None,
    };
    bake(&scene, &plan, &options, &AtomicBool::new(false)).unwrap();
    scene
}

/// Bakes `plan` (adaptively under `adaptive` when given, else as planned) into
/// `options.output` on `threads` threads; asserts it ran to the end and computed rows.
pub fn bake_on_threads(
    scene: &Scene,
    plan: &BakePlan,
    adaptive: Option<Adaptive>,
    threads: usize,
    options: &BakeOptions,
) -> BakeReport {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let report = pool
        .install(|| bake_adaptive(scene, plan, options, adaptive, &AtomicBool::new(false)))
        .unwrap();
    assert!(!report.cancelled && report.rows_computed > 0);
    report
}
