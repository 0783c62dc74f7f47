//! Baking in a test on a thread pool of a chosen size, so determinism tests can compare 1 and
//! 2 threads.

use slfvk::bake::adaptive::Adaptive;
use slfvk::bake::plan::BakePlan;
use slfvk::bake::run::{bake_adaptive, BakeOptions, BakeReport};
use slfvk::scene::Scene;
use std::sync::atomic::AtomicBool;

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
