//! Radiance lookup in a surface light field with the interpolation of DESIGN §3: the 4
//! spatial neighbours of a texture-space point are each evaluated in the view direction —
//! bilinearly between the 4 nearest direction cells of the shape's map, across the map's
//! borders by its own rule ([`DirectionGrid::cell`]: lat-long wraps in azimuth and clamps in
//! polar angle, the hemisphere clamps, the reflected map folds) — from their own data (their
//! own cluster when compressed), then blended bilinearly. The map places the view direction
//! with the looked-up point's normal (`math::direction`'s docs: the fragment's, not the
//! texels'). The GPU renderer implements the same function; a parity test keeps them equal.
//!
//! Texel (x, y) has its centre at UV ((x + ½)/X, (y + ½)/Y); UVs clamp to the texel centres
//! at the borders (the bake's gutter makes those values plausible).

use super::settings::ShapeSettings;
use super::Compressed;
use crate::math::DirectionGrid;
use glam::{Vec2, Vec3};

/// A table of radiance per (point, direction): raw F, or a compressed shape.
pub trait RadianceTable {
    /// Spatial resolution (X, Y).
    fn spatial(&self) -> (u32, u32);
    /// Direction grid (Z, W).
    fn grid(&self) -> DirectionGrid;
    /// Radiance of point `row` (= y·X + x) in direction `column` (= v·Z + u).
    fn value(&self, row: usize, column: usize) -> Vec3;
}

/// A raw matrix F of one shape (m × n × RGB, the `.slfraw` layout).
pub struct RawTable<'a> {
    /// The shape's settings: its X×Y points and Z×W directions.
    pub settings: ShapeSettings,
    pub data: &'a [f32],
}

impl RadianceTable for RawTable<'_> {
    fn spatial(&self) -> (u32, u32) {
        (self.settings.grid.x, self.settings.grid.y)
    }
    fn grid(&self) -> DirectionGrid {
        self.settings.directions()
    }
    fn value(&self, row: usize, column: usize) -> Vec3 {
        let i = (row * self.settings.grid.columns() as usize + column) * 3;
        Vec3::new(self.data[i], self.data[i + 1], self.data[i + 2])
    }
}

/// A compressed shape reconstructed with its first `terms` terms.
pub struct CompressedTable<'a> {
    /// The shape's settings: its X×Y points and Z×W directions.
    pub settings: ShapeSettings,
    pub data: &'a Compressed,
    pub terms: usize,
}

impl RadianceTable for CompressedTable<'_> {
    fn spatial(&self) -> (u32, u32) {
        (self.settings.grid.x, self.settings.grid.y)
    }
    fn grid(&self) -> DirectionGrid {
        self.settings.directions()
    }
    fn value(&self, row: usize, column: usize) -> Vec3 {
        Vec3::from_array(self.data.reconstruct(row, column, self.terms))
    }
}

/// Bilinear neighbours of continuous coordinate `c` (texel centres at i + ½) on `size` texels,
/// clamped at the borders: the two indices and the weight of the second.
fn neighbours(c: f32, size: u32) -> (u32, u32, f32) {
    let (i, t) = lower(c);
    let clamp = |v: i64| v.clamp(0, i64::from(size) - 1) as u32;
    (clamp(i), clamp(i + 1), t)
}

/// The lower of the two cells around continuous coordinate `c` (centres at i + ½), unclamped,
/// and the weight of the upper one.
fn lower(c: f32) -> (i64, f32) {
    let s = c - 0.5;
    let base = s.floor();
    (base as i64, s - base)
}

/// Radiance of point `row` towards `dir` from a point of normal `normal`, filtered between
/// the 4 nearest cells.
fn directional<T: RadianceTable + ?Sized>(table: &T, row: usize, dir: Vec3, normal: Vec3) -> Vec3 {
    let grid = table.grid();
    if grid.len() == 1 {
        return table.value(row, 0);
    }
    let (cu, cv) = grid.cell_coords(dir, normal);
    let ((i, tu), (j, tv)) = (lower(cu), lower(cv));
    let at = |di: i64, dj: i64| {
        let (u, v) = grid.cell(i + di, j + dj);
        table.value(row, grid.column(u, v))
    };
    let top = at(0, 0).lerp(at(1, 0), tu);
    let bottom = at(0, 1).lerp(at(1, 1), tu);
    top.lerp(bottom, tv)
}

/// The interpolated radiance at lightmap coordinate `uv` in world direction `dir` (unit,
/// outgoing), at a point of unit shading normal `normal` (the maps other than lat-long place
/// `dir` by it).
pub fn interpolate<T: RadianceTable + ?Sized>(
    table: &T,
    uv: Vec2,
    dir: Vec3,
    normal: Vec3,
) -> Vec3 {
    let (x, y) = table.spatial();
    let uv = uv.clamp(Vec2::ZERO, Vec2::ONE);
    let (x0, x1, tx) = neighbours(uv.x * x as f32, x);
    let (y0, y1, ty) = neighbours(uv.y * y as f32, y);
    let at = |px: u32, py: u32| directional(table, (py * x + px) as usize, dir, normal);
    let top = at(x0, y0).lerp(at(x1, y0), tx);
    let bottom = at(x0, y1).lerp(at(x1, y1), tx);
    top.lerp(bottom, ty)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::DirectionMap;

    /// A table whose value is linear in the texel and cell indices.
    struct Linear {
        grid: DirectionGrid,
    }

    impl RadianceTable for Linear {
        fn spatial(&self) -> (u32, u32) {
            (4, 3)
        }
        fn grid(&self) -> DirectionGrid {
            self.grid
        }
        fn value(&self, row: usize, column: usize) -> Vec3 {
            let (x, y) = ((row % 4) as f32, (row / 4) as f32);
            let (u, v) = (
                (column as u32 % self.grid.z) as f32,
                (column as u32 / self.grid.z) as f32,
            );
            Vec3::new(x + 10.0 * y, u, v)
        }
    }

    fn grid(z: u32, w: u32, map: DirectionMap) -> DirectionGrid {
        DirectionGrid { z, w, s: 1, map }
    }

    #[test]
    fn texel_and_cell_centres_return_their_values_and_midpoints_interpolate() {
        let n = Vec3::new(0.2, 0.9, 0.1).normalize();
        for map in DirectionMap::ALL {
            let table = Linear {
                grid: grid(8, 4, map),
            };
            let dir = table.grid.direction(3, 2, n);
            let centre = interpolate(&table, Vec2::new(1.5 / 4.0, 2.5 / 3.0), dir, n);
            assert!(
                (centre - Vec3::new(21.0, 3.0, 2.0)).length() < 1e-3,
                "{map}: {centre}"
            );
            let mid = interpolate(&table, Vec2::new(2.0 / 4.0, 1.0 / 3.0), dir, n);
            assert!((mid.x - (1.5 + 5.0)).abs() < 1e-3, "{mid}");
            // Beyond the outermost centres the value clamps.
            let edge = interpolate(&table, Vec2::new(0.0, 0.0), dir, n);
            assert!((edge.x - 0.0).abs() < 1e-5);
        }
    }

    #[test]
    fn azimuth_wraps_between_the_last_and_the_first_cell() {
        let table = Linear {
            grid: grid(8, 4, DirectionMap::LatLong),
        };
        // ξ1 = 0 (cell coordinate 0): halfway between cell 7 and cell 0.
        let dir = crate::math::latlong_direction(1e-6, 0.5 * (2.5 / 4.0) * 2.0);
        let v = interpolate(&table, Vec2::splat(0.5), dir, Vec3::Y);
        assert!((v.y - 3.5).abs() < 1e-2, "{v}");
    }

    /// A table holding a smooth function of the direction, tabulated at the cell centres of
    /// its map for one normal.
    struct Smooth {
        grid: DirectionGrid,
        normal: Vec3,
    }

    fn smooth(d: Vec3) -> Vec3 {
        Vec3::new(
            1.0 + d.x + 0.5 * d.y * d.z,
            1.0 + d.y,
            2.0 + d.z - d.x * d.y,
        )
    }

    impl RadianceTable for Smooth {
        fn spatial(&self) -> (u32, u32) {
            (1, 1)
        }
        fn grid(&self) -> DirectionGrid {
            self.grid
        }
        fn value(&self, _row: usize, column: usize) -> Vec3 {
            let (u, v) = (column as u32 % self.grid.z, column as u32 / self.grid.z);
            smooth(self.grid.direction(u, v, self.normal))
        }
    }

    #[test]
    fn every_map_interpolates_seamlessly_across_its_borders() {
        // Directions swept along great circles cross every border of every map (the lat-long
        // seam, the octahedron's folded edges; the hemisphere's horizon is left out, and the
        // lat-long poles, where every azimuth meets and the seed's map clamps); the
        // interpolated value never jumps more than the function changes over a few cells.
        let n = Vec3::new(0.3, 0.9, -0.2).normalize();
        for map in DirectionMap::ALL {
            let table = Smooth {
                grid: grid(16, 16, map),
                normal: n,
            };
            for circle in 0..12 {
                let a = circle as f32 * 0.53;
                let axis = Vec3::new(a.cos(), 0.3 * a.sin(), a.sin()).normalize();
                let (e1, e2) = crate::math::tangent_frame(axis);
                let mut previous: Option<Vec3> = None;
                for step in 0..2000 {
                    let t = step as f32 / 2000.0 * std::f32::consts::TAU;
                    let d = (e1 * t.cos() + e2 * t.sin()).normalize();
                    let pole = map == DirectionMap::LatLong && d.y.abs() > 0.98;
                    if pole || map == DirectionMap::Hemisphere && d.dot(n) < 0.05 {
                        previous = None;
                        continue;
                    }
                    let value = interpolate(&table, Vec2::splat(0.5), d, n);
                    // Bilinear between cells of a 16×16 map: within a few % of the function.
                    let error = (value - smooth(d)).length();
                    assert!(error < 0.15, "{map}: at {d} {value} against {}", smooth(d));
                    if let Some(p) = previous {
                        assert!(
                            (value - p).length() < 0.03,
                            "{map}: a jump from {p} to {value} at {d}"
                        );
                    }
                    previous = Some(value);
                }
            }
        }
    }

    #[test]
    fn a_one_by_one_grid_is_view_independent() {
        let table = Linear {
            grid: grid(1, 1, DirectionMap::LatLong),
        };
        let a = interpolate(&table, Vec2::splat(0.4), Vec3::Y, Vec3::Y);
        let b = interpolate(&table, Vec2::splat(0.4), Vec3::X, Vec3::Y);
        assert_eq!(a, b);
    }
}
