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
//! - **Which shapes**: those whose lightmap set is missing, not finite, outside [0, 1]² by
//!   more than [`UV_EPSILON`], or overlapping: more than [`MAX_OVERLAP_FRACTION`] of its
//!   covered area claimed by two triangles ([`unusable_reason`], [`overlap_fraction`]), as
//!   when `TEXCOORD_0` reuses texture space for mirrored or repeated parts (Duck: 94%). The
//!   overlap is measured once, at import, on a grid fixed by the mesh with the position map's fill
//!   rule, so the decision does not depend on the X×Y a bake picks later; the position map
//!   applies the same fraction to its own texels (its `max_overlap_fraction` default), which
//!   at a coarse X×Y can still refuse a set just under the threshold by sampling. A shape
//!   whose material reads `TEXCOORD_1` in a texture keeps its UVs (and stays excluded or
//!   refused): the generated set becomes `TEXCOORD_1`, and material textures must keep
//!   sampling their own UVs.
//! - **Gutters**: a generated atlas is packed for the smallest page of [`PAGES`] (16² to
//!   256² texels) on which uvunwrap fits every chart on one page with [`PADDING`] = 2 texels
//!   of padding (charts ≥ 4 texels apart) and still covers at least [`MIN_UTILISATION`] of it;
//!   the page side is [`GeneratedLightmap::page`]. The planner never bakes the shape below
//!   that side (it raises X×Y to it, with the reason, and the plan's texels per metre are those
//!   of the X it bakes), so at the X×Y a shape is baked at every chart keeps ≥ 2·X/page ≥ 2
//!   texels of its own gutter on each side: one for the bilinear footprint, one because a
//!   gutter texel bakes the surface of the *nearest* covered texel, which beside a thin chart
//!   can be the neighbour's (with 1 texel of padding, Duck's atlas at its page read another
//!   chart in 0.8% of bilinear lookups; with 2, none: `tests/lightmap_uvs.rs`). Larger X only
//!   widens the gutter. This makes the planner's X a fixed point of the packing rather than
//!   re-packing per X: the UVs stay a function of the asset alone, so every consumer of a
//!   scene (the bake, the renderers, probe, embed, the viewer, `export-scene`) sees the very
//!   UVs the bake used, with no second code path that could disagree, and the content hash
//!   (the cache key) covers them as it covers any `uv1`. The price: a shape baked well above
//!   its page keeps the page's proportion of gutter (lower utilisation than a pack at its own
//!   X), and a small shape whose charts need a large page gets more texels than its area's
//!   share of the budget. uvunwrap crops the page to the rows used and the atlas spans
//!   v ∈ [0, 1], which only widens gutters along v at Y = X.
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

/// The page sides a generated atlas may be packed for, smallest first (module docs: gutters).
pub const PAGES: [u32; 5] = [16, 32, 64, 128, 256];
/// Empty texels around each chart on its page: charts are ≥ 4 texels apart there (module
/// docs: gutters).
pub const PADDING: u32 = 2;
/// The least fraction of its page a packing must cover to be taken; below it the relative
/// gutter costs too much and the next page is tried (the last is taken whatever it covers).
pub const MIN_UTILISATION: f32 = 0.4;
/// How far outside [0, 1]² a lightmap UV may lie and still count as inside (exporters round).
pub const UV_EPSILON: f32 = 1e-4;
/// The largest fraction of a lightmap set's covered area that may be claimed twice: above it
/// the importer generates a set ([`overlap_fraction`]), and the position map refuses a bake
/// whose covered texels are claimed twice beyond it (its `max_overlap_fraction` default).
pub const MAX_OVERLAP_FRACTION: f32 = 0.001;
/// The finest grid [`overlap_fraction`] measures on: a chart covering 1% of [0, 1]² has ~10⁴
/// centres there, so the 0.1% threshold is a measure, not a coin toss.
pub const OVERLAP_GRID: u32 = 1024;
/// The coarsest: a set covering [0, 1]² still has 4096 centres, 4 of them at the threshold.
pub const MIN_OVERLAP_GRID: u32 = 64;
/// Cells per triangle the grid aims at (a mesh of 4096 triangles gets the finest grid):
/// enough that a mesh's triangles are resolved, few enough that cost follows the mesh.
pub const CELLS_PER_TRIANGLE: f64 = 256.0;
/// The most centre tests [`overlap_fraction`] spends on one shape (the grid halves, down to
/// [`MIN_OVERLAP_GRID`], until the triangles' bounding boxes fit): keeps hostile input cheap.
pub const OVERLAP_WORK: u64 = 1 << 24;

/// Why `shape`'s lightmap set cannot be baked as it is, if it cannot: missing, not finite, or
/// outside [0, 1]² (only the vertices a triangle uses count).
pub fn unusable_reason(shape: &Shape) -> Option<String> {
    let set = shape.lightmap_set_name();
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
    if outside > 0 {
        return Some(format!(
            "{set} tiles ({outside} of {} coordinates outside [0, 1]²)",
            used.iter().filter(|&&u| u).count()
        ));
    }
    let fraction = overlap_fraction(shape);
    (fraction > f64::from(MAX_OVERLAP_FRACTION)).then(|| {
        format!(
            "{set} overlaps ({} of its area claimed twice)",
            percent(fraction)
        )
    })
}

/// `fraction` as a percentage with the digits that matter (`94%`, `0.35%`).
fn percent(fraction: f64) -> String {
    let p = fraction * 100.0;
    if p >= 10.0 {
        format!("{p:.0}%")
    } else {
        format!("{p:.2}%")
    }
}

/// The fraction of the area `shape`'s lightmap triangles cover in [0, 1]² that more than one
/// triangle claims, measured on a grid of up to [`OVERLAP_GRID`]² centres
/// ([`CELLS_PER_TRIANGLE`] per triangle; coarser when the triangles' bounding boxes would cost
/// more than [`OVERLAP_WORK`] tests), a function of the shape alone, never of a bake, with the position
/// map's fill rule: corners snapped to 1/256 of a cell, exact integer edge functions, an edge
/// owning the centres on it when it runs towards +v (or along −u), triangles reoriented to
/// positive area. Triangles sharing an edge, or two triangles meeting at copies of the same
/// UVs (vertices split for normals), then never claim a centre twice, so what is counted is
/// two surfaces on one spot: stacked or mirrored charts, texture space reused. Triangles with
/// zero UV or world area are skipped, as the position map skips them. The set must already be
/// finite and inside [0, 1]² (within [`UV_EPSILON`]).
pub fn overlap_fraction(shape: &Shape) -> f64 {
    let uvs = shape.lightmap_uvs();
    let corners = |t: &[u32; 3]| -> Option<[Vec2; 3]> {
        let c = t.map(|v| uvs.get(v as usize).copied());
        let [p0, p1, p2] = t.map(|v| shape.positions.get(v as usize).copied());
        let world = (p1? - p0?).cross(p2? - p0?).length_squared();
        (world > 0.0).then_some([c[0]?, c[1]?, c[2]?])
    };
    let triangles: Vec<[Vec2; 3]> = shape.triangles.iter().filter_map(corners).collect();
    let mut grid = overlap_grid(triangles.len());
    while grid > MIN_OVERLAP_GRID && bounding_work(&triangles, grid) > OVERLAP_WORK {
        grid /= 2;
    }
    let mut claims = vec![0u8; (grid * grid) as usize];
    for t in &triangles {
        claim_centres(t, grid, &mut claims);
    }
    let covered = claims.iter().filter(|&&c| c > 0).count();
    let twice = claims.iter().filter(|&&c| c > 1).count();
    twice as f64 / covered.max(1) as f64
}

/// The grid side for `triangles` triangles: [`CELLS_PER_TRIANGLE`] cells each, a power of two
/// in [[`MIN_OVERLAP_GRID`], [`OVERLAP_GRID`]], so a quad costs 64² cells, not 1024², and a
/// scene of thousands of small shapes imports in a blink.
fn overlap_grid(triangles: usize) -> u32 {
    let wanted = (CELLS_PER_TRIANGLE * triangles as f64).sqrt().ceil() as u32;
    wanted
        .next_power_of_two()
        .clamp(MIN_OVERLAP_GRID, OVERLAP_GRID)
}

/// Texel-centre tests the triangles' bounding boxes cost on a `grid`² grid.
fn bounding_work(triangles: &[[Vec2; 3]], grid: u32) -> u64 {
    let cells = |a: f32, b: f32| ((b - a) * grid as f32).max(0.0) as u64 + 2;
    triangles
        .iter()
        .map(|t| {
            let (lo, hi) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
            cells(lo.x, hi.x) * cells(lo.y, hi.y)
        })
        .sum()
}

/// Adds one claim (saturating at 2) to each cell of `claims` whose centre triangle `t` covers
/// (the fill rule of [`overlap_fraction`]).
fn claim_centres(t: &[Vec2; 3], grid: u32, claims: &mut [u8]) {
    const TEXEL: i64 = 256;
    let snap = |uv: Vec2| {
        let s = (uv.as_dvec2() * f64::from(grid) * TEXEL as f64).round();
        [s.x as i64, s.y as i64]
    };
    let mut s = t.map(snap);
    let edge = |a: [i64; 2], b: [i64; 2], p: [i64; 2]| {
        (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
    };
    match edge(s[0], s[1], s[2]) {
        0 => return,
        area if area < 0 => s.swap(1, 2),
        _ => {}
    }
    let owns = |a: [i64; 2], b: [i64; 2]| b[1] > a[1] || (b[1] == a[1] && b[0] < a[0]);
    let last = i64::from(grid) - 1;
    let span = |k: usize| {
        let (lo, hi) = (s.iter().map(|p| p[k]).min(), s.iter().map(|p| p[k]).max());
        let first = (lo.unwrap_or(0) - TEXEL / 2 + TEXEL - 1)
            .div_euclid(TEXEL)
            .max(0);
        (
            first,
            (hi.unwrap_or(0) - TEXEL / 2).div_euclid(TEXEL).min(last),
        )
    };
    let ((x0, x1), (y0, y1)) = (span(0), span(1));
    let edges = [(s[0], s[1]), (s[1], s[2]), (s[2], s[0])];
    for y in y0..=y1 {
        for x in x0..=x1 {
            let centre = [x * TEXEL + TEXEL / 2, y * TEXEL + TEXEL / 2];
            let inside = edges.iter().all(|&(a, b)| {
                let e = edge(a, b, centre);
                e > 0 || (e == 0 && owns(a, b))
            });
            if inside {
                let cell = &mut claims[(y * i64::from(grid) + x) as usize];
                *cell = (*cell + 1).min(2);
            }
        }
    }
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
        let (charts, page) = generate(shape)
            .with_context(|| format!("generating lightmap UVs for shape '{}'", shape.name))?;
        shape.generated_lightmap = Some(GeneratedLightmap {
            reason,
            charts,
            page,
        });
    }
    Ok(())
}

/// Whether any texture of `m` samples `TEXCOORD_1`.
fn reads_texcoord_1(m: &Material) -> bool {
    m.textures()
        .iter()
        .any(|t| t.is_some_and(|t| t.texcoord == 1))
}

/// Unwraps `shape` into one atlas page (the smallest of [`PAGES`] that holds it well), stores
/// the result as `uv1` with the vertex arrays re-indexed through the seams; returns the chart
/// count and the page side.
fn generate(shape: &mut Shape) -> Result<(u32, u32)> {
    let positions: Vec<[f32; 3]> = shape.positions.iter().map(|p| p.to_array()).collect();
    let indices: Vec<u32> = shape.triangles.iter().flatten().copied().collect();
    let mesh = uvunwrap::MeshInput::new(&positions, &indices);
    let mut packed = None;
    for (i, &page) in PAGES.iter().enumerate() {
        let options = uvunwrap::Options {
            density: uvunwrap::Density::Auto { page_size: page },
            padding: PADDING,
            ..Default::default()
        };
        let last = i + 1 == PAGES.len();
        match uvunwrap::generate(&[mesh], &options) {
            Ok(a) if a.page_count == 1 && (a.utilization >= MIN_UTILISATION || last) => {
                packed = Some((a, page));
                break;
            }
            Ok(a) if last => anyhow::bail!(
                "uvunwrap needs {} pages at {page}² texels; the bake needs one",
                a.page_count
            ),
            Err(e) if last => anyhow::bail!("uvunwrap at {page}² texels: {e}"),
            _ => {}
        }
    }
    let (atlas, page) = packed.context("no page side to pack for")?;
    anyhow::ensure!(atlas.meshes.len() == 1, "uvunwrap returned no mesh");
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
    Ok((atlas.chart_count, page))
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
