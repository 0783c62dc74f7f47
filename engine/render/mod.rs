//! Rendering: what a user sees of a scene, on every path the same picture.
//!
//! - [`raster`]: the GPU renderer — SLF maps as 3D textures, reconstruction per pixel in the
//!   fragment shader, an HDR target tone-mapped into any output image (offscreen or swapchain).
//! - [`offline`]: the CPU ray caster with the same reconstruction (`slf::lookup`), shapes not in
//!   the light field path-traced.
//! - [`reference`](mod@reference): the path-traced ground truth every render is measured against.
//! - [`image_file`]: linear HDR images and their EXR/PNG files (ACES tone curve).
//! - [`viewer`]: `slfvk run`, the window (or headless frames) over the raster renderer.
#![forbid(unsafe_code)]

pub mod image_file;
pub mod offline;
pub mod raster;
pub mod reference;
pub mod viewer;
