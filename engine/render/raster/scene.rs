//! A scene on the GPU: per shape its world-space triangles (one vertex buffer each: position,
//! normal, lightmap UV, base-colour texture coordinates, non-indexed), its material's images
//! (`super::material`: alpha test, base-colour texture, fallback light) and, when the `.slf` holds the shape (matched by name),
//! its SLF textures; otherwise the fallback of [`super::fallback`] (the emission of a light,
//! else the base colour lit by the environment's irradiance, or under a headlight).
//! Optionally the raw bake of each shape, for the reconstruction-error view.
#![forbid(unsafe_code)]

use super::background::Background;
use super::fallback::irradiance_coefficients;
use super::material::{texcoord, MaterialImages, MaterialUploader};
use super::textures::{map_format, texel_bytes, LayoutInfo, ShapeLayout, ShapeTextures};
use crate::gpu::{
    Buffer, BufferDesc, DescriptorSet, Device, Filter, Format, Image, ImageDesc, Recorder, Sampler,
    SamplerDesc, SetEntry,
};
use crate::scene::{Material, Scene, Shape};
use crate::slf::compressed::SlfReader;
use crate::slf::raw::RawReader;
use anyhow::{bail, Context, Result};
use glam::{Vec2, Vec3};
use std::sync::Arc;

/// Floats per vertex: position (3), normal (3), lightmap UV (2), base-colour texture
/// coordinates (2, for the alpha test and the fallback's colour).
pub(crate) const VERTEX_FLOATS: usize = 10;

/// How one shape is drawn.
pub(crate) enum ShapeLook {
    /// From its SLF maps.
    Slf(Box<ShapeTextures>),
    /// Not in the light field ([`super::fallback`]): `emitted` colours are drawn as they are,
    /// others are a base colour lit by the environment fallback or a headlight.
    Plain { color: Vec3, emitted: bool },
}

/// One drawable shape.
pub(crate) struct GpuShape {
    pub name: String,
    pub vertices: Buffer,
    pub vertex_count: u32,
    pub look: ShapeLook,
    /// The raw bake as X×Y×(Z·W) RGBA32F, when attached.
    pub raw: Option<Arc<Image>>,
    /// Its material's alpha test, base-colour texture and fallback light (`super::material`).
    pub alpha: MaterialImages,
    /// The eight images its draw reads (`SURFACE_BINDINGS`), written once; placeholders where
    /// the shape has none. Rebuilt when raw data is attached.
    pub set: DescriptorSet,
}

/// [`GpuScene::bytes_per_fragment`] of one shape's maps.
fn fragment_bytes(t: &ShapeTextures, terms: u32) -> u64 {
    let texel = |image: &Image| image.desc().format.texel_bytes();
    let terms = if t.layout_info.mean_only {
        0
    } else {
        u64::from(terms.min(t.layout_info.terms))
    };
    let mut neighbour = texel(&t.mean);
    if terms > 0 {
        neighbour += texel(&t.cluster_ids) + texel(&t.tile_corners);
        let surface = t.surface.as_deref().map_or(0, texel);
        let atlas = t.atlas.as_deref().map_or(0, texel);
        neighbour += terms * (surface + 4 * atlas);
    }
    4 * neighbour
}

/// The scene's shapes on the GPU, with the samplers and placeholders their draws bind.
pub struct GpuScene {
    pub(crate) device: Arc<Device>,
    pub(crate) shapes: Vec<GpuShape>,
    /// Bilinear, clamped: the view atlas (the gutters make clamping and wrapping exact).
    pub(crate) linear: Arc<Sampler>,
    /// For texelFetch-only images.
    pub(crate) nearest: Arc<Sampler>,
    /// 1×1×1 zero volumes bound where a shape has no surface map / atlas / raw data.
    pub(crate) placeholder_float: Arc<Image>,
    /// 1×1 zero R32UI, bound as cluster ids / cluster map of plain shapes.
    pub(crate) placeholder_uint: Arc<Image>,
    /// 1×1 zero RGBA, bound as the mean map of plain shapes.
    pub(crate) placeholder_2d: Arc<Image>,
    /// What the HDR target shows where no shape is drawn: the scene's environment.
    pub(crate) background: Background,
}

/// The samplers and placeholders every shape's descriptor set draws from.
struct Common {
    linear: Arc<Sampler>,
    nearest: Arc<Sampler>,
    placeholder_float: Arc<Image>,
    placeholder_uint: Arc<Image>,
    placeholder_2d: Arc<Image>,
}

impl GpuScene {
    /// Uploads `scene`'s triangles and, for every shape `slf` holds, its maps (RGBA16F when the
    /// file stores f16, RGBA32F for f32). Errors name the shape and the limit or file.
    pub fn upload(device: &Arc<Device>, scene: &Scene, slf: &SlfReader) -> Result<GpuScene> {
        let format = map_format(slf.header().precision);
        let common = Common::new(device)?;
        let mut shapes = Vec::with_capacity(scene.shapes.len());
        let mut materials = MaterialUploader::new(device);
        let coefficients = scene.environment.as_ref().map(irradiance_coefficients);
        for (index, shape) in scene.shapes.iter().enumerate() {
            let look = shape_look(device, scene, slf, shape, format)?;
            let material = material_of(scene, shape)?;
            let lit_by_fallback = matches!(look, ShapeLook::Plain { emitted: false, .. });
            let alpha = materials.images(
                scene,
                material,
                (index, &shape.name),
                coefficients.as_ref().filter(|_| lit_by_fallback),
            )?;
            let drawn = Drawn {
                look,
                material,
                alpha,
            };
            if let Some(gpu_shape) = upload_shape(device, shape, drawn, &common)? {
                shapes.push(gpu_shape);
            }
        }
        let gpu_scene = GpuScene {
            device: device.clone(),
            shapes,
            linear: common.linear,
            nearest: common.nearest,
            placeholder_float: common.placeholder_float,
            placeholder_uint: common.placeholder_uint,
            placeholder_2d: common.placeholder_2d,
            background: Background::upload(device, scene.environment.as_ref())?,
        };
        gpu_scene.prepare_reads()?;
        Ok(gpu_scene)
    }

    /// Moves every image the draws read to SHADER_READ_ONLY_OPTIMAL and every vertex buffer
    /// to the vertex-input state, and waits: afterwards draws need no barrier, so they can be
    /// recorded inside any rendering scope (a host's too) and on any later command buffer.
    fn prepare_reads(&self) -> Result<()> {
        let sets: Vec<&DescriptorSet> = self
            .shapes
            .iter()
            .map(|s| &s.set)
            .chain(self.background.set())
            .collect();
        let vertices: Vec<&Buffer> = self.shapes.iter().map(|s| &s.vertices).collect();
        let mut rec = Recorder::new(&self.device, "slf scene: prepare reads")?;
        rec.prepare_reads(&sets, &vertices)?;
        let id = self.device.submit(rec)?;
        self.device.wait(id)
    }

    /// Uploads the raw bake of every shape both `raw` and this scene hold with the same grid,
    /// for [`Mode::Error`](super::Mode::Error); returns how many shapes got raw data. A shape
    /// whose directions exceed the device's 3D-image depth is an error naming it.
    pub fn attach_raw(&mut self, raw: &RawReader) -> Result<usize> {
        let mut attached = 0;
        for shape in &mut self.shapes {
            let ShapeLook::Slf(textures) = &shape.look else {
                continue;
            };
            let info = textures.layout_info;
            let Some(index) = raw
                .header()
                .shapes
                .iter()
                .position(|s| s.name == shape.name)
            else {
                continue;
            };
            check_raw_grid(raw, index, &shape.name, &info)?;
            let image = upload_raw(&self.device, raw, index, &shape.name, &info)?;
            shape.raw = Some(Arc::new(image));
            attached += 1;
        }
        if attached > 0 {
            self.rewrite_sets()?;
            self.prepare_reads()?;
        }
        Ok(attached)
    }

    /// Writes every shape's descriptor set again (after raw bakes were attached).
    fn rewrite_sets(&mut self) -> Result<()> {
        let common = Common {
            linear: self.linear.clone(),
            nearest: self.nearest.clone(),
            placeholder_float: self.placeholder_float.clone(),
            placeholder_uint: self.placeholder_uint.clone(),
            placeholder_2d: self.placeholder_2d.clone(),
        };
        for shape in &mut self.shapes {
            shape.set = shape_set(
                &self.device,
                &shape.name,
                &shape.look,
                shape.raw.as_ref(),
                &shape.alpha,
                &common,
            )?;
        }
        Ok(())
    }

    /// Bytes one fragment of the costliest SLF shape fetches from its maps at `terms` terms,
    /// counted from the formats of the images its draw binds, as `reconstruct.glsl` fetches
    /// them: for each of the 4 spatial neighbours, its mean texel, and unless the shape is
    /// mean-only its cluster id, its cluster's tile corner and per term one surface-map texel
    /// and the 4 atlas texels of the bilinear view lookup. Fetched bytes, not DRAM traffic:
    /// neighbouring pixels share texels, so a texture cache serves part of them. 0 for a
    /// scene without SLF shapes.
    pub fn bytes_per_fragment(&self, terms: u32) -> u64 {
        self.shapes
            .iter()
            .filter_map(|shape| match &shape.look {
                ShapeLook::Slf(t) => Some(fragment_bytes(t, terms)),
                ShapeLook::Plain { .. } => None,
            })
            .max()
            .unwrap_or(0)
    }

    /// The names of the shapes drawn from SLF maps.
    pub fn slf_shapes(&self) -> Vec<&str> {
        self.shapes
            .iter()
            .filter(|s| matches!(s.look, ShapeLook::Slf(_)))
            .map(|s| s.name.as_str())
            .collect()
    }

    /// The names of the shapes drawn with the fallback (not in the `.slf`).
    pub fn plain_shapes(&self) -> Vec<&str> {
        self.shapes
            .iter()
            .filter(|s| matches!(s.look, ShapeLook::Plain { .. }))
            .map(|s| s.name.as_str())
            .collect()
    }
}

/// The raw bake's shape `index` has the spatial and direction grid of the `.slf` shape `name`.
fn check_raw_grid(raw: &RawReader, index: usize, name: &str, info: &LayoutInfo) -> Result<()> {
    let raw_info = &raw.header().shapes[index];
    if [
        raw_info.settings.grid.x,
        raw_info.settings.grid.y,
        raw_info.settings.grid.z,
        raw_info.settings.grid.w,
    ] != [info.spatial[0], info.spatial[1], info.grid[0], info.grid[1]]
    {
        bail!(
            "{}: shape {:?} is {}×{} × {}×{} in the raw bake but {:?} × {:?} in the .slf",
            raw.path().display(),
            name,
            raw_info.settings.grid.x,
            raw_info.settings.grid.y,
            raw_info.settings.grid.z,
            raw_info.settings.grid.w,
            info.spatial,
            info.grid
        );
    }
    Ok(())
}

/// The raw bake of shape `index` as an X×Y×(Z·W) RGBA32F image: F is row-major (point,
/// direction), so the point runs fastest in the image and the direction is the depth.
fn upload_raw(
    device: &Arc<Device>,
    raw: &RawReader,
    index: usize,
    name: &str,
    info: &LayoutInfo,
) -> Result<Image> {
    let raw_info = &raw.header().shapes[index];
    let data = raw.read_shape(index)?;
    let texels: Vec<[f32; 4]> = data
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2], 0.0])
        .collect();
    let (rows, columns) = (raw_info.rows(), raw_info.columns());
    let mut ordered = vec![[0.0; 4]; texels.len()];
    for row in 0..rows {
        for column in 0..columns {
            ordered[column * rows + row] = texels[row * columns + column];
        }
    }
    let desc = ImageDesc::new_3d(
        Format::Rgba32Float,
        [info.spatial[0], info.spatial[1], columns as u32],
    );
    let image = Image::new(device, desc, &format!("{name} raw bake"))
        .with_context(|| format!("the raw bake of shape {name:?}"))?;
    device.write_image(&image, &texel_bytes(&ordered, Format::Rgba32Float)?)?;
    Ok(image)
}

impl Common {
    fn new(device: &Arc<Device>) -> Result<Common> {
        let placeholder = |desc: ImageDesc, name: &str, bytes: &[u8]| -> Result<Arc<Image>> {
            let image = Image::new(device, desc, name)?;
            device.write_image(&image, bytes)?;
            Ok(Arc::new(image))
        };
        Ok(Common {
            linear: Arc::new(Sampler::new(
                device,
                SamplerDesc::clamped(Filter::Linear),
                "slf linear",
            )?),
            nearest: Arc::new(Sampler::new(
                device,
                SamplerDesc::clamped(Filter::Nearest),
                "slf nearest",
            )?),
            placeholder_float: placeholder(
                ImageDesc::new_3d(Format::Rgba32Float, [1, 1, 1]),
                "placeholder volume",
                &[0; 16],
            )?,
            placeholder_uint: placeholder(
                ImageDesc::new_2d(Format::R32Uint, [1, 1]),
                "placeholder ids",
                &[0; 4],
            )?,
            placeholder_2d: placeholder(
                ImageDesc::new_2d(Format::Rgba32Float, [1, 1]),
                "placeholder mean",
                &[0; 16],
            )?,
        })
    }
}

/// The descriptor set of one shape's draw: the five SLF maps (placeholders for a plain shape),
/// then the raw bake (a placeholder without one).
fn shape_set(
    device: &Arc<Device>,
    name: &str,
    look: &ShapeLook,
    raw: Option<&Arc<Image>>,
    alpha: &MaterialImages,
    common: &Common,
) -> Result<DescriptorSet> {
    let linear = &common.linear;
    let nearest = &common.nearest;
    let volume = &common.placeholder_float;
    let sampled = |image: &Arc<Image>, sampler: &Arc<Sampler>| {
        SetEntry::Sampled(image.clone(), sampler.clone())
    };
    let raw = sampled(raw.unwrap_or(volume), nearest);
    let mut entries = match look {
        ShapeLook::Slf(t) => vec![
            sampled(t.surface.as_ref().unwrap_or(volume), nearest),
            sampled(t.atlas.as_ref().unwrap_or(volume), linear),
            sampled(&t.mean, nearest),
            sampled(&t.cluster_ids, nearest),
            sampled(&t.tile_corners, nearest),
            raw,
        ],
        ShapeLook::Plain { .. } => vec![
            sampled(volume, nearest),
            sampled(volume, linear),
            sampled(&common.placeholder_2d, nearest),
            sampled(&common.placeholder_uint, nearest),
            sampled(&common.placeholder_uint, nearest),
            raw,
        ],
    };
    entries.push(sampled(
        alpha.alpha.as_ref().unwrap_or(&common.placeholder_2d),
        nearest,
    ));
    entries.push(sampled(&alpha.params, nearest));
    DescriptorSet::graphics(device, entries, &format!("{name} draw set"))
}

/// How `shape` is drawn: from its maps in `slf` (uploaded in `format`), else the fallback.
fn shape_look(
    device: &Arc<Device>,
    scene: &Scene,
    slf: &SlfReader,
    shape: &Shape,
    format: Format,
) -> Result<ShapeLook> {
    let Some(index) = slf.find(&shape.name) else {
        let material = material_of(scene, shape)?;
        return Ok(if material.is_emissive() {
            ShapeLook::Plain {
                color: material.emissive,
                emitted: true,
            }
        } else {
            ShapeLook::Plain {
                color: material.base_color.truncate(),
                emitted: false,
            }
        });
    };
    let stored = slf.read_shape(index)?;
    let layout = ShapeLayout::new(&stored.info, &stored.data)
        .with_context(|| format!("{}", slf.path().display()))?;
    Ok(ShapeLook::Slf(Box::new(ShapeTextures::upload(
        device,
        &shape.name,
        &layout,
        format,
    )?)))
}

/// How one shape is drawn, before its vertex buffer exists.
struct Drawn<'s> {
    look: ShapeLook,
    material: &'s Material,
    alpha: MaterialImages,
}

/// The material of `shape`, or an error naming both.
fn material_of<'s>(scene: &'s Scene, shape: &Shape) -> Result<&'s Material> {
    scene.materials.get(shape.material).with_context(|| {
        format!(
            "shape {:?}: material {} does not exist",
            shape.name, shape.material
        )
    })
}

/// The vertex buffer of `shape`; `None` for a shape without triangles.
fn upload_shape(
    device: &Arc<Device>,
    shape: &Shape,
    drawn: Drawn<'_>,
    common: &Common,
) -> Result<Option<GpuShape>> {
    let uvs = shape.lightmap_uvs();
    let mut vertices = Vec::with_capacity(shape.triangles.len() * 3 * VERTEX_FLOATS);
    for (t, triangle) in shape.triangles.iter().enumerate() {
        for &v in triangle {
            let v = v as usize;
            let position = shape.positions.get(v).with_context(|| {
                format!(
                    "shape {:?}: triangle {t} uses vertex {v} of {}",
                    shape.name,
                    shape.positions.len()
                )
            })?;
            let normal = shape.normals.get(v).copied().unwrap_or(Vec3::Z);
            let uv = uvs.get(v).copied().unwrap_or(Vec2::ZERO);
            vertices.extend_from_slice(&position.to_array());
            vertices.extend_from_slice(&normal.to_array());
            vertices.extend_from_slice(&uv.to_array());
            vertices.extend_from_slice(&texcoord(shape, drawn.material, v).to_array());
        }
    }
    if vertices.is_empty() {
        return Ok(None);
    }
    let bytes: &[u8] = bytemuck::cast_slice(&vertices);
    let buffer = Buffer::new(
        device,
        BufferDesc::vertex(bytes.len() as u64),
        &format!("{} vertices", shape.name),
    )?;
    device.write_buffer(&buffer, bytes)?;
    let set = shape_set(device, &shape.name, &drawn.look, None, &drawn.alpha, common)?;
    Ok(Some(GpuShape {
        name: shape.name.clone(),
        vertex_count: (vertices.len() / VERTEX_FLOATS) as u32,
        vertices: buffer,
        look: drawn.look,
        raw: None,
        alpha: drawn.alpha,
        set,
    }))
}
