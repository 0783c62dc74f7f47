//! `slfvk bench rd` end to end on a tiny scene: two metal spheres (roughness 0.25 and 0.45)
//! under a small environment map with a bright patch, planned at draft with X×Y 8² and one
//! sample, on a ladder of k {1, 3} × η {2, 8}. The bench runs; bytes on the GPU grow with k
//! and η and their float maps halve from f32 to f16 (the integer maps stay); fetches follow
//! 4·(3 + 2k); the errors are finite; `--report-only` writes `rd.md` again byte for byte from
//! `results.csv`; a second run reuses both bakes and measures the same; bad input is an error
//! naming the value. CPU only.

mod common;

use common::shapes::sphere;
use common::TempDir;
use glam::{Vec3, Vec4};
use slfvk::bench::rd::{rd_benchmark, read_csv, report_only, RdParams, RdRow, ALL_GLOSSY};
use slfvk::scene::{Environment, EnvironmentMap, Material, Scene};
use slfvk::slf::compressed::Precision;
use slfvk::slf::settings::SettingsOverrides;
use std::process::Command;
use std::sync::atomic::AtomicBool;

fn metal(roughness: f32) -> Material {
    Material {
        name: format!("metal {roughness}"),
        base_color: Vec4::new(0.9, 0.8, 0.7, 1.0),
        metallic: 1.0,
        roughness,
        ..Default::default()
    }
}

/// A 32×16 equirectangular sky: dim blue, a bright warm patch up and to one side, a dark
/// ground, so the spheres' reflections depend on the direction.
fn patchy_sky() -> Environment {
    let (width, height) = (32u32, 16u32);
    let texels = (0..width * height)
        .map(|i| {
            let (x, y) = (i % width, i / width);
            if y >= height / 2 {
                Vec3::splat(0.05)
            } else if (10..14).contains(&x) && (3..6).contains(&y) {
                Vec3::new(40.0, 30.0, 20.0)
            } else {
                Vec3::new(0.3, 0.4, 0.6)
            }
        })
        .collect();
    Environment::Map(EnvironmentMap {
        source: "patchy sky (test)".into(),
        width,
        height,
        scale: 1.0,
        texels,
    })
}

fn two_metal_spheres() -> Scene {
    Scene {
        name: "two metal spheres".into(),
        shapes: vec![
            sphere(Vec3::new(-0.6, 0.0, 0.0), 0.5, 32, 16, 0),
            sphere(Vec3::new(0.6, 0.0, 0.0), 0.5, 32, 16, 1),
        ],
        materials: vec![metal(0.25), metal(0.45)],
        environment: Some(patchy_sky()),
        ..Default::default()
    }
}

fn tiny(out: std::path::PathBuf) -> RdParams {
    RdParams {
        overrides: SettingsOverrides {
            x: Some(8),
            y: Some(8),
            spp: Some(1),
            ..Default::default()
        },
        terms: vec![1, 3],
        clusters: vec![2, 8],
        width: 32,
        height: 32,
        truth_spp: 32,
        ..RdParams::new(out)
    }
}

/// The row of `rows` for (bake, shape, k, η, precision).
fn find<'a>(
    rows: &'a [RdRow],
    bake: &str,
    shape: &str,
    k: u32,
    eta: u32,
    precision: Precision,
) -> &'a RdRow {
    rows.iter()
        .find(|r| {
            r.bake == bake
                && r.shape == shape
                && r.k_asked == k
                && r.eta_asked == eta
                && r.precision == precision
        })
        .unwrap_or_else(|| panic!("no row {bake} {shape} k {k} η {eta} {precision}"))
}

/// ⌈√η⌉.
fn tiles(eta: u32) -> u64 {
    (1..).find(|t: &u64| t * t >= u64::from(eta)).unwrap()
}

#[test]
fn the_bench_measures_bytes_fetches_and_errors_and_its_report_is_reproducible() {
    let dir = TempDir::new("bench-rd");
    let scene = two_metal_spheres();
    let params = tiny(dir.0.clone());
    let cancel = AtomicBool::new(false);
    let report = rd_benchmark(&scene, &params, &cancel).unwrap();
    eprintln!("{report}");
    let rows = read_csv(&dir.file("results.csv")).unwrap();
    assert_eq!(rows, report.rows);
    // 2 bakes × (2 k × 2 η × 2 precisions + the raw bake) × (2 shapes + all).
    assert_eq!(rows.len(), 54);
    for r in rows.iter().filter(|r| r.is_raw()) {
        assert_eq!((r.gpu_bytes, r.fetches_per_pixel), (0, 0), "{r:?}");
        assert!(r.image_rel_rmse > 0.0 && r.image_rel_rmse < 2.0, "{r:?}");
        let compressed = find(&rows, &r.bake, &r.shape, 3, 8, Precision::F32);
        assert_eq!(r.pixels, compressed.pixels, "{r:?}");
    }
    let shapes = ["sphere0", "sphere1", ALL_GLOSSY];
    for bake in ["planner", "latlong"] {
        for shape in shapes {
            for precision in [Precision::F32, Precision::F16] {
                let at = |k, eta| find(&rows, bake, shape, k, eta, precision).gpu_bytes;
                for eta in [2, 8] {
                    assert!(
                        at(3, eta) > at(1, eta),
                        "{bake} {shape} η {eta}: bytes grow with k"
                    );
                }
                for k in [1, 3] {
                    assert!(
                        at(k, 8) > at(k, 2),
                        "{bake} {shape} k {k}: bytes grow with η"
                    );
                }
            }
        }
    }
    for r in rows.iter().filter(|r| !r.is_all_glossy() && !r.is_raw()) {
        let (k, eta) = (r.k.unwrap(), r.eta.unwrap());
        assert_eq!(r.fetches_per_pixel, 4 * (3 + 2 * k), "{r:?}");
        let grid = r.grid.unwrap();
        assert_eq!((grid.x, grid.y), (8, 8), "{r:?}");
        let expected_map = if r.bake == "planner" {
            "reflected"
        } else {
            "latlong"
        };
        assert_eq!(r.map, expected_map, "{r:?}");
        assert!(r.pixels > 20, "{r:?}");
        assert!(r.image_rel_rmse > 0.0 && r.image_rel_rmse < 2.0, "{r:?}");
        assert!(r.matrix_rel_rmse > 0.0 && r.matrix_rel_rmse < 1.0, "{r:?}");
        assert!(r.eq24_error > 0.0, "{r:?}");
        if r.precision == Precision::F32 {
            // The float maps halve at f16; the cluster ids and tile corners (R32UI) stay.
            let f16 = find(
                &rows,
                &r.bake,
                &r.shape,
                r.k_asked,
                r.eta_asked,
                Precision::F16,
            );
            let integers = 4 * (u64::from(grid.x * grid.y) + tiles(eta) * tiles(eta));
            assert_eq!(2 * f16.gpu_bytes, r.gpu_bytes + integers, "{r:?}");
        }
    }
    for r in rows.iter().filter(|r| r.is_all_glossy()) {
        let parts: Vec<&RdRow> = rows
            .iter()
            .filter(|p| {
                !p.is_all_glossy()
                    && p.bake == r.bake
                    && (p.k_asked, p.eta_asked, p.precision)
                        == (r.k_asked, r.eta_asked, r.precision)
            })
            .collect();
        assert_eq!(parts.len(), 2);
        assert_eq!(r.gpu_bytes, parts.iter().map(|p| p.gpu_bytes).sum::<u64>());
        assert_eq!(r.pixels, parts.iter().map(|p| p.pixels).sum::<usize>());
        let (lo, hi) = (
            parts
                .iter()
                .map(|p| p.image_rel_rmse)
                .fold(f64::INFINITY, f64::min),
            parts.iter().map(|p| p.image_rel_rmse).fold(0.0, f64::max),
        );
        assert!(
            r.image_rel_rmse >= lo * 0.999 && r.image_rel_rmse <= hi * 1.001,
            "{r:?}"
        );
    }
    let md = std::fs::read_to_string(dir.file("rd.md")).unwrap();
    assert!(md.contains("## Pareto front: planner"), "{md}");
    assert!(md.contains("## planner against latlong"), "{md}");
    std::fs::remove_file(dir.file("rd.md")).unwrap();
    std::fs::remove_file(dir.file("rd.png")).unwrap();
    let again = report_only(&dir.0).unwrap();
    assert_eq!(again, md);
    assert_eq!(std::fs::read_to_string(dir.file("rd.md")).unwrap(), md);
    assert!(std::fs::metadata(dir.file("rd.png")).unwrap().len() > 1000);
    assert!(
        !dir.file("rd-point.slf").exists(),
        "the scratch .slf is removed"
    );

    // A second run of one point reuses both bakes (and the truth) and measures the same.
    let one = RdParams {
        terms: vec![3],
        clusters: vec![8],
        reuse_bake: true,
        ..tiny(dir.0.clone())
    };
    let second = rd_benchmark(&scene, &one, &cancel).unwrap();
    assert!(second.bakes.iter().all(|b| b.reused), "{second}");
    assert!(second.truth_line.contains("from the cache"), "{second}");
    for r in &second.rows {
        let first = find(
            &rows,
            &r.bake,
            &r.shape,
            r.k_asked,
            r.eta_asked,
            r.precision,
        );
        assert_eq!(r, first);
    }
}

#[test]
fn bad_input_is_an_error_naming_the_value() {
    let dir = TempDir::new("bench-rd-bad");
    let scene = two_metal_spheres();
    let cancel = AtomicBool::new(false);
    let error = |params: RdParams| -> String {
        format!("{:#}", rd_benchmark(&scene, &params, &cancel).unwrap_err())
    };
    let named = RdParams {
        shapes: Some(vec!["sphere7".into()]),
        ..tiny(dir.0.clone())
    };
    let e = error(named);
    assert!(e.contains("\"sphere7\"") && e.contains("sphere0"), "{e}");
    let zero = RdParams {
        clusters: vec![4, 0],
        ..tiny(dir.0.clone())
    };
    assert!(error(zero).contains("η 0"));
    let twice = RdParams {
        terms: vec![2, 2],
        ..tiny(dir.0.clone())
    };
    assert!(error(twice).contains("k 2 is listed twice"));
    // A results.csv that is not bench rd's is refused with its path and line.
    std::fs::write(dir.file("results.csv"), "a,b\n1,2\n").unwrap();
    let e = format!("{:#}", report_only(&dir.0).unwrap_err());
    assert!(e.contains("results.csv: line 1"), "{e}");

    // The command line: exit code 1 and the value named, before any scene is loaded.
    let slfvk = env!("CARGO_BIN_EXE_slfvk");
    let out = dir.file("cli");
    let run = |extra: &[&str]| {
        let output = Command::new(slfvk)
            .args(["bench", "rd", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        (
            output.status.code(),
            String::from_utf8_lossy(&output.stderr).to_string(),
        )
    };
    let (code, stderr) = run(&["--quality", "final"]);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("quality final"), "{stderr}");
    let (code, stderr) = run(&["--terms", "0"]);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("k 0"), "{stderr}");
}
