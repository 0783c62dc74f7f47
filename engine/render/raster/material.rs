//! What the geometry pass needs of a shape's material beyond its light field: the coverage
//! of glTF `alphaMode`, tested in `surface.frag` exactly as the tracer tests it
//! (`trace::tracer`, `scene::AlphaMode`).
//!
//! - Alpha α = base-colour factor alpha × the base-colour texture's alpha at the texture's own
//!   coordinates: `TEXCOORD_n` by the texture's `texCoord`, through its KHR_texture_transform
//!   (`TextureRef::uv`). The transform is affine, so it is applied per vertex on the CPU and
//!   the rasteriser interpolates the result (vertex attribute 3). The texture (linear RGBA as
//!   the importer decoded it) is uploaded as RGBA32F, so values are the CPU's bit for bit, and
//!   read with `texelFetch`; the shader does the wrap (repeat, mirrored repeat, clamp) and the
//!   nearest or bilinear filter itself, the twin of `Texture::sample`. The same texture gives
//!   the colour of a shape drawn by the environment fallback (`super::fallback`); a shape that
//!   neither alpha-tests nor uses the fallback uploads none.
//! - MASK: `discard` where α < `alphaCutoff` (the tracer's hole), so no depth is written there.
//! - BLEND: hashed alpha testing (Wyman & McGuire 2017, without the derivative-scaled hash
//!   grid): the fragment is kept when a hash of (pixel, shape, triangle) — a unit float — is
//!   below α. This is the raster form of the tracer's stochastic coverage: each primary ray
//!   (one per pixel) accepts the surface with probability α, deterministically (the same frame
//!   gives the same pixels), and what is behind shows through the discarded fragments, so the
//!   picture averages to α·front + (1 − α)·behind over a neighbourhood, as the tracer's does
//!   over samples. No sorting and no blending state: the geometry pass stays order-independent.
//! - OPAQUE: α is ignored, as glTF says.
//!
//! The parameters are per shape and the push constants are full, so each shape's descriptor
//! set carries a 12×1 RGBA32F image of them (binding 7 of `SURFACE_BINDINGS`; binding 6 is the
//! base-colour texture), written at upload like the SLF maps: texel 0 (mode, cutoff, factor α,
//! bilinear), 1 (wrap s, wrap t, has a texture, shape index), modes and wraps the
//! `RASTER_ALPHA_*` / `RASTER_WRAP_*` constants; texel 2 (1 when the shape is drawn with the
//! environment fallback of [`super::fallback`], else 0) and texels 3..12 that fallback's nine
//! RGB irradiance coefficients.
#![forbid(unsafe_code)]

use crate::gpu::{Device, Format, Image, ImageDesc};
use crate::scene::{AlphaMode, Material, Scene, Shape, Wrap};
use crate::shader_constants::{
    RASTER_ALPHA_BLEND, RASTER_ALPHA_MASK, RASTER_ALPHA_OPAQUE, RASTER_WRAP_CLAMP,
    RASTER_WRAP_MIRROR, RASTER_WRAP_REPEAT,
};
use anyhow::{Context, Result};
use glam::{Vec2, Vec3};
use std::collections::HashMap;
use std::sync::Arc;

/// The per-shape images of the alpha test and the fallback: the base-colour texture (`None`
/// where neither reads it) and the 12×1 parameter image.
pub(crate) struct MaterialImages {
    pub alpha: Option<Arc<Image>>,
    pub params: Arc<Image>,
}

/// Uploads each base-colour texture once for all the shapes that use it.
pub(crate) struct MaterialUploader {
    device: Arc<Device>,
    textures: HashMap<usize, Arc<Image>>,
}

impl MaterialUploader {
    pub fn new(device: &Arc<Device>) -> Self {
        Self {
            device: device.clone(),
            textures: HashMap::new(),
        }
    }

    /// The images of scene shape `index` with `material` (named `shape` in errors), drawn
    /// with the environment fallback's `coefficients` when given.
    pub fn images(
        &mut self,
        scene: &Scene,
        material: &Material,
        (index, shape): (usize, &str),
        coefficients: Option<&[Vec3; 9]>,
    ) -> Result<MaterialImages> {
        // The texture is read by the alpha test and by the fallback's colour only.
        let reads_texture = material.alpha_mode != AlphaMode::Opaque || coefficients.is_some();
        let texture = material
            .base_color_texture
            .filter(|_| reads_texture)
            .map(|t| t.texture);
        let alpha = match texture {
            Some(index) => Some(self.texture(scene, index, shape)?),
            None => None,
        };
        let wrap_code = |w: Wrap| match w {
            Wrap::Repeat => RASTER_WRAP_REPEAT,
            Wrap::MirroredRepeat => RASTER_WRAP_MIRROR,
            Wrap::ClampToEdge => RASTER_WRAP_CLAMP,
        } as f32;
        let (mode, cutoff) = match material.alpha_mode {
            AlphaMode::Opaque => (RASTER_ALPHA_OPAQUE, 0.0),
            AlphaMode::Mask(cutoff) => (RASTER_ALPHA_MASK, cutoff),
            AlphaMode::Blend => (RASTER_ALPHA_BLEND, 0.0),
        };
        let (linear, wrap) = texture
            .and_then(|i| scene.textures.get(i))
            .map_or((false, [Wrap::Repeat; 2]), |t| (t.linear, t.wrap));
        let mut texels = vec![
            mode as f32,
            cutoff,
            material.base_color.w,
            f32::from(u8::from(linear)),
            wrap_code(wrap[0]),
            wrap_code(wrap[1]),
            f32::from(u8::from(alpha.is_some())),
            // Exact in f32 below 2^24 shapes; the hash only needs shapes to differ.
            index as f32,
        ];
        texels.extend([f32::from(u8::from(coefficients.is_some())), 0.0, 0.0, 0.0]);
        for c in coefficients.unwrap_or(&[Vec3::ZERO; 9]) {
            texels.extend([c.x, c.y, c.z, 0.0]);
        }
        let params = Image::new(
            &self.device,
            ImageDesc::new_2d(Format::Rgba32Float, [12, 1]),
            &format!("{shape} alpha parameters"),
        )?;
        self.device
            .write_image(&params, bytemuck::cast_slice(&texels))?;
        Ok(MaterialImages {
            alpha,
            params: Arc::new(params),
        })
    }

    fn texture(&mut self, scene: &Scene, index: usize, shape: &str) -> Result<Arc<Image>> {
        if let Some(image) = self.textures.get(&index) {
            return Ok(image.clone());
        }
        let texture = scene.textures.get(index).with_context(|| {
            format!("shape {shape:?}: base-colour texture {index} does not exist")
        })?;
        let context = || {
            format!(
                "shape {shape:?}: uploading base-colour texture {:?} ({}×{})",
                texture.name, texture.width, texture.height
            )
        };
        // A texture without texels reads as opaque white (`Texture::sample`): one texel of 1.
        let (size, texels): ([u32; 2], Vec<[f32; 4]>) =
            if texture.width == 0 || texture.height == 0 || texture.texels.is_empty() {
                ([1, 1], vec![[1.0; 4]])
            } else {
                let texels = texture.texels.iter().map(|t| t.to_array()).collect();
                ([texture.width, texture.height], texels)
            };
        let image = Image::new(
            &self.device,
            ImageDesc::new_2d(Format::Rgba32Float, size),
            &format!("{} base colour", texture.name),
        )
        .with_context(context)?;
        self.device
            .write_image(&image, bytemuck::cast_slice(&texels))
            .with_context(context)?;
        let image = Arc::new(image);
        self.textures.insert(index, image.clone());
        Ok(image)
    }
}

/// The base-colour texture's coordinates at vertex `v` of `shape` (zero without a texture):
/// the set its `texCoord` names, through its transform, as `TextureRef::uv` gives them.
pub(crate) fn texcoord(shape: &Shape, material: &Material, v: usize) -> Vec2 {
    material.base_color_texture.map_or(Vec2::ZERO, |t| {
        let at = |set: &[Vec2]| set.get(v).copied().unwrap_or(Vec2::ZERO);
        t.uv(at(&shape.uv0), at(&shape.uv1))
    })
}
