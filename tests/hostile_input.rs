//! Hostile input (issue 8): every file of the Khronos validator corpus through `slfvk plan`,
//! hand-made adversarial glTF through `plan` and a tiny `bake`, absurd values of every
//! command's flags, and a bounded mutation test of the glTF/GLB importer and of the CLI on
//! damaged `.slfraw`/`.slf` files. Each hostile input must end in exit code 0 or 1 (never
//! 101, never a signal) within a bounded time, and a refusal must name the file or flag and
//! what is wrong.

mod common;

use common::{validator_corpus, Rng};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use slfvk::scene::import::{load, load_bytes};
use slfvk::slf::raw::RawReader;

/// The longest any single hostile command may run.
const COMMAND_LIMIT: Duration = Duration::from_secs(60);

/// A fresh empty directory under the target directory for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("hostile_input")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// What one run of the binary did.
struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    elapsed: Duration,
}

impl Run {
    fn text(&self) -> String {
        format!(
            "exit {:?} after {:.1} s\n--- stdout\n{}\n--- stderr\n{}",
            self.code,
            self.elapsed.as_secs_f64(),
            self.stdout,
            self.stderr
        )
    }
}

/// Runs `slfvk args` with the cache in `cache`, killing it past [`COMMAND_LIMIT`] (a hang is a
/// failure, reported as such).
fn slfvk(args: &[&str], cache: &Path) -> Run {
    let started = Instant::now();
    let mut child = Command::new(env!("CARGO_BIN_EXE_slfvk"))
        .args(args)
        .env("XDG_CACHE_HOME", cache)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Drain the pipes on threads so a chatty child cannot block on a full pipe.
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let read_out = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut out, &mut s);
        s
    });
    let read_err = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = std::io::Read::read_to_string(&mut err, &mut s);
        s
    });
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > COMMAND_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("slfvk {args:?} ran past {COMMAND_LIMIT:?} (a hang)");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    Run {
        code: status.code(),
        stdout: read_out.join().unwrap(),
        stderr: read_err.join().unwrap(),
        elapsed: started.elapsed(),
    }
}

/// Asserts a refusal: exit code 1 and an error line that contains every needle.
#[track_caller]
fn assert_refused(run: &Run, needles: &[&str]) {
    assert_eq!(run.code, Some(1), "expected exit 1:\n{}", run.text());
    let error = run
        .stderr
        .lines()
        .find(|l| l.starts_with("error: "))
        .unwrap_or_else(|| panic!("no error line:\n{}", run.text()));
    for needle in needles {
        assert!(
            error.contains(needle),
            "error does not name {needle:?}:\n{}",
            run.text()
        );
    }
}

#[track_caller]
fn assert_success(run: &Run) {
    assert_eq!(run.code, Some(0), "expected success:\n{}", run.text());
}

#[test]
fn validator_corpus_through_the_plan_command_never_panics_or_hangs() {
    let files = validator_corpus();
    assert!(files.len() > 300, "found {} files", files.len());
    let cache = scratch("corpus");
    let (mut planned, mut refused, mut slowest) = (0, 0, (Duration::ZERO, PathBuf::new()));
    let mut reasons = std::collections::BTreeMap::<String, usize>::new();
    for file in &files {
        let name = file.to_str().unwrap();
        let run = slfvk(&["plan", name, "--quality", "draft"], &cache);
        if run.elapsed > slowest.0 {
            slowest = (run.elapsed, file.clone());
        }
        match run.code {
            Some(0) => planned += 1,
            Some(1) => {
                let error = run.stderr.lines().find(|l| l.starts_with("error: "));
                let error =
                    error.unwrap_or_else(|| panic!("{name}: no error line\n{}", run.text()));
                assert!(
                    error.contains(name),
                    "{name}: the error does not name the file: {error}"
                );
                let reason = error.rsplit(": ").next().unwrap_or_default();
                assert!(!reason.trim().is_empty(), "{name}: no reason: {error}");
                *reasons.entry(reason_kind(error)).or_default() += 1;
                refused += 1;
            }
            _ => panic!("{name}: neither planned nor refused:\n{}", run.text()),
        }
    }
    eprintln!(
        "validator corpus through `slfvk plan`: {} files, {planned} planned, {refused} refused; \
         slowest {:.2} s ({})",
        files.len(),
        slowest.0.as_secs_f64(),
        slowest.1.display()
    );
    for (reason, count) in &reasons {
        eprintln!("  {count:>4} refused: {reason}");
    }
    // Measured on tests/data/validator: how the importer and the planner treat the corpus. A
    // changed count is a changed behaviour, to be explained (and this table updated) or fixed.
    // The corpus has no Draco file: decoding KHR_draco_mesh_compression changed no count (the
    // two "extension" refusals require other extensions).
    // The three "other" are two node graphs with a node reached twice and a primitive whose
    // POSITION accessor does not exist. Of the 242 planned files three have a punctual light;
    // the other 239 have no light and are planned in the white environment (before it, those
    // 239 were refused with "has no light").
    let expected = [
        ("fails validation", 67),
        ("does not parse", 51),
        ("bad GLB header", 7),
        ("other", 3),
        ("extension", 2),
    ];
    let expected: std::collections::BTreeMap<String, usize> = expected
        .iter()
        .map(|&(reason, count)| (reason.to_string(), count))
        .collect();
    assert_eq!(reasons, expected, "refusals per reason");
    assert_eq!(planned, 242, "corpus files planned");
    planner_and_position_maps_on_the_corpus_geometry(&files);
}

/// The planner in-process (where the white environment of `load_scene` is not added), with a
/// light given to every loadable file: run the planner and an 8×8 position map of each planned shape in-process, where a
/// panic is caught and named.
fn planner_and_position_maps_on_the_corpus_geometry(files: &[PathBuf]) {
    use slfvk::bake::plan::{plan, Quality};
    use slfvk::bake::position_map::{rasterize, PositionMapParams};
    use slfvk::slf::settings::SettingsOverrides;
    let (mut planned, mut maps, mut refused_maps, mut panicked) = (0, 0, 0, Vec::new());
    let mut excluded = 0;
    for file in files {
        let Ok(mut scene) = load(file) else {
            continue;
        };
        scene.lights.push(slfvk::scene::Light {
            name: "added".into(),
            kind: slfvk::scene::LightKind::Directional,
            position: glam::Vec3::ZERO,
            direction: glam::Vec3::NEG_Y,
            intensity: glam::Vec3::ONE,
            range: None,
        });
        let result = std::panic::catch_unwind(|| {
            let overrides = SettingsOverrides {
                x: Some(8),
                y: Some(8),
                ..Default::default()
            };
            let Ok(plan) = plan(&scene, Quality::Draft, &overrides, 1) else {
                return (0, 0, 0, 0);
            };
            let (mut ok, mut err) = (0, 0);
            for p in &plan.shapes {
                match rasterize(
                    &scene.shapes[p.shape],
                    p.settings.grid.x,
                    p.settings.grid.y,
                    &PositionMapParams::default(),
                ) {
                    Ok(_) => ok += 1,
                    Err(_) => err += 1,
                }
            }
            (1, ok, err, plan.excluded.len())
        });
        match result {
            Ok((p, ok, err, ex)) => {
                planned += p;
                excluded += ex;
                maps += ok;
                refused_maps += err;
            }
            Err(_) => panicked.push(file.clone()),
        }
    }
    eprintln!(
        "validator corpus with a light added: {planned} scenes planned ({excluded} shapes \
         excluded), {maps} position maps made, {refused_maps} refused, {} panicked",
        panicked.len()
    );
    assert!(panicked.is_empty(), "panicked on {panicked:?}");
    // Regression floor, measured: 242 (the rest do not load), with 0 shapes excluded and 0
    // position maps made (measured with generated lightmap UVs, engine/scene/lightmap.rs).
    assert!(
        planned >= 240,
        "only {planned} corpus scenes planned with a light"
    );
}

/// A coarse class of a refusal, for the corpus summary.
fn reason_kind(error: &str) -> String {
    let kinds = [
        ("has no light", "no light"),
        ("parsing glTF", "does not parse"),
        ("invalid glTF", "fails validation"),
        ("GLB", "bad GLB header"),
        ("could not be loaded", "buffer missing or short"),
        ("lies outside", "view outside its buffer"),
        ("overrun", "accessor outside its view"),
        ("image", "image"),
        ("extension", "extension"),
    ];
    kinds
        .iter()
        .find(|(needle, _)| error.contains(needle))
        .map_or("other", |(_, kind)| kind)
        .to_string()
}

// ---------------------------------------------------------------------------------------
// Hand-made adversarial glTF.

/// One triangle mesh of a test scene.
#[derive(Clone)]
struct Mesh {
    positions: Vec<[f32; 3]>,
    uvs: Option<Vec<[f32; 2]>>,
    indices: Option<Vec<u32>>,
}

/// The unit quad z = 0 with UVs = xy, as two triangles.
fn quad() -> Mesh {
    Mesh {
        positions: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ],
        uvs: Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
        indices: Some(vec![0, 1, 2, 0, 2, 3]),
    }
}

/// A scene with `mesh` on node 0 (named `probe`) and a point light above it (node 1), its
/// data in one embedded base64 buffer. Accessors: 0 POSITION, 1 TEXCOORD_0 (if any), then
/// the indices (if any).
fn scene_json(mesh: &Mesh) -> Value {
    let mut bin = Vec::new();
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut add = |bytes: Vec<u8>, count: usize, kind: &str, component: u32| {
        views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
        accessors.push(json!({
            "bufferView": views.len() - 1, "componentType": component, "count": count, "type": kind
        }));
        bin.extend(bytes);
        accessors.len() - 1
    };
    let floats = |v: &[f32]| v.iter().flat_map(|f| f.to_le_bytes()).collect::<Vec<u8>>();
    let flat: Vec<f32> = mesh.positions.iter().flatten().copied().collect();
    let mut attributes =
        json!({"POSITION": add(floats(&flat), mesh.positions.len(), "VEC3", 5126)});
    if let Some(uvs) = &mesh.uvs {
        let flat: Vec<f32> = uvs.iter().flatten().copied().collect();
        attributes["TEXCOORD_0"] = json!(add(floats(&flat), uvs.len(), "VEC2", 5126));
    }
    let mut primitive = json!({"attributes": attributes});
    if let Some(indices) = &mesh.indices {
        let bytes = indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        primitive["indices"] = json!(add(bytes, indices.len(), "SCALAR", 5125));
    }
    json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": 20.0}]}},
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [
            {"name": "probe", "mesh": 0},
            {"name": "lamp", "translation": [0.5, 0.5, 2.0],
             "extensions": {"KHR_lights_punctual": {"light": 0}}}
        ],
        "meshes": [{"name": "m", "primitives": [primitive]}],
        "buffers": [{
            "byteLength": bin.len(),
            "uri": format!("data:application/octet-stream;base64,{}", base64::encode(&bin))
        }],
        "bufferViews": views,
        "accessors": accessors
    })
}

/// A GLB of `json` with its buffer 0 moved into the binary chunk.
fn glb(mut json: Value) -> Vec<u8> {
    let uri = json["buffers"][0]["uri"].as_str().unwrap().to_string();
    let bin = base64::decode(uri.split_once(";base64,").unwrap().1).unwrap();
    json["buffers"][0].as_object_mut().unwrap().remove("uri");
    let mut text = serde_json::to_vec(&json).unwrap();
    while !text.len().is_multiple_of(4) {
        text.push(b' ');
    }
    let mut bin = bin;
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + text.len() + 8 + bin.len();
    let mut out = Vec::new();
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((text.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(text);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    out
}

/// A PNG whose header declares `width × height` (valid chunk CRCs) and whose one IDAT holds
/// a few bytes: a decoder that trusts the header allocates width × height first.
fn png_declaring(width: u32, height: u32) -> Vec<u8> {
    fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
        out.extend((data.len() as u32).to_be_bytes());
        let mut crc = crc32fast::Hasher::new();
        crc.update(kind);
        crc.update(data);
        out.extend(kind);
        out.extend(data);
        out.extend(crc.finalize().to_be_bytes());
    }
    let mut out = b"\x89PNG\r\n\x1a\n".to_vec();
    let mut ihdr = Vec::new();
    ihdr.extend(width.to_be_bytes());
    ihdr.extend(height.to_be_bytes());
    ihdr.extend([8, 6, 0, 0, 0]); // 8-bit RGBA, deflate, no filter, no interlace
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(
        &mut out,
        b"IDAT",
        &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01],
    );
    chunk(&mut out, b"IEND", &[]);
    out
}

/// Adds a base-colour texture from image `uri` to the scene's mesh.
fn with_texture(mut json: Value, uri: &str) -> Value {
    json["images"] = json!([{"uri": uri}]);
    json["textures"] = json!([{"source": 0}]);
    json["materials"] = json!([{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]);
    json["meshes"][0]["primitives"][0]["material"] = json!(0);
    json
}

/// What a hostile file should do.
enum Expect {
    /// `plan` succeeds; stderr names every needle (a warning), and a tiny bake succeeds with
    /// only finite values when `bake` is set.
    Plans {
        warnings: &'static [&'static str],
        bake: Bake,
    },
    /// `plan` exits 1 naming the file and every needle.
    Refused(&'static [&'static str]),
}

/// What the tiny bake of a plannable file should do.
#[derive(Clone, Copy)]
enum Bake {
    /// Not tried (the plan is the point of the case).
    Skip,
    /// Succeeds; every value of the `.slfraw` is finite.
    Finite,
    /// Exits 1 naming every needle.
    Refused(&'static [&'static str]),
}

/// One adversarial case: a file name, its bytes, and extra files beside it.
struct Case {
    file: &'static str,
    bytes: Vec<u8>,
    beside: Vec<(&'static str, Vec<u8>)>,
    expect: Expect,
}

fn case(file: &'static str, json: &Value, expect: Expect) -> Case {
    Case {
        file,
        bytes: serde_json::to_vec(json).unwrap(),
        beside: Vec::new(),
        expect,
    }
}

fn adversarial_cases() -> Vec<Case> {
    use Expect::{Plans, Refused};
    let mut cases = Vec::new();
    let nan = f32::NAN;
    let plans = |warnings| Plans {
        warnings,
        bake: Bake::Finite,
    };
    // The scene's only shape is gone: planning works, baking has nothing to do.
    let nothing_to_bake = |warnings| Plans {
        warnings,
        bake: Bake::Refused(&["nothing to bake", "no shape can be baked"]),
    };

    let mut m = quad();
    m.positions.push([nan, 0.0, 0.0]);
    m.uvs.as_mut().unwrap().push([0.5, 0.5]);
    m.indices.as_mut().unwrap().extend([1, 4, 2]);
    cases.push(case(
        "nan_some.gltf",
        &scene_json(&m),
        plans(&["dropped 1 of 3 triangles: 1 with a NaN"]),
    ));
    let mut m = quad();
    m.positions = vec![[nan; 3]; 4];
    cases.push(case(
        "nan_all.gltf",
        &scene_json(&m),
        nothing_to_bake(&["no triangle with area is left"]),
    ));
    let mut m = quad();
    m.positions[3] = [0.0, f32::INFINITY, 0.0];
    cases.push(case(
        "inf_some.gltf",
        &scene_json(&m),
        plans(&["dropped 1 of 2 triangles"]),
    ));
    let mut m = quad();
    m.positions[3] = [0.0, 1e30, 0.0];
    cases.push(case(
        "huge_coordinate.gltf",
        &scene_json(&m),
        plans(&["dropped 1 of 2 triangles"]),
    ));
    let mut m = quad();
    m.indices.as_mut().unwrap().extend([0, 1, 1, 0, 1, 0]);
    m.positions.push([2.0, 0.0, 0.0]);
    m.uvs.as_mut().unwrap().push([1.0, 0.0]);
    m.indices.as_mut().unwrap().extend([0, 1, 4]); // collinear: zero area
    cases.push(case(
        "degenerate_some.gltf",
        &scene_json(&m),
        plans(&["dropped 3 of 5 triangles: 3 with zero area"]),
    ));
    let mut m = quad();
    m.positions = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [3.0, 0.0, 0.0],
    ];
    cases.push(case(
        "degenerate_all.gltf",
        &scene_json(&m),
        nothing_to_bake(&["no triangle with area is left"]),
    ));
    let mut m = quad();
    m.uvs = None;
    // A missing, tiling, NaN or overlapping lightmap set gets generated UVs
    // (engine/scene/lightmap.rs): the shape bakes.
    cases.push(case("no_uvs.gltf", &scene_json(&m), plans(&[])));
    let mut m = quad();
    m.uvs = Some(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 0.0]]); // both triangles on one half
    cases.push(case("overlapping_uvs.gltf", &scene_json(&m), plans(&[])));
    let mut m = quad();
    m.uvs.as_mut().unwrap()[2] = [3.0, 1.0];
    cases.push(case("uvs_outside.gltf", &scene_json(&m), plans(&[])));
    let mut m = quad();
    m.uvs.as_mut().unwrap()[2] = [nan, 1.0];
    cases.push(case("uvs_nan.gltf", &scene_json(&m), plans(&[])));

    let mut m = quad();
    m.indices = Some(vec![0, 1, 7]);
    cases.push(case(
        "index_out_of_range.gltf",
        &scene_json(&m),
        Refused(&["index 2 is 7", "4 vertices"]),
    ));
    let mut json = scene_json(&quad());
    json["accessors"][0]["count"] = json!(1u64 << 31);
    cases.push(case("count_2_31.gltf", &json, Refused(&["POSITION"])));
    let mut json = scene_json(&quad());
    json["accessors"][0]
        .as_object_mut()
        .unwrap()
        .remove("bufferView");
    json["accessors"][0]["count"] = json!(1u64 << 25);
    cases.push(case(
        "count_without_view.gltf",
        &json,
        Refused(&["no buffer view", "33554432"]),
    ));
    let mut json = scene_json(&quad());
    json["bufferViews"][0]["byteOffset"] = json!(1 << 20);
    cases.push(case(
        "offset_beyond_buffer.gltf",
        &json,
        Refused(&["outside its buffer"]),
    ));
    let mut json = scene_json(&quad());
    json["buffers"][0]["uri"] = json!("missing.bin");
    cases.push(case("missing_bin.gltf", &json, Refused(&["missing.bin"])));
    let mut json = scene_json(&quad());
    json["buffers"][0]["uri"] = json!("/dev/zero");
    cases.push(case(
        "device_as_buffer.gltf",
        &json,
        Refused(&["/dev/zero", "not a regular file"]),
    ));
    let json = with_texture(scene_json(&quad()), "missing.png");
    cases.push(case("missing_image.gltf", &json, Refused(&["missing.png"])));
    let mut huge = case(
        "huge_png.gltf",
        &with_texture(scene_json(&quad()), "huge.png"),
        Refused(&["100000×100000"]),
    );
    huge.beside
        .push(("huge.png", png_declaring(100_000, 100_000)));
    cases.push(huge);
    cases.push(Case {
        file: "broken.gltf",
        bytes: br#"{"asset": {"version": "2.0"}, "nodes": [{"mesh": 0"#.to_vec(),
        beside: Vec::new(),
        expect: Refused(&["parsing glTF"]),
    });
    cases.push(Case {
        file: "empty.gltf",
        bytes: Vec::new(),
        beside: Vec::new(),
        expect: Refused(&["parsing glTF"]),
    });
    let mut lying = glb(scene_json(&quad()));
    lying[12..16].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes()); // JSON chunk length
    cases.push(Case {
        file: "lying_chunk.glb",
        bytes: lying,
        beside: Vec::new(),
        expect: Refused(&["parsing glTF"]),
    });
    // The Draco Suzanne with its stream's buffer view cut to 20000 of 20997 bytes (a same-length
    // edit of the JSON chunk, so the GLB's chunk lengths stay true).
    let suzanne = std::fs::read(common::models().join("Suzanne/suzanne.glb")).unwrap();
    let view = br#""bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":20997}"#;
    let at = suzanne
        .windows(view.len())
        .position(|w| w == view)
        .expect("suzanne.glb's buffer view");
    let mut cut = suzanne.clone();
    cut[at + view.len() - 6..at + view.len() - 1].copy_from_slice(b"20000");
    cases.push(Case {
        file: "draco_truncated.glb",
        bytes: cut,
        beside: Vec::new(),
        expect: Refused(&[
            "Suzanne/Suzanne#0",
            "KHR_draco_mesh_compression",
            "buffer view 0",
        ]),
    });
    let mut lying = glb(scene_json(&quad()));
    lying[8..12].copy_from_slice(&u32::MAX.to_le_bytes()); // total length
    cases.push(Case {
        file: "lying_length.glb",
        bytes: lying,
        beside: Vec::new(),
        expect: Refused(&["GLB declares 4294967295 bytes"]),
    });
    cases.push(Case {
        file: "valid.glb",
        bytes: glb(scene_json(&quad())),
        beside: Vec::new(),
        expect: plans(&[]),
    });

    // Found by the gltf_import fuzz target: the gltf crate's `Image::source` and
    // `Camera::projection` unwrap what its validation lets through.
    let mut json = with_texture(scene_json(&quad()), "unused.png");
    json["images"] = json!([{"bufferView": 0}]);
    cases.push(case(
        "image_view_without_mime_type.gltf",
        &json,
        Refused(&["decoding image 0"]),
    ));
    let mut json = with_texture(scene_json(&quad()), "unused.png");
    json["images"] = json!([{"name": "nothing"}]);
    cases.push(case(
        "image_without_source.gltf",
        &json,
        Refused(&["neither a uri nor a bufferView"]),
    ));
    let mut json = scene_json(&quad());
    json["cameras"] = json!([{"type": "orthographic", "perspective": {"yfov": 1.0, "znear": 0.1}}]);
    json["nodes"][1]["camera"] = json!(0);
    cases.push(case(
        "camera_type_mismatch.gltf",
        &json,
        plans(&["lacks the projection object"]),
    ));
    let mut json = scene_json(&quad());
    json["extensions"]["KHR_lights_punctual"]["lights"][0]["intensity"] = json!(1e39);
    cases.push(case(
        "infinite_light.gltf",
        &json,
        Refused(&["light lamp", "not finite"]),
    ));
    let mut json = scene_json(&quad());
    json["materials"] = json!([{"name": "sun", "emissiveFactor": [1e39, 1.0, 1.0]}]);
    json["meshes"][0]["primitives"][0]["material"] = json!(0);
    cases.push(case(
        "infinite_emission.gltf",
        &json,
        Refused(&["material sun", "emissiveFactor"]),
    ));
    let mut json = scene_json(&quad());
    json["nodes"][0]["children"] = json!([0]);
    cases.push(case(
        "own_ancestor.gltf",
        &json,
        Refused(&["node 0 is reached twice"]),
    ));
    let mut json = scene_json(&quad());
    json["nodes"][0]["children"] = json!([2]);
    json["nodes"]
        .as_array_mut()
        .unwrap()
        .push(json!({"children": [0]}));
    cases.push(case("cycle.gltf", &json, Refused(&["reached twice"])));
    let mut json = scene_json(&quad());
    let depth = 5000;
    let nodes = json["nodes"].as_array_mut().unwrap();
    nodes[0].as_object_mut().unwrap().remove("mesh");
    nodes[0]["children"] = json!([2]);
    for i in 0..depth {
        let next = if i + 1 < depth {
            json!([3 + i])
        } else {
            json!([])
        };
        nodes.push(json!({"children": next, "mesh": 0}));
    }
    cases.push(case(
        "deep_hierarchy.gltf",
        &json,
        Plans {
            warnings: &[],
            bake: Bake::Skip,
        },
    ));
    let mut json = scene_json(&quad());
    let many = 100_000;
    let nodes = json["nodes"].as_array_mut().unwrap();
    nodes.extend((0..many).map(|_| json!({"mesh": 0})));
    json["scenes"][0]["nodes"] = json!((0..many + 2).collect::<Vec<_>>());
    cases.push(case(
        "hundred_thousand_instances.gltf",
        &json,
        Refused(&["more than 65536 shapes"]),
    ));
    cases
}

#[test]
fn adversarial_gltf_is_refused_by_name_or_baked_without_nan() {
    let dir = scratch("adversarial");
    let cache = dir.join("cache");
    let mut summary = Vec::new();
    for case in adversarial_cases() {
        let file = dir.join(case.file);
        std::fs::write(&file, &case.bytes).unwrap();
        for (name, bytes) in &case.beside {
            std::fs::write(dir.join(name), bytes).unwrap();
        }
        let name = file.to_str().unwrap();
        let plan = slfvk(&["plan", name, "--quality", "draft"], &cache);
        let outcome = match &case.expect {
            Expect::Refused(needles) => {
                let mut all = vec![name];
                all.extend_from_slice(needles);
                assert_refused(&plan, &all);
                "refused"
            }
            Expect::Plans { warnings, bake } => {
                assert_success(&plan);
                for w in *warnings {
                    assert!(
                        plan.stderr.contains(w),
                        "{}: no warning {w:?}:\n{}",
                        case.file,
                        plan.text()
                    );
                }
                let scene = load(&file).unwrap();
                for shape in &scene.shapes {
                    assert!(
                        shape.positions.iter().all(|p| p.is_finite()),
                        "{}: shape {} keeps a non-finite position",
                        case.file,
                        shape.name
                    );
                }
                check_tiny_bake(&dir, &cache, &file, *bake);
                "planned"
            }
        };
        summary.push(format!(
            "{} {outcome} in {:.2} s",
            case.file,
            plan.elapsed.as_secs_f64()
        ));
    }
    eprintln!("adversarial glTF:\n  {}", summary.join("\n  "));
}

/// Bakes `file` at 4×4 texels, 1 spp, and checks the outcome.
fn check_tiny_bake(dir: &Path, cache: &Path, file: &Path, bake: Bake) {
    let raw = dir.join(file.with_extension("slfraw").file_name().unwrap());
    let args = [
        "bake",
        file.to_str().unwrap(),
        "-o",
        raw.to_str().unwrap(),
        "--quality",
        "draft",
        "--x",
        "4",
        "--y",
        "4",
        "--spp",
        "1",
        "--fresh",
    ];
    if matches!(bake, Bake::Skip) {
        return;
    }
    let run = slfvk(&args, cache);
    match bake {
        Bake::Skip => {}
        Bake::Finite => {
            assert_success(&run);
            let reader = RawReader::open(&raw).unwrap();
            for (i, shape) in reader.header().shapes.iter().enumerate() {
                let values = reader.read_shape(i).unwrap();
                assert!(
                    values.iter().all(|v| v.is_finite()),
                    "{}: shape {} baked a non-finite value",
                    file.display(),
                    shape.name
                );
            }
        }
        Bake::Refused(needles) => assert_refused(&run, needles),
    }
}

// ---------------------------------------------------------------------------------------
// Absurd command-line values.

/// A tiny bake of the built-in scene and its compression, made once for the tests below.
fn tiny_files() -> &'static (PathBuf, PathBuf) {
    static FILES: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    FILES.get_or_init(|| {
        let dir = scratch("tiny");
        let raw = dir.join("tiny.slfraw");
        let slf = dir.join("tiny.slf");
        let (r, s) = (raw.to_str().unwrap(), slf.to_str().unwrap());
        let tiny = [
            "--quality",
            "draft",
            "--x",
            "2",
            "--y",
            "2",
            "--z",
            "2",
            "--w",
            "2",
        ];
        let mut bake = vec!["bake", "-o", r, "--spp", "1", "--s", "1"];
        bake.extend(tiny);
        assert_success(&slfvk(&bake, &dir));
        assert_success(&slfvk(&["compress", r, "-o", s, "--backend", "cpu"], &dir));
        (raw, slf)
    })
}

#[test]
fn absurd_flag_values_are_refused_by_flag_and_value() {
    let dir = scratch("flags");
    let (raw, slf) = tiny_files();
    let (raw, slf) = (raw.to_str().unwrap(), slf.to_str().unwrap());
    let out = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let (slfraw_out, slf_out, png, csv) =
        (out("o.slfraw"), out("o.slf"), out("o.png"), out("p.csv"));
    let rays = out("rays.csv");
    let acc = out("accuracy");
    std::fs::write(&rays, "x,y,z,dx,dy,dz\n0,0,0,0,1,0\n").unwrap();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (vec!["plan", "--x", "0"], vec!["x = 0"]),
        (vec!["plan", "--y", "0"], vec!["y = 0"]),
        (vec!["plan", "--z", "0"], vec!["z = 0"]),
        (vec!["plan", "--w", "0"], vec!["w = 0"]),
        (vec!["plan", "--s", "0"], vec!["s = 0"]),
        (vec!["plan", "--spp", "0"], vec!["spp = 0"]),
        (vec!["plan", "--k", "0"], vec!["k = 0"]),
        (vec!["plan", "--clusters", "0"], vec!["clusters = 0"]),
        (vec!["plan", "--x", "100000"], vec!["x = 100000", "65536"]),
        (
            vec!["plan", "--x", "65536", "--y", "65536"],
            vec!["65536×65536", "points"],
        ),
        (
            vec!["plan", "--z", "4096", "--w", "4096"],
            vec!["4096×4096", "directions"],
        ),
        (vec!["plan", "--s", "65"], vec!["s = 65", "64"]),
        (
            vec!["plan", "--s", "64", "--spp", "4294967295"],
            vec!["s²·spp", "4294967295"],
        ),
        (
            vec![
                "plan", "--x", "8192", "--y", "8192", "--z", "64", "--w", "32",
            ],
            vec!["8192×8192×64×32", "1536.0 GiB", "32.0 GiB"],
        ),
        (
            vec!["plan", "--quality", "insane"],
            vec!["'insane'", "--quality"],
        ),
        (
            vec!["compress", raw, "-o", &slf_out, "--backend", "tpu"],
            vec!["'tpu'", "--backend"],
        ),
        (
            vec!["compress", raw, "-o", &slf_out, "--precision", "f64"],
            vec!["'f64'", "--precision"],
        ),
        (
            vec!["bench", "accuracy", "--out", &acc, "--sweeps", "k,q"],
            vec!["'q'", "--sweeps"],
        ),
        (
            vec!["plan", "--x", "99999999999"],
            vec!["'99999999999'", "--x"],
        ),
        (vec!["plan", "--spp=-1"], vec!["'-1'", "--spp"]),
        (vec!["bake", "-o", &slfraw_out, "--x", "0"], vec!["x = 0"]),
        (
            vec!["bake", "-o", &slfraw_out, "--spp", "0"],
            vec!["spp = 0"],
        ),
        (
            vec![
                "bake",
                "-o",
                &slfraw_out,
                "--threads",
                "0",
                "--x",
                "2",
                "--y",
                "2",
            ],
            vec!["--threads 0"],
        ),
        (
            vec![
                "compress",
                raw,
                "-o",
                &slf_out,
                "--backend",
                "cpu",
                "--terms",
                "0",
            ],
            vec!["--terms 0"],
        ),
        (
            vec![
                "compress",
                raw,
                "-o",
                &slf_out,
                "--backend",
                "cpu",
                "--clusters",
                "0",
            ],
            vec!["--clusters 0"],
        ),
        (
            vec!["render", "--reference", "-o", &png, "--width", "0"],
            vec!["0×512"],
        ),
        (
            vec!["render", "--reference", "-o", &png, "--height", "0"],
            vec!["512×0"],
        ),
        (
            vec!["render", "--reference", "-o", &png, "--spp", "0"],
            vec!["0 spp"],
        ),
        (
            vec![
                "render",
                "--reference",
                "-o",
                &png,
                "--width",
                "100000",
                "--height",
                "100000",
            ],
            vec!["--width 100000", "268435456"],
        ),
        (
            vec!["render", "--slf", slf, "-o", &png, "--spp", "0"],
            vec!["0 spp"],
        ),
        (
            vec!["render", "--slf", slf, "-o", &png, "--width", "0"],
            vec!["0×512"],
        ),
        (
            vec!["render", "--reference", "-o", &png, "--camera", "99"],
            vec!["99"],
        ),
        (vec!["run", "--headless", "--width", "0"], vec!["--width 0"]),
        (
            vec!["run", "--headless", "--height", "100000"],
            vec!["--height 100000", "16384"],
        ),
        (
            vec!["run", "--headless", "--frames", "0"],
            vec!["--frames 0"],
        ),
        (
            vec![
                "probe",
                "--rays",
                &rays,
                "--reference",
                "--spp",
                "0",
                "-o",
                &csv,
            ],
            vec!["--spp 0"],
        ),
        (
            vec!["probe", "--rays", "/dev/zero", "--reference", "-o", &csv],
            vec!["/dev/zero", "not a regular file"],
        ),
        (
            vec!["plan", "/dev/zero"],
            vec!["/dev/zero", "not a regular file"],
        ),
        (vec!["info", "/dev/zero"], vec!["/dev/zero", "truncated"]),
        (vec!["bench", "cpca", "--rows", "0"], vec!["--rows 0"]),
        (vec!["bench", "cpca", "--terms", "0"], vec!["--terms 0"]),
        (
            vec!["bench", "cpca", "--clusters", "0"],
            vec!["--clusters 0"],
        ),
        (
            vec![
                "bench",
                "cpca",
                "--rows",
                "4294967295",
                "--columns",
                "4294967295",
            ],
            vec!["--rows 4294967295", "--columns 4294967295", "would need"],
        ),
        (vec!["bench", "rays", "--rays", "0"], vec!["--rays 0"]),
        (
            vec!["bench", "rays", "--triangles", "1000000000000"],
            vec!["--triangles 1000000000000"],
        ),
        (vec!["bench", "rays", "--threads", "0"], vec!["--threads 0"]),
        (
            vec!["bench", "paths", "--seconds", "0"],
            vec!["--seconds 0"],
        ),
        (vec!["bench", "paths", "--x", "0"], vec!["x = 0"]),
        (
            vec!["bench", "fps", "--slf", slf, "--frames", "0"],
            vec!["at least one frame"],
        ),
        (
            vec!["bench", "fps", "--slf", slf, "--width", "0"],
            vec!["--width 0"],
        ),
        (vec!["bench", "stages", "--frames", "0"], vec!["--frames 0"]),
        (vec!["bench", "stages", "--width", "0"], vec!["--width 0"]),
        (vec!["bench", "stages", "--spp", "0"], vec!["--spp 0"]),
        (
            vec!["bench", "accuracy", "--out", &acc, "--budget-minutes", "0"],
            vec!["--budget-minutes 0"],
        ),
        (
            vec![
                "bench",
                "accuracy",
                "--out",
                &acc,
                "--budget-minutes",
                "NaN",
            ],
            vec!["--budget-minutes NaN"],
        ),
        (
            vec!["bench", "accuracy", "--out", &acc, "--probes", "0"],
            vec!["--probes 0"],
        ),
        (
            vec!["bench", "accuracy", "--out", &acc, "--frame-height", "0"],
            vec!["--frame-height 0"],
        ),
    ];
    let mut slowest = Duration::ZERO;
    for (args, needles) in &cases {
        let run = slfvk(args, &dir);
        slowest = slowest.max(run.elapsed);
        assert_refused(&run, needles);
    }
    eprintln!(
        "{} absurd flag values refused, slowest {:.2} s",
        cases.len(),
        slowest.as_secs_f64()
    );
}

#[test]
fn gpu_sizes_beyond_the_device_limit_are_refused_naming_the_limit() {
    let dir = scratch("gpu_limits");
    let devices = slfvk(&["devices"], &dir);
    if devices.code != Some(0) {
        let why = format!("`slfvk devices` finds none: {}", devices.stderr.trim());
        common::skip_without_gpu("gpu_sizes_beyond_the_device_limit", &why);
        return;
    }
    let (_, slf) = tiny_files();
    let png = dir.join("o.png");
    let wide = ["--width", "100000", "--height", "8"];
    let mut render = vec![
        "render",
        "--slf",
        slf.to_str().unwrap(),
        "--gpu",
        "-o",
        png.to_str().unwrap(),
    ];
    render.extend(wide);
    let mut fps = vec![
        "bench",
        "fps",
        "--slf",
        slf.to_str().unwrap(),
        "--frames",
        "1",
    ];
    fps.extend(wide);
    for args in [render, fps] {
        assert_refused(&slfvk(&args, &dir), &["[100000, 8]", "maxImageDimension2D"]);
    }
}

#[test]
fn terms_and_clusters_beyond_the_matrix_are_clamped_with_a_warning() {
    let dir = scratch("clamp");
    let plan = slfvk(
        &[
            "plan",
            "--quality",
            "draft",
            "--x",
            "2",
            "--y",
            "2",
            "--k",
            "1000",
            "--clusters",
            "1000",
        ],
        &dir,
    );
    assert_success(&plan);
    assert!(
        plan.stdout.contains("k 1000 clamped to 1"),
        "{}",
        plan.text()
    );
    assert!(
        plan.stdout.contains("η 1000 clamped to 4"),
        "{}",
        plan.text()
    );
    let (raw, _) = tiny_files();
    let slf = dir.join("clamped.slf");
    let run = slfvk(
        &[
            "compress",
            raw.to_str().unwrap(),
            "-o",
            slf.to_str().unwrap(),
            "--backend",
            "cpu",
            "--terms",
            "50",
        ],
        &dir,
    );
    assert_success(&run);
    assert!(
        run.stdout.contains("warning: shape") && run.stdout.contains("k 50 clamped to"),
        "{}",
        run.text()
    );
}

// ---------------------------------------------------------------------------------------
// Bounded mutation tests.

/// Numbers that stress indices, counts and offsets when written over a JSON number.
const HOSTILE_NUMBERS: &[&str] = &[
    "0",
    "-1",
    "3",
    "255",
    "65536",
    "2147483648",
    "4294967295",
    "18446744073709551615",
    "1e39",
    "-1e39",
    "0.5",
];

/// One mutant of `bytes`: a truncation, bit flips, a run of one byte, a huge u32 or u64 at
/// one of `offsets` (or anywhere), or (for JSON) one number replaced by a hostile one.
fn mutate(bytes: &[u8], offsets: &[usize], json: bool, rng: &mut Rng) -> Vec<u8> {
    let mut m = bytes.to_vec();
    match rng.below(if json { 5 } else { 4 }) {
        0 => m.truncate(rng.below(bytes.len())),
        1 => {
            for _ in 0..1 + rng.below(8) {
                let at = rng.below(m.len());
                m[at] ^= 1 << rng.below(8);
            }
        }
        2 => {
            let at = rng.below(m.len());
            let len = (1 + rng.below(64)).min(m.len() - at);
            let byte = [0u8, 0xFF, b'9', b'"'][rng.below(4)];
            m[at..at + len].fill(byte);
        }
        3 => {
            let at = if !offsets.is_empty() && rng.below(2) == 0 {
                offsets[rng.below(offsets.len())]
            } else {
                rng.below(m.len())
            };
            let huge: &[u8] = if rng.below(2) == 0 {
                &[0xFF, 0xFF, 0xFF, 0x7F]
            } else {
                &[0xFF; 8]
            };
            let end = (at + huge.len()).min(m.len());
            m[at..end].copy_from_slice(&huge[..end - at]);
        }
        _ => {
            let numbers: Vec<(usize, usize)> = number_spans(&m);
            if let Some(&(start, end)) = numbers.get(rng.below(numbers.len().max(1))) {
                let replacement = HOSTILE_NUMBERS[rng.below(HOSTILE_NUMBERS.len())];
                m.splice(start..end, replacement.bytes());
            }
        }
    }
    m
}

/// Byte ranges of the unsigned integer literals of a JSON text.
fn number_spans(text: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut i = 0;
    while i < text.len() {
        if text[i].is_ascii_digit() && (i == 0 || !text[i - 1].is_ascii_alphanumeric()) {
            let start = i;
            while i < text.len() && text[i].is_ascii_digit() {
                i += 1;
            }
            spans.push((start, i));
        } else {
            i += 1;
        }
    }
    spans
}

#[test]
fn mutated_gltf_and_glb_never_panic_and_finish_in_bounded_time() {
    let dir = scratch("mutants");
    // No base64 buffer in the JSON mutants: a .bin beside it, so number mutations reach
    // accessors and views rather than the base64 text.
    let mut json = with_texture(scene_json(&quad()), "tex.png");
    let uri = json["buffers"][0]["uri"].as_str().unwrap().to_string();
    let bin = base64::decode(uri.split_once(";base64,").unwrap().1).unwrap();
    std::fs::write(dir.join("mesh.bin"), &bin).unwrap();
    let mut png = Vec::new();
    image::DynamicImage::new_rgba8(2, 2)
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .unwrap();
    std::fs::write(dir.join("tex.png"), &png).unwrap();
    json["buffers"][0]["uri"] = json!("mesh.bin");
    let text = serde_json::to_vec_pretty(&json).unwrap();
    let binary = glb(scene_json(&quad()));
    let json_len = u32::from_le_bytes(binary[12..16].try_into().unwrap()) as usize;
    let glb_offsets = [4, 8, 12, 16, 20 + json_len, 24 + json_len];
    assert!(load_bytes(&text, &dir, "base.gltf").is_ok());
    assert!(load_bytes(&binary, &dir, "base.glb").is_ok());

    let mutants = 1000;
    let mut rng = Rng(0x4057_11E5);
    let (mut loaded, mut refused, mut panicked) = (0, 0, Vec::new());
    let started = Instant::now();
    let mut slowest = Duration::ZERO;
    for i in 0..mutants {
        let (base, offsets, is_json): (&[u8], &[usize], bool) = if i % 2 == 0 {
            (&text, &[], true)
        } else {
            (&binary, &glb_offsets, false)
        };
        let mutant = mutate(base, offsets, is_json, &mut rng);
        let one = Instant::now();
        match std::panic::catch_unwind(|| load_bytes(&mutant, &dir, "mutant")) {
            Ok(Ok(scene)) => {
                loaded += 1;
                let finite = scene
                    .shapes
                    .iter()
                    .all(|s| s.positions.iter().all(|p| p.is_finite()));
                assert!(finite, "mutant {i} loaded a non-finite position");
            }
            Ok(Err(_)) => refused += 1,
            Err(_) => {
                let path = dir.join(format!(
                    "panic-{i}.{}",
                    if is_json { "gltf" } else { "glb" }
                ));
                std::fs::write(&path, &mutant).unwrap();
                panicked.push(path);
            }
        }
        slowest = slowest.max(one.elapsed());
    }
    eprintln!(
        "{mutants} glTF/GLB mutants: {loaded} loaded, {refused} refused, {} panicked in {:.2} s \
         (slowest {:.3} s)",
        panicked.len(),
        started.elapsed().as_secs_f64(),
        slowest.as_secs_f64()
    );
    assert!(panicked.is_empty(), "panicked on {panicked:?}");
    assert!(
        slowest < Duration::from_secs(5),
        "a mutant took {slowest:?}"
    );
    assert!(
        loaded > 0 && refused > 0,
        "mutants should both load and fail"
    );
}

#[test]
fn damaged_light_field_files_are_refused_by_the_commands_with_exit_code_1() {
    let dir = scratch("damaged");
    let (raw, slf) = tiny_files();
    // And an adaptive one (format version 2, with cell statistics), which `info` summarises.
    let adaptive = dir.join("adaptive.slfraw");
    let mut bake = vec![
        "bake",
        "-o",
        adaptive.to_str().unwrap(),
        "--quality",
        "draft",
    ];
    bake.extend(["--x", "2", "--y", "2", "--z", "2", "--w", "2", "--spp", "1"]);
    // On the lat-long map: format version 2 (the default maps make it 3, as `tiny_files`'s).
    bake.extend(["--s", "1", "--target-error", "20", "--map", "latlong"]);
    assert_success(&slfvk(&bake, &dir));
    let info = slfvk(&["info", adaptive.to_str().unwrap()], &dir);
    assert_success(&info);
    for needle in [
        "format version 2",
        "target error 20.00%",
        "cells sampled",
        "all shapes",
    ] {
        assert!(info.text().contains(needle), "{needle}: {}", info.text());
    }
    let mut rng = Rng(0xDA_3A6E);
    let mut runs = 0;
    for (original, extension) in [(raw, "slfraw"), (slf, "slf"), (&adaptive, "slfraw")] {
        let bytes = std::fs::read(original).unwrap();
        for i in 0..6 {
            let mutant = match i % 3 {
                0 => bytes[..rng.below(bytes.len())].to_vec(),
                1 => mutate(&bytes, &[8, 12, 16, 24, 32], false, &mut rng),
                _ => {
                    let mut m = bytes.clone();
                    let at = 8 + rng.below(56);
                    m[at..at + 8].copy_from_slice(&u64::MAX.to_le_bytes());
                    m
                }
            };
            let path = dir.join(format!("damaged{i}.{extension}"));
            std::fs::write(&path, &mutant).unwrap();
            let name = path.to_str().unwrap();
            let out = dir.join("out.slf");
            let mut commands = vec![vec!["info", name]];
            if extension == "slfraw" {
                commands.push(vec![
                    "compress",
                    name,
                    "-o",
                    out.to_str().unwrap(),
                    "--backend",
                    "cpu",
                ]);
            }
            for args in commands {
                let run = slfvk(&args, &dir);
                runs += 1;
                match run.code {
                    Some(0) => {}
                    Some(1) => assert_refused(&run, &[name]),
                    _ => panic!("{args:?}: neither succeeded nor refused:\n{}", run.text()),
                }
            }
        }
    }
    eprintln!("{runs} commands on damaged .slfraw/.slf files ended in 0 or 1");
}
