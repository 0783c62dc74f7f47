//! Rendering: what a user sees of a scene, on every path the same picture.
//!
//! - [`raster`]: the GPU renderer — SLF maps as 3D textures, reconstruction per pixel in the
//!   fragment shader, the environment as the background, alphaMode as an alpha test, a
//!   documented fallback for shapes the light field lacks, an HDR target tone-mapped into any
//!   output image (offscreen or swapchain).
//! - [`offline`]: the CPU ray caster with the same reconstruction (`slf::lookup`), shapes not in
//!   the light field path-traced.
//! - [`mod@reference`]: the path-traced ground truth every render is measured against.
//! - [`image_file`]: linear HDR images and their EXR/PNG files (ACES tone curve).
//!
//! The viewer (`crate::viewer`) and the pipeline (`crate::pipeline`) sit above this module and
//! use it; it imports neither.
#![forbid(unsafe_code)]

pub mod image_file;
pub mod offline;
pub mod raster;
pub mod reference;

use anyhow::{bail, Result};

/// The one check of a CPU render's size (offline and reference): every value at least 1, and
/// at most 2^28 pixels so the image buffer stays far below memory.
pub(crate) fn check_render_size(width: u32, height: u32, spp: u32) -> Result<()> {
    if width == 0 || height == 0 || spp == 0 {
        bail!("render size {width}×{height} with {spp} spp: every value must be at least 1");
    }
    if u64::from(width) * u64::from(height) > 1 << 28 {
        bail!(
            "render size --width {width} × --height {height} exceeds 2^28 = {} pixels",
            1u64 << 28
        );
    }
    Ok(())
}
