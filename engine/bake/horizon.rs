//! The cells of a shape's direction grid that lie below each texel's surface, and what
//! compression stores there on the reflected map.
//!
//! The bake traces only the sub-directions the surface sends light into (above its geometric
//! surface, or either side of a transmissive shape) and counts the others zero, so a cell's
//! value is its *coverage* (the fraction of its s×s sub-directions above) times the mean
//! radiance over those. On the lat-long map (the seed's) that is kept as it is. On the
//! reflected map ([`DirectionMap::Reflected`]) every texel fills a different half of the
//! sphere of mirror directions, and a viewer, who is always above the surface, never looks up
//! the other half; [`fill_below`] therefore stores there what the other texels say about the
//! same mirror direction, and divides a partly covered cell by its coverage (the mean over
//! the directions a viewer can take). A distant light's highlight has one value per mirror
//! direction, so after the fill the rows agree wherever the light field does, and a low-rank
//! basis is not spent on each texel's horizon.
#![forbid(unsafe_code)]

use super::position_map::{PositionMap, SurfaceSample};
use crate::math::{DirectionGrid, DirectionMap};
use crate::scene::{Scene, Shape};
use glam::Vec3;
use rayon::prelude::*;

/// Whether the shape's surface sends light into directions below it (a transmissive
/// material): then no cell is below it. The planner's rule too.
pub fn transmits(scene: &Scene, shape: &Shape) -> bool {
    scene
        .materials
        .get(shape.material)
        .is_some_and(|m| m.transmission > 0.0)
}

/// Whether a bake of `grid` on a shape that transmits or not needs [`fill_below`] before it
/// is compressed: an opaque shape on the reflected map with more than one cell.
pub fn needs_fill(grid: DirectionGrid, transmissive: bool) -> bool {
    grid.map == DirectionMap::Reflected && grid.len() > 1 && !transmissive
}

/// Of cell `column`'s s×s sub-directions at the texel of `sample`, how many lie above its
/// geometric surface: the ones the bake traces (`bake::run`'s `ShapeJob::cell_directions`).
pub fn covered_sub_directions(grid: DirectionGrid, sample: &SurfaceSample, column: usize) -> u32 {
    let normal = sample.frame_normal();
    let (u, v) = (column as u32 % grid.z, column as u32 / grid.z);
    (0..grid.s * grid.s)
        .filter(|i| {
            let dir = grid.sub_direction(u, v, i % grid.s, i / grid.s, grid.s, normal);
            dir.dot(sample.geometric_normal) > 0.0
        })
        .count() as u32
}

/// On matrix `data` (rows × Z·W × RGB, the `.slfraw` layout) of an opaque shape baked over
/// `map` with directions `grid`: each partly covered cell divided by its coverage, each cell
/// wholly below its texel's surface set to the mean of that column over the texels where it
/// is above (columns above no texel: the mean of their neighbours', spread outwards by the
/// map's border rule). Empty texels keep their zeros. Deterministic: the sums run in row order.
pub fn fill_below(data: &mut [f32], map: &PositionMap, grid: DirectionGrid) {
    let columns = grid.len();
    let full = grid.s * grid.s;
    // Per row, per column: covered sub-directions (u32::MAX for an empty texel).
    let coverage: Vec<Vec<u32>> = map
        .samples
        .par_iter()
        .map(|sample| match sample {
            Some(sample) => (0..columns)
                .map(|c| covered_sub_directions(grid, sample, c))
                .collect(),
            None => Vec::new(),
        })
        .collect();
    let mut sums = vec![[0f64; 3]; columns];
    let mut counts = vec![0u64; columns];
    for (row, cover) in coverage.iter().enumerate() {
        for (c, &n) in cover.iter().enumerate() {
            if n == 0 {
                continue;
            }
            let cell = &mut data[(row * columns + c) * 3..][..3];
            if n < full {
                let scale = full as f32 / n as f32;
                cell.iter_mut().for_each(|v| *v *= scale);
            }
            for (sum, &v) in sums[c].iter_mut().zip(cell.iter()) {
                *sum += f64::from(v);
            }
            counts[c] += 1;
        }
    }
    let means = spread_means(grid, &sums, &counts);
    for (row, cover) in coverage.iter().enumerate() {
        for (c, _) in cover.iter().enumerate().filter(|(_, &n)| n == 0) {
            data[(row * columns + c) * 3..][..3].copy_from_slice(&means[c].to_array());
        }
    }
}

/// Per column the mean of its `sums` over `counts`; a column of no count takes the mean of
/// its neighbours that have one, ring by ring outwards (zero if no column has a count).
fn spread_means(grid: DirectionGrid, sums: &[[f64; 3]], counts: &[u64]) -> Vec<Vec3> {
    let mut means: Vec<Option<Vec3>> = sums
        .iter()
        .zip(counts)
        .map(|(s, &n)| (n > 0).then(|| Vec3::from_array(s.map(|v| (v / n as f64) as f32))))
        .collect();
    loop {
        let next: Vec<Option<Vec3>> = (0..grid.len())
            .map(|c| {
                means[c].or_else(|| {
                    let (u, v) = (i64::from(c as u32 % grid.z), i64::from(c as u32 / grid.z));
                    let found: Vec<Vec3> = [(-1, 0), (1, 0), (0, -1), (0, 1)]
                        .into_iter()
                        .filter_map(|(du, dv)| {
                            let (nu, nv) = grid.cell(u + du, v + dv);
                            means[grid.column(nu, nv)]
                        })
                        .collect();
                    (!found.is_empty()).then(|| found.iter().sum::<Vec3>() / found.len() as f32)
                })
            })
            .collect();
        let progressed = next.iter().filter(|m| m.is_some()).count()
            > means.iter().filter(|m| m.is_some()).count();
        means = next;
        if !progressed {
            break;
        }
    }
    means.into_iter().map(|m| m.unwrap_or(Vec3::ZERO)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bake::position_map::TexelKind;
    use glam::Vec2;

    /// A 1-row position map of texels with the given normals (geometric = shading), the last
    /// one empty.
    fn map_of(normals: &[Vec3]) -> PositionMap {
        let mut samples: Vec<Option<SurfaceSample>> = normals
            .iter()
            .map(|&n| {
                Some(SurfaceSample {
                    position: Vec3::ZERO,
                    normal: n,
                    geometric_normal: n,
                    triangle: 0,
                    barycentric: Vec2::ZERO,
                    uv0: Vec2::ZERO,
                    uv1: Vec2::ZERO,
                })
            })
            .collect();
        samples.push(None);
        let mut kinds = vec![TexelKind::Covered; normals.len()];
        kinds.push(TexelKind::Empty);
        PositionMap {
            width: samples.len() as u32,
            height: 1,
            kinds,
            samples,
            warnings: Vec::new(),
        }
    }

    fn normals() -> Vec<Vec3> {
        (0..9)
            .map(|i| {
                let t = i as f32 * 0.61;
                Vec3::new(0.8 * t.sin(), 0.7 + 0.3 * t.cos(), 0.6 * (2.0 * t).cos()).normalize()
            })
            .collect()
    }

    /// The bake of a light field that is one function of the mirror direction, as the bake
    /// stores it: coverage × value, zero for an empty texel.
    fn baked(map: &PositionMap, grid: DirectionGrid, radiance: impl Fn(Vec3) -> Vec3) -> Vec<f32> {
        let mut data = Vec::new();
        for sample in &map.samples {
            for c in 0..grid.len() {
                let Some(sample) = sample else {
                    data.extend([0.0; 3]);
                    continue;
                };
                let (u, v) = (c as u32 % grid.z, c as u32 / grid.z);
                let r = crate::math::DirectionMap::Reflected.direction(
                    glam::Vec2::new(
                        (u as f32 + 0.5) / grid.z as f32,
                        (v as f32 + 0.5) / grid.w as f32,
                    ),
                    Vec3::Y,
                );
                // The reflected map's cell centre for normal +Y is reflect(r, +Y); its mirror
                // direction is r itself at every normal.
                let r = crate::math::reflect(r, Vec3::Y);
                let cover =
                    covered_sub_directions(grid, sample, c) as f32 / (grid.s * grid.s) as f32;
                data.extend((radiance(r) * cover).to_array());
            }
        }
        data
    }

    #[test]
    fn a_light_field_of_the_mirror_direction_alone_becomes_one_row_repeated() {
        let grid = DirectionGrid {
            z: 8,
            w: 8,
            s: 1,
            map: DirectionMap::Reflected,
        };
        let map = map_of(&normals());
        let f = |r: Vec3| Vec3::new(1.0 + r.y, 2.0 + r.x * r.z, 0.5 + r.z.abs());
        let mut data = baked(&map, grid, f);
        let before = data.clone();
        fill_below(&mut data, &map, grid);
        let row = |r: usize| &data[r * grid.len() * 3..(r + 1) * grid.len() * 3];
        // Every covered texel's row is the first's: rank 1.
        for r in 1..normals().len() {
            for (a, b) in row(0).iter().zip(row(r)) {
                assert!((a - b).abs() < 1e-5, "row {r}: {a} against {b}");
            }
        }
        // Cells above a texel are kept; the empty texel keeps its zeros.
        let covered = normals().len();
        for (i, (a, b)) in before.iter().zip(&data).enumerate() {
            if *a != 0.0 {
                assert_eq!(a, b, "entry {i}");
            }
        }
        assert!(row(covered).iter().all(|&v| v == 0.0));
    }

    #[test]
    fn columns_below_every_texel_take_their_neighbours_values_and_partial_cells_are_rescaled() {
        // Every texel faces +Y: the lower half of the sphere of mirror directions is below all
        // of them; with s = 2 the cells on the horizon are half covered.
        let grid = DirectionGrid {
            z: 6,
            w: 6,
            s: 2,
            map: DirectionMap::Reflected,
        };
        let map = map_of(&[Vec3::Y, Vec3::Y]);
        let mut data = baked(&map, grid, |_| Vec3::ONE);
        assert!(data.contains(&0.0) && data.iter().any(|&v| v > 0.0 && v < 1.0));
        fill_below(&mut data, &map, grid);
        let covered_rows = &data[..2 * grid.len() * 3];
        assert!(
            covered_rows.iter().all(|&v| (v - 1.0).abs() < 1e-5),
            "{covered_rows:?}"
        );
    }

    #[test]
    fn needs_fill_only_for_opaque_shapes_on_the_reflected_map() {
        let at = |map, z| DirectionGrid { z, w: z, s: 1, map };
        assert!(needs_fill(at(DirectionMap::Reflected, 8), false));
        assert!(!needs_fill(at(DirectionMap::Reflected, 8), true));
        assert!(!needs_fill(at(DirectionMap::Reflected, 1), false));
        assert!(!needs_fill(at(DirectionMap::LatLong, 8), false));
        assert!(!needs_fill(at(DirectionMap::Hemisphere, 8), false));
    }
}
