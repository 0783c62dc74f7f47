//! The GPU-test harness: a device with the validation layer required, a visible SKIP line
//! when no Vulkan device exists (a failure under `SLFVK_REQUIRE_GPU=1`), and a teardown that
//! fails the test on any validation message or leaked allocation; an Xvfb server for the
//! window tests; a loud skip for a capability other than the GPU that this machine lacks (a
//! failure under `SLFVK_STRICT=1` where the capability exists); where the glTF models and the
//! validator corpus of `tests/data` are; a self-removing temporary directory and the seeded
//! random numbers the file tests draw from.
#![allow(dead_code)] // each test target uses a different part of the harness

pub mod bake;
pub mod oracle;
pub mod raw;
pub mod seams;
pub mod shapes;

use slfvk::gpu::{is_no_device, Device, Diagnostics, Instance, InstanceDesc, Validation};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// A device for one test; call [`GpuTest::finish`] at the end.
pub struct GpuTest {
    pub device: Arc<Device>,
    diagnostics: Arc<Diagnostics>,
}

impl GpuTest {
    /// Tears the device down and asserts that the validation layer and the allocator reported
    /// nothing (the layer reports leaked objects only at device destruction).
    pub fn finish(self) {
        let diagnostics = self.diagnostics;
        assert_eq!(
            Arc::strong_count(&self.device),
            1,
            "a resource still holds the device"
        );
        drop(self.device);
        if let Err(e) = diagnostics.check_clean() {
            panic!("{e:#}");
        }
    }
}

/// Opens the default device with validation required (`SLFVK_VALIDATION=sync` adds
/// synchronization validation), or prints a SKIP line and returns `None` when there is none.
pub fn gpu(test: &str) -> Option<GpuTest> {
    match open() {
        Ok(device) => {
            let diagnostics = device.diagnostics();
            Some(GpuTest {
                device,
                diagnostics,
            })
        }
        Err(e) if is_no_device(&e) => {
            skip_without_gpu(test, &format!("{e:#}"));
            None
        }
        Err(e) => panic!("{test}: cannot open the GPU: {e:#}"),
    }
}

/// The skip of a GPU test that found no Vulkan device (`why`): a SKIP line, or a failure
/// under `SLFVK_REQUIRE_GPU=1`. For tests that look for the device another way than
/// [`gpu`] (through a spawned `slfvk`, say).
pub fn skip_without_gpu(test: &str, why: &str) {
    if std::env::var("SLFVK_REQUIRE_GPU").as_deref() == Ok("1") {
        panic!("SLFVK_REQUIRE_GPU=1 but no Vulkan device: {why}");
    }
    say(&format!(
        "SKIP {test}: no Vulkan device ({why}); SLFVK_REQUIRE_GPU=1 makes this a failure"
    ));
}

/// Skips a test for want of a capability other than the GPU (`reason` says which), loudly: a
/// SKIP line, or a failure under `SLFVK_STRICT=1` (which `tools/test.sh` sets) when
/// `machine_has_it` says this machine could have run it (`false` where it demonstrably
/// cannot, such as a tmpfs mount without `CAP_SYS_ADMIN`).
pub fn skip(test: &str, reason: &str, machine_has_it: bool) {
    let strict = std::env::var("SLFVK_STRICT").as_deref() == Ok("1");
    if strict && machine_has_it {
        panic!("SLFVK_STRICT=1 but {test} would skip: {reason}");
    }
    let consequence = if machine_has_it {
        "SLFVK_STRICT=1 makes this a failure"
    } else {
        "this machine lacks the capability, so even SLFVK_STRICT=1 allows it"
    };
    say(&format!("SKIP {test}: {reason}; {consequence}"));
}

/// A line on the process's real stderr: the test harness captures `eprintln!` (and shows it
/// only for a failing test), but not a direct write, so CI's log shows every skip.
fn say(line: &str) {
    let _ = writeln!(std::io::stderr(), "{line}");
}

/// Whether this process may mount filesystems: `CAP_SYS_ADMIN` (bit 21) in the effective set
/// of `/proc/self/status` (root on a CI machine has it; root in a default container does not).
pub fn can_mount() -> bool {
    let Ok(status) = std::fs::read_to_string("/proc/self/status") else {
        return false;
    };
    status
        .lines()
        .find_map(|line| line.strip_prefix("CapEff:"))
        .and_then(|hex| u64::from_str_radix(hex.trim(), 16).ok())
        .is_some_and(|effective| effective & (1 << 21) != 0)
}

/// The `SLFVK_VALIDATION` for a spawned `slfvk` that must run under the validation layer:
/// `sync` in the synchronization-validation pass of `tools/test.sh`, else `required`.
pub fn child_validation() -> &'static str {
    match std::env::var("SLFVK_VALIDATION").as_deref() {
        Ok("sync") => "sync",
        _ => "required",
    }
}

fn open() -> anyhow::Result<Arc<Device>> {
    let mut desc = InstanceDesc::from_env()?;
    desc.validation = Validation::Required;
    let instance = Instance::new(&desc)?;
    let adapter = instance.choose_adapter()?;
    Device::new(instance, &adapter)
}

/// Why a window test skips when [`Xvfb::start`] finds no server.
pub const NO_XVFB: &str = "Xvfb cannot be started (tools/setup.sh installs xvfb)";

/// An Xvfb server on a free display number, stopped on drop.
pub struct Xvfb {
    child: Child,
    pub display: String,
}

impl Xvfb {
    /// Starts one, or `None` when Xvfb is not installed or no display number works.
    pub fn start() -> Option<Self> {
        for n in 90..190 {
            if Path::new(&format!("/tmp/.X11-unix/X{n}")).exists()
                || Path::new(&format!("/tmp/.X{n}-lock")).exists()
            {
                continue;
            }
            let child = match Command::new("Xvfb")
                .args([
                    &format!(":{n}"),
                    "-screen",
                    "0",
                    "1280x720x24",
                    "-nolisten",
                    "tcp",
                ])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
            {
                Ok(child) => child,
                Err(_) => return None,
            };
            let mut xvfb = Xvfb {
                child,
                display: format!(":{n}"),
            };
            let deadline = Instant::now() + Duration::from_secs(10);
            while Instant::now() < deadline {
                if Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() {
                    return Some(xvfb);
                }
                if let Ok(Some(_)) = xvfb.child.try_wait() {
                    break; // lost a race for this number; try the next
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = xvfb.child.kill();
            let _ = xvfb.child.wait();
        }
        None
    }
}

impl Drop for Xvfb {
    /// SIGTERM first, so the server removes its socket and lock file (SIGKILL would leave
    /// them behind and use up display numbers); SIGKILL only if it does not stop.
    fn drop(&mut self) {
        let terminated = Command::new("kill")
            .arg(self.child.id().to_string())
            .status()
            .is_ok_and(|s| s.success());
        let deadline = Instant::now() + Duration::from_secs(5);
        while terminated && Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `tests/data/models`: the real glTF 2.0 models the tests load (provenance and licences in
/// `tests/data/README.md`).
pub fn models() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/models"))
}

/// Every `.gltf`/`.glb` file of the Khronos validator corpus (`tests/data/validator/test`),
/// sorted.
pub fn validator_corpus() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).expect("reading the validator corpus") {
            let path = entry.expect("reading the validator corpus").path();
            if path.is_dir() {
                walk(&path, out);
            } else if matches!(
                path.extension().and_then(|e| e.to_str()),
                Some("gltf" | "glb")
            ) {
                out.push(path);
            }
        }
    }
    let mut files = Vec::new();
    let corpus = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/validator/test");
    walk(Path::new(corpus), &mut files);
    files.sort();
    files
}

/// A unique directory under the system temp dir, removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(label: &str) -> TempDir {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let unique = COUNTER.fetch_add(1, Ordering::Relaxed);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let dir = std::env::temp_dir().join(format!(
            "slfvk-{label}-{}-{unique}-{nanos}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }

    pub fn file(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }

    /// The names in the directory, sorted.
    pub fn entries(&self) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(&self.0)
            .expect("list temp dir")
            .map(|entry| {
                entry
                    .expect("dir entry")
                    .file_name()
                    .to_string_lossy()
                    .into()
            })
            .collect();
        names.sort();
        names
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// SplitMix64: small, seeded, good enough for test data and choices, so a failure reproduces
/// exactly.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 53 random bits.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [−1, 1), 53 random bits.
    pub fn signed(&mut self) -> f64 {
        2.0 * self.unit() - 1.0
    }

    /// Uniform in `0..bound` (`bound` > 0).
    pub fn below(&mut self, bound: usize) -> usize {
        (self.next_u64() % bound as u64) as usize
    }

    /// Uniform in `[low, high)`, with values that are not exact in f16.
    pub fn float(&mut self, low: f32, high: f32) -> f32 {
        let unit = (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        low + (high - low) * unit
    }

    pub fn floats(&mut self, count: usize, low: f32, high: f32) -> Vec<f32> {
        (0..count).map(|_| self.float(low, high)).collect()
    }
}
