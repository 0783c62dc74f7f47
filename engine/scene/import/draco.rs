//! `KHR_draco_mesh_compression`: a primitive whose geometry is a Draco stream in a buffer view,
//! decoded with the pure-Rust `draco-core` crate (chosen by the survey in BENCHMARKS.md).
//!
//! Why it looks the way it does:
//! - The extension names the buffer view and, per glTF attribute semantic, the Draco attribute's
//!   unique id; the primitive's accessors still exist but usually have no buffer view (they give
//!   the count, type and `normalized` only). So the decoded Draco attribute is the data, and the
//!   accessor says how to read it: its component count must match, and when it is `normalized`
//!   an integer Draco attribute (e.g. `KHR_mesh_quantization` texture coordinates stored as
//!   shorts) is normalised as glTF says, by the stream's integer type.
//!   Draco's own quantisation (positions, normals, UVs stored as n-bit integers) is undone by
//!   the decoder: what comes out is what the encoder was given, within its quantisation step.
//! - A semantic the extension does not list is read from its accessor as in any primitive; it
//!   must then have the decoded vertex count.
//! - Draco carries triangles only: its faces are the triangle list, whatever `mode` says.
//! - A stream is untrusted input: the decoder never panics (the crate forbids `unsafe` and
//!   checks every read), its output is capped at the vertices the scene may still have (the
//!   importer's `MAX_SCENE_VERTICES` less those already imported) and at as many faces as an
//!   index accessor may hold, before anything is allocated, and every face index is checked
//!   against the point count before use. A decode failure names the buffer view
//!   and the decoder's reason; the caller adds the file and the shape (`node/mesh#primitive`).
//! - Each instance of a mesh decodes its primitives again: simple, and bounded by
//!   [`super::MAX_SHAPES`]; a cache would matter only for heavily instanced Draco meshes.

use anyhow::{anyhow, bail, ensure, Context, Result};
use draco_core::{DecodeLimits, DecoderBuffer, FaceIndex, Mesh, MeshDecoder};
use gltf::accessor::DataType;
use gltf::Accessor;
use serde_json::{Map, Value};

use super::accessors::{to_float, view_bytes, MAX_ACCESSOR_COMPONENTS};
use super::document::BufferData;

/// The extension's name, as in `extensionsRequired` and on the primitive.
pub(super) const EXTENSION: &str = "KHR_draco_mesh_compression";

/// A primitive's decoded Draco mesh and which Draco attribute holds each glTF semantic.
pub(super) struct DracoPrimitive {
    mesh: Mesh,
    /// glTF semantic name (`POSITION`, `TEXCOORD_0`, ...) → Draco attribute unique id.
    attributes: Map<String, Value>,
}

impl DracoPrimitive {
    /// Decodes the primitive's Draco stream into at most `max_vertices` vertices; `None` when
    /// the primitive has no such extension.
    pub(super) fn decode(
        primitive: &gltf::Primitive,
        document: &gltf::Document,
        buffers: &[BufferData],
        max_vertices: usize,
    ) -> Result<Option<Self>> {
        let Some(extension) = primitive.extension_value(EXTENSION) else {
            return Ok(None);
        };
        let (view_index, attributes) = parse_extension(extension)?;
        let view = document.views().nth(view_index).ok_or_else(|| {
            anyhow!(
                "{EXTENSION} refers to buffer view {view_index}, but there are {} views",
                document.views().len()
            )
        })?;
        let bytes = view_bytes(&view, buffers).with_context(|| format!("reading {EXTENSION}"))?;
        let mesh = decode_mesh(bytes, max_vertices).with_context(|| {
            format!("decoding the {EXTENSION} stream in buffer view {view_index}")
        })?;
        Ok(Some(Self { mesh, attributes }))
    }

    /// Whether the stream carries glTF semantic `name`.
    pub(super) fn carries(&self, name: &str) -> bool {
        self.attributes.contains_key(name)
    }

    /// The decoded vertex count.
    pub(super) fn vertex_count(&self) -> usize {
        self.mesh.num_points()
    }

    /// The decoded triangles (Draco's faces), every index checked against the vertex count.
    pub(super) fn triangles(&self) -> Result<Vec<[u32; 3]>> {
        let points = self.vertex_count();
        (0..self.mesh.num_faces())
            .map(|f| {
                let face = self.mesh.face(FaceIndex(f as u32)).map(|p| p.0);
                ensure!(
                    face.iter().all(|&i| (i as usize) < points),
                    "{EXTENSION}: face {f} is {face:?}, but the stream decodes {points} vertices"
                );
                Ok(face)
            })
            .collect()
    }

    /// The attribute for glTF semantic `name` as `N`-component vectors, read as `accessor`
    /// declares them; `None` when the extension does not carry the semantic.
    pub(super) fn vectors<const N: usize>(
        &self,
        name: &str,
        accessor: &Accessor,
    ) -> Result<Option<Vec<[f32; N]>>> {
        let Some(id) = self.attributes.get(name) else {
            return Ok(None);
        };
        let id = id
            .as_u64()
            .and_then(|id| u32::try_from(id).ok())
            .ok_or_else(|| anyhow!("{EXTENSION}: attribute {name} has id {id}, not a u32"))?;
        let attribute = self.mesh.attribute_by_unique_id(id).ok_or_else(|| {
            anyhow!(
                "{EXTENSION}: attribute {name} is Draco attribute {id}, which the stream does \
                 not have ({} attributes)",
                self.mesh.num_attributes()
            )
        })?;
        let components = usize::from(attribute.num_components());
        let declared = accessor.dimensions().multiplicity();
        ensure!(
            components == N && declared == N,
            "{EXTENSION}: attribute {name} has {components} components in the stream and \
             {declared} in accessor {}, expected {N}",
            accessor.index()
        );
        let points = self.vertex_count();
        if accessor.count() != points {
            log::warn!(
                target: super::document::LOG_TARGET,
                "{EXTENSION}: accessor {} ({name}) declares {} elements but the stream decodes \
                 {points} vertices; using the decoded ones",
                accessor.index(),
                accessor.count()
            );
        }
        // The stream's own component type is what the values are in (an accessor of
        // normalized shorts over a float Draco attribute must not divide floats by 65535).
        let ty = gltf_type(attribute.data_type());
        let normalized = accessor.normalized() && ty != DataType::F32;
        let values = attribute.read_f32s(points, N);
        Ok(Some(
            values
                .chunks_exact(N)
                .map(|c| std::array::from_fn(|i| to_float(f64::from(c[i]), ty, normalized)))
                .collect(),
        ))
    }
}

/// The glTF component type whose normalisation applies to a Draco component type; `F32` (no
/// normalisation) for the types glTF has no normalised form of.
fn gltf_type(ty: draco_core::DataType) -> DataType {
    use draco_core::DataType as Draco;
    match ty {
        Draco::Int8 => DataType::I8,
        Draco::Uint8 => DataType::U8,
        Draco::Int16 => DataType::I16,
        Draco::Uint16 => DataType::U16,
        Draco::Uint32 => DataType::U32,
        _ => DataType::F32,
    }
}

/// The extension object's `bufferView` and `attributes`.
fn parse_extension(extension: &Value) -> Result<(usize, Map<String, Value>)> {
    let view = extension
        .get("bufferView")
        .and_then(Value::as_u64)
        .and_then(|v| usize::try_from(v).ok())
        .ok_or_else(|| anyhow!("{EXTENSION} has no bufferView index ({extension})"))?;
    let attributes = match extension.get("attributes") {
        Some(Value::Object(map)) => map.clone(),
        _ => bail!("{EXTENSION} has no attributes object"),
    };
    ensure!(
        attributes.contains_key("POSITION"),
        "{EXTENSION}'s attributes have no POSITION"
    );
    Ok((view, attributes))
}

/// Decodes a Draco mesh stream into at most `max_vertices` points and as many faces as an index
/// accessor may hold (a header naming more is refused before anything is allocated).
fn decode_mesh(bytes: &[u8], max_vertices: usize) -> Result<Mesh> {
    let limits = DecodeLimits::default()
        .with_max_points(max_vertices as u64)
        .with_max_faces((MAX_ACCESSOR_COMPONENTS / 3) as u64);
    let mut buffer = DecoderBuffer::new(bytes).with_limits(limits);
    let mut mesh = Mesh::new();
    MeshDecoder::new()
        .decode(&mut buffer, &mut mesh)
        .map_err(|e| anyhow!("{e}"))?;
    ensure!(
        mesh.num_points() <= max_vertices,
        "the stream decodes {} vertices, more than the {max_vertices} the scene may still have",
        mesh.num_points()
    );
    Ok(mesh)
}
