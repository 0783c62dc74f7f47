//! Lightmap UVs generated when a shape has none usable (issue 14).
//!
//! The bake parameterises each shape over its lightmap set ([`Shape::lightmap_uvs`]:
//! `TEXCOORD_1`, else `TEXCOORD_0`). Most assets author `TEXCOORD_0` for textures: it tiles,
//! mirrors or leaves [0, 1]², or the shape has no UVs at all. Such a shape gets a generated
//! atlas instead of being excluded, as production bakers (Unity, Bakery, Godot) do.
//!
//! Why it looks the way it does:
//! - **uvunwrap** (pure Rust: segmentation, LSCM + ARAP, shape packing) and not xatlas-rs: on
//!   the repository's models and the built-in scene's shapes it gave lower L2 stretch (mean
//!   within 0.6% of optimal on every curved mesh; xatlas folds Suzanne), 2–5× faster, with
//!   xatlas packing 1–15 points denser (BENCHMARKS.md "Lightmap UV generation"); xatlas-rs
//!   0.1.3 does not link on Linux as published. uvunwrap keeps C++ out of the build, and
//!   without its `direct-solver` feature its output depends only on IEEE-754 arithmetic:
//!   bit-identical for any thread count and CPU, which a cache key needs.
//! - **Which shapes**: those whose lightmap set is missing, not finite, or outside [0, 1]² by
//!   more than [`UV_EPSILON`] ([`unusable_reason`]). Overlap within [0, 1]² is measured later,
//!   by the position map at the planner's X×Y, and still refuses the bake. A shape whose
//!   material reads `TEXCOORD_1` in a texture keeps its UVs (and stays excluded): the generated
//!   set becomes `TEXCOORD_1`, and material textures must keep sampling their own UVs.
//! - **Gutters**: the planner picks X×Y after import, so the atlas is packed for a hint of
//!   [`RESOLUTION_HINT`]² texels with [`PADDING`] texels of padding: charts are at least
//!   `2·PADDING/RESOLUTION_HINT` = 1/32 of the atlas apart, i.e. X/32 texels at X×X. From
//!   X = 64 (the `preview` preset) every chart has at least one texel of its own gutter on each
//!   side, which bilinear reconstruction needs; at `draft` (32) neighbouring charts share the one
//!   texel between them. Larger X only widens the gutter.
//! - **Seams**: uvunwrap splits vertices on chart seams. The shape's vertex arrays (positions,
//!   normals, tangents, `TEXCOORD_0`) are re-indexed through each output vertex's `xref`, and
//!   the triangles keep their order, so triangle indices elsewhere stay valid and materials see
//!   the same `TEXCOORD_0` values as before. Vertices stay in input order with seam copies
//!   after their originals, so a shape without seams keeps its numbering exactly.
//! - Generated UVs are stored as `uv1`, so [`Scene::content_hash`] (the cache key) covers them,
//!   `export-scene` writes them as `TEXCOORD_1`, and the plan prints
//!   [`Shape::generated_lightmap`] per shape.

use anyhow::{Context, Result};
use glam::Vec2;

use super::{GeneratedLightmap, Material, Scene, Shape};

/// The atlas resolution generated UVs are packed for (module docs: gutters).
pub const RESOLUTION_HINT: u32 = 128;
/// Empty texels around each chart at [`RESOLUTION_HINT`].
pub const PADDING: u32 = 2;
/// How far outside [0, 1]² a lightmap UV may lie and still count as inside (exporters round).
pub const UV_EPSILON: f32 = 1e-4;

/// Why `shape`'s lightmap set cannot be baked as it is, if it cannot: missing, not finite, or
/// outside [0, 1]² (only the vertices a triangle uses count).
pub fn unusable_reason(shape: &Shape) -> Option<String> {
    let set = if shape.uv1.is_empty() {
        "TEXCOORD_0"
    } else {
        "TEXCOORD_1"
    };
    let uvs = shape.lightmap_uvs();
    if uvs.is_empty() {
        return Some("no TEXCOORD_0/1".to_string());
    }
    let mut used = vec![false; uvs.len()];
    for &v in shape.triangles.iter().flatten() {
        if let Some(u) = used.get_mut(v as usize) {
            *u = true;
        }
    }
    let used_uvs = || uvs.iter().zip(&used).filter(|(_, &u)| u).map(|(uv, _)| uv);
    let non_finite = used_uvs().filter(|uv| !uv.is_finite()).count();
    if non_finite > 0 {
        return Some(format!("{set} is not finite ({non_finite} coordinates)"));
    }
    let outside = used_uvs()
        .filter(|uv| uv.min_element() < -UV_EPSILON || uv.max_element() > 1.0 + UV_EPSILON)
        .count();
    (outside > 0).then(|| {
        format!(
            "{set} tiles ({outside} of {} coordinates outside [0, 1]²)",
            used.iter().filter(|&&u| u).count()
        )
    })
}

/// Generates lightmap UVs for every shape of `scene` whose set is unusable (module docs).
pub fn generate_missing(scene: &mut Scene) -> Result<()> {
    let Scene {
        shapes, materials, ..
    } = scene;
    for shape in shapes.iter_mut() {
        let Some(reason) = unusable_reason(shape) else {
            continue;
        };
        if materials.get(shape.material).is_some_and(reads_texcoord_1) {
            continue;
        }
        let charts = generate(shape)
            .with_context(|| format!("generating lightmap UVs for shape '{}'", shape.name))?;
        shape.generated_lightmap = Some(GeneratedLightmap { reason, charts });
    }
    Ok(())
}

/// Whether any texture of `m` samples `TEXCOORD_1`.
fn reads_texcoord_1(m: &Material) -> bool {
    m.textures()
        .iter()
        .any(|t| t.is_some_and(|t| t.texcoord == 1))
}

/// Unwraps `shape` into one atlas page, stores the result as `uv1` with the vertex arrays
/// re-indexed through the seams; returns the chart count.
fn generate(shape: &mut Shape) -> Result<u32> {
    let positions: Vec<[f32; 3]> = shape.positions.iter().map(|p| p.to_array()).collect();
    let indices: Vec<u32> = shape.triangles.iter().flatten().copied().collect();
    let options = uvunwrap::Options {
        density: uvunwrap::Density::Auto {
            page_size: RESOLUTION_HINT,
        },
        padding: PADDING,
        ..Default::default()
    };
    let mesh = uvunwrap::MeshInput::new(&positions, &indices);
    let atlas =
        uvunwrap::generate(&[mesh], &options).map_err(|e| anyhow::anyhow!("uvunwrap: {e}"))?;
    anyhow::ensure!(
        atlas.page_count == 1 && atlas.meshes.len() == 1,
        "uvunwrap made {} pages at {RESOLUTION_HINT}² texels; the bake needs one",
        atlas.page_count
    );
    let out = &atlas.meshes[0];
    // Output vertices in input order (seam copies after their original, in uvunwrap's order),
    // so a shape without seams keeps its vertex numbering and triangles exactly.
    let mut order: Vec<usize> = (0..out.vertices.len()).collect();
    order.sort_by_key(|&i| (out.vertices[i].xref, i));
    let mut new_index = vec![0u32; order.len()];
    for (new, &old) in order.iter().enumerate() {
        new_index[old] = new as u32;
    }
    let xref: Vec<usize> = order
        .iter()
        .map(|&i| out.vertices[i].xref as usize)
        .collect();
    reindex(&mut shape.positions, &xref, "POSITION")?;
    reindex(&mut shape.normals, &xref, "normals")?;
    reindex(&mut shape.tangents, &xref, "tangents")?;
    reindex(&mut shape.uv0, &xref, "TEXCOORD_0")?;
    // uvunwrap crops the page to the rows used and spans it with v ∈ [0, 1], so the atlas
    // fills [0, 1]² (texels are then taller than wide when the crop was short; the bench's
    // stretch figures measure exactly these UVs).
    shape.uv1 = order
        .iter()
        .map(|&i| Vec2::from(out.vertices[i].uv))
        .collect();
    shape.triangles = out
        .indices
        .chunks_exact(3)
        .map(|t| [0, 1, 2].map(|k| new_index[t[k] as usize]))
        .collect();
    Ok(atlas.chart_count)
}

/// `attribute[i]` becomes `attribute[xref[i]]` (absent attributes stay absent); an error naming
/// the attribute when it is shorter than the positions.
fn reindex<T: Copy>(attribute: &mut Vec<T>, xref: &[usize], name: &str) -> Result<()> {
    if !attribute.is_empty() {
        let picked: Option<Vec<T>> = xref.iter().map(|&i| attribute.get(i).copied()).collect();
        *attribute = picked.with_context(|| {
            format!(
                "{name} has {} entries, fewer than the positions",
                attribute.len()
            )
        })?;
    }
    Ok(())
}
