//! glTF 2.0 import (`.gltf` with embedded or external data, `.glb`) into a world-space
//! [`Scene`].
//!
//! Why it looks the way it does:
//! - The `gltf` crate parses and validates the JSON, but its accessor reader and its buffer and
//!   image import panic on some malformed files (empty accessors, short views, mismatched
//!   strides, bad percent-encoding). A bake tool must refuse such files with a message, so this
//!   module loads buffers and images and reads accessors itself, checking every offset, length
//!   and index before use.
//! - Every mesh primitive instance becomes one [`Shape`] in world space, named
//!   `node/mesh#primitive` (unnamed nodes and meshes are `node<i>` / `mesh<i>`; a repeated name
//!   gets `~2`, `~3`, ...). A negative-determinant transform flips the winding so front faces
//!   stay front faces; normals go through the inverse transpose; instances with a singular
//!   transform are skipped with a warning (they have no area).
//! - A bake needs surfaces: POINTS and LINES* primitives are skipped with a warning (a scene
//!   may carry helper lines next to its surfaces); strips and fans become triangle lists.
//! - Materials and textures are imported on first use, so an unused broken image does not fail
//!   a load. A texture is decoded once per colour space: an image used as colour (base colour,
//!   emissive, specular colour: sRGB-decoded) and as data (linear) becomes two textures.
//! - Extensions: those in [`SUPPORTED_EXTENSIONS`] are read; any other required extension is an
//!   error naming it, any other used one a warning.
//!
//! # Hostile input
//!
//! A file is refused (an error naming it and what is wrong) when nothing sane can be made of
//! the part that is broken: JSON or GLB that does not parse (broken JSON, an empty file, GLB
//! chunk lengths that lie), an index out of range (accessor, node, material, texture, a vertex
//! index beyond the vertex count), an accessor or view whose bytes lie outside its buffer (a
//! `byteOffset` past the end, a count of 2^31), a buffer or image that is missing or does not
//! decode *when a shape uses it*, a node that is its own ancestor or has two parents (the walk
//! is iterative and marks visited nodes, so a cycle ends the load instead of recursing), more
//! than [`MAX_SHAPES`] shapes or [`MAX_SCENE_VERTICES`] vertices in all (10^5 instances of one
//! mesh), an image beyond [`MAX_IMAGE_TEXELS`] texels (checked from its header before any
//! pixel is decoded), and an accessor without a buffer view beyond
//! [`MAX_ZERO_ACCESSOR_COMPONENTS`] (its zeros would be allocated from a number in the JSON).
//! An external URI must name a regular file (not a device or pipe, which could stream forever).
//!
//! Material factors, light intensities and colours must be finite (a JSON number like `1e39`
//! parses as an f32 infinity); a camera whose field of view is not in (0, π) is skipped with a
//! warning.
//!
//! A shape is loaded with a warning naming it and the count when only some of its geometry is
//! unusable: triangles with a vertex that is NaN, infinite or beyond [`MAX_COORDINATE`] (after
//! the node transform), and triangles of zero area (repeated or collinear corners) are dropped,
//! and vertices only they used are removed, so no NaN reaches the bounds, the BVH or the bake.
//! A shape left without triangles is skipped with a warning (it has no surface to bake).
//! UV problems are the planner's and the position map's to report, because they depend on
//! which set is the lightmap: a missing set, NaN or out-of-[0, 1]² lightmap UVs exclude the
//! shape from the plan with the reason; overlapping charts are measured when rasterised.

use std::collections::HashMap;
use std::path::Path;
use std::rc::Rc;

use anyhow::{anyhow, bail, ensure, Context, Result};
use glam::{Affine2, Mat3, Mat4, Vec2, Vec3, Vec4};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::{Mode, Semantic};
use gltf::texture::{MagFilter, WrappingMode};
use gltf::{Accessor, Document};

use super::texture::srgb_to_linear;
use super::{Camera, Light, LightKind, Material, Scene, Shape, Texture, TextureRef, Wrap};
use crate::slf::settings::{SettingsOverrides, EXTRAS_KEYS};

/// glTF extensions this importer reads (and the exporter may write).
pub const SUPPORTED_EXTENSIONS: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_materials_emissive_strength",
    "KHR_materials_ior",
    "KHR_materials_specular",
    "KHR_materials_transmission",
    "KHR_mesh_quantization",
    "KHR_texture_transform",
];

/// The most accessor components (elements × components) one accessor may declare.
const MAX_ACCESSOR_COMPONENTS: usize = 1 << 28;
/// The most components of an accessor without a buffer view: its zeros are allocated from a
/// count in the JSON alone, so the bound is tighter than for data the file actually holds.
pub const MAX_ZERO_ACCESSOR_COMPONENTS: usize = 1 << 24;
/// The largest vertex coordinate magnitude kept: differences and cross products of
/// coordinates up to this stay finite in f32 (2·10^15 squared is ~4·10^30 < 3.4·10^38).
pub const MAX_COORDINATE: f32 = 1e15;
/// The most shapes (mesh primitive instances) a scene may have; each gets its own light field.
pub const MAX_SHAPES: usize = 1 << 16;
/// The most vertices of all shapes together (about 56 bytes each in memory).
pub const MAX_SCENE_VERTICES: usize = 1 << 26;
/// The most texels one image may declare (8192²: 1 GiB as RGBA f32).
pub const MAX_IMAGE_TEXELS: u64 = 1 << 26;

/// Loads a glTF 2.0 file (`.gltf` or `.glb`) as a world-space scene: the default scene (else
/// the first; else every root node when the file has no scenes).
pub fn load(path: &Path) -> Result<Scene> {
    let file = path.display().to_string();
    let bytes = read_regular_file(path).with_context(|| format!("reading glTF file {file}"))?;
    let base = path.parent().unwrap_or_else(|| Path::new("."));
    load_bytes(&bytes, base, &file).with_context(|| format!("loading glTF file {file}"))
}

/// Loads a glTF 2.0 document already in memory (JSON or GLB bytes) named `file` in messages
/// and in [`Scene::name`]; relative URIs resolve against `base`. [`load`] reads a file and
/// calls this; hosts that hold a scene in memory, and the fuzz targets in `fuzz/`, call it
/// directly.
pub fn load_bytes(bytes: &[u8], base: &Path, file: &str) -> Result<Scene> {
    let (document, blob) = parse_document(bytes)?;
    let buffers = load_buffers(&document, base, blob);
    let mut importer = Importer {
        document: &document,
        buffers: &buffers,
        base,
        scene: Scene {
            name: file.to_string(),
            ..Scene::default()
        },
        materials: HashMap::new(),
        textures: HashMap::new(),
        images: HashMap::new(),
        shape_names: HashMap::new(),
        vertices: 0,
    };
    importer.import_nodes()?;
    Ok(importer.scene)
}

/// Parses JSON or GLB, checks the extensions, then validates the document.
fn parse_document(bytes: &[u8]) -> Result<(Document, Option<Vec<u8>>)> {
    if bytes.starts_with(b"glTF") {
        check_glb_header(bytes)?;
    }
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice_without_validation(bytes).context("parsing glTF")?;
    let mut json = document.into_json();
    check_extensions(&json.extensions_required, &json.extensions_used)?;
    // Checked above against our own list; the gltf crate's list is narrower.
    json.extensions_required.clear();
    check_position_references(&json)?;
    Ok((validate(json)?, blob))
}

/// The GLB header checks the `gltf` crate's reader relies on without making (it underflows on a
/// declared length below the header size).
fn check_glb_header(bytes: &[u8]) -> Result<()> {
    let word = |at: usize| {
        bytes
            .get(at..at + 4)
            .map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]]))
    };
    let (version, length) = (word(4), word(8));
    ensure!(version == Some(2), "GLB version is {version:?}, expected 2");
    let length = length.ok_or_else(|| anyhow!("GLB header is truncated"))? as usize;
    ensure!(
        (20..=bytes.len()).contains(&length),
        "GLB declares {length} bytes but the file has {}",
        bytes.len()
    );
    Ok(())
}

/// Every primitive's POSITION accessor exists (the `gltf` crate's validation indexes it
/// before checking the index).
fn check_position_references(json: &gltf::json::Root) -> Result<()> {
    for (m, mesh) in json.meshes.iter().enumerate() {
        for (p, primitive) in mesh.primitives.iter().enumerate() {
            for (semantic, accessor) in &primitive.attributes {
                ensure!(
                    accessor.value() < json.accessors.len(),
                    "mesh {m} primitive {p}: attribute {semantic:?} refers to accessor {}, \
                     but there are {} accessors",
                    accessor.value(),
                    json.accessors.len()
                );
            }
        }
    }
    Ok(())
}

/// The `gltf` crate's validation (every index in range, which its API relies on), minus the
/// rules this importer does not need: an accessor without a buffer view is all zeros (spec
/// §3.6.2.2, handled by the reader), and POSITION `min`/`max` are never read.
fn validate(json: gltf::json::Root) -> Result<Document> {
    use gltf::json::validation::Validate;
    let mut errors = Vec::new();
    json.validate(&json, gltf::json::Path::new, &mut |path, error| {
        let path = path();
        if !is_tolerated(path.as_str(), &error) {
            errors.push(format!("{path}: {error}"));
        }
    });
    ensure!(errors.is_empty(), "invalid glTF: {}", errors.join("; "));
    Ok(Document::from_json_without_validation(json))
}

fn is_tolerated(path: &str, error: &gltf::json::validation::Error) -> bool {
    let missing = matches!(error, gltf::json::validation::Error::Missing);
    let accessor_view = path.starts_with("accessors[") && path.ends_with("].bufferView");
    let position_bounds = path.ends_with(".attributes[\"POSITION\"].min")
        || path.ends_with(".attributes[\"POSITION\"].max");
    missing && (accessor_view || position_bounds)
}

/// Errors on a required extension we cannot honour; warns on an unknown used one.
fn check_extensions(required: &[String], used: &[String]) -> Result<()> {
    if let Some(missing) = required
        .iter()
        .find(|name| !SUPPORTED_EXTENSIONS.contains(&name.as_str()))
    {
        bail!(
            "the file requires glTF extension {missing}, which slfvk does not support \
             (supported: {})",
            SUPPORTED_EXTENSIONS.join(", ")
        );
    }
    for name in used {
        if !SUPPORTED_EXTENSIONS.contains(&name.as_str()) {
            log::warn!("glTF extension {name} is used but not supported; ignoring it");
        }
    }
    Ok(())
}

/// A buffer's bytes, or why they could not be loaded (reported only when an accessor or image
/// actually reads the buffer, so an unused broken buffer does not fail a load).
type BufferData = std::result::Result<Vec<u8>, String>;

/// Loads every buffer: the GLB binary chunk, data URIs, or files relative to `base`.
fn load_buffers(document: &Document, base: &Path, blob: Option<Vec<u8>>) -> Vec<BufferData> {
    let mut blob = blob;
    document
        .buffers()
        .map(|buffer| {
            let data = match buffer.source() {
                gltf::buffer::Source::Bin => blob
                    .take()
                    .ok_or_else(|| anyhow!("it has no URI and there is no GLB binary chunk")),
                gltf::buffer::Source::Uri(uri) => read_uri(base, uri),
            };
            let data = data.map_err(|e| format!("{e:#}"))?;
            if data.len() < buffer.length() {
                return Err(format!(
                    "it declares {} bytes but holds {}",
                    buffer.length(),
                    data.len()
                ));
            }
            Ok(data)
        })
        .collect()
}

/// The bytes behind a URI: a base64 `data:` URI or a (percent-encoded) path relative to `base`.
fn read_uri(base: &Path, uri: &str) -> Result<Vec<u8>> {
    if let Some(data) = uri.strip_prefix("data:") {
        let (_, payload) = data
            .split_once(";base64,")
            .ok_or_else(|| anyhow!("data URI is not base64 ({})", shorten(uri)))?;
        return base64::decode(payload)
            .with_context(|| format!("decoding base64 data URI {}", shorten(uri)));
    }
    ensure!(
        !uri.contains("://"),
        "URI {uri} uses an unsupported scheme (only relative paths and data URIs)"
    );
    let relative = percent_decode(uri).with_context(|| format!("decoding URI {uri}"))?;
    let path = base.join(relative);
    read_regular_file(&path).with_context(|| format!("reading {} (URI {uri})", path.display()))
}

/// The bytes of a regular file; a device, pipe or directory is refused before reading
/// (`/dev/zero` would be read until memory runs out, a pipe could block forever).
fn read_regular_file(path: &Path) -> Result<Vec<u8>> {
    let metadata = std::fs::metadata(path)?;
    ensure!(
        metadata.is_file(),
        "{} is not a regular file",
        path.display()
    );
    Ok(std::fs::read(path)?)
}

/// The first characters of a possibly huge data URI, for messages.
fn shorten(uri: &str) -> String {
    uri.chars().take(48).collect::<String>() + "…"
}

/// Decodes `%XX` escapes of a URI path into UTF-8.
fn percent_decode(uri: &str) -> Result<String> {
    let bytes = uri.as_bytes();
    let mut decoded = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = uri
                .get(i + 1..i + 3)
                .and_then(|h| u8::from_str_radix(h, 16).ok())
                .ok_or_else(|| anyhow!("bad percent escape at byte {i}"))?;
            decoded.push(hex);
            i += 3;
        } else {
            decoded.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(decoded).context("URI is not UTF-8 after percent decoding")
}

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

/// The state of one import: the document and its buffers, the scene being built, and the
/// caches that map glTF indices to scene indices.
struct Importer<'a> {
    document: &'a Document,
    buffers: &'a [BufferData],
    base: &'a Path,
    scene: Scene,
    /// glTF material index (`None`: the default material) → scene material.
    materials: HashMap<Option<usize>, usize>,
    /// (glTF texture, colour space) → scene texture.
    textures: HashMap<(usize, ColorSpace), usize>,
    images: HashMap<usize, Rc<DecodedImage>>,
    /// How often each shape name was used, for numbering repeats.
    shape_names: HashMap<String, usize>,
    /// Vertices of the shapes imported so far (bounded by [`MAX_SCENE_VERTICES`]).
    vertices: usize,
}

/// One node instance: its world transform and names.
struct Instance<'n> {
    node: gltf::Node<'n>,
    world: Mat4,
    name: String,
}

impl<'a> Importer<'a> {
    /// Walks the chosen scene's hierarchy, importing meshes, lights and cameras.
    fn import_nodes(&mut self) -> Result<()> {
        let document = self.document;
        let roots: Vec<gltf::Node> = match document
            .default_scene()
            .or_else(|| document.scenes().next())
        {
            Some(scene) => scene.nodes().collect(),
            None => root_nodes(document),
        };
        let mut visited = vec![false; document.nodes().len()];
        let mut stack: Vec<(gltf::Node, Mat4)> = roots
            .into_iter()
            .rev()
            .map(|n| (n, Mat4::IDENTITY))
            .collect();
        while let Some((node, parent)) = stack.pop() {
            let index = node.index();
            ensure!(
                !visited[index],
                "node {index} is reached twice (a cycle or a node with two parents)"
            );
            visited[index] = true;
            let local = Mat4::from_cols_array_2d(&node.transform().matrix());
            let world = parent * local;
            let name = node
                .name()
                .map_or_else(|| format!("node{index}"), str::to_string);
            ensure!(world.is_finite(), "node {name} has a non-finite transform");
            let children: Vec<gltf::Node> = node.children().collect();
            self.import_node(Instance { node, world, name })?;
            stack.extend(children.into_iter().rev().map(|c| (c, world)));
        }
        Ok(())
    }

    fn import_node(&mut self, instance: Instance) -> Result<()> {
        if let Some(mesh) = instance.node.mesh() {
            self.import_mesh(&instance, &mesh)?;
        }
        if let Some(light) = instance.node.light() {
            self.scene.lights.push(import_light(&instance, &light)?);
        }
        if let Some(camera) = instance.node.camera() {
            if !has_its_projection(self.document, &camera) {
                log::warn!(
                    "camera {} lacks the projection object its type names; skipping it",
                    camera.index()
                );
            } else if let Some(camera) = import_camera(&instance, &camera) {
                self.scene.cameras.push(camera);
            }
        }
        Ok(())
    }

    fn import_mesh(&mut self, instance: &Instance, mesh: &gltf::Mesh) -> Result<()> {
        let mesh_name = mesh
            .name()
            .map_or_else(|| format!("mesh{}", mesh.index()), str::to_string);
        let normal_matrix = Mat3::from_mat4(instance.world).inverse().transpose();
        if !normal_matrix.is_finite() {
            log::warn!(
                "node {} has a singular transform; skipping its mesh {mesh_name}",
                instance.name
            );
            return Ok(());
        }
        for primitive in mesh.primitives() {
            let name = self.unique_name(format!(
                "{}/{mesh_name}#{}",
                instance.name,
                primitive.index()
            ));
            if !is_triangle_mode(primitive.mode()) {
                log::warn!(
                    "shape {name}: skipping a {:?} primitive (only triangles can be baked)",
                    primitive.mode()
                );
                continue;
            }
            ensure!(
                self.scene.shapes.len() < MAX_SHAPES,
                "the scene has more than {MAX_SHAPES} shapes (mesh primitive instances); \
                 each would get its own light field"
            );
            let Some(shape) = self
                .import_primitive(instance, mesh, &primitive, name.clone())
                .with_context(|| format!("importing shape {name}"))?
            else {
                continue;
            };
            self.vertices += shape.positions.len();
            ensure!(
                self.vertices <= MAX_SCENE_VERTICES,
                "the scene's shapes have more than {MAX_SCENE_VERTICES} vertices in all \
                 (reached at shape {name})"
            );
            self.scene.shapes.push(shape);
        }
        Ok(())
    }

    fn unique_name(&mut self, name: String) -> String {
        let count = self.shape_names.entry(name.clone()).or_insert(0);
        *count += 1;
        if *count == 1 {
            name
        } else {
            format!("{name}~{count}")
        }
    }

    fn import_primitive(
        &mut self,
        instance: &Instance,
        mesh: &gltf::Mesh,
        primitive: &gltf::Primitive,
        name: String,
    ) -> Result<Option<Shape>> {
        let slf = merge_slf(
            parse_slf(mesh.extras(), "the mesh")?,
            parse_slf(instance.node.extras(), "the node")?,
        );
        if primitive.morph_targets().len() > 0 {
            log::warn!("shape {name}: morph targets are ignored (the base mesh is baked)");
        }
        let material = self.material(primitive.material())?;
        let mut local = self.read_local_mesh(primitive)?;
        let total = local.triangles.len();
        let dropped = local.retain_usable_triangles(instance.world);
        if let Some(why) = dropped.describe() {
            log::warn!(
                "shape {name}: dropped {} of {total} triangles: {why}",
                dropped.total()
            );
        }
        if local.triangles.is_empty() {
            log::warn!("shape {name}: no triangle with area is left; skipping the shape");
            return Ok(None);
        }
        let mut shape = Shape {
            name,
            material,
            slf,
            ..Shape::default()
        };
        to_world(&mut shape, &local, instance.world);
        let normal_ref = self.scene.materials[material].normal_texture;
        if let Some(normal_ref) = normal_ref {
            shape.tangents = match &local.tangents {
                Some(tangents) => world_tangents(tangents, instance.world, &shape.normals),
                None => compute_tangents(&shape, normal_ref.texcoord),
            };
        }
        Ok(Some(shape))
    }

    /// Reads and checks a primitive's attributes and triangles in its local space.
    fn read_local_mesh(&self, primitive: &gltf::Primitive) -> Result<LocalMesh> {
        let positions_accessor = primitive
            .get(&Semantic::Positions)
            .ok_or_else(|| anyhow!("the primitive has no POSITION attribute"))?;
        let positions: Vec<Vec3> = read_vectors::<3>(&positions_accessor, self.buffers)
            .context("reading POSITION")?
            .into_iter()
            .map(Vec3::from)
            .collect();
        let count = positions.len();
        let attribute = |semantic: Semantic, what: &str| -> Result<Option<Accessor>> {
            match primitive.get(&semantic) {
                Some(a) if a.count() != count => {
                    bail!("{what} has {} elements but POSITION has {count}", a.count())
                }
                other => Ok(other),
            }
        };
        let normals = attribute(Semantic::Normals, "NORMAL")?
            .map(|a| read_vectors::<3>(&a, self.buffers).context("reading NORMAL"))
            .transpose()?
            .map(|v| v.into_iter().map(Vec3::from).collect());
        let tangents = attribute(Semantic::Tangents, "TANGENT")?
            .map(|a| read_vectors::<4>(&a, self.buffers).context("reading TANGENT"))
            .transpose()?
            .map(|v| v.into_iter().map(Vec4::from).collect());
        let mut uvs = [Vec::new(), Vec::new()];
        for (set, uv) in uvs.iter_mut().enumerate() {
            let what = format!("TEXCOORD_{set}");
            if let Some(a) = attribute(Semantic::TexCoords(set as u32), &what)? {
                *uv = read_vectors::<2>(&a, self.buffers)
                    .with_context(|| format!("reading {what}"))?
                    .into_iter()
                    .map(Vec2::from)
                    .collect();
            }
        }
        let indices = match primitive.indices() {
            Some(a) => read_indices(&a, self.buffers, count).context("reading indices")?,
            None => (0..count as u32).collect(),
        };
        let [uv0, uv1] = uvs;
        Ok(LocalMesh {
            positions,
            normals,
            tangents,
            uv0,
            uv1,
            triangles: assemble_triangles(&indices, primitive.mode()),
        })
    }

    /// The scene material for a glTF material, importing it on first use.
    fn material(&mut self, material: gltf::Material) -> Result<usize> {
        if let Some(&index) = self.materials.get(&material.index()) {
            return Ok(index);
        }
        let imported = match material.index() {
            None => Material::default(),
            Some(i) => self
                .import_material(&material)
                .with_context(|| format!("importing material {i}"))?,
        };
        let index = self.scene.materials.len();
        self.scene.materials.push(imported);
        self.materials.insert(material.index(), index);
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
        if let Some(&index) = self.textures.get(&key) {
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
        let index = self.scene.textures.len();
        self.scene.textures.push(Texture {
            name,
            width: image.width,
            height: image.height,
            texels,
            wrap: [wrap(sampler.wrap_s()), wrap(sampler.wrap_t())],
            linear: sampler.mag_filter() != Some(MagFilter::Nearest),
        });
        self.textures.insert(key, index);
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

/// The nodes that are nobody's child, for files without scenes.
fn root_nodes(document: &Document) -> Vec<gltf::Node<'_>> {
    let mut is_child = vec![false; document.nodes().len()];
    for node in document.nodes() {
        for child in node.children() {
            is_child[child.index()] = true;
        }
    }
    document.nodes().filter(|n| !is_child[n.index()]).collect()
}

fn is_triangle_mode(mode: Mode) -> bool {
    matches!(
        mode,
        Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan
    )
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

/// A primitive's checked attributes in its local space.
struct LocalMesh {
    positions: Vec<Vec3>,
    normals: Option<Vec<Vec3>>,
    tangents: Option<Vec<Vec4>>,
    uv0: Vec<Vec2>,
    uv1: Vec<Vec2>,
    triangles: Vec<[u32; 3]>,
}

/// Triangles [`LocalMesh::retain_usable_triangles`] dropped, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Dropped {
    /// With a vertex whose world position is not finite or beyond [`MAX_COORDINATE`].
    unusable_vertex: usize,
    /// With zero (or non-finite) world area.
    zero_area: usize,
}

impl Dropped {
    fn total(&self) -> usize {
        self.unusable_vertex + self.zero_area
    }

    /// The reasons with their counts, `None` when nothing was dropped.
    fn describe(&self) -> Option<String> {
        let reasons: Vec<String> = [
            (
                self.unusable_vertex,
                format!("with a NaN, infinite or huge (> {MAX_COORDINATE:e}) vertex"),
            ),
            (self.zero_area, "with zero area".to_string()),
        ]
        .into_iter()
        .filter(|(count, _)| *count > 0)
        .map(|(count, why)| format!("{count} {why}"))
        .collect();
        (!reasons.is_empty()).then(|| reasons.join(", "))
    }
}

impl LocalMesh {
    /// Keeps the triangles whose world-space corners (under `world`) are finite, within
    /// [`MAX_COORDINATE`], and span a positive area; when an unusable vertex exists, every
    /// vertex no kept triangle uses is removed too, so no stage sees its position.
    fn retain_usable_triangles(&mut self, world: Mat4) -> Dropped {
        let usable: Vec<bool> = self
            .positions
            .iter()
            .map(|&p| {
                let p = world.transform_point3(p);
                p.is_finite() && p.abs().max_element() <= MAX_COORDINATE
            })
            .collect();
        let mut dropped = Dropped::default();
        let positions = &self.positions;
        self.triangles.retain(|t| {
            if !t.iter().all(|&i| usable[i as usize]) {
                dropped.unusable_vertex += 1;
                return false;
            }
            let [a, b, c] = t.map(|i| world.transform_point3(positions[i as usize]));
            let area = (b - a).cross(c - a).length_squared();
            if !(area.is_finite() && area > 0.0) {
                dropped.zero_area += 1;
                return false;
            }
            true
        });
        if usable.iter().any(|&u| !u) {
            self.remove_unused_vertices();
        }
        dropped
    }

    /// Renumbers the vertices the triangles use, in order, and drops the rest from every
    /// attribute.
    fn remove_unused_vertices(&mut self) {
        let mut new_index = vec![u32::MAX; self.positions.len()];
        let mut kept = Vec::new();
        for t in &mut self.triangles {
            for i in t.iter_mut() {
                let slot = &mut new_index[*i as usize];
                if *slot == u32::MAX {
                    *slot = kept.len() as u32;
                    kept.push(*i as usize);
                }
                *i = *slot;
            }
        }
        fn pick<T: Copy>(values: &[T], kept: &[usize]) -> Vec<T> {
            if values.is_empty() {
                Vec::new()
            } else {
                kept.iter().map(|&i| values[i]).collect()
            }
        }
        self.positions = pick(&self.positions, &kept);
        self.normals = self.normals.as_deref().map(|n| pick(n, &kept));
        self.tangents = self.tangents.as_deref().map(|t| pick(t, &kept));
        self.uv0 = pick(&self.uv0, &kept);
        self.uv1 = pick(&self.uv1, &kept);
    }
}

/// Triangle lists from TRIANGLES, TRIANGLE_STRIP or TRIANGLE_FAN indices (spec §3.7.2.1);
/// incomplete trailing triangles and the degenerate joins of strips and fans are dropped.
fn assemble_triangles(indices: &[u32], mode: Mode) -> Vec<[u32; 3]> {
    let n = indices.len();
    match mode {
        Mode::TriangleStrip => (2..n)
            .map(|i| {
                let (a, b, c) = (indices[i - 2], indices[i - 1], indices[i]);
                if i % 2 == 0 {
                    [a, b, c]
                } else {
                    [b, a, c]
                }
            })
            .filter(|[a, b, c]| a != b && b != c && a != c)
            .collect(),
        Mode::TriangleFan => (2..n)
            .map(|i| [indices[i - 1], indices[i], indices[0]])
            .filter(|[a, b, c]| a != b && b != c && a != c)
            .collect(),
        _ => indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect(),
    }
}

/// Fills a shape's world-space positions, normals, UVs and triangles from a local mesh.
fn to_world(shape: &mut Shape, local: &LocalMesh, world: Mat4) {
    let linear = Mat3::from_mat4(world);
    let normal_matrix = linear.inverse().transpose();
    shape.positions = local
        .positions
        .iter()
        .map(|&p| world.transform_point3(p))
        .collect();
    shape.triangles = local.triangles.clone();
    if linear.determinant() < 0.0 {
        for t in &mut shape.triangles {
            t.swap(1, 2);
        }
    }
    let computed = area_weighted_normals(&shape.positions, &shape.triangles);
    shape.normals = match &local.normals {
        Some(normals) => normals
            .iter()
            .zip(&computed)
            .map(|(&n, &fallback)| {
                let n = (normal_matrix * n).normalize_or_zero();
                if n == Vec3::ZERO {
                    fallback
                } else {
                    n
                }
            })
            .collect(),
        None => computed,
    };
    shape.uv0 = local.uv0.clone();
    shape.uv1 = local.uv1.clone();
}

/// Unit vertex normals as the area-weighted sum of the adjacent face normals (+Z for vertices
/// with no area around them).
pub(crate) fn area_weighted_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut sums = vec![Vec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let face = (b - a).cross(c - a);
        for &i in t {
            sums[i as usize] += face;
        }
    }
    sums.into_iter()
        .map(|n| n.try_normalize().unwrap_or(Vec3::Z))
        .collect()
}

/// File tangents in world space: `xyz` by the model matrix, handedness flipped by a mirroring
/// transform, re-orthogonalised against the world normal.
fn world_tangents(tangents: &[Vec4], world: Mat4, normals: &[Vec3]) -> Vec<Vec4> {
    let linear = Mat3::from_mat4(world);
    let sign = linear.determinant().signum();
    tangents
        .iter()
        .zip(normals)
        .map(|(t, &n)| {
            let tangent = orthonormal_tangent(linear * t.truncate(), n);
            tangent.extend(if t.w < 0.0 { -sign } else { sign })
        })
        .collect()
}

/// `t` made perpendicular to unit `n` and normalised; any perpendicular when `t` is degenerate.
fn orthonormal_tangent(t: Vec3, n: Vec3) -> Vec3 {
    (t - n * n.dot(t))
        .try_normalize()
        .unwrap_or_else(|| n.any_orthonormal_vector())
}

/// Per-vertex tangents from the UV set `texcoord` (falling back to the other set), the usual
/// per-triangle UV-gradient accumulation with Gram–Schmidt; handedness from the bitangent.
fn compute_tangents(shape: &Shape, texcoord: u32) -> Vec<Vec4> {
    let uvs = match (texcoord, shape.uv0.is_empty(), shape.uv1.is_empty()) {
        (1, _, false) | (_, true, false) => &shape.uv1,
        _ => &shape.uv0,
    };
    let mut tangent_sums = vec![Vec3::ZERO; shape.positions.len()];
    let mut bitangent_sums = vec![Vec3::ZERO; shape.positions.len()];
    if !uvs.is_empty() {
        for t in &shape.triangles {
            let [p0, p1, p2] = t.map(|i| shape.positions[i as usize]);
            let [w0, w1, w2] = t.map(|i| uvs[i as usize]);
            let (e1, e2) = (p1 - p0, p2 - p0);
            let (d1, d2) = (w1 - w0, w2 - w0);
            let det = d1.x * d2.y - d2.x * d1.y;
            if det.abs() < 1e-20 {
                continue;
            }
            let tangent = (e1 * d2.y - e2 * d1.y) / det;
            let bitangent = (e2 * d1.x - e1 * d2.x) / det;
            for &i in t {
                tangent_sums[i as usize] += tangent;
                bitangent_sums[i as usize] += bitangent;
            }
        }
    }
    shape
        .normals
        .iter()
        .enumerate()
        .map(|(i, &n)| {
            let tangent = orthonormal_tangent(tangent_sums[i], n);
            let handedness = if n.cross(tangent).dot(bitangent_sums[i]) < 0.0 {
                -1.0
            } else {
                1.0
            };
            tangent.extend(handedness)
        })
        .collect()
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

/// A light, or an error naming it when its intensity or colour is not finite (a light of
/// infinite power has no sane bake).
fn import_light(instance: &Instance, light: &gltf::khr_lights_punctual::Light) -> Result<Light> {
    use gltf::khr_lights_punctual::Kind;
    let kind = match light.kind() {
        Kind::Point => LightKind::Point,
        Kind::Directional => LightKind::Directional,
        Kind::Spot {
            inner_cone_angle,
            outer_cone_angle,
        } => LightKind::Spot {
            inner_cone: inner_cone_angle,
            outer_cone: outer_cone_angle,
        },
    };
    let name = light
        .name()
        .map_or_else(|| instance.name.clone(), str::to_string);
    let intensity = Vec3::from(light.color()) * light.intensity();
    ensure!(
        intensity.is_finite(),
        "light {name}: color × intensity {intensity} is not finite"
    );
    Ok(Light {
        name,
        kind,
        position: instance.world.transform_point3(Vec3::ZERO),
        direction: instance
            .world
            .transform_vector3(Vec3::NEG_Z)
            .try_normalize()
            .unwrap_or(Vec3::NEG_Z),
        intensity,
        range: light.range(),
    })
}

/// Whether the camera's JSON has the `perspective` or `orthographic` object its `type` names
/// (`Camera::projection` unwraps it; the validation only asks for one of the two).
fn has_its_projection(document: &Document, camera: &gltf::Camera) -> bool {
    use gltf::json::camera::Type;
    use gltf::json::validation::Checked;
    let json = &document.as_json().cameras[camera.index()];
    match json.type_ {
        Checked::Valid(Type::Perspective) => json.perspective.is_some(),
        Checked::Valid(Type::Orthographic) => json.orthographic.is_some(),
        Checked::Invalid => false,
    }
}

/// A perspective camera with the node's scale removed; orthographic cameras are skipped with
/// a warning (the renderers are perspective only).
fn import_camera(instance: &Instance, camera: &gltf::Camera) -> Option<Camera> {
    let name = camera
        .name()
        .map_or_else(|| instance.name.clone(), str::to_string);
    match camera.projection() {
        gltf::camera::Projection::Orthographic(_) => {
            log::warn!("camera {name} is orthographic; skipping it (perspective only)");
            None
        }
        gltf::camera::Projection::Perspective(p) => {
            let (_, rotation, translation) = instance.world.to_scale_rotation_translation();
            let world_from_camera =
                Mat4::from_rotation_translation(rotation.normalize(), translation);
            if !world_from_camera.is_finite() {
                log::warn!("camera {name} has a singular transform; skipping it");
                return None;
            }
            let yfov = p.yfov();
            if !(yfov > 0.0 && yfov < std::f32::consts::PI) {
                log::warn!("camera {name} has a field of view of {yfov} rad; skipping it");
                return None;
            }
            Some(Camera {
                name,
                world_from_camera,
                yfov: p.yfov(),
                aspect: p.aspect_ratio(),
                znear: p.znear(),
                zfar: p.zfar(),
            })
        }
    }
}

/// Node keys override mesh keys.
fn merge_slf(mesh: SettingsOverrides, node: SettingsOverrides) -> SettingsOverrides {
    node.or(mesh)
}

/// Reads `extras.slf` (DESIGN §1): every key one of [`EXTRAS_KEYS`] (x, y, z, w, s, k,
/// clusters) with a positive integer value; `owner` names the node or mesh in errors.
fn parse_slf(extras: &gltf::json::Extras, owner: &str) -> Result<SettingsOverrides> {
    let mut slf = SettingsOverrides::default();
    let Some(raw) = extras else {
        return Ok(slf);
    };
    let extras: serde_json::Value = serde_json::from_str(raw.get())
        .with_context(|| format!("{owner}: extras are not valid JSON"))?;
    let Some(value) = extras.get("slf") else {
        return Ok(slf);
    };
    let object = value
        .as_object()
        .ok_or_else(|| anyhow!("{owner}: extras.slf is not an object"))?;
    for (key, v) in object {
        let n = v
            .as_u64()
            .filter(|&n| n > 0)
            .and_then(|n| u32::try_from(n).ok())
            .ok_or_else(|| anyhow!("{owner}: extras.slf.{key} = {v} is not a positive integer"))?;
        let field = Some(key.as_str())
            .filter(|key| EXTRAS_KEYS.contains(key))
            .and_then(|key| slf.field_mut(key));
        let Some(field) = field else {
            bail!("{owner}: unknown key extras.slf.{key} (x, y, z, w, s, k, clusters)");
        };
        *field = Some(n);
    }
    Ok(slf)
}

/// Reads a float vector accessor (`N` components), converting normalized integers per the
/// glTF spec (§3.11) and plain integers (`KHR_mesh_quantization`) by value.
fn read_vectors<const N: usize>(
    accessor: &Accessor,
    buffers: &[BufferData],
) -> Result<Vec<[f32; N]>> {
    let dims = accessor.dimensions().multiplicity();
    ensure!(
        dims == N && !matches!(accessor.dimensions(), Dimensions::Mat2),
        "accessor {} is {:?}, expected {N} components",
        accessor.index(),
        accessor.dimensions()
    );
    let ty = accessor.data_type();
    let normalized = accessor.normalized();
    let components = read_components(accessor, buffers)?;
    Ok(components
        .chunks_exact(N)
        .map(|c| std::array::from_fn(|i| to_float(c[i], ty, normalized)))
        .collect())
}

/// A component's float value: normalized integers map to [0, 1] or [−1, 1].
fn to_float(value: f64, ty: DataType, normalized: bool) -> f32 {
    if !normalized {
        return value as f32;
    }
    let scaled = match ty {
        DataType::I8 => (value / 127.0).max(-1.0),
        DataType::U8 => value / 255.0,
        DataType::I16 => (value / 32767.0).max(-1.0),
        DataType::U16 => value / 65535.0,
        DataType::U32 => value / f64::from(u32::MAX),
        DataType::F32 => value,
    };
    scaled as f32
}

/// Reads an index accessor and checks every index against the vertex count.
fn read_indices(
    accessor: &Accessor,
    buffers: &[BufferData],
    vertex_count: usize,
) -> Result<Vec<u32>> {
    ensure!(
        accessor.dimensions() == Dimensions::Scalar
            && matches!(
                accessor.data_type(),
                DataType::U8 | DataType::U16 | DataType::U32
            ),
        "index accessor {} is {:?} {:?}, expected unsigned integer scalars",
        accessor.index(),
        accessor.dimensions(),
        accessor.data_type()
    );
    let indices = read_components(accessor, buffers)?;
    indices
        .iter()
        .enumerate()
        .map(|(i, &index)| {
            ensure!(
                (index as usize) < vertex_count,
                "index {i} is {index}, but there are only {vertex_count} vertices"
            );
            Ok(index as u32)
        })
        .collect()
}

/// All components of an accessor (elements × components, row-major), with sparse
/// substitution, as f64 (exact for every glTF component type).
fn read_components(accessor: &Accessor, buffers: &[BufferData]) -> Result<Vec<f64>> {
    let dims = accessor.dimensions().multiplicity();
    let count = accessor.count();
    let total = count
        .checked_mul(dims)
        .filter(|&n| n <= MAX_ACCESSOR_COMPONENTS)
        .ok_or_else(|| {
            anyhow!(
                "accessor {} declares too many elements ({count})",
                accessor.index()
            )
        })?;
    let ty = accessor.data_type();
    let mut values = match accessor.view() {
        Some(view) => {
            let layout = Layout {
                offset: accessor.offset(),
                stride: view.stride(),
                count,
                dims,
                ty,
            };
            read_strided(view_bytes(&view, buffers)?, &layout)
                .with_context(|| format!("accessor {}", accessor.index()))?
        }
        None => {
            ensure!(
                total <= MAX_ZERO_ACCESSOR_COMPONENTS,
                "accessor {} has no buffer view but declares {count} elements (more than \
                 {MAX_ZERO_ACCESSOR_COMPONENTS} components of zeros)",
                accessor.index()
            );
            vec![0.0; total]
        }
    };
    if let Some(sparse) = accessor.sparse() {
        apply_sparse(&mut values, &sparse, dims, ty, buffers)
            .with_context(|| format!("sparse accessor {}", accessor.index()))?;
    }
    Ok(values)
}

/// Overwrites the elements a sparse accessor lists.
fn apply_sparse(
    values: &mut [f64],
    sparse: &gltf::accessor::sparse::Sparse,
    dims: usize,
    ty: DataType,
    buffers: &[BufferData],
) -> Result<()> {
    use gltf::accessor::sparse::IndexType;
    let count = sparse.count();
    let indices = sparse.indices();
    let index_type = match indices.index_type() {
        IndexType::U8 => DataType::U8,
        IndexType::U16 => DataType::U16,
        IndexType::U32 => DataType::U32,
    };
    let index_layout = Layout {
        offset: indices.offset(),
        stride: None,
        count,
        dims: 1,
        ty: index_type,
    };
    let sparse_indices = read_strided(view_bytes(&indices.view(), buffers)?, &index_layout)?;
    let value_layout = Layout {
        offset: sparse.values().offset(),
        stride: None,
        count,
        dims,
        ty,
    };
    let sparse_values = read_strided(view_bytes(&sparse.values().view(), buffers)?, &value_layout)?;
    let elements = values.len() / dims.max(1);
    for (k, &index) in sparse_indices.iter().enumerate() {
        let index = index as usize;
        ensure!(
            index < elements,
            "sparse index {index} is out of range ({elements} elements)"
        );
        values[index * dims..(index + 1) * dims]
            .copy_from_slice(&sparse_values[k * dims..(k + 1) * dims]);
    }
    Ok(())
}

/// The bytes of a buffer view, checked against its buffer.
fn view_bytes<'b>(view: &gltf::buffer::View, buffers: &'b [BufferData]) -> Result<&'b [u8]> {
    let index = view.buffer().index();
    let buffer = buffers
        .get(index)
        .ok_or_else(|| anyhow!("buffer view {} refers to a missing buffer", view.index()))?
        .as_ref()
        .map_err(|reason| anyhow!("buffer {index} could not be loaded: {reason}"))?;
    view.offset()
        .checked_add(view.length())
        .and_then(|end| buffer.get(view.offset()..end))
        .ok_or_else(|| {
            anyhow!(
                "buffer view {} (bytes {}+{}) lies outside its buffer of {} bytes",
                view.index(),
                view.offset(),
                view.length(),
                buffer.len()
            )
        })
}

/// Where an accessor's elements lie in a view.
struct Layout {
    offset: usize,
    stride: Option<usize>,
    count: usize,
    dims: usize,
    ty: DataType,
}

/// Reads `count` elements of `dims` components from `bytes`, checking the byte range first.
fn read_strided(bytes: &[u8], layout: &Layout) -> Result<Vec<f64>> {
    let size = layout.ty.size();
    let element = size * layout.dims;
    let stride = layout.stride.unwrap_or(element);
    ensure!(
        stride >= element,
        "byte stride {stride} is smaller than the element size {element}"
    );
    if layout.count == 0 {
        return Ok(Vec::new());
    }
    let end = (layout.count - 1)
        .checked_mul(stride)
        .and_then(|s| s.checked_add(layout.offset))
        .and_then(|s| s.checked_add(element))
        .filter(|&end| end <= bytes.len())
        .ok_or_else(|| {
            anyhow!(
                "{} elements of {element} bytes (stride {stride}, offset {}) overrun a view of {} bytes",
                layout.count,
                layout.offset,
                bytes.len()
            )
        })?;
    let data = &bytes[layout.offset..end];
    let mut values = Vec::with_capacity(layout.count * layout.dims);
    for e in 0..layout.count {
        let start = e * stride;
        for c in 0..layout.dims {
            let at = start + c * size;
            values.push(component(&data[at..at + size], layout.ty));
        }
    }
    Ok(values)
}

/// One little-endian component; `bytes` has exactly the component's size (checked by the
/// caller's range check).
fn component(bytes: &[u8], ty: DataType) -> f64 {
    let mut word = [0u8; 4];
    word[..bytes.len()].copy_from_slice(bytes);
    match ty {
        DataType::I8 => f64::from(word[0] as i8),
        DataType::U8 => f64::from(word[0]),
        DataType::I16 => f64::from(i16::from_le_bytes([word[0], word[1]])),
        DataType::U16 => f64::from(u16::from_le_bytes([word[0], word[1]])),
        DataType::U32 => f64::from(u32::from_le_bytes(word)),
        DataType::F32 => f64::from(f32::from_le_bytes(word)),
    }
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

    #[test]
    fn strips_and_fans_become_lists() {
        let strip = assemble_triangles(&[0, 1, 2, 3, 4], Mode::TriangleStrip);
        assert_eq!(strip, vec![[0, 1, 2], [2, 1, 3], [2, 3, 4]]);
        let fan = assemble_triangles(&[0, 1, 2, 3], Mode::TriangleFan);
        assert_eq!(fan, vec![[1, 2, 0], [2, 3, 0]]);
        let list = assemble_triangles(&[0, 1, 2, 3], Mode::Triangles);
        assert_eq!(list, vec![[0, 1, 2]]);
    }

    #[test]
    fn normalized_components_follow_the_spec() {
        assert_eq!(to_float(-128.0, DataType::I8, true), -1.0);
        assert_eq!(to_float(127.0, DataType::I8, true), 1.0);
        assert_eq!(to_float(255.0, DataType::U8, true), 1.0);
        assert_eq!(to_float(32767.0, DataType::I16, true), 1.0);
        assert_eq!(to_float(65535.0, DataType::U16, true), 1.0);
        assert_eq!(to_float(7.0, DataType::U16, false), 7.0);
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("a%20b.bin").unwrap(), "a b.bin");
        assert!(percent_decode("a%2").is_err());
        assert!(percent_decode("%ff").is_err());
    }

    fn local_quad() -> LocalMesh {
        LocalMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            normals: Some(vec![Vec3::Z; 4]),
            tangents: None,
            uv0: vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y],
            uv1: Vec::new(),
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    #[test]
    fn triangles_with_unusable_vertices_go_with_the_vertices() {
        let mut mesh = local_quad();
        mesh.positions[1] = Vec3::new(f32::NAN, 0.0, 0.0);
        let dropped = mesh.retain_usable_triangles(Mat4::IDENTITY);
        assert_eq!(
            dropped,
            Dropped {
                unusable_vertex: 1,
                zero_area: 0
            }
        );
        assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
        assert_eq!(
            mesh.positions,
            vec![Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), Vec3::Y]
        );
        assert_eq!(mesh.uv0, vec![Vec2::ZERO, Vec2::ONE, Vec2::Y]);
        assert_eq!(mesh.normals.as_ref().map(Vec::len), Some(3));
        // A transform can make finite positions unusable too.
        let mut mesh = local_quad();
        let dropped = mesh.retain_usable_triangles(Mat4::from_scale(Vec3::splat(1e30)));
        assert_eq!(dropped.unusable_vertex, 2);
        assert!(mesh.triangles.is_empty() && mesh.positions.is_empty());
    }

    #[test]
    fn zero_area_triangles_are_dropped_and_the_vertices_kept() {
        let mut mesh = local_quad();
        mesh.triangles.extend([[0, 0, 1], [0, 1, 1]]);
        mesh.positions[3] = Vec3::new(2.0, 2.0, 0.0); // collinear with 0 and 2
        let dropped = mesh.retain_usable_triangles(Mat4::IDENTITY);
        assert_eq!(
            dropped,
            Dropped {
                unusable_vertex: 0,
                zero_area: 3
            }
        );
        assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
        assert_eq!(
            mesh.positions.len(),
            4,
            "no unusable vertex: no renumbering"
        );
    }

    #[test]
    fn strided_reads_are_bounds_checked() {
        let bytes = [0u8; 10];
        let layout = Layout {
            offset: 0,
            stride: Some(4),
            count: 3,
            dims: 1,
            ty: DataType::F32,
        };
        assert!(read_strided(&bytes, &layout).is_err());
        let short_stride = Layout {
            stride: Some(2),
            count: 1,
            ..layout
        };
        assert!(read_strided(&bytes, &short_stride).is_err());
    }
}
