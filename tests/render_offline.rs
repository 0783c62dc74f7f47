//! The CPU offline renderer and the accuracy of the chain bake → compress → render:
//! uncompressed reconstruction equals the probe, no seams at chart borders or cluster borders
//! (each check shown able to fail on a deliberately broken variant), the draft chain against
//! the path-traced reference (PSNR floor), path-traced fallbacks equal to the reference, and
//! the command line's errors.
//!
//! The built-in scene is baked once at `draft` quality and compressed on the CPU, shared by
//! every test of this file (a few seconds on 2 cores); the other bakes are tiny.

mod common;

use common::seams::chart_seam;
use glam::{Vec2, Vec3, Vec4};
use slfvk::bake::plan::{plan, BakePlan, Quality};
use slfvk::bake::position_map::{rasterize, PositionMapParams, TexelKind};
use slfvk::bake::run::{bake, BakeOptions};
use slfvk::math::{psnr, DirectionGrid};
use slfvk::pipeline::{compress_file, Backend, CompressOptions, TermsOverride, DEFAULT_SEED};
use slfvk::render::image_file::{tone_map, Image};
use slfvk::render::offline::{
    render_offline, Answer, FieldFormat, LightField, OfflineParams, OfflineRenderer,
};
use slfvk::render::reference::{render_reference, ReferenceParams};
use slfvk::scene::builtin::builtin_scene;
use slfvk::scene::bvh::Ray;
use slfvk::scene::{Light, LightKind, Material, Scene, Shape};
use slfvk::slf::compressed::{write_slf, SlfReader};
use slfvk::slf::lookup::{interpolate, CompressedTable, RadianceTable, RawTable};
use slfvk::slf::raw::RawReader;
use slfvk::slf::settings::SettingsOverrides;
use slfvk::slf::Compressed;
use slfvk::trace::sampler::Sampler;
use slfvk::trace::tracer::Tracer;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::AtomicBool;
use std::sync::OnceLock;

/// The bounces of `slfvk render` and of the bake: the safety cap (Russian roulette ends paths).
const MAX_BOUNCES: u32 = slfvk::trace::integrator::SAFETY_MAX_BOUNCES;

/// This file's scratch folder under Cargo's target tmp dir, emptied once per run.
fn scratch() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("render_offline");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    })
}

/// Bakes `scene` with `quality` and `overrides` into `scratch()/name.slfraw`.
fn bake_into(
    scene: &Scene,
    quality: Quality,
    overrides: &SettingsOverrides,
    name: &str,
) -> PathBuf {
    bake_plan(
        scene,
        &plan(scene, quality, overrides, DEFAULT_SEED).unwrap(),
        name,
    )
}

/// Bakes `plan` of `scene` into `scratch()/name.slfraw`.
fn bake_plan(scene: &Scene, plan: &BakePlan, name: &str) -> PathBuf {
    let path = scratch().join(format!("{name}.slfraw"));
    let options = BakeOptions {
        output: path.clone(),
        fresh: true,
        progress: false,
        shard: None,
    };
    let report = bake(scene, plan, &options, &AtomicBool::new(false)).unwrap();
    assert!(!report.cancelled);
    path
}

/// Compresses `raw`, a bake of `scene`, on the CPU (the plan's k and η unless given) into
/// `name.slf`.
fn compress_into(
    scene: &Scene,
    raw: &Path,
    name: &str,
    terms: Option<u32>,
    clusters: Option<u32>,
) -> PathBuf {
    let path = scratch().join(format!("{name}.slf"));
    let options = CompressOptions {
        overrides: vec![TermsOverride {
            shape: None,
            terms,
            clusters,
        }],
        ..CompressOptions::new(Backend::Cpu).with_scene(std::sync::Arc::new(scene.clone()))
    };
    let report = compress_file(raw, &path, &options, &AtomicBool::new(false)).unwrap();
    println!("{report}");
    path
}

/// The built-in scene baked at draft quality and compressed with its plan (CPU backend).
struct Chain {
    scene: Scene,
    raw: PathBuf,
    slf: PathBuf,
}

fn chain() -> &'static Chain {
    static CHAIN: OnceLock<Chain> = OnceLock::new();
    CHAIN.get_or_init(|| {
        let scene = builtin_scene();
        let started = std::time::Instant::now();
        let raw = bake_into(
            &scene,
            Quality::Draft,
            &SettingsOverrides::default(),
            "draft",
        );
        let baked = started.elapsed().as_secs_f64();
        let slf = compress_into(&scene, &raw, "draft", None, None);
        println!(
            "draft chain: bake {baked:.1} s, compress {:.1} s",
            started.elapsed().as_secs_f64() - baked
        );
        Chain { scene, raw, slf }
    })
}

fn shape_index(scene: &Scene, prefix: &str) -> usize {
    scene
        .shapes
        .iter()
        .position(|s| s.name.starts_with(prefix))
        .unwrap()
}

/// The tone-mapped [0, 1] values of an image (what a viewer shows, exposure 0).
fn displayed(image: &Image) -> Vec<f32> {
    image
        .pixels
        .iter()
        .flat_map(|&c| tone_map(c, 0.0))
        .map(|v| f32::from(v) / 255.0)
        .collect()
}

fn write_png(image: &Image, name: &str) -> PathBuf {
    let path = scratch().join(name);
    image.write(&path, 0.0).unwrap();
    path
}

// ----- uncompressed reconstruction equals the probe -----

/// Probe points: where a grid of the camera's rays hits the scene; the direction is back
/// along the ray (towards the camera), as the offline renderer looks them up.
fn camera_probes(scene: &Scene, n: u32) -> Vec<Ray> {
    let camera = scene.camera_or_default(None).unwrap();
    let tracer = Tracer::new(scene);
    (0..n * n)
        .map(|i| {
            let film = Vec2::new(
                ((i % n) as f32 + 0.37) / n as f32,
                ((i / n) as f32 + 0.61) / n as f32,
            );
            camera.ray(film, 1.0)
        })
        .filter(|ray| tracer.intersect(ray, f32::INFINITY).is_some())
        .collect()
}

fn slfvk(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_slfvk"))
        .args(args)
        .output()
        .unwrap()
}

fn text(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

/// `slfvk probe --slfraw raw` at the surface points of `rays`, looking back along them.
fn probe_slfraw(scene: &Scene, raw: &Path, rays: &[Ray]) -> Vec<Vec3> {
    let tracer = Tracer::new(scene);
    let mut csv = String::from("x,y,z,dx,dy,dz\n");
    for ray in rays {
        let hit = tracer.intersect(ray, f32::INFINITY).unwrap();
        let (p, d) = (hit.position, -ray.dir);
        csv += &format!("{},{},{},{},{},{}\n", p.x, p.y, p.z, d.x, d.y, d.z);
    }
    let input = scratch().join("probes.csv");
    let output = scratch().join("probes-out.csv");
    std::fs::write(&input, csv).unwrap();
    let out = slfvk(&[
        "probe",
        "--slfraw",
        raw.to_str().unwrap(),
        "--rays",
        input.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out));
    std::fs::read_to_string(&output)
        .unwrap()
        .lines()
        .skip(1)
        .map(|line| {
            let v: Vec<f32> = line.split(',').map(|x| x.parse().unwrap()).collect();
            Vec3::new(v[6], v[7], v[8])
        })
        .collect()
}

fn relative_error(a: Vec3, b: Vec3) -> f32 {
    (a - b).length() / b.length().max(1e-3)
}

#[test]
fn full_rank_reconstruction_and_raw_mode_match_probe_slfraw_at_probe_points() {
    // 8×8 points per shape. View-independent shapes keep their one direction (k = n = 1 is
    // exact); the glossy spheres get 8×4 directions with k = n = 32 and one cluster: full rank
    // (their 64 × 32 residuals have full column rank).
    let scene = builtin_scene();
    let overrides = SettingsOverrides {
        x: Some(8),
        y: Some(8),
        spp: Some(1),
        ..Default::default()
    };
    let mut plan = plan(&scene, Quality::Draft, &overrides, DEFAULT_SEED).unwrap();
    for shape in plan.shapes.iter_mut().filter(|s| s.view_dependent) {
        let settings = &mut shape.settings;
        // The lat-long map, whose compression input is the bake as it is: on the reflected
        // map compression fills the cells below each texel (`bake::horizon`, tested there).
        settings.grid.map = slfvk::math::DirectionMap::LatLong;
        (settings.grid.z, settings.grid.w) = (8, 4);
        settings.sampling.s = 1;
        (settings.compression.k, settings.compression.clusters) = (32, 1);
    }
    let raw = bake_plan(&scene, &plan, "full-rank");
    let slf = compress_into(&scene, &raw, "full-rank", None, None);
    let rays = camera_probes(&scene, 12);
    assert!(rays.len() > 100, "{} probes", rays.len());
    let probed = probe_slfraw(&scene, &raw, &rays);

    for (format, path, tolerance) in [
        (FieldFormat::Raw, &raw, 1e-4),
        (FieldFormat::Compressed, &slf, 1e-4),
    ] {
        let field = LightField::open(path, format, &scene, false).unwrap();
        let renderer = OfflineRenderer::new(&scene, &field, None, MAX_BOUNCES).unwrap();
        let mut worst = 0f32;
        for (ray, expected) in rays.iter().zip(&probed) {
            let (radiance, answer) = renderer.radiance_along(ray, &mut Sampler::new(1)).unwrap();
            assert_eq!(answer, Answer::LightField, "{ray:?}");
            worst = worst.max(relative_error(radiance, *expected));
        }
        println!(
            "{format:?}: worst relative difference to probe --slfraw {worst:.2e} over {} probes",
            rays.len()
        );
        assert!(
            worst <= tolerance,
            "{format:?}: {worst:.2e} > {tolerance:.0e}"
        );
    }
}

// ----- no seams at a chart border -----

/// A 2 m square floor in two UV charts that meet along x = 0 in 3D but lie apart in UV:
/// x ∈ [−1, 0] → u ∈ [0.05, 0.45], x ∈ [0, 1] → u ∈ [0.95, 0.55] (mirrored), z → v ∈
/// [0.05, 0.95]; lit by a point light off to the side, so the radiance has a gradient and no
/// noise (a point light's direct light is exact, and nothing else reflects).
fn two_chart_scene() -> Scene {
    let chart = |x0: f32, x1: f32, u0: f32, u1: f32| {
        let positions = vec![
            Vec3::new(x0, 0.0, 1.0),
            Vec3::new(x1, 0.0, 1.0),
            Vec3::new(x1, 0.0, -1.0),
            Vec3::new(x0, 0.0, -1.0),
        ];
        let uv = vec![
            Vec2::new(u0, 0.95),
            Vec2::new(u1, 0.95),
            Vec2::new(u1, 0.05),
            Vec2::new(u0, 0.05),
        ];
        (positions, uv)
    };
    let (mut positions, mut uv0) = chart(-1.0, 0.0, 0.05, 0.45);
    let (p, u) = chart(0.0, 1.0, 0.95, 0.55);
    positions.extend(p);
    uv0.extend(u);
    let floor = Shape {
        name: "floor".into(),
        material: 0,
        normals: vec![Vec3::Y; 8],
        positions,
        uv0,
        triangles: vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]],
        ..Default::default()
    };
    Scene {
        name: "two charts".into(),
        shapes: vec![floor],
        materials: vec![Material {
            base_color: Vec4::splat(0.8),
            metallic: 0.0,
            roughness: 1.0,
            specular: 0.0,
            ..Default::default()
        }],
        textures: Vec::new(),
        lights: vec![Light {
            name: "lamp".into(),
            kind: LightKind::Point,
            position: Vec3::new(0.5, 0.8, 0.1),
            direction: Vec3::NEG_Y,
            intensity: Vec3::splat(3.0),
            range: None,
        }],
        cameras: Vec::new(),
        environment: None,
    }
}

#[test]
fn no_seam_where_two_charts_meet_and_the_measure_sees_an_empty_gutter() {
    let scene = two_chart_scene();
    let xy = 32;
    let overrides = SettingsOverrides {
        x: Some(xy),
        y: Some(xy),
        spp: Some(4),
        ..Default::default()
    };
    let raw = bake_into(&scene, Quality::Draft, &overrides, "two-charts");
    let field = LightField::open(&raw, FieldFormat::Raw, &scene, false).unwrap();
    let renderer = OfflineRenderer::new(&scene, &field, None, MAX_BOUNCES).unwrap();
    // Looking straight down on the floor: the ray's hit and its lightmap UV, as a render.
    let down = |x: f32, z: f32| Ray {
        origin: Vec3::new(x, 1.0, z),
        dir: Vec3::NEG_Y,
    };
    let rendered = |x: f32, z: f32| {
        let (radiance, answer) = renderer
            .radiance_along(&down(x, z), &mut Sampler::new(0))
            .unwrap();
        assert_eq!(answer, Answer::LightField);
        radiance
    };
    // A chart is 0.4 in u for 1 m of x: one texel is 1/(0.4·X) m.
    let texel = 1.0 / (0.4 * xy as f32);
    let (seam, variation) = chart_seam(&rendered, texel);
    println!("two charts: rms seam {seam:.3e}, rms one-texel variation {variation:.3e}");
    assert!(variation > 1e-3, "the light gives the floor a gradient");
    // Bound: each side's value at the edge blends its last covered texel with a gutter texel
    // baked on the edge itself, so both sides agree, and follow their interior, to well
    // under one texel's variation.
    let bound = 0.5 * variation;
    assert!(seam <= bound, "seam: rms {seam:.3e} > {bound:.3e}");

    // The measure can fail: the same lookup with the gutter texels emptied (as a bake without
    // dilation would leave them) shows the seam.
    let info = RawReader::open(&raw).unwrap().header().shapes[0].clone();
    let mut data = RawReader::open(&raw).unwrap().read_shape(0).unwrap();
    let map = rasterize(&scene.shapes[0], xy, xy, &PositionMapParams::default()).unwrap();
    for (texel, kind) in map.kinds.iter().enumerate() {
        if *kind == TexelKind::Gutter {
            data[texel * 3..texel * 3 + 3].fill(0.0);
        }
    }
    assert_eq!(
        info.settings.directions(),
        DirectionGrid {
            z: 1,
            w: 1,
            s: 1,
            map: slfvk::math::DirectionMap::LatLong,
        }
    );
    let table = RawTable {
        settings: info.settings,
        data: &data,
    };
    let tracer = Tracer::new(&scene);
    let no_gutter = |x: f32, z: f32| {
        let hit = tracer.intersect(&down(x, z), f32::INFINITY).unwrap();
        interpolate(&table, hit.lightmap_uv(&scene.shapes[0]), Vec3::Y, Vec3::Y)
    };
    let (broken_seam, _) = chart_seam(&no_gutter, texel);
    println!("without the gutter: rms seam {broken_seam:.3e}");
    assert!(
        broken_seam > 4.0 * bound,
        "the measure must see an empty gutter: {broken_seam:.3e} vs bound {bound:.3e}"
    );
}

// ----- no seams across clusters -----

/// A compressed shape reconstructed, for every point, from one cluster's view maps: the
/// seed's non-seamless lookup (the cluster of the texel nearest the hit for all 4
/// neighbours), the failure the per-neighbour cluster rule prevents.
struct OneCluster<'a> {
    x: u32,
    y: u32,
    grid: DirectionGrid,
    data: &'a Compressed,
    cluster: usize,
}

impl RadianceTable for OneCluster<'_> {
    fn spatial(&self) -> (u32, u32) {
        (self.x, self.y)
    }
    fn grid(&self) -> DirectionGrid {
        self.grid
    }
    fn value(&self, row: usize, column: usize) -> Vec3 {
        let (d, k) = (self.data, self.data.terms);
        Vec3::from_array(std::array::from_fn(|c| {
            let mut v = d.mean[row * 3 + c];
            for t in 0..k {
                v += d.surface[(row * k + t) * 3 + c]
                    * d.view[((self.cluster * d.columns + column) * k + t) * 3 + c];
            }
            v
        }))
    }
}

#[test]
fn no_seam_across_clusters_and_the_measure_sees_one_cluster_per_lookup() {
    let chain = chain();
    // Both glossy spheres, on the planner's reflected map (the lat-long map's filtering across
    // its own borders is `slf::lookup`'s unit tests'), the pink one distorted.
    for name in ["blue_sphere", "pink_sphere"] {
        seams_of(chain, name);
    }
}

/// Every border between neighbouring texels of different clusters on shape `name`: the
/// reconstruction is continuous across it, and the measure sees a one-cluster lookup jump.
fn seams_of(chain: &Chain, name: &str) {
    let scene = &chain.scene;
    let index = shape_index(scene, name);
    let reader = SlfReader::open(&chain.slf).unwrap();
    let shape = reader
        .read_shape(reader.find(&scene.shapes[index].name).unwrap())
        .unwrap();
    let (info, data) = (&shape.info, &shape.data);
    assert!(data.clusters > 1 && data.terms > 1, "{info:?}");
    let grid = info.settings.directions();
    let table = CompressedTable {
        settings: info.settings,
        data,
        terms: data.terms,
    };
    let (x, y) = (info.settings.grid.x, info.settings.grid.y);
    let map = rasterize(&scene.shapes[index], x, y, &PositionMapParams::default()).unwrap();
    let size = Vec2::new(x as f32, y as f32);
    let nearest_cluster = |uv: Vec2| {
        let t = (uv * size).floor().clamp(Vec2::ZERO, size - 1.0);
        data.cluster_of[(t.y as u32 * x + t.x as u32) as usize] as usize
    };
    let one_cluster = |uv: Vec2, dir: Vec3, normal: Vec3| {
        let broken = OneCluster {
            x,
            y,
            grid,
            data,
            cluster: nearest_cluster(uv),
        };
        interpolate(&broken, uv, dir, normal)
    };
    // Every pair of covered neighbours (along u and along v) in different clusters: the
    // border between them is halfway between their centres. Look along the first one's normal.
    let epsilon = 1e-3;
    let (mut borders, mut broken_fails, mut worst) = (0, 0, 0f32);
    for ty in 0..y {
        for tx in 0..x {
            for (dx, dy) in [(1, 0), (0, 1)] {
                let (ux, uy) = (tx + dx, ty + dy);
                if ux >= x || uy >= y {
                    continue;
                }
                let (a, b) = ((ty * x + tx) as usize, (uy * x + ux) as usize);
                if data.cluster_of[a] == data.cluster_of[b]
                    || map.kinds[a] != TexelKind::Covered
                    || map.kinds[b] != TexelKind::Covered
                {
                    continue;
                }
                let sample = map.samples[a].unwrap();
                let (dir, normal) = (sample.normal, sample.frame_normal());
                let centre_a = (Vec2::new(tx as f32, ty as f32) + 0.5) / size;
                let centre_b = (Vec2::new(ux as f32, uy as f32) + 0.5) / size;
                let step = (centre_b - centre_a) * (epsilon / 2.0);
                let middle = (centre_a + centre_b) * 0.5;
                let measure = |lookup: &dyn Fn(Vec2, Vec3, Vec3) -> Vec3| {
                    let at = |uv| lookup(uv, dir, normal);
                    let jump = (at(middle + step) - at(middle - step)).length();
                    let variation = (at(centre_b) - at(centre_a)).length();
                    (jump, variation)
                };
                let (jump, variation) = measure(&|uv, d, n| interpolate(&table, uv, d, n));
                // Bilinear blending moves by `epsilon` of the texel-to-texel variation over a
                // step of `epsilon` texels; allow 5× that plus f32 rounding.
                let bound = 5.0 * epsilon * variation + 1e-5;
                assert!(
                    jump <= bound,
                    "seam between texels {a} and {b} (clusters {} and {}): jump {jump:.3e} > \
                     {bound:.3e}",
                    data.cluster_of[a],
                    data.cluster_of[b]
                );
                worst = worst.max(jump / bound);
                let (broken_jump, _) = measure(&one_cluster);
                broken_fails += usize::from(broken_jump > bound);
                borders += 1;
            }
        }
    }
    println!(
        "{borders} cluster borders on {}: worst jump {:.2} of the bound; one cluster per \
         lookup breaks the bound at {broken_fails}",
        info.name, worst
    );
    assert!(borders >= 20, "only {borders} cluster borders");
    assert!(
        broken_fails * 2 >= borders,
        "the measure must see one-cluster lookups: {broken_fails} of {borders} borders"
    );
}

// ----- the full chain against the path-traced reference -----

#[test]
fn draft_chain_render_is_close_to_the_path_traced_reference() {
    let chain = chain();
    let (size, spp, reference_spp) = (64, 4, 256);
    let params = OfflineParams {
        width: size,
        height: size,
        spp,
        camera: None,
        seed: DEFAULT_SEED,
        terms: None,
        max_bounces: MAX_BOUNCES,
        jitter: true,
    };
    let started = std::time::Instant::now();
    let reference = render_reference(
        &chain.scene,
        &ReferenceParams {
            width: size,
            height: size,
            spp: reference_spp,
            camera: None,
            seed: DEFAULT_SEED ^ 1,
            max_bounces: MAX_BOUNCES,
        },
    )
    .unwrap();
    let reference_seconds = started.elapsed().as_secs_f64();
    let shown = displayed(&reference);
    let psnr_of = |format: FieldFormat, path: &Path| {
        let field = LightField::open(path, format, &chain.scene, false).unwrap();
        let started = std::time::Instant::now();
        let render = render_offline(&chain.scene, &field, &params).unwrap();
        let seconds = started.elapsed().as_secs_f64();
        assert!(render.traced_samples < render.field_samples / 4);
        let db = psnr(&displayed(&render.image), &shown, 1.0);
        let png = write_png(&render.image, &format!("draft-{format:?}.png"));
        println!(
            "draft chain {size}×{size}, {format:?}: {spp} spp in {seconds:.2} s, PSNR {db:.2} dB \
             against the reference ({reference_spp} spp, {reference_seconds:.2} s) → {}",
            png.display()
        );
        db
    };
    let raw_db = psnr_of(FieldFormat::Raw, &chain.raw);
    let db = psnr_of(FieldFormat::Compressed, &chain.slf);
    write_png(&reference, "draft-reference.png");
    println!("compression costs {:.2} dB", raw_db - db);
    // Measured 25.9 dB (the uncompressed bake: 28.7 dB), PSNR of the tone-mapped image. What
    // limits it is the draft bake, not the renderer: 16 paths per diffuse texel and 4 per
    // glossy direction leave blotches that bilinear reconstruction magnifies, 32² texels
    // blur contact shadows, and k = 4, η = 16 lose some of the spheres' lobes. The
    // reference's own noise is far below (256 vs 2048 spp: 37 dB). The floor leaves ~2 dB
    // for changes in the bake or the compression; a broken lookup costs far more.
    const PSNR_FLOOR: f64 = 24.0;
    assert!(db >= PSNR_FLOOR, "PSNR {db:.2} dB < {PSNR_FLOOR} dB");
}

#[test]
fn path_traced_answers_equal_the_reference_exactly() {
    // A .slf with only the light: its baked radiance is its emission, exactly, and every other
    // ray is path-traced with the reference's per-pixel streams, so the images are equal.
    let chain = chain();
    let reader = SlfReader::open(&chain.slf).unwrap();
    let light = reader
        .find(&chain.scene.shapes[shape_index(&chain.scene, "light")].name)
        .unwrap();
    let only_light = scratch().join("only-light.slf");
    write_slf(
        &only_light,
        reader.header().scene_hash,
        reader.header().settings_hash,
        reader.header().precision,
        &[reader.read_shape(light).unwrap()],
    )
    .unwrap();
    let field =
        LightField::open(&only_light, FieldFormat::Compressed, &chain.scene, false).unwrap();
    assert_eq!(field.covered_shapes(), 1);
    let (size, spp) = (32, 2);
    let render = render_offline(
        &chain.scene,
        &field,
        &OfflineParams {
            width: size,
            height: size,
            spp,
            camera: None,
            seed: 7,
            terms: None,
            max_bounces: MAX_BOUNCES,
            jitter: true,
        },
    )
    .unwrap();
    let reference = render_reference(
        &chain.scene,
        &ReferenceParams {
            width: size,
            height: size,
            spp,
            camera: None,
            seed: 7,
            max_bounces: MAX_BOUNCES,
        },
    )
    .unwrap();
    assert!(render.field_samples > 0, "the camera sees the light");
    assert_eq!(render.image.pixels, reference.pixels);
}

// ----- the command line -----

#[test]
fn render_from_slf_and_slfraw_writes_images_and_reports_the_mean_colour() {
    let chain = chain();
    for (flag, file, name) in [
        ("--slf", &chain.slf, "cli.png"),
        ("--slfraw", &chain.raw, "cli.exr"),
    ] {
        let output = scratch().join(name);
        let out = slfvk(&[
            "render",
            flag,
            file.to_str().unwrap(),
            "-o",
            output.to_str().unwrap(),
            "--width",
            "24",
            "--height",
            "16",
            "--spp",
            "1",
        ]);
        let report = text(&out);
        assert!(out.status.success(), "{report}");
        for needle in ["24×16", "mean colour", "from the light field", " s,"] {
            assert!(report.contains(needle), "missing {needle:?}: {report}");
        }
        assert!(output.exists());
    }
}

#[test]
fn render_refuses_bad_inputs_with_clear_errors_and_exit_code_1() {
    let chain = chain();
    let slf = chain.slf.to_str().unwrap();
    let raw = chain.raw.to_str().unwrap();
    let png = scratch().join("bad.png");
    let png = png.to_str().unwrap();
    // A .slf of another scene: the same shapes under a different scene hash.
    let reader = SlfReader::open(&chain.slf).unwrap();
    let shapes: Vec<_> = (0..reader.shapes().len())
        .map(|i| reader.read_shape(i).unwrap())
        .collect();
    let other = scratch().join("other-scene.slf");
    write_slf(
        &other,
        reader.header().scene_hash ^ 1,
        reader.header().settings_hash,
        reader.header().precision,
        &shapes,
    )
    .unwrap();
    let other = other.to_str().unwrap();
    let small = ["--width", "8", "--height", "8", "--spp", "1"];
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["--slf", "/nonexistent/a.slf", "-o", png],
            "/nonexistent/a.slf",
        ),
        (vec!["--slf", other, "-o", png], "another scene"),
        (
            vec!["--slf", slf, "--terms", "9", "-o", png],
            "terms 9 exceeds k = 4",
        ),
        (vec!["--slfraw", raw, "--terms", "1", "-o", png], "raw bake"),
        (vec!["--slf", slf, "-o", "out.jpg"], "unknown image type"),
        (vec!["--slf", raw, "-o", png], "use --slfraw"),
        (vec!["-o", png], "needs one of --reference, --slf"),
        (
            vec!["--reference", "--terms", "2", "-o", png],
            "--slf renders only",
        ),
        (vec!["--slf", slf, "--camera", "3", "-o", png], "--camera 3"),
    ];
    for (args, needle) in cases {
        let mut all = vec!["render"];
        all.extend(&args);
        all.extend(&small);
        let out = slfvk(&all);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {}", text(&out));
        assert!(text(&out).contains(needle), "{args:?}: {}", text(&out));
        assert!(!text(&out).contains("panicked"), "{args:?}: {}", text(&out));
    }
    assert!(!Path::new(png).exists());
    // --force takes the other scene's file, shapes matched by name.
    let out = slfvk(
        &[
            &["render", "--slf", other, "--force", "-o", png][..],
            &small,
        ]
        .concat(),
    );
    assert!(out.status.success(), "{}", text(&out));
}

#[test]
fn compressing_a_reflected_map_needs_the_scene_it_was_baked_from() {
    let chain = chain();
    let out = scratch().join("no-scene.slf");
    let cancel = AtomicBool::new(false);
    let refused = compress_file(
        &chain.raw,
        &out,
        &CompressOptions::new(Backend::Cpu),
        &cancel,
    );
    let message = format!("{:#}", refused.unwrap_err());
    assert!(
        message.contains("reflected direction map") && message.contains("blue_sphere"),
        "{message}"
    );
    let mut other = chain.scene.clone();
    other.materials[0].base_color = glam::Vec4::new(0.3, 0.3, 0.3, 1.0);
    let options = CompressOptions::new(Backend::Cpu).with_scene(std::sync::Arc::new(other));
    let refused = compress_file(&chain.raw, &out, &options, &cancel);
    let message = format!("{:#}", refused.unwrap_err());
    assert!(message.contains("baked from another scene"), "{message}");
    assert!(!out.exists(), "nothing written");
}
