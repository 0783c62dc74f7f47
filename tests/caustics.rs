//! Caustics (issue 15 item 2): where the wall speckles of a Cornell box with metal spheres
//! come from, and what the remedies (`trace::caustics`) do about them.
//!
//! Two measurements, `#[ignore]`d because they trace millions of paths (run them with
//! `cargo test --test caustics -- --ignored --nocapture`; BENCHMARKS.md "Caustics" has their
//! tables): the event table (each wall cell's mean and variance attributed to path signatures)
//! and the remedy comparison (each remedy's wall cells against a long unclamped reference).
//! Both evaluate wall cells exactly as the bake's fixed-spp estimate does (same seeds, same
//! sample indices), on every `stride`-th covered texel of the five walls.
//!
//! `the_observed_terms_of_a_wall_path_sum_to_its_radiance` checks in CI what both rest on (the
//! observer's terms add up to each path's radiance). The other tests: the planner turns the remedy on only where caustic paths exist (a glossy
//! surface that sees a light, a diffuse one), a diffuse-only scene bakes byte-identically with
//! and without it, the clamp's bias on the furnace is bounded and exactly what it reports, and
//! a bake with the remedy (fixed spp and adaptive) is deterministic for the thread count.

mod common;

use common::bake::bake_on_threads;
use glam::Vec3;
use rayon::prelude::*;
use slfvk::bake::adaptive::Adaptive;
use slfvk::bake::plan::{plan, BakePlan, CausticsChoice, Quality};
use slfvk::bake::position_map::TexelKind;
use slfvk::bake::run::{raw_header, BakeOptions};
use slfvk::math::hash_words;
use slfvk::pipeline::load_scene;
use slfvk::scene::Scene;
use slfvk::slf::raw::RawReader;
use slfvk::slf::settings::SettingsOverrides;
use slfvk::trace::caustics::{
    clamped_sum, luminance, CausticRemedy, CellSample, PathEvent, PathObserver,
};
use slfvk::trace::integrator::Integrator;
use slfvk::trace::sampler::Sampler;
use slfvk::trace::tracer::SurfaceHit;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

const WALLS: [&str; 5] = ["floor", "ceiling", "back_wall", "left_wall", "right_wall"];

fn cornell_metal() -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/scenes/cornell-metal.gltf");
    load_scene(Some(&path), None).unwrap()
}

/// One wall cell as the bake sees it: its surface point, the bake's seed for it, and where
/// it lies (shape, texel x, y).
struct WallCell {
    hit: SurfaceHit,
    seed: u64,
    shape: usize,
    xy: (u32, u32),
}

/// Every `stride`-th covered texel of the five walls of `plan` (a 1×1 direction grid each).
fn wall_cells(scene: &Scene, plan: &BakePlan, stride: usize) -> Vec<WallCell> {
    let tracer = slfvk::trace::tracer::Tracer::new(scene);
    let mut cells = Vec::new();
    for (index, p) in plan.shapes.iter().enumerate() {
        if !WALLS.iter().any(|w| p.name.starts_with(w)) {
            continue;
        }
        assert_eq!(
            p.settings.grid.columns(),
            1,
            "{} bakes one direction",
            p.name
        );
        let map = p.position_map(scene).unwrap();
        let covered = (0..map.kinds.len()).filter(|&t| map.kinds[t] == TexelKind::Covered);
        for texel in covered.step_by(stride) {
            let sample = map.samples[texel].unwrap();
            let hit = tracer.surface(p.shape as u32, sample.triangle, sample.barycentric);
            let x = p.settings.grid.x;
            cells.push(WallCell {
                hit: SurfaceHit {
                    position: sample.position,
                    ..hit
                },
                seed: hash_words(&[plan.seed, index as u64, texel as u64, 0]),
                shape: index,
                xy: (texel as u32 % x, texel as u32 / x),
            });
        }
    }
    cells
}

/// The path signature a term is filed under: its own for ≤ 3 scattering vertices, else
/// whether a glossy vertex was on the way.
fn bucket(event: &PathEvent) -> String {
    if event.vertices <= 3 {
        event.signature()
    } else if event.glossy != 0 {
        "≥4 vertices, a G among them".into()
    } else {
        "≥4 vertices, D only".into()
    }
}

/// One sample's terms, luminance per signature.
#[derive(Default)]
struct SampleTerms(BTreeMap<String, f64>);

impl PathObserver for SampleTerms {
    fn term(&mut self, event: PathEvent, value: Vec3) {
        if value != Vec3::ZERO {
            *self.0.entry(bucket(&event)).or_default() += f64::from(luminance(value));
        }
    }
}

/// Per signature over all cells: Σ cell means, Σ cell variances (per sample), fireflies led.
#[derive(Default)]
struct EventTable {
    mean: BTreeMap<String, f64>,
    variance: BTreeMap<String, f64>,
    fireflies: BTreeMap<String, u64>,
    total_mean: f64,
    total_variance: f64,
    samples: u64,
    firefly_samples: u64,
}

impl EventTable {
    /// Adds one cell's samples (luminance per signature, and the total).
    fn add_cell(&mut self, samples: &[(SampleTerms, f64)]) {
        let n = samples.len() as f64;
        let cell_mean = samples.iter().map(|s| s.1).sum::<f64>() / n;
        let cell_sq = samples.iter().map(|s| s.1 * s.1).sum::<f64>() / n;
        self.total_mean += cell_mean;
        self.total_variance += cell_sq - cell_mean * cell_mean;
        self.samples += samples.len() as u64;
        let mut sums: BTreeMap<&str, (f64, f64)> = BTreeMap::new();
        for (terms, total) in samples {
            for (key, &v) in &terms.0 {
                let e = sums.entry(key.as_str()).or_default();
                e.0 += v;
                e.1 += v * v;
            }
            if *total > 10.0 * cell_mean && cell_mean > 0.0 {
                self.firefly_samples += 1;
                let lead = terms.0.iter().max_by(|a, b| a.1.total_cmp(b.1));
                if let Some((key, _)) = lead {
                    *self.fireflies.entry(key.clone()).or_default() += 1;
                }
            }
        }
        for (key, (s, sq)) in sums {
            let m = s / n;
            *self.mean.entry(key.into()).or_default() += m;
            *self.variance.entry(key.into()).or_default() += sq / n - m * m;
        }
    }

    fn print(&self) {
        println!(
            "{:<30} {:>12} {:>16} {:>18}",
            "signature", "share of mean", "share of variance", "fireflies led"
        );
        let mut rows: Vec<_> = self.mean.keys().collect();
        rows.sort_by(|a, b| self.variance[*b].total_cmp(&self.variance[*a]));
        for key in rows {
            println!(
                "{:<30} {:>11.2}% {:>15.2}% {:>18}",
                key,
                100.0 * self.mean[key] / self.total_mean,
                100.0 * self.variance[key] / self.total_variance,
                self.fireflies.get(key).copied().unwrap_or(0)
            );
        }
        println!(
            "(signatures' variances do not add up exactly: covariances; {} samples, {} of them \
             fireflies > 10× their cell's mean)",
            self.samples, self.firefly_samples
        );
    }
}

#[test]
#[ignore = "a measurement: ~1 M paths; BENCHMARKS.md \"Caustics\""]
fn event_table_of_the_wall_cells_of_cornell_metal_at_preview() {
    let scene = cornell_metal();
    let mut p = plan(&scene, Quality::Preview, &SettingsOverrides::default(), 1).unwrap();
    p.set_caustics(CausticsChoice::Off);
    let integrator = p.integrator(&scene).unwrap();
    let cells = wall_cells(&scene, &p, 7);
    let spp = p.shapes[cells[0].shape].settings.sampling.spp;
    let started = Instant::now();
    let mut table = EventTable::default();
    for cell in &cells {
        let mut sampler = Sampler::new(cell.seed);
        let samples: Vec<(SampleTerms, f64)> = (0..spp)
            .map(|i| {
                sampler.start(i);
                let mut terms = SampleTerms::default();
                let dir = cell.hit.shading_normal;
                let l = integrator.observed_radiance_from(&cell.hit, dir, &mut sampler, &mut terms);
                (terms, f64::from(luminance(l)))
            })
            .collect();
        table.add_cell(&samples);
    }
    println!(
        "cornell-metal, preview, {} wall cells × {spp} paths ({:.1} s):",
        cells.len(),
        started.elapsed().as_secs_f64()
    );
    table.print();
    let glossy_variance: f64 = table
        .variance
        .iter()
        .filter(|(k, _)| k.contains('G'))
        .map(|(_, v)| v)
        .sum();
    assert!(glossy_variance > 0.0, "no path through a glossy vertex");
}

/// What the two measurements above rest on, checked in CI at a small size: the observer sees
/// every term the integrator adds, so each path's signature terms sum to its radiance (what
/// the event table splits), and wall paths through the metal spheres are seen as such.
#[test]
fn the_observed_terms_of_a_wall_path_sum_to_its_radiance() {
    let scene = cornell_metal();
    let mut p = plan(&scene, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
    p.set_caustics(CausticsChoice::Off);
    let integrator = p.integrator(&scene).unwrap();
    let cells = wall_cells(&scene, &p, 29);
    let spp = p.shapes[cells[0].shape].settings.sampling.spp;
    let mut glossy_terms = 0;
    for cell in &cells {
        let mut sampler = Sampler::new(cell.seed);
        for i in 0..spp {
            sampler.start(i);
            let mut terms = SampleTerms::default();
            let dir = cell.hit.shading_normal;
            let l = integrator.observed_radiance_from(&cell.hit, dir, &mut sampler, &mut terms);
            let (total, sum) = (f64::from(luminance(l)), terms.0.values().sum::<f64>());
            assert!(
                (total - sum).abs() <= 1e-4 * total.max(1e-3),
                "cell {:?}: radiance {total}, terms {sum}: {:?}",
                cell.xy,
                terms.0
            );
            glossy_terms += terms.0.keys().filter(|k| k.contains('G')).count();
        }
    }
    assert!(
        glossy_terms > 0,
        "no wall path through a glossy vertex in {} cells",
        cells.len()
    );
}

/// A cell's estimate under `remedy` as the bake makes it (`spp` paths from the bake's seed;
/// the clamp over the cell's own samples), in luminance.
fn cell_estimate(integrator: &Integrator<'_>, cell: &WallCell, spp: u32, seed: u64) -> f64 {
    let mut sampler = Sampler::new(seed);
    let dir = cell.hit.shading_normal;
    let samples: Vec<CellSample> = (0..spp)
        .map(|i| {
            sampler.start(i);
            let (total, indirect) = integrator.radiance_split_from(&cell.hit, dir, &mut sampler);
            CellSample { total, indirect }
        })
        .collect();
    let sum = match integrator.caustics.clamp {
        Some(factor) => clamped_sum(&samples, factor).0,
        None => samples.iter().map(|s| s.total).sum(),
    };
    f64::from(luminance(sum)) / f64::from(spp)
}

/// The long reference of a cell: `paths` unclamped paths of an independent seed; its mean
/// luminance and the variance of that mean.
fn reference(integrator: &Integrator<'_>, cell: &WallCell, paths: u32) -> (f64, f64) {
    let mut sampler = Sampler::new(hash_words(&[0x4ef, cell.seed]));
    let dir = cell.hit.shading_normal;
    let (mut sum, mut sq) = (0.0, 0.0);
    for i in 0..paths {
        sampler.start(i);
        let y = f64::from(luminance(integrator.radiance_from(
            &cell.hit,
            dir,
            &mut sampler,
        )));
        sum += y;
        sq += y * y;
    }
    let n = f64::from(paths);
    let mean = sum / n;
    (mean, (sq / n - mean * mean).max(0.0) / n)
}

/// [`reference`] of every cell, kept in the temporary directory between runs (the
/// reference never changes: plain path tracing, fixed seeds).
fn cached_reference(
    integrator: &Integrator<'_>,
    cells: &[WallCell],
    paths: u32,
) -> Vec<(f64, f64)> {
    let file = std::env::temp_dir().join(format!(
        "slfvk-caustics-reference-{}-{paths}.bin",
        cells.len()
    ));
    if let Ok(bytes) = std::fs::read(&file) {
        if bytes.len() == cells.len() * 16 {
            let f = |i: usize| f64::from_le_bytes(bytes[i * 8..i * 8 + 8].try_into().unwrap());
            return (0..cells.len()).map(|i| (f(2 * i), f(2 * i + 1))).collect();
        }
    }
    let truth: Vec<(f64, f64)> = cells
        .par_iter()
        .map(|c| reference(integrator, c, paths))
        .collect();
    let bytes: Vec<u8> = truth
        .iter()
        .flat_map(|t| [t.0, t.1])
        .flat_map(f64::to_le_bytes)
        .collect();
    std::fs::write(&file, bytes).unwrap();
    truth
}

/// One remedy's wall cells against the reference.
struct Comparison {
    seconds: f64,
    rel_rmse: f64,
    speckles: usize,
    bias: f64,
    worst_block: (f64, String),
}

/// `estimates` against `truth` (mean, variance of the mean) over `cells`: the relative RMSE
/// with the reference's own variance taken out, speckles (cells brighter than the reference by
/// more than half of it plus 3 of its standard errors), the mean bias and the worst 13×13
/// texel block's bias (blocks of ≥ 3 cells).
fn compare(
    cells: &[WallCell],
    truth: &[(f64, f64)],
    estimates: &[f64],
    names: &[String],
) -> Comparison {
    let n = cells.len() as f64;
    let mean_ref = truth.iter().map(|t| t.0).sum::<f64>() / n;
    let mse = estimates
        .iter()
        .zip(truth)
        .map(|(e, t)| (e - t.0).powi(2) - t.1)
        .sum::<f64>()
        / n;
    let speckles = estimates
        .iter()
        .zip(truth)
        .filter(|(e, t)| **e > 1.5 * t.0 + 3.0 * t.1.sqrt())
        .count();
    let mut blocks: BTreeMap<(usize, u32, u32), (f64, f64, u32)> = BTreeMap::new();
    for ((cell, e), t) in cells.iter().zip(estimates).zip(truth) {
        let b = blocks
            .entry((cell.shape, cell.xy.0 / 13, cell.xy.1 / 13))
            .or_default();
        b.0 += e;
        b.1 += t.0;
        b.2 += 1;
    }
    let worst_block = blocks
        .iter()
        .filter(|(_, b)| b.2 >= 3 && b.1 > 0.0)
        .map(|(k, b)| {
            (
                b.0 / b.1 - 1.0,
                format!("{} block {},{}", names[k.0], k.1, k.2),
            )
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .unwrap_or((0.0, String::new()));
    Comparison {
        seconds: 0.0,
        rel_rmse: mse.max(0.0).sqrt() / mean_ref,
        speckles,
        bias: estimates.iter().sum::<f64>() / (n * mean_ref) - 1.0,
        worst_block,
    }
}

#[test]
#[ignore = "a measurement: ~50 M paths (the reference cached); BENCHMARKS.md \"Caustics\""]
fn remedies_against_a_long_reference_on_the_walls_of_cornell_metal_at_preview() {
    let scene = cornell_metal();
    let mut p = plan(&scene, Quality::Preview, &SettingsOverrides::default(), 1).unwrap();
    p.set_caustics(CausticsChoice::Off);
    let plain = p.integrator(&scene).unwrap();
    let cells = wall_cells(&scene, &p, 7);
    let names: Vec<String> = p.shapes.iter().map(|s| s.name.clone()).collect();
    let spp = p.shapes[cells[0].shape].settings.sampling.spp;
    let ref_paths = 2048;
    let started = Instant::now();
    let truth = cached_reference(&plain, &cells, ref_paths);
    println!(
        "cornell-metal preview walls: {} cells × {spp} paths; reference {ref_paths} paths per \
         cell ({:.0} s)",
        cells.len(),
        started.elapsed().as_secs_f64()
    );
    let remedy = |clamp: Option<f32>, regularize: Option<f32>| CausticRemedy { clamp, regularize };
    let remedies = [
        ("off", CausticRemedy::OFF, 1),
        ("off, 2× spp", CausticRemedy::OFF, 2),
        ("clamp 4", remedy(Some(4.0), None), 1),
        ("clamp 8", remedy(Some(8.0), None), 1),
        ("clamp 16", remedy(Some(16.0), None), 1),
        ("regularize 0.5", remedy(None, Some(0.5)), 1),
        ("regularize 0.6", remedy(None, Some(0.6)), 1),
        ("regularize 0.8", remedy(None, Some(0.8)), 1),
        ("reg 0.5+clamp 8", remedy(Some(8.0), Some(0.5)), 1),
        ("reg 0.6+clamp 8", remedy(Some(8.0), Some(0.6)), 1),
        ("reg 0.6+clamp 16", remedy(Some(16.0), Some(0.6)), 1),
        ("reg 0.6+clamp 32", remedy(Some(32.0), Some(0.6)), 1),
    ];
    println!(
        "{:<16} {:>8} {:>9} {:>9} {:>9}  worst 13² block",
        "remedy", "time s", "rel RMSE", "speckles", "bias"
    );
    for (name, remedy, times) in remedies {
        let mut integrator = p.integrator(&scene).unwrap();
        integrator.caustics = remedy;
        let started = Instant::now();
        let estimates: Vec<f64> = cells
            .par_iter()
            .map(|c| cell_estimate(&integrator, c, spp * times, c.seed))
            .collect();
        let c = Comparison {
            seconds: started.elapsed().as_secs_f64(),
            ..compare(&cells, &truth, &estimates, &names)
        };
        println!(
            "{:<16} {:>8.2} {:>8.1}% {:>9} {:>+8.2}%  {:+.1}% ({})",
            name,
            c.seconds,
            100.0 * c.rel_rmse,
            c.speckles,
            100.0 * c.bias,
            100.0 * c.worst_block.0,
            c.worst_block.1
        );
    }
}

/// cornell-metal with its metal spheres made Lambertian: a diffuse-only scene.
fn diffuse_cornell() -> Scene {
    let mut scene = cornell_metal();
    for m in &mut scene.materials {
        m.metallic = 0.0;
        m.specular = 0.0;
        m.transmission = 0.0;
    }
    scene
}

/// Small settings for every shape: a bake of cornell-metal in a few seconds.
fn small() -> SettingsOverrides {
    SettingsOverrides {
        x: Some(8),
        y: Some(8),
        z: Some(4),
        w: Some(2),
        s: Some(1),
        spp: Some(4),
        ..Default::default()
    }
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("slfvk-caustics-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("out.slfraw")
}

/// Bakes `scene` at `small()` settings under `choice` with `threads` threads, adaptively to
/// `adaptive_percent` when given; the file's bytes and the plan.
fn bake_small(
    scene: &Scene,
    choice: CausticsChoice,
    threads: usize,
    name: &str,
    adaptive_percent: Option<f32>,
) -> (Vec<u8>, BakePlan) {
    let mut p = plan(scene, Quality::Draft, &small(), 7).unwrap();
    p.set_caustics(choice);
    let output = temp(name);
    let options = BakeOptions {
        output: output.clone(),
        fresh: true,
        progress: false,
        shard: None,
    };
    let adaptive = adaptive_percent.map(|pct| Adaptive::for_scene(scene, pct).unwrap());
    bake_on_threads(scene, &p, adaptive, threads, &options);
    (std::fs::read(&output).unwrap(), p)
}

#[test]
fn the_planner_turns_the_remedy_on_only_where_a_glossy_surface_meets_a_diffuse_one() {
    let metal = plan(
        &cornell_metal(),
        Quality::Preview,
        &SettingsOverrides::default(),
        1,
    )
    .unwrap();
    assert!(metal.effects.caustics);
    assert_eq!(metal.caustics.clamp, Some(16.0));
    assert_eq!(metal.caustics.regularize, Some(0.6));
    let text = metal.to_string();
    assert!(text.contains("caustics on"), "{text}");
    assert!(
        text.contains("caustic remedy: regularise glossy vertices after a diffuse one to roughness ≥ 0.6, then clamp indirect light at 16 × the cell's trimmed mean, because glossy \"silver\""),
        "{text}"
    );
    let diffuse = plan(
        &diffuse_cornell(),
        Quality::Preview,
        &SettingsOverrides::default(),
        1,
    )
    .unwrap();
    assert!(!diffuse.effects.caustics && diffuse.caustics.is_off());
    assert!(
        diffuse
            .to_string()
            .contains("caustic remedy: off: no glossy surface"),
        "{diffuse}"
    );
    let mut off = metal.clone();
    off.set_caustics("off".parse().unwrap());
    assert!(off.caustics.is_off());
    assert!(off
        .to_string()
        .contains("caustic remedy: off: --caustics off"));
    assert!("sometimes".parse::<CausticsChoice>().is_err());
}

#[test]
fn a_diffuse_only_scene_bakes_byte_identically_with_and_without_the_remedy() {
    let scene = diffuse_cornell();
    let (auto, p) = bake_small(&scene, CausticsChoice::Auto, 2, "diffuse-auto", None);
    let (off, _) = bake_small(&scene, CausticsChoice::Off, 2, "diffuse-off", None);
    assert!(p.caustics.is_off());
    assert!(auto == off, "auto and off differ on a diffuse-only scene");
    // Regularisation forced on changes nothing either: no glossy vertex to roughen (its
    // settings hash differs, so compare the rows, not the files).
    let (regularized, _) = bake_small(&scene, CausticsChoice::Regularize, 2, "diffuse-reg", None);
    let rows = |bytes: &[u8], name: &str| {
        let path = temp(name);
        std::fs::write(&path, bytes).unwrap();
        let reader = RawReader::open(&path).unwrap();
        (0..reader.header().shapes.len())
            .map(|i| reader.read_shape(i).unwrap())
            .collect::<Vec<_>>()
    };
    assert!(rows(&regularized, "rows-reg") == rows(&off, "rows-off"));
}

#[test]
fn a_bake_with_the_remedy_is_deterministic_for_the_thread_count_and_keyed_apart() {
    let scene = cornell_metal();
    let (one, p) = bake_small(&scene, CausticsChoice::Auto, 1, "metal-1", None);
    let (two, _) = bake_small(&scene, CausticsChoice::Auto, 2, "metal-2", None);
    assert!(!p.caustics.is_off());
    assert!(one == two, "1 and 2 threads differ");
    // Adaptive: each batch clamps its own samples, still independent of the thread count.
    let (one, _) = bake_small(&scene, CausticsChoice::Auto, 1, "metal-a1", Some(5.0));
    let (two, _) = bake_small(&scene, CausticsChoice::Auto, 2, "metal-a2", Some(5.0));
    assert!(one == two, "adaptive: 1 and 2 threads differ");
    let (_, off) = bake_small(&scene, CausticsChoice::Off, 2, "metal-off", None);
    let with = raw_header(&scene, &p).settings_hash;
    assert_ne!(with, raw_header(&scene, &off).settings_hash);
}

#[test]
fn the_clamp_removes_under_one_percent_of_a_furnace_at_albedo_0_8() {
    // The closed emissive Lambertian sphere: L = 1 / (1 − 0.8) = 5 everywhere; every path's
    // value lies within a small factor of it, so the clamp at 16 × the trimmed mean (module
    // docs) should remove almost nothing: measured on the very samples the bake would take.
    let scene = Scene {
        name: "furnace".into(),
        shapes: vec![common::shapes::inward_sphere(1.0, 64, 32)],
        materials: vec![slfvk::scene::Material {
            name: "lambert".into(),
            base_color: glam::Vec4::new(0.8, 0.8, 0.8, 1.0),
            metallic: 0.0,
            roughness: 1.0,
            specular: 0.0,
            emissive: Vec3::ONE,
            ..Default::default()
        }],
        ..Default::default()
    };
    let mut p = plan(&scene, Quality::Draft, &SettingsOverrides::default(), 7).unwrap();
    assert!(
        p.caustics.is_off(),
        "no glossy surface: {}",
        p.caustics_line
    );
    p.set_caustics(CausticsChoice::Clamp);
    let integrator = p.integrator(&scene).unwrap();
    let factor = p.caustics.clamp.unwrap();
    let (share, mean) = furnace_clamp(&integrator, factor);
    println!(
        "furnace a = 0.8, clamp {factor}: removed {:.4}% of the energy, L = {mean:.4}",
        100.0 * share
    );
    assert!(share < 0.01, "removed {share}");
    assert!((mean - 5.0).abs() < 0.02 * 5.0, "L = {mean}");
    // A tight clamp does cut (the bookkeeping above is exercised): still a bounded share.
    let (tight, _) = furnace_clamp(&integrator, 1.5);
    println!("clamp 1.5: removed {:.3}%", 100.0 * tight);
    assert!(tight > 0.0 && tight < 0.2, "clamp 1.5 removed {tight}");
}

/// The share of the furnace's energy the clamp at `factor` removes from 256 cells of 64
/// paths (the removed luminance [`clamped_sum`] reports, checked against the sums), and the
/// clamped mean radiance.
fn furnace_clamp(integrator: &Integrator<'_>, factor: f32) -> (f64, f64) {
    let shape = &integrator.tracer.scene.shapes[0];
    let (mut kept, mut removed, mut total) = (0.0f64, 0.0f64, 0.0f64);
    for point in 0..256u32 {
        let triangle = (point * 7919) % shape.triangles.len() as u32;
        let hit = integrator
            .tracer
            .surface(0, triangle, glam::Vec2::new(0.3, 0.3));
        let mut sampler = Sampler::new(hash_words(&[3, u64::from(point)]));
        let samples: Vec<CellSample> = (0..64)
            .map(|i| {
                sampler.start(i);
                let dir = hit.shading_normal;
                let (total, indirect) = integrator.radiance_split_from(&hit, dir, &mut sampler);
                CellSample { total, indirect }
            })
            .collect();
        let (sum, cut) = clamped_sum(&samples, factor);
        let all: f64 = samples.iter().map(|s| f64::from(luminance(s.total))).sum();
        let sum = f64::from(luminance(sum));
        assert!(
            (sum + f64::from(cut) - all).abs() <= 1e-4 * all,
            "{sum} + {cut} ≠ {all}"
        );
        kept += sum;
        removed += f64::from(cut);
        total += all;
    }
    (removed / total, kept / (256.0 * 64.0))
}

#[test]
fn a_glossy_shape_that_sees_no_light_leaves_the_remedy_off() {
    // A metal ball inside a closed diffuse shell, the light outside: no caustic path starts
    // at the ball. Without the shell it sees the light and the remedy is on.
    let material = |name: &str, metallic: f32, emissive: f32| slfvk::scene::Material {
        name: name.into(),
        base_color: glam::Vec4::new(0.8, 0.8, 0.8, 1.0),
        metallic,
        roughness: 0.2,
        specular: 0.0,
        emissive: Vec3::splat(emissive),
        ..Default::default()
    };
    let light = slfvk::scene::Shape {
        name: "light".into(),
        material: 2,
        positions: vec![
            Vec3::new(-0.5, 2.0, -0.5),
            Vec3::new(0.5, 2.0, -0.5),
            Vec3::new(0.5, 2.0, 0.5),
            Vec3::new(-0.5, 2.0, 0.5),
        ],
        normals: vec![Vec3::NEG_Y; 4],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
        ..Default::default()
    };
    let ball = common::shapes::sphere(Vec3::ZERO, 0.2, 16, 8, 0);
    let shell = common::shapes::sphere(Vec3::ZERO, 0.5, 32, 16, 1);
    let scene = |shapes: Vec<slfvk::scene::Shape>| Scene {
        name: "hidden ball".into(),
        shapes,
        materials: vec![
            material("metal", 1.0, 0.0),
            material("white", 0.0, 0.0),
            material("light", 0.0, 10.0),
        ],
        ..Default::default()
    };
    let hidden = scene(vec![ball.clone(), shell.clone(), light.clone()]);
    let p = plan(&hidden, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
    assert!(
        p.caustics.is_off() && !p.effects.caustics,
        "{}",
        p.caustics_line
    );
    assert!(
        p.caustics_line
            .contains("off: no glossy surface sees a light"),
        "{}",
        p.caustics_line
    );
    // The shell moved aside (still in the scene as the diffuse receiver).
    let mut aside = shell;
    for v in &mut aside.positions {
        *v += Vec3::new(3.0, 0.0, 0.0);
    }
    let open = scene(vec![ball, aside, light]);
    let p = plan(&open, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
    assert!(!p.caustics.is_off(), "{}", p.caustics_line);
}
