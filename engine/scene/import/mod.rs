//! glTF 2.0 import (`.gltf` with embedded or external data, `.glb`) into a world-space
//! [`Scene`].
//!
//! Why it looks the way it does:
//! - The `gltf` crate parses and validates the JSON, but its accessor reader and its buffer and
//!   image import panic on some malformed files (empty accessors, short views, mismatched
//!   strides, bad percent-encoding). A bake tool must refuse such files with a message, so this
//!   module loads buffers and images and reads accessors itself, checking every offset, length
//!   and index before use.
//! - Every mesh primitive instance becomes one [`Shape`](super::Shape) in world space, named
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
//!   error naming it, any other used one a warning. A `KHR_draco_mesh_compression` primitive's
//!   geometry comes from its decoded Draco stream (`draco`), the rest of the file as usual.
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
//! pixel is decoded), an accessor without a buffer view beyond
//! [`MAX_ZERO_ACCESSOR_COMPONENTS`] (its zeros would be allocated from a number in the JSON),
//! and a Draco stream that does not decode (truncated, corrupt, an attribute id it lacks, a
//! component count that disagrees with the accessor, more vertices than the scene may still
//! have).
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
//! A shape whose lightmap set is missing, NaN or outside [0, 1]² gets generated lightmap UVs
//! ([`super::lightmap`]) as the last step of the load; overlapping charts are the position
//! map's to measure when rasterised, at the planner's X×Y.
//!
//! # Files
//!
//! One job each, and no two use each other: `document` parses and validates
//! the JSON or GLB and loads the buffers; `nodes` walks the node hierarchy into shapes, lights
//! and cameras; `materials` imports materials, textures and images on first use; `geometry`
//! turns a primitive's local attributes into world-space triangles, normals and tangents;
//! `accessors` reads accessor data with every offset checked; `draco` decodes a
//! `KHR_draco_mesh_compression` stream (for `geometry`); `extras` reads the per-shape
//! `extras.slf` settings.

use std::path::Path;

use anyhow::{Context, Result};

use super::Scene;

mod accessors;
mod document;
mod draco;
mod extras;
mod geometry;
mod materials;
mod nodes;

pub use accessors::MAX_ZERO_ACCESSOR_COMPONENTS;
pub use document::SUPPORTED_EXTENSIONS;
pub(crate) use geometry::area_weighted_normals;
pub use geometry::MAX_COORDINATE;
pub use materials::MAX_IMAGE_TEXELS;
pub use nodes::{MAX_SCENE_VERTICES, MAX_SHAPES};

/// Loads a glTF 2.0 file (`.gltf` or `.glb`) as a world-space scene: the default scene (else
/// the first; else every root node when the file has no scenes).
pub fn load(path: &Path) -> Result<Scene> {
    let file = path.display().to_string();
    let bytes =
        document::read_regular_file(path).with_context(|| format!("reading glTF file {file}"))?;
    let base = path.parent().unwrap_or_else(|| Path::new("."));
    load_bytes(&bytes, base, &file).with_context(|| format!("loading glTF file {file}"))
}

/// Loads a glTF 2.0 document already in memory (JSON or GLB bytes) named `file` in messages
/// and in [`Scene::name`]; relative URIs resolve against `base`. [`load`] reads a file and
/// calls this; hosts that hold a scene in memory, and the fuzz targets in `fuzz/`, call it
/// directly.
pub fn load_bytes(bytes: &[u8], base: &Path, file: &str) -> Result<Scene> {
    let (document, blob) = document::parse_document(bytes)?;
    let buffers = document::load_buffers(&document, base, blob);
    let mut scene = nodes::Importer::new(&document, &buffers, base, file).import()?;
    super::lightmap::generate_missing(&mut scene)?;
    Ok(scene)
}
