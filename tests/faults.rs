//! Faults on the real binary, as a user meets them: a bake killed with SIGKILL and resumed,
//! Ctrl-C (SIGINT) in every long command, a full disk, a lost GPU device.
//!
//! The tests run one at a time (they time child processes on a 2-core machine, and a
//! neighbour's bake would skew the kill points), each in its own temporary folder.

mod common;

use slfvk::math::{hash_words, unit_f32};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Mutex, MutexGuard, OnceLock, PoisonError};
use std::time::{Duration, Instant};

/// The built-in scene at a size whose debug-build bake takes a few seconds here at one path
/// per direction: 9 shapes of 24×24 points × 32×16 directions, one ~3.5 MB chunk each.
const SMALL_BAKE: [&str; 12] = [
    "--quality",
    "draft",
    "--x",
    "24",
    "--y",
    "24",
    "--z",
    "32",
    "--w",
    "16",
    "--s",
    "1",
];

/// Seed of the kill delays.
const KILL_SEED: u64 = 0x51_6B11;

/// How long a command may take to stop after SIGINT before the test calls it a hang.
const STOP_LIMIT: Duration = Duration::from_secs(120);

fn serial() -> MutexGuard<'static, ()> {
    static SERIAL: Mutex<()> = Mutex::new(());
    SERIAL.lock().unwrap_or_else(PoisonError::into_inner)
}

/// This process's folder in the system's temporary folder (folders of earlier runs whose
/// process is gone are removed first, so failed runs do not pile up).
fn root() -> &'static Path {
    static ROOT: OnceLock<PathBuf> = OnceLock::new();
    ROOT.get_or_init(|| {
        let temporary = std::env::temp_dir();
        for entry in std::fs::read_dir(&temporary)
            .into_iter()
            .flatten()
            .flatten()
        {
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(pid) = name.strip_prefix("slfvk-faults-") else {
                continue;
            };
            if pid.parse::<u32>().is_ok() && !Path::new("/proc").join(pid).exists() {
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
        let root = temporary.join(format!("slfvk-faults-{}", std::process::id()));
        std::fs::create_dir_all(&root).unwrap();
        root
    })
}

/// An empty folder for one test (removed by the test when it passes).
fn temp_dir(name: &str) -> PathBuf {
    let dir = root().join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn slfvk(args: &[&str]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_slfvk"));
    command.args(args).stdin(Stdio::null());
    command
}

/// `slfvk bake` of [`SMALL_BAKE`] with `spp` paths per direction into `output`.
fn bake_spp(output: &Path, spp: &str) -> Command {
    let mut command = slfvk(&["bake", "-o", output.to_str().unwrap(), "--spp", spp]);
    command.args(SMALL_BAKE);
    command
}

fn bake_command(output: &Path) -> Command {
    bake_spp(output, "1")
}

/// Runs `command` to its end with stdout and stderr in `log`; returns the status and both.
fn run_logged(mut command: Command, log: &Path) -> (ExitStatus, String) {
    let status = command
        .stdout(File::create(log).unwrap())
        .stderr(File::create(log.with_extension("err")).unwrap())
        .status()
        .unwrap();
    (status, logs(log))
}

fn logs(log: &Path) -> String {
    let read = |p: &Path| std::fs::read_to_string(p).unwrap_or_default();
    read(log) + &read(&log.with_extension("err"))
}

/// Files of `dir` that only a write in progress leaves: `.partial` bakes and `.tmp` files.
fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".partial") || n.ends_with(".tmp"))
        .collect()
}

/// An uninterrupted bake of [`SMALL_BAKE`] (made once per test process) and its duration.
fn reference_bake() -> &'static (PathBuf, Duration) {
    static BAKE: OnceLock<(PathBuf, Duration)> = OnceLock::new();
    BAKE.get_or_init(|| {
        let dir = temp_dir("reference");
        let path = dir.join("scene.slfraw");
        let started = Instant::now();
        let (status, text) = run_logged(bake_command(&path), &dir.join("bake.log"));
        assert!(status.success(), "{text}");
        (path, started.elapsed())
    })
}

/// Waits up to `delay` for `child`; `true` when it exited in that time.
fn exits_within(child: &mut Child, delay: Duration) -> bool {
    let started = Instant::now();
    while started.elapsed() < delay {
        if child.try_wait().unwrap().is_some() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    false
}

#[test]
fn a_bake_killed_at_random_points_resumes_to_the_same_bytes() {
    let _serial = serial();
    let (reference, whole) = reference_bake();
    let dir = temp_dir("sigkill");
    let output = dir.join("scene.slfraw");
    let mut landed = 0;
    for kill in 0..3u64 {
        // Each run has less left to do, so each kill comes earlier: most land mid-bake.
        let fraction =
            (0.15 + 0.35 * unit_f32(hash_words(&[KILL_SEED, kill]))) * 0.75f32.powi(kill as i32);
        let delay = whole.mul_f32(fraction);
        let mut child = bake_command(&output)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        if exits_within(&mut child, delay) {
            eprintln!(
                "kill {kill}: the bake finished within {delay:?}, before the kill; the bytes \
                 are still compared"
            );
            assert!(child.wait().unwrap().success());
            break;
        }
        child.kill().unwrap(); // SIGKILL on Unix
        let status = child.wait().unwrap();
        assert_eq!(status.code(), None, "killed by a signal: {status}");
        landed += 1;
        assert!(
            !output.exists(),
            "kill {kill} after {delay:?} left a file under the final name {}",
            output.display()
        );
        let partial = slfvk::slf::raw::partial_path(&output);
        let size = std::fs::metadata(&partial).map_or(0, |m| m.len());
        eprintln!(
            "kill {kill} after {delay:?}: {size} bytes in {}",
            partial.display()
        );
    }
    let (status, text) = run_logged(bake_command(&output), &dir.join("resume.log"));
    assert!(status.success(), "{text}");
    let (ours, theirs) = (
        std::fs::read(&output).unwrap(),
        std::fs::read(reference).unwrap(),
    );
    assert!(
        ours == theirs,
        "after {landed} kills the resumed bake ({} bytes) differs from the uninterrupted one ({} bytes)",
        ours.len(),
        theirs.len()
    );
    assert_eq!(leftovers(&dir), Vec::<String>::new());
    eprintln!("{landed} of 3 kills landed mid-bake (uninterrupted bake: {whole:?}); {text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Starts `command`, waits until `ready` says it is busy, sends SIGINT and waits for it to
/// stop; returns its status and output. Fails when it ends before `ready` or does not stop.
fn interrupt(mut command: Command, log: &Path, ready: impl Fn() -> bool) -> (ExitStatus, String) {
    let mut child = command
        .stdout(File::create(log).unwrap())
        .stderr(File::create(log.with_extension("err")).unwrap())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while !ready() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!(
                "ended ({status}) before it could be interrupted:\n{}",
                logs(log)
            );
        }
        if started.elapsed() > STOP_LIMIT {
            let _ = child.kill();
            panic!("never got busy:\n{}", logs(log));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let interrupted = Instant::now();
    if !exits_within(&mut child, STOP_LIMIT) {
        child.kill().unwrap();
        panic!(
            "did not stop within {STOP_LIMIT:?} of SIGINT:\n{}",
            logs(log)
        );
    }
    let status = child.wait().unwrap();
    eprintln!("stopped {:?} after SIGINT", interrupted.elapsed());
    (status, logs(log))
}

/// Ready once `delay` has passed since the first call.
fn after(delay: Duration) -> impl Fn() -> bool {
    let started = Instant::now();
    move || started.elapsed() >= delay
}

fn assert_interrupted(status: ExitStatus, text: &str) {
    assert_eq!(status.code(), Some(130), "{text}");
    assert!(text.contains("error: "), "{text}");
    let line = text.lines().find(|l| l.contains("interrupted"));
    assert!(line.is_some(), "no line says 'interrupted' in\n{text}");
    assert!(!text.contains("panicked"), "{text}");
}

/// A command stopped by Ctrl-C: exit 130 with the message, `output` not written, nothing left
/// in `dir` (which is then removed).
fn assert_stopped_writing_nothing(status: ExitStatus, text: &str, output: &Path, dir: &Path) {
    assert_interrupted(status, text);
    assert!(text.contains("was not written"), "{text}");
    assert!(!output.exists());
    assert_eq!(leftovers(dir), Vec::<String>::new());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn ctrl_c_stops_a_bake_keeping_a_resumable_partial_file() {
    let _serial = serial();
    let dir = temp_dir("sigint-bake");
    let output = dir.join("scene.slfraw");
    let partial = slfvk::slf::raw::partial_path(&output);
    // 8 paths per direction: far longer than the wait for the first chunk.
    let command = bake_spp(&output, "8");
    // Past 4 MiB the first shape's chunk (3.5 MB) is complete: something to resume.
    let (status, text) = interrupt(command, &dir.join("bake.log"), || {
        std::fs::metadata(&partial).is_ok_and(|m| m.len() > 4 << 20)
    });
    assert_interrupted(status, &text);
    assert!(text.contains("run the same command to resume"), "{text}");
    assert!(
        !output.exists(),
        "an interrupted bake wrote {}",
        output.display()
    );
    assert!(partial.exists());
    // Resumable: the next run picks up the rows on disk (and is interrupted again once it
    // writes its first chunk: past its pilot, whose length depends on the machine's load).
    let command = bake_spp(&output, "8");
    let before = std::fs::metadata(&partial).unwrap().modified().unwrap();
    let (status, text) = interrupt(command, &dir.join("resume.log"), || {
        std::fs::metadata(&partial)
            .and_then(|m| m.modified())
            .is_ok_and(|t| t > before)
    });
    assert_interrupted(status, &text);
    let resumed = text.lines().find_map(|l| {
        l.split(" resumed)")
            .next()?
            .rsplit('(')
            .next()?
            .parse::<u64>()
            .ok()
    });
    assert!(
        resumed.is_some_and(|rows| rows > 0),
        "nothing resumed:\n{text}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `slfvk compress` of `raw` on `backend` with many clusters and terms: seconds per shape on
/// the CPU, so an interrupt lands inside one.
fn compress_many_clusters(raw: &Path, output: &Path, backend: &str) -> Command {
    slfvk(&[
        "compress",
        raw.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
        "--backend",
        backend,
        "--clusters",
        "512",
        "--terms",
        "16",
    ])
}

#[test]
fn ctrl_c_stops_a_cpu_compression_without_writing_the_slf() {
    let _serial = serial();
    let (raw, _) = reference_bake();
    let dir = temp_dir("sigint-compress");
    let output = dir.join("scene.slf");
    let command = compress_many_clusters(raw, &output, "cpu");
    let (status, text) = interrupt(
        command,
        &dir.join("compress.log"),
        after(Duration::from_secs(1)),
    );
    assert_stopped_writing_nothing(status, &text, &output, &dir);
}

#[test]
fn ctrl_c_stops_a_gpu_compression_between_submissions() {
    let _serial = serial();
    let Some(gpu) = common::gpu("ctrl_c_stops_a_gpu_compression") else {
        return;
    };
    gpu.finish();
    let (raw, _) = reference_bake();
    let dir = temp_dir("sigint-compress-gpu");
    let output = dir.join("scene.slf");
    // On lavapipe this compression takes minutes; the interrupt lands in the first shape.
    let mut command = compress_many_clusters(raw, &output, "gpu");
    command.env("SLFVK_VALIDATION", common::child_validation());
    let (status, text) = interrupt(
        command,
        &dir.join("compress.log"),
        after(Duration::from_secs(2)),
    );
    assert!(
        !text.contains("VUID-") && !text.contains("SYNC-HAZARD"),
        "{text}"
    );
    assert_stopped_writing_nothing(status, &text, &output, &dir);
}

#[test]
fn ctrl_c_stops_a_reference_render_without_writing_the_image() {
    let _serial = serial();
    let dir = temp_dir("sigint-render");
    let output = dir.join("reference.exr");
    let command = slfvk(&[
        "render",
        "--reference",
        "--width",
        "256",
        "--height",
        "256",
        "--spp",
        "1024",
        "-o",
        output.to_str().unwrap(),
    ]);
    let (status, text) = interrupt(
        command,
        &dir.join("render.log"),
        after(Duration::from_secs(1)),
    );
    assert_stopped_writing_nothing(status, &text, &output, &dir);
}

#[test]
fn ctrl_c_stops_bench_accuracy_with_exit_code_130() {
    let _serial = serial();
    let dir = temp_dir("sigint-accuracy");
    let out = dir.join("accuracy");
    let command = slfvk(&[
        "bench",
        "accuracy",
        "--out",
        out.to_str().unwrap(),
        "--width",
        "32",
        "--height",
        "24",
        "--spp",
        "4",
        "--probes",
        "64",
        "--sweeps",
        "k",
        "--base-spp",
        "64",
        "--compress",
        "cpu",
        "--frame",
        "cpu",
    ]);
    let log = dir.join("accuracy.log");
    let stderr = log.with_extension("err");
    // Interrupted once the ground truth is done and the first point's bake runs.
    let (status, text) = interrupt(command, &log, || {
        std::fs::read_to_string(&stderr).is_ok_and(|t| t.contains("points planned"))
    });
    assert_interrupted(status, &text);
    // The sweep's interrupted bake stays as a resumable `.partial`; no temporary file is left.
    let temporaries: Vec<String> = leftovers(&out)
        .into_iter()
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert_eq!(temporaries, Vec::<String>::new());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `command` under bash with the file-size limit `kib` KiB and SIGXFSZ ignored, so a write
/// past the limit fails with `EFBIG` instead of killing the process.
fn with_file_size_limit(command: &Command, kib: u64) -> Command {
    let mut line = format!("trap '' XFSZ; ulimit -f {kib}; exec");
    for part in std::iter::once(command.get_program()).chain(command.get_args()) {
        line.push_str(&format!(" '{}'", part.to_str().unwrap()));
    }
    let mut limited = Command::new("bash");
    limited.args(["-c", &line]).stdin(Stdio::null());
    limited
}

fn assert_disk_full(status: ExitStatus, text: &str, path: &Path) {
    assert_eq!(status.code(), Some(1), "{text}");
    let wanted = format!("disk full while writing {}", path.display());
    let line = text.lines().find(|l| l.contains(&wanted));
    assert!(line.is_some(), "no {wanted:?} in\n{text}");
    assert!(text.contains("bytes written"), "{text}");
}

#[test]
fn a_bake_past_the_file_size_limit_reports_a_full_disk_and_resumes_to_the_same_bytes() {
    let _serial = serial();
    let (reference, _) = reference_bake();
    let dir = temp_dir("efbig");
    let output = dir.join("scene.slfraw");
    let partial = slfvk::slf::raw::partial_path(&output);
    let limited = with_file_size_limit(&bake_command(&output), 2048);
    let (status, text) = run_logged(limited, &dir.join("bake.log"));
    assert_disk_full(status, &text, &partial);
    assert!(text.contains("needed"), "{text}");
    assert!(!output.exists());
    assert!(partial.exists(), "the partial bake is kept for resuming");
    let (status, text) = run_logged(bake_command(&output), &dir.join("resume.log"));
    assert!(status.success(), "{text}");
    assert!(std::fs::read(&output).unwrap() == std::fs::read(reference).unwrap());
    assert_eq!(leftovers(&dir), Vec::<String>::new());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_image_past_the_file_size_limit_reports_a_full_disk_and_keeps_the_old_image() {
    let _serial = serial();
    let dir = temp_dir("efbig-image");
    let output = dir.join("image.exr");
    std::fs::write(&output, b"the previous image").unwrap();
    let render = slfvk(&[
        "render",
        "--reference",
        "--width",
        "128",
        "--height",
        "128",
        "--spp",
        "1",
        "-o",
        output.to_str().unwrap(),
    ]);
    let (status, text) = run_logged(with_file_size_limit(&render, 64), &dir.join("render.log"));
    assert_disk_full(status, &text, &output);
    assert_eq!(std::fs::read(&output).unwrap(), b"the previous image");
    assert_eq!(leftovers(&dir), Vec::<String>::new());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A 1 MiB tmpfs mounted for one test, unmounted on drop.
struct TinyFilesystem(PathBuf);

impl TinyFilesystem {
    /// Mounts it on `dir`, or says why `mount` refused.
    fn mount(dir: &Path) -> Result<Self, String> {
        let output = Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=1m", "slfvk-faults"])
            .arg(dir)
            .output()
            .map_err(|e| format!("cannot run mount: {e}"))?;
        if !output.status.success() {
            let stderr = String::from_utf8_lossy(&output.stderr);
            return Err(format!("{} ({})", stderr.trim(), output.status));
        }
        Ok(Self(dir.to_path_buf()))
    }
}

impl Drop for TinyFilesystem {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_bake_on_a_full_filesystem_reports_no_space_left() {
    let _serial = serial();
    let dir = temp_dir("enospc");
    let filesystem = match TinyFilesystem::mount(&dir) {
        Ok(filesystem) => filesystem,
        Err(refusal) => {
            // Mounting needs CAP_SYS_ADMIN; where the process has it, a refusal is a failure
            // under SLFVK_STRICT=1. Without it, the file-size-limit tests still cover EFBIG.
            common::skip(
                "a_bake_on_a_full_filesystem_reports_no_space_left",
                &format!("cannot mount a 1 MiB tmpfs: {refusal}"),
                common::can_mount(),
            );
            return;
        }
    };
    let output = dir.join("scene.slfraw");
    let partial = slfvk::slf::raw::partial_path(&output);
    let log = root().join("enospc.log");
    let (status, text) = run_logged(bake_command(&output), &log);
    assert_disk_full(status, &text, &partial);
    assert!(text.contains("No space left on device"), "{text}");
    assert!(!output.exists());
    drop(filesystem);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The CLI with `SLFVK_TEST_DEVICE_LOST=1` (every GPU wait reports a lost device), under the
/// validation layer.
fn with_device_lost(mut command: Command) -> Command {
    command
        .env("SLFVK_TEST_DEVICE_LOST", "1")
        .env("SLFVK_VALIDATION", common::child_validation());
    command
}

fn assert_device_lost(status: ExitStatus, text: &str, while_doing: &str) {
    assert_eq!(status.code(), Some(1), "{text}");
    let wanted = format!("the GPU device was lost (driver reset or crash) while {while_doing}");
    assert!(text.contains(&wanted), "no {wanted:?} in\n{text}");
    assert!(!text.contains("panicked"), "{text}");
    // Khronos messages carry a VUID or a SYNC-HAZARD id; none may appear, even in teardown.
    assert!(
        !text.contains("VUID-") && !text.contains("SYNC-HAZARD"),
        "{text}"
    );
}

#[test]
fn a_lost_device_during_compression_and_rendering_is_a_clear_error() {
    let _serial = serial();
    let Some(gpu) = common::gpu("a_lost_device_during_compression_and_rendering") else {
        return;
    };
    gpu.finish();
    let (raw, _) = reference_bake();
    let dir = temp_dir("device-lost");
    let slf = dir.join("scene.slf");
    let compress = |backend: &str| {
        slfvk(&[
            "compress",
            raw.to_str().unwrap(),
            "-o",
            slf.to_str().unwrap(),
            "--backend",
            backend,
        ])
    };
    let (status, text) = run_logged(with_device_lost(compress("gpu")), &dir.join("gpu.log"));
    assert_device_lost(status, &text, "compressing shape");
    assert!(!slf.exists());
    let (status, text) = run_logged(compress("cpu"), &dir.join("cpu.log"));
    assert!(status.success(), "{text}");
    let image = dir.join("frame.png");
    let render = slfvk(&[
        "render",
        "--slf",
        slf.to_str().unwrap(),
        "--gpu",
        "--width",
        "32",
        "--height",
        "32",
        "-o",
        image.to_str().unwrap(),
    ]);
    let (status, text) = run_logged(with_device_lost(render), &dir.join("render.log"));
    assert_device_lost(status, &text, "rendering on the GPU");
    assert!(!image.exists());
    assert_eq!(leftovers(&dir), Vec::<String>::new());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn ctrl_c_quits_a_benchmark_that_writes_only_at_its_end() {
    let _serial = serial();
    let dir = temp_dir("sigint-bench-cpca");
    // The default matrix is the seed's sphere (65536 × 2048): minutes of work.
    let command = slfvk(&["bench", "cpca"]);
    let (status, text) = interrupt(
        command,
        &dir.join("cpca.log"),
        after(Duration::from_secs(1)),
    );
    assert_interrupted(status, &text);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A cache in `dir` with a header-only `.slf` under the built-in scene's draft cache name, so
/// `slfvk run` opens at once; returns the environment that points the viewer at it.
fn viewer_cache(dir: &Path) -> [(&'static str, String); 2] {
    let scene = slfvk::scene::builtin::builtin_scene();
    let plan = slfvk::bake::plan::plan(
        &scene,
        slfvk::bake::plan::Quality::Draft,
        &Default::default(),
        slfvk::pipeline::DEFAULT_SEED,
    )
    .unwrap();
    let key = slfvk::pipeline::SlfKey::new(&scene, &plan);
    let cache = dir.join("slfvk");
    std::fs::create_dir_all(&cache).unwrap();
    let slf = cache.join(key.cache_name("builtin"));
    let precision = slfvk::slf::compressed::Precision::F32;
    slfvk::slf::compressed::write_slf(&slf, key.scene_hash, key.settings_hash, precision, &[])
        .unwrap();
    [
        ("XDG_CACHE_HOME", dir.to_str().unwrap().to_string()),
        ("SLFVK_VALIDATION", common::child_validation().to_string()),
    ]
}

#[test]
fn ctrl_c_stops_the_headless_viewer_keeping_whole_frames() {
    let _serial = serial();
    let Some(gpu) = common::gpu("ctrl_c_stops_the_headless_viewer") else {
        return;
    };
    gpu.finish();
    let dir = temp_dir("sigint-viewer");
    let cache = viewer_cache(&dir);
    let frames = dir.join("frames");
    let mut command = slfvk(&[
        "run",
        "--quality",
        "draft",
        "--headless",
        "--frames",
        "100000",
        "--width",
        "32",
        "--height",
        "24",
        "--out",
        frames.to_str().unwrap(),
    ]);
    command.envs(cache);
    let first = frames.join("frame-0000.png");
    let (status, text) = interrupt(command, &dir.join("run.log"), || first.exists());
    assert_interrupted(status, &text);
    assert!(text.contains("the viewer stopped"), "{text}");
    assert!(
        text.contains("validation: 0 message(s), 0 leaked"),
        "{text}"
    );
    assert_eq!(leftovers(&frames), Vec::<String>::new());
    let written = std::fs::read_dir(&frames).unwrap().count();
    assert!((1..100000).contains(&written), "{written} frames");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn ctrl_c_closes_the_viewer_window() {
    let _serial = serial();
    let Some(gpu) = common::gpu("ctrl_c_closes_the_viewer_window") else {
        return;
    };
    gpu.finish();
    let Some(xvfb) = common::Xvfb::start() else {
        common::skip("ctrl_c_closes_the_viewer_window", common::NO_XVFB, true);
        return;
    };
    let dir = temp_dir("sigint-window");
    let cache = viewer_cache(&dir);
    let shots = dir.join("shots");
    std::fs::create_dir_all(&shots).unwrap();
    let mut command = slfvk(&[
        "run",
        "--quality",
        "draft",
        "--frames",
        "100000",
        "--width",
        "64",
        "--height",
        "48",
        "--screenshot-at",
        "2",
        "--out",
        shots.to_str().unwrap(),
    ]);
    command
        .envs(cache)
        .env("DISPLAY", &xvfb.display)
        .env_remove("WAYLAND_DISPLAY");
    // The screenshot of frame 2 says the window is up and presenting.
    let (status, text) = interrupt(command, &dir.join("run.log"), || {
        std::fs::read_dir(&shots).is_ok_and(|mut d| d.next().is_some())
    });
    drop(xvfb);
    assert_interrupted(status, &text);
    assert!(text.contains("the viewer stopped"), "{text}");
    assert!(
        !text.contains("headless"),
        "ran headless instead of in the window:\n{text}"
    );
    assert!(
        text.contains("validation: 0 message(s), 0 leaked"),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
