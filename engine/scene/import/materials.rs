//! Materials, textures and images, imported on first use (so an unused broken image does not
//! fail a load). A texture is decoded once per colour space: an image used as colour (base
//! colour, emissive, specular colour: sRGB-decoded) and as data (linear) becomes two textures.
//! Images are size-checked from their header before any pixel is decoded.

use std::collections::HashMap;
use std::path::Path;
use std::rc::Rc;

use anyhow::{anyhow, bail, ensure, Context, Result};
use glam::{Affine2, Vec2, Vec3, Vec4};
use gltf::texture::{MagFilter, WrappingMode};
use gltf::Document;

use super::accessors::view_bytes;
use super::document::{read_uri, BufferData};
use crate::scene::texture::srgb_to_linear;
use crate::scene::{AlphaMode, Material, Texture, TextureRef, Wrap};

/// The most texels one image may declare (8192²: 1 GiB as RGBA f32).
pub const MAX_IMAGE_TEXELS: u64 = 1 << 26;

/// How a material uses a texture, which fixes its decoding.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum ColorSpace {
    /// Colour (base colour, emissive, specular colour): sRGB-decoded.
    Srgb,
    /// Data (metallic-roughness, normal, specular, transmission): used as stored.
    Linear,
}

/// An image decoded to RGBA in [0, 1], not yet colour-decoded.
struct DecodedImage {
    width: u32,
    height: u32,
    texels: Vec<Vec4>,
}

/// The scene's materials and textures as they are imported, with the caches that map glTF
/// indices to their indices.
pub(super) struct MaterialImporter<'a> {
    document: &'a Document,
    buffers: &'a [BufferData],
    base: &'a Path,
    /// The scene materials, in the order of first use.
    pub(super) materials: Vec<Material>,
    /// The scene textures, in the order of first use.
    pub(super) textures: Vec<Texture>,
    /// glTF material index (`None`: the default material) → index in `materials`.
    material_index: HashMap<Option<usize>, usize>,
    /// (glTF texture, colour space) → index in `textures`.
    texture_index: HashMap<(usize, ColorSpace), usize>,
    images: HashMap<usize, Rc<DecodedImage>>,
}

impl<'a> MaterialImporter<'a> {
    /// No material or texture yet; images and URIs resolve in `document`, `buffers` and `base`.
    pub(super) fn new(document: &'a Document, buffers: &'a [BufferData], base: &'a Path) -> Self {
        Self {
            document,
            buffers,
            base,
            materials: Vec::new(),
            textures: Vec::new(),
            material_index: HashMap::new(),
            texture_index: HashMap::new(),
            images: HashMap::new(),
        }
    }

    /// The scene material for a glTF material, importing it on first use.
    pub(super) fn material(&mut self, material: gltf::Material) -> Result<usize> {
        if let Some(&index) = self.material_index.get(&material.index()) {
            return Ok(index);
        }
        let imported = match material.index() {
            None => Material::default(),
            Some(i) => self
                .import_material(&material)
                .with_context(|| format!("importing material {i}"))?,
        };
        let index = self.materials.len();
        self.materials.push(imported);
        self.material_index.insert(material.index(), index);
        Ok(index)
    }

    fn import_material(&mut self, m: &gltf::Material) -> Result<Material> {
        let pbr = m.pbr_metallic_roughness();
        let strength = m.emissive_strength().unwrap_or(1.0);
        let mut material = Material {
            name: m.name().map_or_else(
                || format!("material{}", m.index().unwrap_or(0)),
                str::to_string,
            ),
            base_color: Vec4::from(pbr.base_color_factor()),
            metallic: pbr.metallic_factor(),
            roughness: pbr.roughness_factor(),
            emissive: Vec3::from(m.emissive_factor()) * strength,
            ior: m.ior().unwrap_or(1.5),
            double_sided: m.double_sided(),
            alpha_mode: match m.alpha_mode() {
                gltf::material::AlphaMode::Opaque => AlphaMode::Opaque,
                gltf::material::AlphaMode::Mask => AlphaMode::Mask(m.alpha_cutoff().unwrap_or(0.5)),
                gltf::material::AlphaMode::Blend => AlphaMode::Blend,
            },
            ..Material::default()
        };
        material.base_color_texture = self.info_ref(pbr.base_color_texture(), ColorSpace::Srgb)?;
        material.metallic_roughness_texture =
            self.info_ref(pbr.metallic_roughness_texture(), ColorSpace::Linear)?;
        material.emissive_texture = self.info_ref(m.emissive_texture(), ColorSpace::Srgb)?;
        if let Some(normal) = m.normal_texture() {
            let transform = normal.extension_value("KHR_texture_transform");
            material.normal_scale = normal.scale();
            material.normal_texture = Some(self.texture_ref(
                &normal.texture(),
                normal.tex_coord(),
                transform_from_json(transform)?,
                ColorSpace::Linear,
            )?);
        }
        if let Some(specular) = m.specular() {
            material.specular = specular.specular_factor();
            material.specular_color = Vec3::from(specular.specular_color_factor());
            material.specular_texture =
                self.info_ref(specular.specular_texture(), ColorSpace::Linear)?;
            material.specular_color_texture =
                self.info_ref(specular.specular_color_texture(), ColorSpace::Srgb)?;
        }
        if let Some(transmission) = m.transmission() {
            material.transmission = transmission.transmission_factor();
            material.transmission_texture =
                self.info_ref(transmission.transmission_texture(), ColorSpace::Linear)?;
        }
        check_factors(&material)?;
        Ok(material)
    }

    fn info_ref(
        &mut self,
        info: Option<gltf::texture::Info>,
        space: ColorSpace,
    ) -> Result<Option<TextureRef>> {
        let Some(info) = info else {
            return Ok(None);
        };
        let transform = info.texture_transform().map(|t| TextureTransform {
            offset: Vec2::from(t.offset()),
            rotation: t.rotation(),
            scale: Vec2::from(t.scale()),
            texcoord: t.tex_coord(),
        });
        self.texture_ref(&info.texture(), info.tex_coord(), transform, space)
            .map(Some)
    }

    fn texture_ref(
        &mut self,
        texture: &gltf::Texture,
        texcoord: u32,
        transform: Option<TextureTransform>,
        space: ColorSpace,
    ) -> Result<TextureRef> {
        let transform = transform.unwrap_or_default();
        let texcoord = transform.texcoord.unwrap_or(texcoord);
        ensure!(
            texcoord <= 1,
            "texture {} uses TEXCOORD_{texcoord}; only TEXCOORD_0 and TEXCOORD_1 are supported",
            texture.index()
        );
        Ok(TextureRef {
            texture: self.texture(texture, space)?,
            texcoord,
            transform: transform.affine(),
        })
    }

    /// The scene texture for a glTF texture in a colour space, decoding it on first use.
    fn texture(&mut self, texture: &gltf::Texture, space: ColorSpace) -> Result<usize> {
        let key = (texture.index(), space);
        if let Some(&index) = self.texture_index.get(&key) {
            return Ok(index);
        }
        let image = self
            .image(&texture.source())
            .with_context(|| format!("loading the image of texture {}", texture.index()))?;
        let texels = match space {
            ColorSpace::Linear => image.texels.clone(),
            ColorSpace::Srgb => image.texels.iter().map(|&t| decode_srgb(t)).collect(),
        };
        let sampler = texture.sampler();
        let name = texture
            .name()
            .or(texture.source().name())
            .map_or_else(|| format!("texture{}", texture.index()), str::to_string);
        let index = self.textures.len();
        self.textures.push(Texture {
            name,
            width: image.width,
            height: image.height,
            texels,
            wrap: [wrap(sampler.wrap_s()), wrap(sampler.wrap_t())],
            linear: sampler.mag_filter() != Some(MagFilter::Nearest),
        });
        self.texture_index.insert(key, index);
        Ok(index)
    }

    fn image(&mut self, image: &gltf::Image) -> Result<Rc<DecodedImage>> {
        if let Some(decoded) = self.images.get(&image.index()) {
            return Ok(Rc::clone(decoded));
        }
        // Not `Image::source`: it unwraps a missing `mimeType` (with a buffer view) and a
        // missing `uri` (without one), neither of which the validation reports.
        let json = &self.document.as_json().images[image.index()];
        let bytes = match (&json.buffer_view, &json.uri) {
            (Some(view), _) => {
                let view = self.document.views().nth(view.value()).ok_or_else(|| {
                    anyhow!("image {} refers to a missing buffer view", image.index())
                })?;
                view_bytes(&view, self.buffers)?.to_vec()
            }
            (None, Some(uri)) => read_uri(self.base, uri)?,
            (None, None) => bail!("image {} has neither a uri nor a bufferView", image.index()),
        };
        let decoded = decode_image(&bytes)
            .with_context(|| format!("decoding image {}", image.index()))?
            .to_rgba32f();
        let decoded = Rc::new(DecodedImage {
            width: decoded.width(),
            height: decoded.height(),
            texels: decoded.pixels().map(|p| Vec4::from(p.0)).collect(),
        });
        self.images.insert(image.index(), Rc::clone(&decoded));
        Ok(decoded)
    }
}

/// Decodes PNG or JPEG bytes, refusing an image whose header declares more than
/// [`MAX_IMAGE_TEXELS`] before any pixel buffer is allocated.
fn decode_image(bytes: &[u8]) -> Result<image::DynamicImage> {
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .context("reading the image header")
    };
    let (width, height) = reader()?
        .into_dimensions()
        .context("reading the image size")?;
    let texels = u64::from(width) * u64::from(height);
    ensure!(
        texels <= MAX_IMAGE_TEXELS,
        "the image declares {width}×{height} texels, more than the {MAX_IMAGE_TEXELS} slfvk \
         decodes"
    );
    let mut limits = image::Limits::default();
    // Backstop for decoders whose header and pixel sizes disagree: 16-bit RGBA at the cap.
    limits.max_alloc = Some(MAX_IMAGE_TEXELS * 8);
    let mut reader = reader()?;
    reader.limits(limits);
    Ok(reader.decode()?)
}

fn wrap(mode: WrappingMode) -> Wrap {
    match mode {
        WrappingMode::ClampToEdge => Wrap::ClampToEdge,
        WrappingMode::MirroredRepeat => Wrap::MirroredRepeat,
        WrappingMode::Repeat => Wrap::Repeat,
    }
}

fn decode_srgb(t: Vec4) -> Vec4 {
    Vec4::new(
        srgb_to_linear(t.x),
        srgb_to_linear(t.y),
        srgb_to_linear(t.z),
        t.w,
    )
}

/// `KHR_texture_transform` parameters.
#[derive(Clone, Copy, Debug)]
struct TextureTransform {
    offset: Vec2,
    rotation: f32,
    scale: Vec2,
    texcoord: Option<u32>,
}

impl Default for TextureTransform {
    fn default() -> Self {
        Self {
            offset: Vec2::ZERO,
            rotation: 0.0,
            scale: Vec2::ONE,
            texcoord: None,
        }
    }
}

impl TextureTransform {
    /// UV → texture coordinates, `T · R · S` as the extension specifies: scale, then rotate
    /// (`u' = cos·u + sin·v`, `v' = −sin·u + cos·v`, counter-clockwise on the image with V
    /// pointing down), then offset.
    fn affine(&self) -> Affine2 {
        let (sin, cos) = self.rotation.sin_cos();
        let rotation = glam::Mat2::from_cols(Vec2::new(cos, -sin), Vec2::new(sin, cos));
        Affine2::from_mat2_translation(
            rotation * glam::Mat2::from_diagonal(self.scale),
            self.offset,
        )
    }
}

/// Parses a `KHR_texture_transform` object the `gltf` crate does not expose typed (on
/// normal textures).
fn transform_from_json(value: Option<&serde_json::Value>) -> Result<Option<TextureTransform>> {
    let Some(value) = value else {
        return Ok(None);
    };
    let number = |v: &serde_json::Value| v.as_f64().map(|x| x as f32);
    let pair = |key: &str, default: Vec2| -> Result<Vec2> {
        match value.get(key) {
            None => Ok(default),
            Some(v) => match v
                .as_array()
                .map(|a| a.iter().filter_map(number).collect::<Vec<_>>())
            {
                Some(xy) if xy.len() == 2 => Ok(Vec2::new(xy[0], xy[1])),
                _ => bail!("KHR_texture_transform {key} is not two numbers"),
            },
        }
    };
    let texcoord = match value.get("texCoord") {
        None => None,
        Some(v) => Some(
            v.as_u64()
                .and_then(|t| u32::try_from(t).ok())
                .ok_or_else(|| anyhow!("KHR_texture_transform texCoord is not an index"))?,
        ),
    };
    Ok(Some(TextureTransform {
        offset: pair("offset", Vec2::ZERO)?,
        rotation: value.get("rotation").and_then(number).unwrap_or(0.0),
        scale: pair("scale", Vec2::ONE)?,
        texcoord,
    }))
}

/// Every factor of `m` is finite: JSON has no NaN, but a number like `1e39` parses as an f32
/// infinity, and an infinite emission or roughness would bake as zeros or NaN.
fn check_factors(m: &Material) -> Result<()> {
    let factors = [
        ("baseColorFactor", m.base_color.to_array().to_vec()),
        ("metallicFactor", vec![m.metallic]),
        ("roughnessFactor", vec![m.roughness]),
        ("normalTexture.scale", vec![m.normal_scale]),
        (
            "emissiveFactor × emissiveStrength",
            m.emissive.to_array().to_vec(),
        ),
        ("ior", vec![m.ior]),
        ("specularFactor", vec![m.specular]),
        ("specularColorFactor", m.specular_color.to_array().to_vec()),
        ("transmissionFactor", vec![m.transmission]),
    ];
    for (name, values) in factors {
        ensure!(
            values.iter().all(|v| v.is_finite()),
            "material {}: {name} {values:?} is not finite",
            m.name
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texture_transform_matches_the_spec_example() {
        // The extension's example: offset (0,1), rotation π/2, scale 0.5 uses the lower-left
        // quadrant of the image.
        let t = TextureTransform {
            offset: Vec2::new(0.0, 1.0),
            rotation: std::f32::consts::FRAC_PI_2,
            scale: Vec2::splat(0.5),
            texcoord: None,
        }
        .affine();
        let corners = [Vec2::ZERO, Vec2::X, Vec2::Y, Vec2::ONE].map(|c| t.transform_point2(c));
        let expected = [
            Vec2::new(0.0, 1.0),
            Vec2::new(0.0, 0.5),
            Vec2::new(0.5, 1.0),
            Vec2::new(0.5, 0.5),
        ];
        for (c, e) in corners.iter().zip(expected) {
            assert!(c.abs_diff_eq(e, 1e-6), "{c} vs {e}");
        }
    }
}
