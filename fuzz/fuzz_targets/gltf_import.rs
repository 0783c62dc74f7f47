//! glTF import from bytes (`.gltf` JSON or `.glb`): any input must load or return an error,
//! never panic, overflow (debug assertions are on), hang or allocate from an unchecked number.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;
use std::sync::OnceLock;

/// An empty directory for relative URIs to resolve against, so an input reads no files but
/// itself (absolute paths still resolve; the importer refuses devices and pipes).
fn base() -> &'static PathBuf {
    static BASE: OnceLock<PathBuf> = OnceLock::new();
    BASE.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("slfvk-fuzz-gltf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("creating the fuzz base directory");
        dir
    })
}

fuzz_target!(|data: &[u8]| {
    let _ = slfvk::scene::import::load_bytes(data, base(), "fuzz input");
});
