//! `slfvk bench accuracy`: the two judgements behind `report.md` (the Pareto front and the
//! ranking of knobs) on synthetic points with hand-computed answers, then end to end on the
//! built-in scene with a tiny plan (X×Y 8², Z×W 8×4, one sample): the CSV's columns, errors
//! that fall as k grows, plots and grids that decode as PNGs, a `report.md` whose front and
//! ranking are the ones those functions compute from the rows, a reused ground truth, and a
//! budget that shrinks the plan. CPU only (compression and frames on the CPU); timings are
//! never asserted.

mod common;

use common::shapes::lambertian_sphere_in_white;
use slfvk::bake::plan::{plan, Quality};
use slfvk::bench::accuracy::ladder::{LadderCaps, MIN_STEP};
use slfvk::bench::accuracy::measure::{plan_for, plan_paths, PointResult};
use slfvk::bench::accuracy::outputs::{tradeoffs, write_csv, CSV_COLUMNS};
use slfvk::bench::accuracy::ranking::{pareto_front, rank_steps, Candidate, Step, Tradeoff};
use slfvk::bench::accuracy::report::ranked_steps;
use slfvk::bench::accuracy::report::{report_markdown, ReportContext};
use slfvk::bench::accuracy::reread::{read_csv, report_only, write_context, CONTEXT_FILE};
use slfvk::bench::accuracy::study::ladder_of;
use slfvk::bench::accuracy::sweep::{fit_budget, sweep_points, Setting};
use slfvk::bench::accuracy::truth::TruthDesc;
use slfvk::bench::accuracy::{estimate_costs, run_accuracy, AccuracyParams};
use slfvk::bench::chain::{chain_benchmark, ChainParams};
use slfvk::pipeline::{Backend, DEFAULT_SEED};
use slfvk::scene::builtin::builtin_scene;
use slfvk::slf::settings::SettingsOverrides;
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
        denoise: true,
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

fn at(seconds: f64, error: f64) -> Tradeoff {
    Tradeoff { seconds, error }
}

#[test]
fn the_pareto_front_is_the_hand_computed_one() {
    assert_eq!(pareto_front(&[]), Vec::<usize>::new());
    assert_eq!(pareto_front(&[at(3.0, 0.2)]), [0]);
    // 2 is beaten by 1 (slower and less accurate), 4 by 0 (as fast, less accurate) and 5 by
    // 0 (slower, as accurate); 6 equals 1, and equal points do not beat each other.
    let points = [
        at(1.0, 0.5),
        at(2.0, 0.3),
        at(3.0, 0.4),
        at(4.0, 0.1),
        at(1.0, 0.7),
        at(1.5, 0.5),
        at(2.0, 0.3),
    ];
    assert_eq!(pareto_front(&points), [0, 1, 6, 3]);
    // Listed by time whatever the input order.
    assert_eq!(pareto_front(&[at(4.0, 0.1), at(1.0, 0.5)]), [1, 0]);
}

#[test]
fn the_ranking_takes_each_knobs_best_move_and_orders_them() {
    let step = |knob, point, gain_db: f64, db_per_second: f64| Step {
        knob,
        point,
        gain_db,
        db_per_second,
    };
    assert_eq!(rank_steps(at(10.0, 0.1), &[]), (vec![], vec![]));
    let moves = [
        ("k", 1, at(10.2, 0.05)),       // free, 6.02 dB
        ("k", 2, at(10.4, 0.025)),      // free, 12.04 dB: k's best free move
        ("spp", 3, at(12.0, 0.05)),     // 6.02 dB in 2 s: spp's best paid move
        ("spp", 4, at(20.0, 0.01)),     // 20 dB in 10 s
        ("s", 5, at(11.0, 0.0999)),     // 0.009 dB: noise, never ranked
        ("s", 6, at(10.0, 0.2)),        // worse: never ranked
        ("xy", 7, at(14.0, 0.01)),      // 20 dB in 4 s: the best paid move
        ("zw", 8, at(12.0, 0.05)),      // ties with spp; spp came first
        ("eta", 9, at(10.1, 0.08)),     // free, 1.94 dB
        ("eta", 10, at(15.0, 0.02)),    // 13.98 dB in 5 s
        ("lookup", 11, at(10.5, 0.09)), // extra time exactly 5% of the base's: free
    ];
    let candidates: Vec<Candidate> = moves
        .iter()
        .map(|&(knob, point, tradeoff)| Candidate {
            knob,
            point,
            tradeoff,
        })
        .collect();
    let (paid, free) = rank_steps(at(10.0, 0.1), &candidates);
    let db = |ratio: f64| 20.0 * ratio.log10();
    let close = |a: &[Step], b: &[Step]| {
        a.len() == b.len()
            && a.iter().zip(b).all(|(a, b)| {
                a.knob == b.knob
                    && a.point == b.point
                    && (a.gain_db - b.gain_db).abs() < 1e-9
                    && (a.db_per_second == b.db_per_second
                        || (a.db_per_second - b.db_per_second).abs() < 1e-9)
            })
    };
    let expected_paid = [
        step("xy", 7, db(10.0), db(10.0) / 4.0),
        step("spp", 3, db(2.0), db(2.0) / 2.0),
        step("zw", 8, db(2.0), db(2.0) / 2.0),
        step("eta", 10, db(5.0), db(5.0) / 5.0),
    ];
    assert!(close(&paid, &expected_paid), "{paid:#?}");
    let expected_free = [
        step("k", 2, db(4.0), f64::INFINITY),
        step("eta", 9, db(1.25), f64::INFINITY),
        step("lookup", 11, db(0.1 / 0.09), f64::INFINITY),
    ];
    assert!(close(&free, &expected_free), "{free:#?}");
}

/// `report.md` lists exactly the front and the ranking computed from the rows, and names the
/// most accurate point.
fn assert_report_follows_the_rows(md: &str, results: &[PointResult], base: &Setting) {
    let front = pareto_front(&tradeoffs(results));
    assert!(!front.is_empty());
    let table: Vec<&str> = md
        .lines()
        .skip_while(|l| !l.starts_with("## Pareto front"))
        .filter(|l| l.starts_with("| ") && !l.starts_with("| time"))
        .collect();
    assert_eq!(table.len(), front.len(), "{md}");
    for (row, &i) in table.iter().zip(&front) {
        let setting = results[i].setting.to_string();
        assert!(
            row.ends_with(&format!("| {setting} |")),
            "{row} is not {setting}"
        );
    }
    let (_, paid, free) = ranked_steps(results, base).expect("the base point was measured");
    let numbered = md.lines().filter(|l| {
        l.split_once(". **")
            .is_some_and(|(rank, _)| rank.parse::<usize>().is_ok())
    });
    assert_eq!(numbered.count(), paid.len(), "{md}");
    let free_lines = md.lines().filter(|l| l.starts_with("- **Free**"));
    assert_eq!(free_lines.count(), free.len(), "{md}");
    let most = results
        .iter()
        .min_by(|a, b| a.image_rel_rmse.total_cmp(&b.image_rel_rmse))
        .unwrap();
    assert!(
        md.contains(&format!("Most accurate point: {} (", most.setting)),
        "{md}"
    );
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
    assert_report_follows_the_rows(&md, &report.results, &params.base);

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

/// `bench chain` on a scene with a known answer (a Lambertian sphere of albedo 0.6 in the
/// white environment: L = 0.6 everywhere): the chain's image is right on average and per pixel
/// within the bake's and the truth's noise, with no speckles; a second run reuses the truth.
#[test]
fn the_chain_bench_finds_a_lambertian_sphere_in_white_light_right_and_reuses_its_truth() {
    let scene = lambertian_sphere_in_white(0.6);
    let p = plan(
        &scene,
        Quality::Draft,
        &SettingsOverrides::default(),
        DEFAULT_SEED,
    )
    .unwrap();
    let params = ChainParams {
        width: 32,
        height: 32,
        truth_spp: 256,
        seed: DEFAULT_SEED,
        adaptive: None,
        out: scratch("chain-sphere"),
        progress: false,
        denoise: None,
        reuse_bake: false,
    };
    let cancel = AtomicBool::new(false);
    let report = chain_benchmark(&scene, &p, &params, &cancel).unwrap();
    eprintln!("{report}");
    assert!(report.pixels > 200, "{report}");
    assert_eq!(report.diffuse_pixels, report.pixels, "{report}");
    for errors in [report.raw, report.compressed] {
        assert!(errors.rel_rmse < 0.05, "{report}");
        assert!((errors.mean_ratio - 1.0).abs() < 0.01, "{report}");
        assert_eq!(errors.speckles, 0, "{report}");
    }
    for png in ["truth.png", "raw.png", "chain.png"] {
        assert_eq!(png_size(&params.out.join(png)), (32, 32), "{png}");
    }
    assert!(report.truth_line.contains("computed now"), "{report}");
    let again = chain_benchmark(&scene, &p, &params, &cancel).unwrap();
    assert!(again.truth_line.contains("from the cache"), "{again}");
    assert_eq!(
        again.raw, report.raw,
        "the same bake and truth measure the same"
    );
}

/// The ladder on the built-in scene's plans: it starts at the draft setting, every rung
/// predicts at least 1.5× the bake paths of the one before (and at most 4.5×: one move at a
/// time), and the last rung is the floor rung (paths per cell at the truth's, X×Y and Z×W at
/// their caps), the only one.
#[test]
fn the_ladder_climbs_in_predicted_cost_to_the_floor_rung() {
    let scene = builtin_scene();
    let base = Setting::draft();
    let rungs = ladder_of(&scene, base, 256, DEFAULT_SEED).unwrap();
    assert_eq!(rungs[0], base);
    let cost = |s: &Setting| plan_paths(&plan_for(&scene, s, DEFAULT_SEED).unwrap()) as f64;
    for pair in rungs.windows(2) {
        let ratio = cost(&pair[1]) / cost(&pair[0]);
        assert!(
            (MIN_STEP..=4.5).contains(&ratio),
            "{} → {}: ×{ratio:.2}",
            pair[0],
            pair[1]
        );
    }
    let diffuse_spp = plan_for(&scene, &base, DEFAULT_SEED)
        .unwrap()
        .shapes
        .iter()
        .find(|p| !p.view_dependent)
        .unwrap()
        .settings
        .sampling
        .spp;
    let caps = LadderCaps::new(256, diffuse_spp);
    let last = rungs.last().unwrap();
    assert!(caps.at_floor(last), "the last rung {last} is not the floor");
    assert!(rungs[..rungs.len() - 1].iter().all(|r| !caps.at_floor(r)));
    assert!(last.spp * last.s * last.s >= 256 && diffuse_spp * last.diffuse_scale >= 256);
    assert!(rungs.len() >= 10, "{} rungs", rungs.len());
}

/// `again` (written from the CSV) is `expected` line for line.
fn assert_same_report(again: &str, expected: &str) {
    for (n, (a, e)) in again.lines().zip(expected.lines()).enumerate() {
        assert_eq!(a, e, "line {} of the report written again differs", n + 1);
    }
    assert_eq!(again, expected);
}

/// A point of a synthetic CSV: every figure distinct, so a row mixed up shows.
fn synthetic_point(i: usize, sweep: &'static str, setting: Setting) -> PointResult {
    let x = i as f64 + 1.0;
    PointResult {
        sweep,
        setting,
        bake_paths: 1000 * i as u64 + 7,
        bake_seconds: 0.5 * x * x,
        bake_reused: i % 2 == 1,
        compress_seconds: 0.01 * x,
        frame_ms: 3.0 + 0.1 * x,
        frame_backend: "cpu offline".into(),
        memory_bytes: 4096 * i as u64,
        matrix_rel_rmse: 0.01 / x,
        image_rel_rmse: 0.3 / x.sqrt() + 0.001 * (i as f64).sin().abs(),
        image_psnr_db: 20.0 + x.ln() * 3.0,
        probe_rel_rmse: 0.2 / x,
        probe_psnr_db: 22.0 + x,
        extrapolated: false,
        image: Vec::new(),
    }
}

/// The report written again from a CSV: a small CSV in, the same tables out; a damaged CSV
/// is refused with its file, line and column.
#[test]
fn the_report_is_written_again_from_results_csv_and_a_damaged_csv_is_named() {
    let dir = scratch("report-only");
    let base = Setting::draft();
    let rung = |spp: u32, denoise: bool| Setting {
        spp,
        denoise,
        ..base
    };
    let mut results = Vec::new();
    for (i, spp) in [4, 8, 16].into_iter().enumerate() {
        results.push(synthetic_point(2 * i, "ladder", rung(spp, false)));
        results.push(synthetic_point(2 * i + 1, "ladder", rung(spp, true)));
    }
    let adaptive = Setting {
        adaptive_pct: 16,
        ..base
    };
    results.push(synthetic_point(6, "adaptive", adaptive));
    results.push(synthetic_point(7, "frame", Setting { k: 9, ..base }));
    let mut predicted = synthetic_point(8, "ladder", rung(64, false));
    predicted.extrapolated = true;
    predicted.frame_ms = f64::NAN;
    predicted.image_psnr_db = f64::NAN;
    let extrapolated = vec![predicted];
    let ctx = ReportContext {
        scene: "synthetic".into(),
        base,
        truth_line: "a 4×3 image".into(),
        frame_backend: "cpu offline".into(),
        dropped: vec!["spp 64: skipped".into()],
        cancelled: false,
        grids: vec![("grid_k.png".into(), vec!["k = 1".into(), "truth".into()])],
        elapsed_seconds: 12.5,
        budget_seconds: Some(60.0),
        floor: 0.01,
    };
    write_csv(&dir.join("results.csv"), &results, &extrapolated).unwrap();
    write_context(&dir.join(CONTEXT_FILE), &ctx).unwrap();
    let expected = report_markdown(&results, &extrapolated, &ctx).unwrap();
    let again = report_only(&dir).unwrap();
    assert_same_report(&again, &expected);
    assert_eq!(
        std::fs::read_to_string(dir.join("report.md")).unwrap(),
        expected
    );
    let (read, read_extrapolated) = read_csv(&dir.join("results.csv")).unwrap();
    assert_eq!(read.len(), results.len());
    assert_eq!(read_extrapolated.len(), 1);
    for (a, b) in read.iter().zip(&results) {
        assert_eq!(
            (a.sweep, a.setting, a.bake_paths),
            (b.sweep, b.setting, b.bake_paths)
        );
        assert_eq!(
            a.image_rel_rmse, b.image_rel_rmse,
            "figures are written in full"
        );
    }
    let ladder_table: Vec<&str> = expected
        .lines()
        .skip_while(|l| !l.starts_with("| rung"))
        .skip(2)
        .take_while(|l| l.starts_with("| "))
        .collect();
    assert_eq!(ladder_table.len(), 4, "{expected}");
    assert!(ladder_table[3].contains("| yes |"), "{expected}");
    assert!(expected.contains("**extrapolated**"), "{expected}");
    for file in [
        "error_vs_time.png",
        "time_to_error.png",
        "error_vs_frame.png",
    ] {
        assert_eq!(png_size(&dir.join(file)), (800, 600), "{file}");
    }

    // Damage: a number that is not one, at line 3 (the second row), column 17 (bake_s).
    let csv = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    let mut lines: Vec<String> = csv.lines().map(String::from).collect();
    let mut fields: Vec<String> = lines[2].split(',').map(String::from).collect();
    fields[16] = "fast".into();
    lines[2] = fields.join(",");
    std::fs::write(dir.join("results.csv"), lines.join("\n")).unwrap();
    let err = format!("{:#}", report_only(&dir).unwrap_err());
    assert!(
        err.contains("results.csv") && err.contains("line 3") && err.contains("column 17 (bake_s)"),
        "{err}"
    );
    lines[2] = "1,ladder,4".into();
    std::fs::write(dir.join("results.csv"), lines.join("\n")).unwrap();
    let err = format!("{:#}", report_only(&dir).unwrap_err());
    assert!(err.contains("results.csv: line 3 has 3 columns"), "{err}");
}

/// The whole study, tiny: ladder rungs with their denoised twins, the predicted rest of the
/// ladder, adaptive points, the k × η frame points, and a report that `--report-only` writes
/// again byte for byte.
#[test]
fn the_study_runs_the_ladder_adaptive_and_frame_phases_and_its_report_is_reproducible() {
    let scene = builtin_scene();
    let out = scratch("study");
    let mut params = tiny_params(&[], Some(40.0));
    params.sweeps = None;
    let report = run_accuracy(&scene, &params, &out, &AtomicBool::new(false)).unwrap();
    let sweeps = |name: &str| report.results.iter().filter(|r| r.sweep == name).count();
    let rungs = ladder_of(&scene, params.base, params.truth.spp, params.seed).unwrap();
    let measured = report
        .results
        .iter()
        .filter(|r| r.sweep == "ladder" && !r.setting.denoise)
        .count();
    assert!(measured >= 1, "{}", report.report_md);
    assert!(
        report
            .results
            .iter()
            .any(|r| r.sweep == "ladder" && r.setting.denoise),
        "no denoised twin: {}",
        report.report_md
    );
    // The rungs the budget left are extrapolated, unless the measured ones sit too near the
    // tiny truth's noise floor for a power law (then the report says so and predicts none).
    let no_law = report
        .report_md
        .contains("Too few rungs above the floor to fit a power law");
    if measured >= 2 && no_law {
        assert!(report.extrapolated.is_empty(), "{}", report.report_md);
    } else if measured >= 2 {
        assert_eq!(
            measured + report.extrapolated.len(),
            rungs.len(),
            "{}",
            report.report_md
        );
    }
    assert!(report.extrapolated.iter().all(|r| r.extrapolated));
    let adaptive = |fixed: bool| {
        report
            .results
            .iter()
            .any(|r| r.sweep == "adaptive" && (r.setting.adaptive_pct == 0) == fixed)
    };
    assert!(adaptive(true) && adaptive(false), "{}", report.report_md);
    eprintln!(
        "{measured} rungs, {} extrapolated, {} adaptive, {} frame points",
        report.extrapolated.len(),
        sweeps("adaptive"),
        sweeps("frame")
    );
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("The truth's noise floor"), "{md}");
    assert_same_report(&report_only(&out).unwrap(), &md);
}
