//! `slfvk bench accuracy` end to end on the built-in scene with a tiny plan (X×Y 8², Z×W 8×4,
//! one sample): the CSV's columns, errors that fall as k grows, plots and grids that decode as
//! PNGs, a `report.md` that names a setting, a reused ground truth, and a budget that shrinks
//! the plan. CPU only (compression and frames on the CPU); timings are never asserted.

use slfvk::bench::accuracy::outputs::CSV_COLUMNS;
use slfvk::bench::accuracy::sweep::{fit_budget, sweep_points, Setting};
use slfvk::bench::accuracy::truth::TruthDesc;
use slfvk::bench::accuracy::{estimate_costs, run_accuracy, AccuracyParams};
use slfvk::pipeline::Backend;
use slfvk::scene::builtin::builtin_scene;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("bench_harness")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn tiny_base() -> Setting {
    Setting {
        spp: 1,
        xy: 8,
        z: 8,
        w: 4,
        ..Setting::draft()
    }
}

fn tiny_params(sweeps: &[&str], budget_seconds: Option<f64>) -> AccuracyParams {
    AccuracyParams {
        base: tiny_base(),
        truth: TruthDesc {
            width: 32,
            height: 24,
            spp: 8,
            probes: 64,
            seed: 7,
            max_bounces: 16,
        },
        budget_seconds,
        sweeps: Some(sweeps.iter().map(|s| s.to_string()).collect()),
        compress: Backend::Cpu,
        frame: Backend::Cpu,
        device: None,
        frame_size: [32, 24],
        seed: 7,
        progress: false,
    }
}

/// Decodes a PNG and returns its size.
fn png_size(path: &Path) -> (u32, u32) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap_or_else(|e| panic!("{} is not a PNG: {e}", path.display()));
    let mut buffer = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buffer).unwrap();
    (info.width, info.height)
}

#[test]
fn the_k_sweep_writes_columns_plots_grids_and_a_report_whose_errors_fall_with_k() {
    let scene = builtin_scene();
    let out = scratch("k");
    let cancel = AtomicBool::new(false);
    let params = tiny_params(&["k", "s"], None);
    let report = run_accuracy(&scene, &params, &out, &cancel).unwrap();
    assert!(!report.cancelled);
    assert!(report.dropped.is_empty());

    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header, CSV_COLUMNS);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), report.results.len());
    assert!(rows.iter().all(|r| r.len() == CSV_COLUMNS.len()));
    let column = |name: &str| CSV_COLUMNS.iter().position(|c| *c == name).unwrap();
    assert!(rows.iter().all(|r| r[column("image_psnr_db")]
        .parse::<f64>()
        .unwrap()
        .is_finite()));

    // The synthetic case: one bake, k = 1…9 terms of the same clustering. The matrix error
    // against the bake cannot grow with k (terms are added, never changed).
    let mut by_k: Vec<(u32, f64, f64)> = report
        .results
        .iter()
        .filter(|r| r.setting.s == 1)
        .map(|r| (r.setting.k, r.matrix_rel_rmse, r.image_rel_rmse))
        .collect();
    by_k.sort_by_key(|r| r.0);
    assert_eq!(
        by_k.iter().map(|r| r.0).collect::<Vec<_>>(),
        [1, 2, 3, 4, 5, 7, 9]
    );
    for pair in by_k.windows(2) {
        assert!(
            pair[1].1 <= pair[0].1 * (1.0 + 1e-4) + 1e-7,
            "matrix error rose from k = {} ({:.4e}) to k = {} ({:.4e})",
            pair[0].0,
            pair[0].1,
            pair[1].0,
            pair[1].1
        );
    }
    assert!(
        by_k[6].1 < by_k[0].1,
        "9 terms are no better than 1: {by_k:?}"
    );
    assert!(
        by_k[6].2 <= by_k[0].2,
        "the image error rose with k: {by_k:?}"
    );

    for (file, min_width) in [
        ("error_vs_time.png", 800),
        ("error_vs_memory.png", 800),
        ("fps_vs_k.png", 800),
        ("grid_k.png", 8 * 32),
        ("grid_s.png", 5 * 32),
    ] {
        let (w, h) = png_size(&out.join(file));
        assert!(w >= min_width && h >= 24, "{file} is {w}×{h}");
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("accuracy per second"), "{md}");
    assert!(
        md.contains("k = ") || md.contains("s = "),
        "report.md names no setting:\n{md}"
    );

    // A second run reuses the ground truth and the bakes.
    let again = run_accuracy(&scene, &tiny_params(&["k"], None), &out, &cancel).unwrap();
    assert!(
        again.report_md.contains("from the cache"),
        "{}",
        again.report_md
    );
    assert!(again.results.iter().all(|r| r.bake_reused));
}

#[test]
fn a_budget_shrinks_the_plan() {
    let scene = builtin_scene();
    let points = sweep_points(tiny_base(), None);
    let costs = estimate_costs(&scene, &points, 7, 1e5, 1e-8, 0.1).unwrap();
    let (all, _) = fit_budget(&costs, f64::INFINITY);
    let (some, planned) = fit_budget(&costs, 5.0);
    let kept = |k: &[bool]| k.iter().filter(|&&k| k).count();
    assert_eq!(kept(&all), points.len());
    assert!(kept(&some) < points.len(), "a 5 s budget kept every point");
    assert!(kept(&some) >= 1 && planned <= 5.0 + costs[0].bake_seconds + costs[0].other_seconds);

    // End to end: a budget of zero runs the base point only and lists the rest as left out.
    let out = scratch("budget");
    let report = run_accuracy(
        &scene,
        &tiny_params(&["spp"], Some(0.0)),
        &out,
        &AtomicBool::new(false),
    )
    .unwrap();
    assert_eq!(report.results.len(), 1);
    assert!(!report.dropped.is_empty());
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("left out"), "{md}");
}
