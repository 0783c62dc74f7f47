//! What guides the filter at each texel of one shape: its UV chart, world position, shading
//! normal, albedo, kind, and the geometric weight of every tap of every à-trous level, all
//! independent of the direction cell (module docs: "Guides").
#![forbid(unsafe_code)]

use std::borrow::Cow;
use std::collections::HashMap;

use anyhow::{ensure, Result};
use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::DenoiseParams;
use crate::bake::horizon::covered_sub_directions;
use crate::bake::position_map::{PositionMap, SurfaceSample, TexelKind};
use crate::math::DirectionGrid;
use crate::scene::{Scene, Shape};

/// Marks "no chart" (empty texels) and "no texel".
pub(super) const NONE: u32 = u32::MAX;
/// Taps per axis of the à-trous kernel, and its B3-spline weights (1, 4, 6, 4, 1)/16.
pub(super) const KERNEL: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];
/// Taps of one level: 5×5.
pub(super) const TAPS: usize = 25;
/// The smallest albedo a channel is divided by when the filter demodulates (a black channel
/// would otherwise divide by zero; it multiplies back by the same value, so nothing is lost).
pub(super) const ALBEDO_FLOOR: f32 = 1e-2;
/// How far (Chebyshev, texels) a gutter texel looks for a covered texel of its own chart.
const REFILL_RADIUS: i64 = 16;

/// One shape's guides (module docs).
pub struct ShapeGuide {
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) kinds: Vec<TexelKind>,
    /// Per texel, its UV chart (a connected component of triangles in UV), [`NONE`] if empty.
    pub(super) charts: Vec<u32>,
    pub(super) albedo: Vec<Vec3>,
    /// Per texel, its surface point (for the below-surface coverage of each cell).
    samples: Vec<Option<SurfaceSample>>,
    /// Per gutter texel, the covered texel of its own chart it is refilled from, else [`NONE`].
    pub(super) refill: Vec<u32>,
    /// World positions and shading normals, for the weights.
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    /// The median world distance between adjacent texels of a chart.
    spacing: f32,
    /// For a shape of several cells, per level [`ShapeGuide::level_weights`], computed once for
    /// all its cells; empty for one cell, whose filter computes each level's as it goes.
    weights: Vec<Vec<[f32; TAPS]>>,
    /// The cells of the shape's matrix, and whether its surface transmits.
    grid: DirectionGrid,
    transmissive: bool,
}

impl ShapeGuide {
    /// The guides of `shape` (of `scene`) baked over `map` with directions `grid`.
    pub fn new(
        scene: &Scene,
        shape: &Shape,
        map: &PositionMap,
        grid: DirectionGrid,
        params: &DenoiseParams,
    ) -> Result<ShapeGuide> {
        params.check()?;
        ensure!(
            map.kinds.len() == map.width as usize * map.height as usize
                && map.samples.len() == map.kinds.len(),
            "shape '{}': position map of {}×{} has {} kinds and {} samples",
            shape.name,
            map.width,
            map.height,
            map.kinds.len(),
            map.samples.len()
        );
        let charts = texel_charts(shape, map);
        let albedo = texel_albedo(scene, shape, map);
        let zero = Vec3::ZERO;
        let field = |f: fn(&crate::bake::position_map::SurfaceSample) -> Vec3| -> Vec<Vec3> {
            map.samples
                .iter()
                .map(|s| s.as_ref().map_or(zero, f))
                .collect()
        };
        let mut guide = ShapeGuide {
            width: map.width as usize,
            height: map.height as usize,
            kinds: map.kinds.clone(),
            charts,
            albedo,
            samples: map.samples.clone(),
            refill: Vec::new(),
            positions: field(|s| s.position),
            normals: field(|s| s.normal),
            spacing: 1.0,
            weights: Vec::new(),
            grid,
            transmissive: scene
                .materials
                .get(shape.material)
                .is_some_and(|m| m.transmission > 0.0),
        };
        guide.refill = guide.refill_sources();
        guide.spacing = guide.texel_spacing();
        if grid.len() > 1 {
            guide.weights = (0..params.levels)
                .map(|level| guide.level_weights(level, params))
                .collect();
        }
        Ok(guide)
    }

    /// Texels of the map.
    pub fn texels(&self) -> usize {
        self.kinds.len()
    }

    /// Direction cells of the shape's matrix.
    pub fn columns(&self) -> usize {
        self.grid.len()
    }

    /// Per texel, the fraction of cell `column`'s sub-directions above its surface: the bake
    /// counts the others zero (an opaque shape), so the radiance is that fraction times the mean
    /// over the ones above. 1 for a transmissive shape and for a 1×1 grid (the normal's cell).
    pub(super) fn coverage(&self, column: usize) -> Vec<f32> {
        let grid = self.grid;
        if self.transmissive || grid.len() == 1 {
            return vec![1.0; self.texels()];
        }
        let full = (grid.s * grid.s) as f32;
        self.samples
            .iter()
            .map(|sample| match sample {
                Some(sample) => covered_sub_directions(grid, sample, column) as f32 / full,
                None => 0.0,
            })
            .collect()
    }

    /// The texel `step·(dx, dy)` from `texel` for tap `tap`, if inside the map.
    pub(super) fn tap_texel(&self, texel: usize, tap: usize, step: usize) -> Option<usize> {
        let (x, y) = ((texel % self.width) as i64, (texel / self.width) as i64);
        let (dx, dy) = ((tap % 5) as i64 - 2, (tap / 5) as i64 - 2);
        let (qx, qy) = (x + dx * step as i64, y + dy * step as i64);
        let inside = (0..self.width as i64).contains(&qx) && (0..self.height as i64).contains(&qy);
        inside.then(|| qy as usize * self.width + qx as usize)
    }

    /// Whether `a` and `b` are covered texels of one chart: the only pairs the filter mixes.
    pub(super) fn same_chart(&self, a: usize, b: usize) -> bool {
        self.kinds[a] == TexelKind::Covered
            && self.kinds[b] == TexelKind::Covered
            && self.charts[a] == self.charts[b]
            && self.charts[a] != NONE
    }

    /// The median world distance between horizontally or vertically adjacent covered texels of
    /// one chart: the scale of the position weight (1 when no two are adjacent).
    fn texel_spacing(&self) -> f32 {
        let positions = &self.positions;
        let mut distances: Vec<f32> = (0..self.texels())
            .flat_map(|t| [(t, t + 1), (t, t + self.width)])
            .filter(|&(a, b)| b < self.texels() && (b != a + 1 || b % self.width != 0))
            .filter(|&(a, b)| self.same_chart(a, b))
            .map(|(a, b)| positions[a].distance(positions[b]))
            .filter(|d| d.is_finite())
            .collect();
        if distances.is_empty() {
            return 1.0;
        }
        let middle = distances.len() / 2;
        let (_, median, _) = distances.select_nth_unstable_by(middle, f32::total_cmp);
        if *median > 0.0 {
            *median
        } else {
            1.0
        }
    }

    /// Level `level`'s weights (step 2^level texels): per texel, per tap, kernel × position ×
    /// normal × albedo weight, 0 where the tap leaves the map, is not a covered texel or lies
    /// in another chart. Precomputed ones when the guide holds them.
    pub(super) fn weights_of_level(
        &self,
        level: u32,
        params: &DenoiseParams,
    ) -> Cow<'_, [[f32; TAPS]]> {
        match self.weights.get(level as usize) {
            Some(weights) => Cow::Borrowed(weights),
            None => Cow::Owned(self.level_weights(level, params)),
        }
    }

    /// [`ShapeGuide::weights_of_level`], computed (in parallel over texels).
    fn level_weights(&self, level: u32, params: &DenoiseParams) -> Vec<[f32; TAPS]> {
        let (positions, normals) = (&self.positions, &self.normals);
        let step = 1usize << level;
        let position_scale = params.sigma_position * step as f32 * self.spacing;
        let position_norm = 1.0 / (2.0 * position_scale * position_scale);
        let albedo_norm = 1.0 / (2.0 * params.sigma_albedo * params.sigma_albedo);
        (0..self.texels())
            .into_par_iter()
            .map(|p| {
                let mut taps = [0f32; TAPS];
                for (tap, weight) in taps.iter_mut().enumerate() {
                    let Some(q) = self
                        .tap_texel(p, tap, step)
                        .filter(|&q| self.same_chart(p, q))
                    else {
                        continue;
                    };
                    let kernel = KERNEL[tap % 5] * KERNEL[tap / 5];
                    let d2 = positions[p].distance_squared(positions[q]);
                    let cos = normals[p].dot(normals[q]).max(0.0);
                    let a2 = self.albedo[p].distance_squared(self.albedo[q]);
                    *weight = kernel
                        * (-d2 * position_norm).exp()
                        * cos.powf(params.normal_power)
                        * (-a2 * albedo_norm).exp();
                }
                taps
            })
            .collect()
    }

    /// Per texel: for a gutter texel, the nearest covered texel (squared distance between
    /// centres, then the lowest index) of its own chart within [`REFILL_RADIUS`]; else [`NONE`].
    fn refill_sources(&self) -> Vec<u32> {
        let (w, h) = (self.width as i64, self.height as i64);
        (0..self.texels())
            .map(|t| {
                if self.kinds[t] != TexelKind::Gutter {
                    return NONE;
                }
                let (x, y, r) = ((t as i64) % w, (t as i64) / w, REFILL_RADIUS);
                let mut best = (i64::MAX, NONE);
                for ny in (y - r).max(0)..=(y + r).min(h - 1) {
                    for nx in (x - r).max(0)..=(x + r).min(w - 1) {
                        let q = (ny * w + nx) as usize;
                        let d = (nx - x).pow(2) + (ny - y).pow(2);
                        let own =
                            self.kinds[q] == TexelKind::Covered && self.charts[q] == self.charts[t];
                        if own && d < best.0 {
                            best = (d, q as u32);
                        }
                    }
                }
                best.1
            })
            .collect()
    }
}

/// Per texel of `map`, the chart of its sample's triangle ([`triangle_charts`]), [`NONE`] for
/// an empty texel.
fn texel_charts(shape: &Shape, map: &PositionMap) -> Vec<u32> {
    let triangle_charts = triangle_charts(shape);
    map.samples
        .iter()
        .map(|sample| {
            sample
                .and_then(|s| triangle_charts.get(s.triangle as usize).copied())
                .unwrap_or(NONE)
        })
        .collect()
}

/// Per triangle of `shape`, its UV chart: the smallest triangle index of its connected
/// component, where two triangles connect when they share an edge both in lightmap UV and in
/// the world (both end points bit-identical in each). A UV seam (split vertices) separates
/// charts even where the surface is continuous in the world, and two pieces of surface that
/// merely touch in UV stay apart: neither is continuous in what the texels see.
pub(super) fn triangle_charts(shape: &Shape) -> Vec<u32> {
    let uvs = shape.lightmap_uvs();
    let key = |v: u32| -> [u32; 5] {
        let uv = uvs.get(v as usize).copied().unwrap_or(Vec2::NAN);
        let p = shape
            .positions
            .get(v as usize)
            .copied()
            .unwrap_or(Vec3::NAN);
        [uv.x, uv.y, p.x, p.y, p.z].map(f32::to_bits)
    };
    let mut parent: Vec<u32> = (0..shape.triangles.len() as u32).collect();
    let mut edges: HashMap<([u32; 5], [u32; 5]), u32> = HashMap::new();
    for (t, corners) in shape.triangles.iter().enumerate() {
        for i in 0..3 {
            let (a, b) = (key(corners[i]), key(corners[(i + 1) % 3]));
            let edge = (a.min(b), a.max(b));
            match edges.get(&edge) {
                Some(&other) => union(&mut parent, other, t as u32),
                None => {
                    edges.insert(edge, t as u32);
                }
            }
        }
    }
    (0..parent.len() as u32)
        .map(|t| find(&mut parent, t))
        .collect()
}

/// The root of `t`'s set, halving the path on the way.
fn find(parent: &mut [u32], mut t: u32) -> u32 {
    while parent[t as usize] != t {
        let grand = parent[parent[t as usize] as usize];
        parent[t as usize] = grand;
        t = grand;
    }
    t
}

/// Joins the sets of `a` and `b` under the smaller root, so a chart's label is its smallest
/// triangle index whatever the order of the joins.
fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    let (low, high) = (ra.min(rb), ra.max(rb));
    parent[high as usize] = low;
}

/// Per texel, the surface albedo the filter demodulates by: the material's base colour times
/// its base-colour texture at the texel's UV (as the path tracer shades it), at least
/// [`ALBEDO_FLOOR`] per channel; 1 for empty texels.
fn texel_albedo(scene: &Scene, shape: &Shape, map: &PositionMap) -> Vec<Vec3> {
    let material = scene.materials.get(shape.material);
    map.samples
        .iter()
        .map(|sample| {
            let (Some(s), Some(m)) = (sample, material) else {
                return Vec3::ONE;
            };
            let texture = m.base_color_texture.as_ref().and_then(|r| {
                let texel = scene.textures.get(r.texture)?;
                Some(texel.sample(r.uv(s.uv0, s.uv1)).truncate())
            });
            (m.base_color.truncate() * texture.unwrap_or(Vec3::ONE)).max(Vec3::splat(ALBEDO_FLOOR))
        })
        .collect()
}
