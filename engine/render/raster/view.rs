//! What one frame shows: the camera's [`View`] (clip matrix, eye, terms, exposure) and the
//! geometry pass's [`Mode`], with slfvk's one projection, [`reversed_z_perspective`]. Both
//! renderers read these ([`Renderer`](super::Renderer) and [`SlfRenderer`](super::SlfRenderer)),
//! so they live here, below both. The mode codes the fragment shader branches on are the
//! `RASTER_MODE_*` constants of `crate::shader_constants`.
#![forbid(unsafe_code)]

use crate::scene::Camera;
use crate::shader_constants::{RASTER_MODE_CLUSTERS, RASTER_MODE_ERROR, RASTER_MODE_RADIANCE};
use glam::{Mat4, Vec3, Vec4};

/// What the geometry pass shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// The reconstructed radiance (tone-mapped with the view's exposure).
    Radiance,
    /// A stable colour per cluster id of the nearest texel (seed Fig. 3.2), not tone-mapped.
    Clusters,
    /// |reconstruction − raw| / |raw| as a heat map (black 0, red ≥ 10%) where raw data is
    /// attached ([`GpuScene::attach_raw`](super::GpuScene::attach_raw)); dark grey elsewhere.
    Error,
}

impl Mode {
    /// The code `surface.frag` branches on (`SurfacePush::params.y`).
    pub(crate) fn code(self) -> u32 {
        match self {
            Mode::Radiance => RASTER_MODE_RADIANCE,
            Mode::Clusters => RASTER_MODE_CLUSTERS,
            Mode::Error => RASTER_MODE_ERROR,
        }
    }
}

/// One frame's view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// World → Vulkan clip space (y down, depth 0..1).
    pub view_proj: Mat4,
    /// The camera position (the reconstruction looks up the direction towards it).
    pub eye: Vec3,
    /// PCA terms used, clamped to each shape's k.
    pub terms: u32,
    /// Exposure in stops (×2^exposure before the tone curve).
    pub exposure: f32,
    pub mode: Mode,
}

impl View {
    /// The view of `camera` for an image of aspect `aspect` (width / height). Pixel centre
    /// (px + ½, py + ½) of a W×H target sees exactly along `camera.ray` at film
    /// ((px + ½)/W, (py + ½)/H): the projection is the ray's pinhole with Vulkan's y-down clip
    /// space. Depth is reversed (a float depth buffer then resolves the corners where walls
    /// meet as exactly as the ray caster does): 1 at `znear`, 0 at `zfar` (at infinity when
    /// the camera has none).
    pub fn from_camera(camera: &Camera, aspect: f32, terms: u32, exposure: f32) -> View {
        let projection = reversed_z_perspective(camera.yfov, aspect, camera.znear, camera.zfar);
        View {
            view_proj: projection * camera.world_from_camera.inverse(),
            eye: camera.world_from_camera.transform_point3(Vec3::ZERO),
            terms,
            exposure,
            mode: Mode::Radiance,
        }
    }

    /// The same view in another mode.
    pub fn with_mode(self, mode: Mode) -> View {
        View { mode, ..self }
    }
}

/// slfvk's projection, the one [`View::from_camera`] uses and a host may use too: camera
/// space looking down −Z with +Y up → Vulkan clip space (y down), reversed depth, 1 at `znear`
/// (at least 10⁻⁶) and 0 at `zfar`, or → 0 far away when `zfar` is `None` (the far plane at
/// infinity; also when `zfar ≤ znear`). Draw with [`DepthCompare::Greater`] and clear depth
/// to 0. `yfov` in radians, `aspect` = width / height.
///
/// Clip x = f/aspect·x, clip y = −f·y (Vulkan's y points down, as film y does), clip w = −z
/// with f = 1/tan(yfov/2), so clip/w is `Camera::ray`'s film; depth = (s·z + o)/(−z) with
/// s = n/(f−n), o = n·f/(f−n) for a far plane f (s = 0, o = n without one).
///
/// [`DepthCompare::Greater`]: crate::gpu::DepthCompare::Greater
pub fn reversed_z_perspective(yfov: f32, aspect: f32, znear: f32, zfar: Option<f32>) -> Mat4 {
    let znear = znear.max(1e-6);
    let f = 1.0 / (0.5 * yfov).tan();
    let (depth_scale, depth_offset) = match zfar {
        Some(zfar) if zfar > znear => (znear / (zfar - znear), znear * zfar / (zfar - znear)),
        _ => (0.0, znear),
    };
    Mat4::from_cols(
        Vec4::new(f / aspect, 0.0, 0.0, 0.0),
        Vec4::new(0.0, -f, 0.0, 0.0),
        Vec4::new(0.0, 0.0, depth_scale, -1.0),
        Vec4::new(0.0, 0.0, depth_offset, 0.0),
    )
}
