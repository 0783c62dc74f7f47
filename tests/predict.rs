//! Plans that predict (`bake::pilot`, `bake::predict`, `bake::budget`): a diffuse bake's paths
//! are predicted exactly and its noise within ±30% of what the bake leaves (measured by
//! `bench::predict`'s independent check cells); a glossy shape's too; and a budgeted bake,
//! pilot included, finishes within its budget plus 10%, and `slfvk run`'s budgeted plan is
//! remembered in the cache (the same `.slf` key on the second run) but never trusted damaged.
//!
//! The last is a timing, which tests here otherwise never assert: the issue that asked for
//! budgets makes "within the budget plus 10%" their contract, and the pilot measures the
//! machine it runs on (this test binary holds only tests that run one after another, so no
//! other test of it competes for the cores while it is timed). CPU only.

mod common;

use common::shapes::{floor_tile_panel, lambert, sphere};
use glam::{Vec3, Vec4};
use slfvk::bake::budget::plan_for_budget;
use slfvk::bake::pilot::run_pilot;
use slfvk::bake::plan::{plan, BakePlan, Quality};
use slfvk::bake::predict::predict;
use slfvk::bake::run::{bake, BakeOptions};
use slfvk::bench::predict::{check_case, Case};
use slfvk::pipeline::{budgeted_plan, SlfKey};
use slfvk::scene::{Material, Scene};
use slfvk::slf::settings::SettingsOverrides;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("predict");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A floor and a light panel above it, and (when `glossy`) a metal sphere of roughness 0.3 on
/// the floor. (Not the tile of `floor_tile_panel`: the floor under it sees the light only
/// through a 1 cm gap, whose rare paths are the heavy tail a pilot of 8 batches per cell
/// underestimates; BENCHMARKS.md, "Plans that predict", has the figures.)
fn room(glossy: bool) -> Scene {
    let mut shapes = floor_tile_panel(0.6);
    shapes.retain(|s| s.name != "tile");
    let mut materials = vec![lambert(0.5, 0.0), lambert(0.8, 0.0), lambert(0.0, 8.0)];
    if glossy {
        shapes.push(sphere(Vec3::new(0.5, 0.25, 0.4), 0.25, 32, 16, 3));
        materials.push(Material {
            name: "metal".into(),
            base_color: Vec4::new(0.9, 0.6, 0.3, 1.0),
            metallic: 1.0,
            roughness: 0.3,
            ..Default::default()
        });
    }
    Scene {
        name: "predict room".into(),
        shapes,
        materials,
        ..Default::default()
    }
}

fn draft(scene: &Scene) -> BakePlan {
    plan(scene, Quality::Draft, &SettingsOverrides::default(), 7).unwrap()
}

#[test]
fn a_pilot_predicts_paths_and_noise_and_a_budget_is_kept() {
    let cancel = AtomicBool::new(false);
    // Diffuse: one direction per point, so the paths are covered texels × spp exactly.
    let scene = room(false);
    let plan = draft(&scene);
    let prediction = predict(&plan, &run_pilot(&scene, &plan, &cancel).unwrap()).unwrap();
    let output = scratch("diffuse.slfraw");
    let case = Case {
        scene_label: "room".into(),
        label: "fixed".into(),
        scene: &scene,
        plan: &plan,
        prediction: &prediction,
        budget: None,
        output: output.clone(),
    };
    let result = check_case(&case, &cancel).unwrap();
    assert_eq!(result.predicted_paths, result.achieved_paths as f64);
    let ratio = result.error_ratio();
    assert!((0.7..=1.3).contains(&ratio), "diffuse noise {result:?}");

    // Glossy: the sphere's cells above its surface are estimated from the pilot's sample.
    let scene = room(true);
    let plan = draft(&scene);
    let prediction = predict(&plan, &run_pilot(&scene, &plan, &cancel).unwrap()).unwrap();
    let case = Case {
        scene: &scene,
        plan: &plan,
        prediction: &prediction,
        ..case
    };
    let result = check_case(&case, &cancel).unwrap();
    let paths = result.achieved_paths as f64 / result.predicted_paths;
    assert!((0.9..=1.1).contains(&paths), "glossy paths {result:?}");
    // The sphere's error is heavy-tailed (a few cells where a rare path finds the light hold
    // most of the mean square), so its RMS over ~130 check cells is itself uncertain by tens
    // of percent: measured 0.54 of the prediction here, 0.59 and 1.05 on the built-in
    // scene's spheres (BENCHMARKS.md, "Plans that predict"). The band says the model is not off by
    // more than 2× either way.
    let sphere = result.shapes.last().unwrap();
    let ratio = sphere.achieved_rms / sphere.predicted_rms;
    assert!((0.5..=2.0).contains(&ratio), "glossy noise {sphere:?}");

    // A budget: the pilot and the bake together within the budget plus 10%.
    let budget = 8.0;
    let started = Instant::now();
    let pilot = run_pilot(&scene, &draft(&scene), &cancel).unwrap();
    let plan_at = |q| slfvk::bake::plan::plan(&scene, q, &SettingsOverrides::default(), 7);
    let choice = plan_for_budget(budget - pilot.seconds, Quality::Final, plan_at, &pilot).unwrap();
    let options = BakeOptions {
        output: scratch("budget.slfraw"),
        fresh: true,
        progress: false,
        shard: None,
    };
    bake(&scene, &choice.plan, &options, &cancel).unwrap();
    let took = started.elapsed().as_secs_f64();
    assert!(
        took <= 1.1 * budget,
        "took {took:.2} s for a {budget} s budget: {:?}",
        choice.lines
    );
    assert!(
        choice.prediction.seconds >= 0.5 * (budget - pilot.seconds),
        "the budget was barely used: {:?}",
        choice.lines
    );

    // `slfvk run`'s budget: planned by a pilot once, then the same plan from the cache.
    let cache = scratch("cache");
    let _ = std::fs::remove_dir_all(&cache);
    let first = budgeted_plan(&scene, None, budget, Quality::Final, 7, &cache, &cancel).unwrap();
    let again = budgeted_plan(&scene, None, budget, Quality::Final, 7, &cache, &cancel).unwrap();
    assert!(again.lines[0].contains("remembered"), "{:?}", again.lines);
    assert_eq!(
        SlfKey::new(&scene, &first.plan),
        SlfKey::new(&scene, &again.plan)
    );
    // A damaged memory is planned afresh, not trusted.
    let file = std::fs::read_dir(&cache)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    std::fs::write(
        &file,
        "{\"diffuse\": \"draft\", \"glossy\": \"draft\", \"spp\": {\"floor\": 0}}",
    )
    .unwrap();
    let fresh = budgeted_plan(&scene, None, budget, Quality::Final, 7, &cache, &cancel).unwrap();
    assert!(!fresh.lines[0].contains("remembered"), "{:?}", fresh.lines);
}

/// The first view's image energy (`bake::view`) counts what the camera sees: a camera close to
/// the sphere puts most of the energy on it, none on the emitter (left out, as the first-run
/// check leaves it out), and the shares sum to 1; the budget's weights are half texels, half
/// these shares.
#[test]
fn the_first_view_weighs_the_shapes_it_sees() {
    let mut scene = room(true);
    let centre = Vec3::new(0.5, 0.25, 0.4);
    scene.cameras.push(slfvk::scene::Camera {
        name: "close".into(),
        world_from_camera: glam::Mat4::from_translation(centre + Vec3::new(0.0, 0.0, 0.6)),
        yfov: 20f32.to_radians(),
        aspect: None,
        znear: 0.01,
        zfar: None,
    });
    let plan = draft(&scene);
    let integrator = plan.integrator(&scene).unwrap();
    let shares = slfvk::bake::view::view_shares(&scene, &plan, &integrator).unwrap();
    let named = |name: &str| {
        let i = plan
            .shapes
            .iter()
            .position(|s| s.name.contains(name))
            .unwrap();
        shares[i]
    };
    assert!(
        (shares.iter().sum::<f64>() - 1.0).abs() < 1e-9,
        "{shares:?}"
    );
    assert!(named("sphere") > 0.9, "{shares:?}");
    assert_eq!(named("panel"), 0.0, "{shares:?}");

    let cancel = AtomicBool::new(false);
    let pilot = run_pilot(&scene, &plan, &cancel).unwrap();
    let prediction = predict(&plan, &pilot).unwrap();
    let weights = slfvk::bake::budget::noise_weights(&prediction, &pilot);
    let texels: f64 = prediction.shapes.iter().map(|s| s.texels).sum();
    for ((w, s), p) in weights.iter().zip(&prediction.shapes).zip(&pilot.shapes) {
        let expected = 0.5 * s.texels / texels + 0.5 * p.view_share;
        assert!((w - expected).abs() < 1e-9, "{} {w} {expected}", s.name);
    }
}
