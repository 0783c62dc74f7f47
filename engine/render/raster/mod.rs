//! The GPU raster renderer (DESIGN §3, seed §2.3): a `.slf` uploaded as 3D textures
//! ([`textures`]), a scene's triangles ([`GpuScene`]), the [`SlfRenderer`] that draws them
//! with the seamless reconstruction of Eq. 2.7 into any rendering scope (an embedding host's
//! too, see `crate::embed`), and a [`Renderer`] built on it that draws into an HDR target,
//! then tone-maps into any output image — offscreen ([`render_offscreen`]) or a swapchain
//! image wrapped as a `gpu::Image`.
//!
//! The reconstruction lives in one GLSL file, `shaders_glsl/raster/reconstruct.glsl`, which the
//! fragment shader and the parity kernel (`parity.comp`, `tests/raster_parity.rs`) include; it
//! equals `slf::lookup::interpolate` over a `CompressedTable` up to the texture unit's
//! filtering-weight precision (the direction filtering is hardware bilinear inside each
//! cluster's gutter-padded tile; everything else is f32 arithmetic as on the CPU).
//!
//! Around the light field: the scene's environment as the background (`background`, its own
//! pass before the geometry), glTF `alphaMode` as an alpha test in the geometry pass
//! (`material`: MASK discards, BLEND a hashed alpha test), and what a shape the `.slf` lacks
//! gets (`fallback`: its emission, or its base colour lit by the environment's irradiance).
//!
//! The radiance a texel stores is for the outgoing world-space direction (from the surface
//! towards the viewer, lat-long of DESIGN §1), so a fragment looks up `normalize(eye − p)`.
#![forbid(unsafe_code)]

mod background;
mod fallback;
mod material;
mod offscreen;
mod renderer;
mod scene;
mod slf_renderer;
pub mod textures;
mod view;

pub use fallback::{fallback_irradiance, irradiance_coefficients};
pub use offscreen::{
    render_offscreen, render_offscreen_frame, render_offscreen_msaa, OffscreenFrame,
};
pub use renderer::{msaa_samples, PassTimes, Renderer, HDR_FORMAT};
pub use scene::GpuScene;
pub use slf_renderer::{DrawParams, SlfRenderer, SlfRendererDesc};
pub use view::{reversed_z_perspective, Mode, View};

use glam::Vec3;

/// The colour of cluster `id` in [`Mode::Clusters`], as `cluster_color.glsl` computes it:
/// Wellons' lowbias32 hash of `id + 1`, three bytes mapped to [0.15, 1].
pub fn cluster_color(id: u32) -> Vec3 {
    let mut x = id.wrapping_add(1);
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^= x >> 16;
    let byte = |shift: u32| ((x >> shift) & 0xff) as f32 / 255.0;
    Vec3::new(byte(0), byte(8), byte(16)) * 0.85 + Vec3::splat(0.15)
}
