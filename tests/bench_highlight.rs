//! `slfvk bench highlight` on scenes with known answers. The known answer: a Lambertian sphere
//! of albedo a in the white environment under a point light of intensity I has
//! L(x→ω) = a·(1 + I·max(0, n·l)/(π d²)) in every direction, and given a 32×16 direction grid
//! on the command line the planner bakes it view-dependent, so every ratio is 1: up to the
//! bake's noise, its spatial interpolation of a cosine and the lat-long cells that straddle the
//! horizon (cosine-weighted off probes rarely go there), within 1.5% in trials at the grid used
//! here (X×Y 16², 8 paths), asserted within 3%.
//! Then the probes' geometry (mirror probes are the reflection of the light and above the
//! surface, off probes at least 3 highlight radii away, no point in shadow), their
//! determinism, the light chosen, and the errors. CPU only, small bakes.

mod common;

use common::shapes::{lambert, quad, sphere};
use glam::Vec3;
use slfvk::bake::plan::{plan, BakePlan, Quality};
use slfvk::bake::run::{bake, BakeOptions};
use slfvk::bench::highlight::light::{brightest_light, LightPlace};
use slfvk::bench::highlight::probes::{highlight_probes, ProbeClass, MIN_COS_LIGHT, OFF_FACTOR};
use slfvk::bench::highlight::{highlight_benchmark, FieldFiles, FieldOrigin, HighlightParams};
use slfvk::pipeline::DEFAULT_SEED;
use slfvk::scene::{Environment, Light, LightKind, Material, Scene};
use slfvk::slf::settings::SettingsOverrides;
use std::path::PathBuf;
use std::process::Command;
use std::sync::atomic::AtomicBool;

const ALBEDO: f32 = 0.6;
const LAMP: Vec3 = Vec3::new(1.5, 2.5, 1.0);
const INTENSITY: f32 = 12.0;

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("bench_highlight")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn lamp(name: &str, position: Vec3, intensity: f32) -> Light {
    Light {
        name: name.into(),
        kind: LightKind::Point,
        position,
        direction: Vec3::NEG_Y,
        intensity: Vec3::splat(intensity),
        range: None,
    }
}

/// A Lambertian unit sphere at the origin of albedo [`ALBEDO`] (roughness 0.3 for the
/// highlight's radius), in the white environment, under a point light at [`LAMP`].
fn lit_sphere() -> Scene {
    let material = Material {
        roughness: 0.3,
        ..lambert(ALBEDO, 0.0)
    };
    Scene {
        name: "near-Lambertian sphere under a lamp in white light".into(),
        shapes: vec![sphere(Vec3::ZERO, 1.0, 48, 24, 0)],
        materials: vec![material],
        lights: vec![lamp("lamp", LAMP, INTENSITY)],
        environment: Some(Environment::WHITE),
        ..Default::default()
    }
}

/// The draft plan with a small, fine-enough grid: X×Y 16², Z×W 32×16 (which makes every shape
/// view-dependent), 8 paths, and the draft preset's glossy compression, k 4 and η 16 (at the
/// Lambertian k 1, η 1 one term cannot follow where each point's horizon cuts its row, and
/// the compressed mirror probes keep 70%).
fn small_plan(scene: &Scene) -> BakePlan {
    let overrides = SettingsOverrides {
        x: Some(16),
        y: Some(16),
        z: Some(32),
        w: Some(16),
        s: Some(1),
        spp: Some(8),
        k: Some(4),
        clusters: Some(16),
        // A Lambertian shape keeps the lat-long map when its grid is forced.
        map: None,
    };
    plan(scene, Quality::Draft, &overrides, DEFAULT_SEED).unwrap()
}

fn params(out: PathBuf, files: FieldFiles) -> HighlightParams {
    HighlightParams {
        points: 24,
        reference_spp: 64,
        files,
        ..HighlightParams::new(out)
    }
}

fn luminance(c: Vec3) -> f64 {
    f64::from(c.dot(Vec3::new(0.2126, 0.7152, 0.0722)))
}

/// The radiance the lit sphere sends from `point` with shading normal `n`, any direction.
fn analytic(point: Vec3, n: Vec3) -> f64 {
    let to_lamp = LAMP - point;
    let d2 = to_lamp.length_squared();
    let cos = n.dot(to_lamp.normalize()).max(0.0);
    f64::from(ALBEDO * (1.0 + INTENSITY * cos / (std::f32::consts::PI * d2)))
}

#[test]
fn every_ratio_is_one_on_a_sphere_whose_radiance_is_known_and_a_reused_bake_measures_the_same() {
    let scene = lit_sphere();
    let plan = small_plan(&scene);
    let out = scratch("known");
    let cancel = AtomicBool::new(false);
    let params = params(out.clone(), FieldFiles::Bake { reuse: true });
    let report = highlight_benchmark(&scene, &plan, &params, &cancel).unwrap();
    eprintln!("{report}");
    assert!(matches!(report.field.origin, FieldOrigin::Baked { .. }));
    assert_eq!(report.shapes.len(), 1, "{report}");
    let shape = &report.shapes[0];
    assert_eq!(shape.draw.points, 24, "{report}");
    let tolerance = 0.03;
    for class in &shape.classes {
        assert!(class.probes >= 20, "{report}");
        for ratios in [class.raw, class.compressed] {
            for ratio in [ratios.energy, ratios.median] {
                let ratio = ratio.unwrap();
                assert!(
                    (ratio - 1.0).abs() < tolerance,
                    "{:?}: {ratio}\n{report}",
                    class.class
                );
            }
        }
        let se = class.reference_rel_se.unwrap();
        assert!(
            se > 0.0 && se < 0.01,
            "the reference's noise {se}\n{report}"
        );
    }
    // The reference itself against the analytic radiance, probe by probe in probes.csv.
    let csv = std::fs::read_to_string(out.join("probes.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (mut reference, mut expected, mut rows) = (0.0, 0.0, 0);
    let set = highlight_probes(&scene, &plan, 24, DEFAULT_SEED).unwrap();
    for (line, probe) in lines.zip(&set.probes) {
        let v: Vec<&str> = line.split(',').collect();
        let f = |name: &str| v[column(name)].parse::<f32>().unwrap();
        assert_eq!(v[column("class")], probe.class.name());
        assert_eq!(Vec3::new(f("x"), f("y"), f("z")), probe.ray.point);
        let rgb = Vec3::new(f("reference_r"), f("reference_g"), f("reference_b"));
        reference += luminance(rgb);
        expected += analytic(probe.ray.point, probe.normal);
        rows += 1;
    }
    assert_eq!(rows, report.probes);
    assert_eq!(rows, set.probes.len());
    assert!(
        (reference / expected - 1.0).abs() < 0.01,
        "reference {reference} against the analytic {expected}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("highlight.json")).unwrap())
            .unwrap();
    assert_eq!(json["shapes"][0]["classes"][0]["class"], "mirror");
    assert_eq!(json["light"]["name"], "lamp");
    assert!(json["shapes"][0]["classes"][1]["raw"]["energy"].is_number());

    let again = highlight_benchmark(&scene, &plan, &params, &cancel).unwrap();
    assert_eq!(again.field.origin, FieldOrigin::Reused);
    assert_eq!(
        again.shapes, report.shapes,
        "the same bake and seed measure the same"
    );
}

#[test]
fn mirror_probes_reflect_the_light_above_the_surface_and_off_probes_keep_their_distance() {
    let scene = lit_sphere();
    let plan = small_plan(&scene);
    let set = highlight_probes(&scene, &plan, 48, 11).unwrap();
    let mut counts = [0, 0];
    for p in &set.probes {
        let d = p.ray.direction;
        assert!((d.length() - 1.0).abs() < 1e-4);
        assert!(
            d.dot(p.normal) > 0.0 && d.dot(p.geometric_normal) > 0.0,
            "{p:?}"
        );
        let l = (LAMP - p.ray.point).normalize();
        assert!(p.normal.dot(l) > MIN_COS_LIGHT, "{p:?}");
        let reflected = 2.0 * p.normal.dot(l) * p.normal - l;
        assert!(reflected.angle_between(p.mirror) < 1e-3, "{p:?}");
        // A point light has no size: the highlight's radius is the lobe's, 2·0.3².
        assert!((p.highlight_radius - 0.18).abs() < 1e-5, "{p:?}");
        match p.class {
            ProbeClass::Mirror => {
                assert!(d.angle_between(reflected) < 1e-3, "{p:?}");
                counts[0] += 1;
            }
            ProbeClass::Off => {
                let angle = d.angle_between(p.mirror);
                assert!(angle >= OFF_FACTOR * p.highlight_radius - 1e-4, "{p:?}");
                counts[1] += 1;
            }
        }
    }
    assert_eq!(counts, [48, 96], "one mirror and two off probes per point");
    let draw = &set.shapes[0];
    assert!(
        draw.eligible < draw.covered,
        "half the sphere faces away from the lamp"
    );
}

#[test]
fn no_point_in_shadow_is_drawn() {
    // A black board at y = 1.3 over the half x < 0.2 hides the lamp from part of the sphere.
    let mut scene = lit_sphere();
    scene.materials.push(lambert(0.0, 0.0));
    let board = quad(
        "board",
        1,
        Vec3::new(-3.0, 1.3, 3.0),
        Vec3::X * 3.2,
        Vec3::NEG_Z * 6.0,
    );
    scene.shapes.push(board);
    let plan = small_plan(&scene);
    let set = highlight_probes(&scene, &plan, 64, 3).unwrap();
    let on_sphere: Vec<_> = set.probes.iter().filter(|p| p.shape == 0).collect();
    assert!(on_sphere.len() > 100);
    let unshadowed = on_sphere.iter().filter(|p| {
        // Where the segment to the lamp crosses the board's plane, x must be beyond it.
        let (p0, to) = (p.ray.point, LAMP - p.ray.point);
        let t = (1.3 - p0.y) / to.y;
        !(0.0..1.0).contains(&t) || p0.x + t * to.x >= 0.2
    });
    assert_eq!(unshadowed.count(), on_sphere.len());
    let free = highlight_probes(&lit_sphere(), &small_plan(&lit_sphere()), 64, 3).unwrap();
    assert!(set.shapes[0].eligible < free.shapes[0].eligible);
}

#[test]
fn the_same_seed_draws_the_same_probes_and_another_seed_others() {
    let scene = lit_sphere();
    let plan = small_plan(&scene);
    let a = highlight_probes(&scene, &plan, 16, 5).unwrap();
    let b = highlight_probes(&scene, &plan, 16, 5).unwrap();
    assert_eq!(a, b);
    let c = highlight_probes(&scene, &plan, 16, 6).unwrap();
    assert_ne!(a.probes, c.probes);
    assert_eq!(a.probes.len(), c.probes.len());
}

#[test]
fn the_brightest_light_is_probed_and_an_area_light_is_its_centroid_and_bounding_radius() {
    let mut scene = lit_sphere();
    scene
        .lights
        .push(lamp("dim", Vec3::new(-2.0, 1.0, 0.0), 1.0));
    let choice = brightest_light(&scene).unwrap();
    assert_eq!((choice.light.name.as_str(), choice.count), ("lamp", 2));
    // A 0.5 m square panel of radiance 20 at y = 2.5: power π·A·Le = π·0.25·20 ≈ 15.7 W,
    // less than the lamp's 4π·12 ≈ 151 W; at radiance 400 it is the brighter.
    scene.materials.push(lambert(0.0, 20.0));
    let panel = quad(
        "panel",
        1,
        Vec3::new(-0.25, 2.5, -0.25),
        Vec3::Z * 0.5,
        Vec3::X * 0.5,
    );
    scene.shapes.push(panel);
    assert_eq!(brightest_light(&scene).unwrap().light.name, "lamp");
    scene.materials[1].emissive = Vec3::splat(400.0);
    let choice = brightest_light(&scene).unwrap();
    let panel = &choice.light;
    assert_eq!((panel.name.as_str(), choice.count), ("panel", 3));
    assert_eq!(panel.place, LightPlace::Area { shape: 1 });
    assert!((panel.centre - Vec3::new(0.0, 2.5, 0.0)).length() < 1e-5);
    assert!((panel.radius - 0.125f32.sqrt()).abs() < 1e-5);
    assert!((panel.power - std::f32::consts::PI * 0.25 * 400.0).abs() < 1e-2);
    assert!((panel.angular_radius(2.0 * panel.radius) - std::f32::consts::FRAC_PI_6).abs() < 1e-5);
}

#[test]
fn a_scene_without_light_or_glossy_shape_and_zero_probes_are_errors_that_say_so() {
    let mut dark = lit_sphere();
    dark.lights.clear();
    let err = highlight_probes(&dark, &small_plan(&dark), 8, 1).unwrap_err();
    assert!(format!("{err:#}").contains("no area light"), "{err:#}");
    // Without a direction grid on the command line the planner bakes the Lambertian sphere
    // with one direction.
    let matte = lit_sphere();
    let draft = plan(&matte, Quality::Draft, &SettingsOverrides::default(), 1).unwrap();
    let err = highlight_probes(&matte, &draft, 8, 1).unwrap_err();
    assert!(format!("{err:#}").contains("no view-dependent"), "{err:#}");
    let scene = lit_sphere();
    let err = highlight_probes(&scene, &small_plan(&scene), 0, 1).unwrap_err();
    assert!(format!("{err:#}").contains("probes 0"), "{err:#}");
    let out = scratch("cli");
    let output = Command::new(env!("CARGO_BIN_EXE_slfvk"))
        .args([
            "bench",
            "highlight",
            "--quality",
            "draft",
            "--probes",
            "0",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("--probes 0"), "{stderr}");
}

#[test]
fn a_bake_of_another_scene_is_refused_by_name_before_any_work() {
    let mut other = lit_sphere();
    other.materials[0].base_color.x = 0.5;
    other.name = "another sphere".into();
    let overrides = SettingsOverrides {
        x: Some(4),
        y: Some(4),
        z: Some(4),
        w: Some(2),
        spp: Some(1),
        ..Default::default()
    };
    let other_plan = plan(&other, Quality::Draft, &overrides, DEFAULT_SEED).unwrap();
    let out = scratch("foreign");
    let raw = out.join("other.slfraw");
    let options = BakeOptions {
        output: raw.clone(),
        fresh: true,
        progress: false,
        shard: None,
    };
    bake(&other, &other_plan, &options, &AtomicBool::new(false)).unwrap();
    let scene = lit_sphere();
    let files = FieldFiles::Given {
        raw: raw.clone(),
        slf: None,
    };
    let params = params(out.join("run"), files);
    let err = highlight_benchmark(
        &scene,
        &small_plan(&scene),
        &params,
        &AtomicBool::new(false),
    )
    .unwrap_err();
    let message = format!("{err:#}");
    assert!(message.contains(&raw.display().to_string()), "{message}");
    assert!(message.contains("another scene"), "{message}");
    assert!(!out.join("run").exists(), "refused before writing anything");
}
