//! Position maps (DESIGN §1 "Parameterisation"): a shape's lightmap UV space rasterised at
//! X×Y texels, each texel holding the surface point the bake evaluates there.
//!
//! # Texel conventions
//!
//! Texel `(x, y)` is at index `y·X + x`; its centre is at UV `((x + ½)/X, (y + ½)/Y)`. UV
//! (0, 0) is the top-left corner and row 0 is the row nearest v = 0, as glTF images are laid
//! out, so a position map and a texture over the same UVs line up texel for texel.
//!
//! # Coverage and the fill rule
//!
//! A texel is [`TexelKind::Covered`] when its centre lies in a triangle of the lightmap UV
//! layout. Corners are snapped to 1/256 of a texel (as GPU rasterisers do) so that the edge
//! functions are exact integers: a shared edge gives two triangles exactly opposite values,
//! and the tie-break for centres exactly on an edge is then decided without rounding. An edge
//! owns the centres on it when its direction `(du, dv)` (in the triangle oriented to positive
//! area) has `dv > 0`, or `dv = 0` and `du < 0`; the same edge seen from the neighbouring
//! triangle runs the other way and does not. This is the same as testing the centre nudged
//! by an infinitesimal `(−1, −δ)`: the nudged point lies in exactly one triangle of a chart,
//! so a centre on an edge or a vertex shared inside one chart belongs to exactly one triangle.
//! Mirrored (clockwise) UV triangles are reoriented first, so winding does not matter.
//!
//! A triangle that covers no centre and has no covered texel within the gutter radius (a chart
//! too small for the grid) gets the texel under its UV centroid, in triangle order, so its
//! surface is baked and lookups on it read that texel and its gutter, not empty texels; where
//! every chart covers a centre, the map is as without this rule.
//!
//! Covered samples interpolate world position, shading normal (renormalised) and both UV sets
//! barycentrically at the centre (in the unsnapped UVs, clamped into the triangle so snapping
//! can never extrapolate).
//!
//! # Gutter
//!
//! Bilinear reconstruction at a chart border reads texels whose centres fall just outside the
//! chart. Every texel that is not covered but lies within `gutter` texels (Chebyshev distance:
//! the square kernel a bilinear footprint needs) of a covered texel becomes
//! [`TexelKind::Gutter`]: it takes the triangle of the nearest covered texel (Euclidean
//! distance between centres, ties to the lowest texel index) and the surface point of that
//! triangle closest, in UV, to its own centre. The point is a real point of the surface, near
//! what the chart would show if it extended, so the radiance baked there blends plausibly.
//! Everything else stays [`TexelKind::Empty`] with no sample.
//!
//! # Validation
//!
//! Errors name the shape: no lightmap UVs, UVs that are NaN or outside [0, 1]² by more than
//! [`UV_EPSILON`], indices out of range, a size of 0, more than [`MAX_AXIS`] texels on an
//! axis or [`MAX_TEXELS`] in all, and overlapping charts: texel centres claimed by more than
//! one triangle (the fill rule rules this out for triangles sharing an edge, so any double
//! claim is two surfaces baked into one texel) above `max_overlap_fraction` of the covered
//! texels. Overlap below that, triangles with zero UV or world area (skipped) and triangles
//! too small to cover any texel centre are reported in [`PositionMap::warnings`].
//!
//! Triangles are rasterised in parallel, each into its own texel list, and the lists are
//! merged in triangle order (the lowest triangle index owns a double-claimed texel), so the
//! map does not depend on the thread count.

use anyhow::{bail, ensure, Result};
use glam::{DVec2, Vec2, Vec3};
use rayon::prelude::*;

use crate::scene::Shape;

/// The most texels on one axis; keeps the snapped edge functions well inside `i64`.
pub const MAX_AXIS: u32 = 1 << 16;
/// The most texels in one map (2^26: 64 Mi texels, about 4.5 GB of samples).
pub const MAX_TEXELS: u64 = 1 << 26;
/// How far outside [0, 1]² a lightmap UV may lie and still count as inside (exporters round);
/// the importer's test for generating lightmap UVs uses the same tolerance, and its overlap
/// threshold is the default of [`PositionMapParams::max_overlap_fraction`].
pub use crate::scene::lightmap::{MAX_OVERLAP_FRACTION, UV_EPSILON};
/// The widest gutter accepted; the gutter search costs (2·gutter + 1)² per uncovered texel.
pub const MAX_GUTTER: u32 = 16;

/// Bits of sub-texel precision of snapped UV corners.
const SUBTEXEL_BITS: u32 = 8;
/// One texel in snapped units.
const TEXEL: i64 = 1 << SUBTEXEL_BITS;
/// Half a texel in snapped units: texel centres lie at `x·TEXEL + HALF_TEXEL`.
const HALF_TEXEL: i64 = TEXEL / 2;
/// Marks "no triangle" / "no texel" in the per-texel index arrays.
const NONE: u32 = u32::MAX;

/// What a texel of a position map holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TexelKind {
    /// Its centre lies in a triangle; the sample is the surface point there.
    Covered,
    /// Not covered, but within the gutter of a covered texel; the sample is the nearest
    /// covered texel's triangle at the point closest to this centre.
    Gutter,
    /// Neither; no sample.
    Empty,
}

/// The surface point a texel bakes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceSample {
    /// World position.
    pub position: Vec3,
    /// Unit shading normal, interpolated from the vertex normals and renormalised (the
    /// geometric normal when the shape has no normals or they cancel).
    pub normal: Vec3,
    /// Unit normal of the triangle from its winding: `(p1 − p0) × (p2 − p0)`.
    pub geometric_normal: Vec3,
    /// Index into [`Shape::triangles`].
    pub triangle: u32,
    /// Barycentric weights `(u, v)` of the triangle's vertices 1 and 2 (vertex 0 has
    /// `1 − u − v`); always inside the triangle.
    pub barycentric: Vec2,
    /// Interpolated `TEXCOORD_0` and `TEXCOORD_1`; zero when the shape lacks the set.
    pub uv0: Vec2,
    pub uv1: Vec2,
}

impl SurfaceSample {
    /// The normal the shape's direction map is placed by at this point (`math::direction`):
    /// the shading normal turned to the geometric normal's side, as the path tracer's
    /// `SurfaceHit::shading_normal` is, so the bake and everything that recomputes its cells
    /// agree.
    pub fn frame_normal(&self) -> Vec3 {
        if self.normal.dot(self.geometric_normal) < 0.0 {
            -self.normal
        } else {
            self.normal
        }
    }
}

/// A shape's lightmap UV space rasterised at `width × height` texels (module docs: texel
/// conventions, fill rule, gutter).
#[derive(Clone, Debug)]
pub struct PositionMap {
    pub width: u32,
    pub height: u32,
    /// Per texel, at index `y·width + x`.
    pub kinds: Vec<TexelKind>,
    /// Per texel: `Some` for covered and gutter texels, `None` for empty ones.
    pub samples: Vec<Option<SurfaceSample>>,
    /// Problems that did not stop the map (small overlaps, skipped triangles), each naming
    /// the shape.
    pub warnings: Vec<String>,
}

impl PositionMap {
    /// The index of texel `(x, y)` in [`Self::kinds`] and [`Self::samples`].
    pub fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    /// The UV of the centre of texel `(x, y)`.
    pub fn texel_centre(&self, x: u32, y: u32) -> Vec2 {
        Vec2::new(
            (x as f32 + 0.5) / self.width as f32,
            (y as f32 + 0.5) / self.height as f32,
        )
    }

    /// The fraction of all texels that are covered, in [0, 1].
    pub fn covered_fraction(&self) -> f32 {
        let covered = self
            .kinds
            .iter()
            .filter(|&&kind| kind == TexelKind::Covered)
            .count();
        covered as f32 / self.kinds.len().max(1) as f32
    }
}

/// Settings of [`rasterize`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionMapParams {
    /// Dilation radius in texels (Chebyshev distance from a covered texel) of the gutter
    /// around every chart. Default 2: bilinear reconstruction needs 1, mip level 1 needs 2.
    /// At most [`MAX_GUTTER`].
    pub gutter: u32,
    /// The largest fraction of covered texels claimed by more than one triangle before the map
    /// is refused as overlapping, in [0, 1]. Default [`MAX_OVERLAP_FRACTION`] (0.001, the
    /// importer's threshold for generating UVs): tolerates the odd centre on a seam.
    pub max_overlap_fraction: f32,
}

impl Default for PositionMapParams {
    fn default() -> Self {
        Self {
            gutter: 2,
            max_overlap_fraction: MAX_OVERLAP_FRACTION,
        }
    }
}

/// Rasterises `shape`'s lightmap UVs ([`Shape::lightmap_uvs`]) at `x × y` texels into its
/// position map; errors (naming the shape) on the invalid layouts the module docs list.
pub fn rasterize(shape: &Shape, x: u32, y: u32, params: &PositionMapParams) -> Result<PositionMap> {
    let grid = Grid::new(shape, x, y)?;
    check_params(shape, params)?;
    let uvs = validated_lightmap_uvs(shape)?;
    let mut warnings = Vec::new();
    let triangles = prepare_triangles(shape, uvs, grid, &mut warnings);
    let mut claims = claim_texels(&triangles, grid);
    warnings.extend(claims.warnings(shape, grid, params)?);
    let isolated = claim_isolated(&mut claims, &triangles, grid, params.gutter);
    if isolated > 0 {
        warnings.push(format!(
            "shape '{}': {isolated} triangles too small for {x}×{y} and alone in their gutter \
             each got the texel under their centroid",
            shape.name
        ));
    }
    let sources = gutter_sources(&claims.owner, grid, params.gutter);
    let samples = sources
        .par_iter()
        .enumerate()
        .map(|(texel, &source)| {
            (source != NONE).then(|| {
                let triangle = &triangles[claims.owner[source as usize] as usize];
                sample_at(shape, triangle, grid.centre(texel))
            })
        })
        .collect();
    let kinds = claims
        .owner
        .iter()
        .zip(&sources)
        .map(|(&owner, &source)| texel_kind(owner, source))
        .collect();
    Ok(PositionMap {
        width: x,
        height: y,
        kinds,
        samples,
        warnings,
    })
}

/// A texel's kind from its owning triangle and its sample source (both [`NONE`] when absent).
fn texel_kind(owner: u32, source: u32) -> TexelKind {
    if owner != NONE {
        TexelKind::Covered
    } else if source != NONE {
        TexelKind::Gutter
    } else {
        TexelKind::Empty
    }
}

/// The texel grid of one map.
#[derive(Clone, Copy, Debug)]
struct Grid {
    width: u32,
    height: u32,
}

impl Grid {
    fn new(shape: &Shape, width: u32, height: u32) -> Result<Self> {
        let name = &shape.name;
        ensure!(
            width > 0 && height > 0,
            "shape '{name}': position map size {width}×{height} has no texels"
        );
        ensure!(
            width <= MAX_AXIS && height <= MAX_AXIS,
            "shape '{name}': position map size {width}×{height} exceeds {MAX_AXIS} texels on an axis"
        );
        let texels = u64::from(width) * u64::from(height);
        ensure!(
            texels <= MAX_TEXELS,
            "shape '{name}': position map size {width}×{height} ({texels} texels) exceeds the \
             limit of {MAX_TEXELS} texels"
        );
        Ok(Self { width, height })
    }

    fn texels(self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The UV of texel `texel`'s centre.
    fn centre(self, texel: usize) -> DVec2 {
        let width = self.width as usize;
        DVec2::new(
            ((texel % width) as f64 + 0.5) / f64::from(self.width),
            ((texel / width) as f64 + 0.5) / f64::from(self.height),
        )
    }

    /// `uv` in snapped texel units (1/256 texel), rounded to nearest.
    fn snap(self, uv: DVec2) -> [i64; 2] {
        let scale = DVec2::new(f64::from(self.width), f64::from(self.height)) * TEXEL as f64;
        let snapped = (uv * scale).round();
        [snapped.x as i64, snapped.y as i64]
    }
}

fn check_params(shape: &Shape, params: &PositionMapParams) -> Result<()> {
    let name = &shape.name;
    ensure!(
        params.gutter <= MAX_GUTTER,
        "shape '{name}': gutter of {} texels exceeds the limit of {MAX_GUTTER}",
        params.gutter
    );
    ensure!(
        (0.0..=1.0).contains(&params.max_overlap_fraction),
        "shape '{name}': max_overlap_fraction {} is not in [0, 1]",
        params.max_overlap_fraction
    );
    Ok(())
}

/// The shape's lightmap UVs, after checking that they exist, that every attribute and index
/// is consistent, and that every UV a triangle uses is finite and inside [0, 1]².
/// Checks `shape`'s lightmap UVs as [`rasterize`] does (present, one per vertex, finite,
/// inside [0, 1]² up to [`UV_EPSILON`]), without rasterising: the planner excludes a shape
/// that fails with this reason instead of letting the bake fail on it.
pub fn check_lightmap_uvs(shape: &Shape) -> Result<()> {
    validated_lightmap_uvs(shape).map(|_| ())
}

fn validated_lightmap_uvs(shape: &Shape) -> Result<&[Vec2]> {
    let name = &shape.name;
    let set = shape.lightmap_set_name();
    let uvs = shape.lightmap_uvs();
    if uvs.is_empty() {
        bail!(
            "shape '{name}' has no lightmap UVs (neither TEXCOORD_1 nor TEXCOORD_0); the bake \
             parameterises each surface over them, so give it a non-overlapping UV set in [0, 1]²"
        );
    }
    check_attribute_lengths(shape)?;
    let used = used_vertices(shape)?;
    let used_uvs = || uvs.iter().enumerate().filter(|&(vertex, _)| used[vertex]);
    if let Some((vertex, uv)) = used_uvs().find(|(_, uv)| !uv.is_finite()) {
        let count = used_uvs().filter(|(_, uv)| !uv.is_finite()).count();
        bail!(
            "shape '{name}': {count} {set} coordinates are not finite (first: vertex {vertex}, \
             {uv})"
        );
    }
    let outside = |uv: &Vec2| (uv.min_element().min(0.0).abs()).max(uv.max_element() - 1.0);
    let worst = used_uvs().max_by(|a, b| outside(a.1).total_cmp(&outside(b.1)));
    if let Some((vertex, uv)) = worst.filter(|(_, uv)| outside(uv) > UV_EPSILON) {
        let count = used_uvs()
            .filter(|(_, uv)| outside(uv) > UV_EPSILON)
            .count();
        bail!(
            "shape '{name}': {count} of {} {set} coordinates lie outside [0, 1]² \
             (worst: vertex {vertex} at {uv}); a lightmap UV set must not wrap or tile",
            uvs.len()
        );
    }
    Ok(uvs)
}

/// Every per-vertex attribute is either absent or has one entry per position.
fn check_attribute_lengths(shape: &Shape) -> Result<()> {
    let vertices = shape.positions.len();
    for (attribute, len) in [
        ("normals", shape.normals.len()),
        ("TEXCOORD_0", shape.uv0.len()),
        ("TEXCOORD_1", shape.uv1.len()),
    ] {
        ensure!(
            len == 0 || len == vertices,
            "shape '{}': {len} {attribute} for {vertices} vertices",
            shape.name
        );
    }
    Ok(())
}

/// Which vertices the triangles use; errors on an index out of range.
fn used_vertices(shape: &Shape) -> Result<Vec<bool>> {
    let mut used = vec![false; shape.positions.len()];
    for (triangle, corners) in shape.triangles.iter().enumerate() {
        for &vertex in corners {
            let Some(flag) = used.get_mut(vertex as usize) else {
                bail!(
                    "shape '{}': triangle {triangle} uses vertex {vertex} of {}",
                    shape.name,
                    shape.positions.len()
                );
            };
            *flag = true;
        }
    }
    Ok(used)
}

/// One triangle ready to rasterise and to sample.
#[derive(Clone, Debug)]
struct UvTriangle {
    /// Index into [`Shape::triangles`].
    index: u32,
    /// Lightmap UVs of the corners, in the triangle's own order.
    corners: [DVec2; 3],
    geometric_normal: Vec3,
    /// The snapped corners, reordered (if needed) to positive signed area.
    snapped: [[i64; 2]; 3],
}

/// The triangles to rasterise, in the order of [`Shape::triangles`], without those with zero
/// UV or world area (counted in `warnings`).
fn prepare_triangles(
    shape: &Shape,
    uvs: &[Vec2],
    grid: Grid,
    warnings: &mut Vec<String>,
) -> Vec<UvTriangle> {
    let prepared: Vec<Result<UvTriangle, Degenerate>> = shape
        .triangles
        .par_iter()
        .enumerate()
        .map(|(index, &vertices)| prepare_triangle(shape, uvs, grid, index as u32, vertices))
        .collect();
    for (kind, what) in [
        (Degenerate::Uv, "zero UV area"),
        (Degenerate::World, "zero world area"),
    ] {
        let count = prepared
            .iter()
            .filter(|t| t.as_ref().err() == Some(&kind))
            .count();
        if count > 0 {
            warnings.push(format!(
                "shape '{}': skipped {count} triangles with {what}",
                shape.name
            ));
        }
    }
    prepared.into_iter().filter_map(Result::ok).collect()
}

/// Why a triangle is skipped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Degenerate {
    Uv,
    World,
}

fn prepare_triangle(
    shape: &Shape,
    uvs: &[Vec2],
    grid: Grid,
    index: u32,
    vertices: [u32; 3],
) -> Result<UvTriangle, Degenerate> {
    let corners = vertices.map(|v| uvs[v as usize].as_dvec2());
    let mut snapped = corners.map(|uv| grid.snap(uv));
    let snapped_area = edge_function(snapped[0], snapped[1], snapped[2]);
    let area = (corners[1] - corners[0]).perp_dot(corners[2] - corners[0]);
    if snapped_area == 0 || area == 0.0 {
        return Err(Degenerate::Uv);
    }
    if snapped_area < 0 {
        snapped.swap(1, 2);
    }
    let [p0, p1, p2] = vertices.map(|v| shape.positions[v as usize]);
    let geometric_normal = (p1 - p0).cross(p2 - p0).try_normalize();
    Ok(UvTriangle {
        index,
        corners,
        geometric_normal: geometric_normal.ok_or(Degenerate::World)?,
        snapped,
    })
}

/// `(b − a) × (p − a)`: positive when `p` is on the interior side of edge `a → b` of a
/// positively oriented triangle, zero on the edge; exact in snapped units.
fn edge_function(a: [i64; 2], b: [i64; 2], p: [i64; 2]) -> i64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Whether edge `a → b` owns the centres that lie exactly on it (the fill rule, module docs).
fn owns_edge(a: [i64; 2], b: [i64; 2]) -> bool {
    let (du, dv) = (b[0] - a[0], b[1] - a[1]);
    dv > 0 || (dv == 0 && du < 0)
}

/// The texels whose centres `triangle` covers, in row-major order, by incremental edge
/// functions over its bounding box.
fn covered_texels(triangle: &UvTriangle, grid: Grid) -> Vec<u32> {
    let [a, b, c] = triangle.snapped;
    let edges = [(a, b), (b, c), (c, a)];
    let (Some((x0, x1)), Some((y0, y1))) = (
        texel_span(edges.map(|(p, _)| p[0]), grid.width),
        texel_span(edges.map(|(p, _)| p[1]), grid.height),
    ) else {
        return Vec::new();
    };
    let first_centre = [x0 * TEXEL + HALF_TEXEL, y0 * TEXEL + HALF_TEXEL];
    // w = E + owns: an integer E counts as inside when E > 0, or E = 0 on an owned edge.
    let mut row_start =
        edges.map(|(p, q)| edge_function(p, q, first_centre) + i64::from(owns_edge(p, q)));
    let step_x = edges.map(|(p, q)| -(q[1] - p[1]) * TEXEL);
    let step_y = edges.map(|(p, q)| (q[0] - p[0]) * TEXEL);
    let mut texels = Vec::new();
    for y in y0..=y1 {
        let mut w = row_start;
        for x in x0..=x1 {
            if w.iter().all(|&wi| wi > 0) {
                texels.push((y * i64::from(grid.width) + x) as u32);
            }
            for i in 0..3 {
                w[i] += step_x[i];
            }
        }
        for i in 0..3 {
            row_start[i] += step_y[i];
        }
    }
    texels
}

/// The texels `[first, last]` along one axis whose centres lie within the snapped
/// coordinates' range, clipped to the map; `None` when there are none.
fn texel_span(coordinates: [i64; 3], texels: u32) -> Option<(i64, i64)> {
    let min = coordinates.into_iter().min()?;
    let max = coordinates.into_iter().max()?;
    // Centres are at t·TEXEL + HALF_TEXEL: the first at or after `min`, the last at or before `max`.
    let first = (min - HALF_TEXEL + TEXEL - 1).div_euclid(TEXEL).max(0);
    let last = (max - HALF_TEXEL)
        .div_euclid(TEXEL)
        .min(i64::from(texels) - 1);
    (first <= last).then_some((first, last))
}

/// Which triangle owns each texel, merged in triangle order.
struct Claims {
    /// Per texel, the owning triangle's position in the prepared list, or [`NONE`].
    owner: Vec<u32>,
    /// Texels claimed by more than one triangle.
    overlapped: usize,
    /// The first such texel and the two triangles' indices in the shape, for the message.
    first_overlap: Option<(usize, u32, u32)>,
    /// Rasterised triangles that cover no texel centre, by position in the prepared list.
    bare: Vec<usize>,
}

fn claim_texels(triangles: &[UvTriangle], grid: Grid) -> Claims {
    let hits: Vec<Vec<u32>> = triangles
        .par_iter()
        .map(|triangle| covered_texels(triangle, grid))
        .collect();
    let mut claims = Claims {
        owner: vec![NONE; grid.texels()],
        overlapped: 0,
        first_overlap: None,
        bare: Vec::new(),
    };
    let mut counted = vec![false; grid.texels()];
    for (position, texels) in hits.iter().enumerate() {
        if texels.is_empty() {
            claims.bare.push(position);
        }
        for &texel in texels {
            let texel = texel as usize;
            let owner = claims.owner[texel];
            if owner == NONE {
                claims.owner[texel] = position as u32;
            } else if !counted[texel] {
                counted[texel] = true;
                claims.overlapped += 1;
                let pair = (triangles[owner as usize].index, triangles[position].index);
                claims.first_overlap.get_or_insert((texel, pair.0, pair.1));
            }
        }
    }
    claims
}

impl Claims {
    /// The warnings about overlap and tiny triangles; an error when the overlap exceeds
    /// `params.max_overlap_fraction` of the covered texels.
    fn warnings(
        &self,
        shape: &Shape,
        grid: Grid,
        params: &PositionMapParams,
    ) -> Result<Vec<String>> {
        let name = &shape.name;
        let mut warnings = Vec::new();
        let (bare, width, height) = (self.bare.len(), grid.width, grid.height);
        if bare > 0 {
            warnings.push(format!(
                "shape '{name}': {bare} triangles cover no texel centre at {width}×{height}; \
                 their surface is represented only by neighbouring texels"
            ));
        }
        let Some((texel, first, second)) = self.first_overlap else {
            return Ok(warnings);
        };
        let covered = self.owner.iter().filter(|&&o| o != NONE).count();
        let fraction = self.overlapped as f64 / covered.max(1) as f64;
        let (x, y) = (texel % grid.width as usize, texel / grid.width as usize);
        let message = format!(
            "shape '{name}': overlapping lightmap UV charts: {} of {covered} covered texels \
             ({:.4}%) are claimed by more than one triangle (first: texel ({x}, {y}), triangles \
             {first} and {second}); overlap bakes two surfaces into one texel",
            self.overlapped,
            fraction * 100.0
        );
        ensure!(
            fraction <= f64::from(params.max_overlap_fraction),
            "{message}, more than the allowed {}%",
            params.max_overlap_fraction * 100.0
        );
        warnings.push(message);
        Ok(warnings)
    }
}

/// Gives each triangle that covers no texel centre and has no covered texel within `gutter`
/// (a chart too small for the grid, alone in its gutter) the texel under its UV centroid, in
/// triangle order (module docs: coverage); returns how many it gave.
fn claim_isolated(claims: &mut Claims, triangles: &[UvTriangle], grid: Grid, r: u32) -> usize {
    let (w, h, r) = (i64::from(grid.width), i64::from(grid.height), i64::from(r));
    let mut claimed = 0;
    for &position in &claims.bare {
        let [a, b, c] = triangles[position].corners;
        let centroid = (a + b + c) / 3.0;
        let x = ((centroid.x * w as f64) as i64).clamp(0, w - 1);
        let y = ((centroid.y * h as f64) as i64).clamp(0, h - 1);
        let near = ((y - r).max(0)..=(y + r).min(h - 1)).any(|ny| {
            ((x - r).max(0)..=(x + r).min(w - 1))
                .any(|nx| claims.owner[(ny * w + nx) as usize] != NONE)
        });
        if !near {
            claims.owner[(y * w + x) as usize] = position as u32;
            claimed += 1;
        }
    }
    claimed
}

/// Per texel, the covered texel whose triangle it samples: itself when covered, the nearest
/// covered texel within `gutter` (Chebyshev) when not, [`NONE`] otherwise.
fn gutter_sources(owner: &[u32], grid: Grid, gutter: u32) -> Vec<u32> {
    let width = grid.width as usize;
    let mut sources = vec![NONE; grid.texels()];
    sources
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, source) in row.iter_mut().enumerate() {
                let texel = y * width + x;
                *source = if owner[texel] == NONE {
                    nearest_covered(owner, grid, x as i64, y as i64, i64::from(gutter))
                } else {
                    texel as u32
                };
            }
        });
    sources
}

/// The covered texel nearest to `(x, y)` (squared distance between centres, then the lowest
/// index) within Chebyshev distance `radius`, or [`NONE`].
fn nearest_covered(owner: &[u32], grid: Grid, x: i64, y: i64, radius: i64) -> u32 {
    let (width, height) = (i64::from(grid.width), i64::from(grid.height));
    let mut best = (i64::MAX, NONE);
    for ny in (y - radius).max(0)..=(y + radius).min(height - 1) {
        for nx in (x - radius).max(0)..=(x + radius).min(width - 1) {
            let texel = (ny * width + nx) as usize;
            let distance = (nx - x).pow(2) + (ny - y).pow(2);
            // Row-major scan with a strict `<`: ties go to the lowest index.
            if owner[texel] != NONE && distance < best.0 {
                best = (distance, texel as u32);
            }
        }
    }
    best.1
}

/// The surface point of `triangle` closest in UV to `uv` (the point at `uv` itself when it
/// lies inside).
fn sample_at(shape: &Shape, triangle: &UvTriangle, uv: DVec2) -> SurfaceSample {
    let barycentric = closest_barycentric(triangle.corners, uv).as_vec2();
    let vertices = shape.triangles[triangle.index as usize];
    let interpolate_uv = |set: &[Vec2]| {
        if set.is_empty() {
            Vec2::ZERO
        } else {
            interpolate(set, vertices, barycentric)
        }
    };
    let shading = if shape.normals.is_empty() {
        None
    } else {
        interpolate(&shape.normals, vertices, barycentric).try_normalize()
    };
    SurfaceSample {
        position: interpolate(&shape.positions, vertices, barycentric),
        normal: shading.unwrap_or(triangle.geometric_normal),
        geometric_normal: triangle.geometric_normal,
        triangle: triangle.index,
        barycentric,
        uv0: interpolate_uv(&shape.uv0),
        uv1: interpolate_uv(&shape.uv1),
    }
}

/// `(1 − u − v)·a + u·b + v·c` over the triangle's vertices.
fn interpolate<T>(values: &[T], [i0, i1, i2]: [u32; 3], barycentric: Vec2) -> T
where
    T: Copy + std::ops::Mul<f32, Output = T> + std::ops::Add<Output = T>,
{
    let Vec2 { x: u, y: v } = barycentric;
    values[i0 as usize] * (1.0 - u - v) + values[i1 as usize] * u + values[i2 as usize] * v
}

/// Barycentric weights `(u, v)` of corners 1 and 2 of the point of triangle `[a, b, c]`
/// closest to `p` (Ericson, *Real-Time Collision Detection* §5.1.5, in 2D): the Voronoi
/// region of `p` picks a corner, an edge or the interior. The triangle has nonzero area.
fn closest_barycentric([a, b, c]: [DVec2; 3], p: DVec2) -> DVec2 {
    let (ab, ac) = (b - a, c - a);
    let (d1, d2) = (ab.dot(p - a), ac.dot(p - a));
    if d1 <= 0.0 && d2 <= 0.0 {
        return DVec2::ZERO;
    }
    let (d3, d4) = (ab.dot(p - b), ac.dot(p - b));
    if d3 >= 0.0 && d4 <= d3 {
        return DVec2::X;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return DVec2::new(d1 / (d1 - d3), 0.0);
    }
    let (d5, d6) = (ab.dot(p - c), ac.dot(p - c));
    if d6 >= 0.0 && d5 <= d6 {
        return DVec2::Y;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return DVec2::new(0.0, d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return DVec2::new(1.0 - w, w);
    }
    let sum = va + vb + vc;
    DVec2::new(vb / sum, vc / sum)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TRIANGLE: [DVec2; 3] = [
        DVec2::new(0.0, 0.0),
        DVec2::new(2.0, 0.0),
        DVec2::new(0.0, 1.0),
    ];

    #[test]
    fn closest_barycentric_is_the_identity_inside() {
        let b = closest_barycentric(TRIANGLE, DVec2::new(0.5, 0.25));
        assert!((b - DVec2::new(0.25, 0.25)).length() < 1e-12, "{b}");
    }

    #[test]
    fn closest_barycentric_clamps_to_corners_and_edges() {
        let cases = [
            (DVec2::new(-1.0, -1.0), DVec2::ZERO),
            (DVec2::new(3.0, -0.5), DVec2::X),
            (DVec2::new(-0.5, 2.0), DVec2::Y),
            (DVec2::new(1.0, -3.0), DVec2::new(0.5, 0.0)),
            (DVec2::new(-2.0, 0.5), DVec2::new(0.0, 0.5)),
            // Beyond the hypotenuse x/2 + y = 1, along its normal (1, 2) from (1, 0.5).
            (DVec2::new(1.1, 0.7), DVec2::new(0.5, 0.5)),
        ];
        for (p, expected) in cases {
            let b = closest_barycentric(TRIANGLE, p);
            assert!((b - expected).length() < 1e-12, "{p}: {b} vs {expected}");
        }
    }

    #[test]
    fn texel_span_takes_the_centres_inside_the_range() {
        // Centres at 0.5, 1.5, 2.5, … texels.
        assert_eq!(texel_span([0, 3 * TEXEL, TEXEL], 8), Some((0, 2)));
        assert_eq!(
            texel_span([HALF_TEXEL, HALF_TEXEL + TEXEL, TEXEL], 8),
            Some((0, 1))
        );
        assert_eq!(
            texel_span([HALF_TEXEL + 1, TEXEL + HALF_TEXEL - 1, TEXEL], 8),
            None
        );
        assert_eq!(texel_span([-TEXEL, 20 * TEXEL, 0], 8), Some((0, 7)));
    }

    #[test]
    fn a_reversed_edge_never_owns_what_the_edge_owns() {
        let directions = [
            [1, 0],
            [-1, 0],
            [0, 1],
            [0, -1],
            [3, 5],
            [-3, 5],
            [3, -5],
            [-3, -5],
        ];
        for d in directions {
            let (a, b) = ([7, 11], [7 + d[0], 11 + d[1]]);
            assert_ne!(owns_edge(a, b), owns_edge(b, a), "{d:?}");
            assert_eq!(edge_function(a, b, [2, 9]), -edge_function(b, a, [2, 9]));
        }
    }
}
