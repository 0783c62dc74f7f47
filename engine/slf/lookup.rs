//! Radiance lookup in a surface light field with the interpolation of DESIGN §3: the 4
//! spatial neighbours of a texture-space point are each evaluated in the view direction —
//! bilinearly between the 4 nearest direction cells (azimuth wraps, polar angle clamps) — from
//! their own data (their own cluster when compressed), then blended bilinearly. The GPU
//! renderer implements the same function; a parity test keeps them equal.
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

/// Bilinear neighbours of continuous coordinate `c` (texel centres at i + ½) on `size`
/// cells: the two indices and the weight of the second.
fn neighbours(c: f32, size: u32, wrap: bool) -> (u32, u32, f32) {
    let s = c - 0.5;
    let base = s.floor();
    let t = s - base;
    let i = base as i64;
    let n = i64::from(size);
    if wrap {
        (i.rem_euclid(n) as u32, (i + 1).rem_euclid(n) as u32, t)
    } else {
        let clamp = |v: i64| v.clamp(0, n - 1) as u32;
        (clamp(i), clamp(i + 1), t)
    }
}

/// Radiance of point `row` in direction `dir`, filtered between the 4 nearest cells.
fn directional<T: RadianceTable + ?Sized>(table: &T, row: usize, dir: Vec3) -> Vec3 {
    let grid = table.grid();
    if grid.len() == 1 {
        return table.value(row, 0);
    }
    let (cu, cv) = grid.cell_coords(dir);
    let (u0, u1, tu) = neighbours(cu, grid.z, true);
    let (v0, v1, tv) = neighbours(cv, grid.w, false);
    let at = |u, v| table.value(row, grid.column(u, v));
    let top = at(u0, v0).lerp(at(u1, v0), tu);
    let bottom = at(u0, v1).lerp(at(u1, v1), tu);
    top.lerp(bottom, tv)
}

/// The interpolated radiance at lightmap coordinate `uv` in world direction `dir` (unit).
pub fn interpolate<T: RadianceTable + ?Sized>(table: &T, uv: Vec2, dir: Vec3) -> Vec3 {
    let (x, y) = table.spatial();
    let uv = uv.clamp(Vec2::ZERO, Vec2::ONE);
    let (x0, x1, tx) = neighbours(uv.x * x as f32, x, false);
    let (y0, y1, ty) = neighbours(uv.y * y as f32, y, false);
    let at = |px: u32, py: u32| directional(table, (py * x + px) as usize, dir);
    let top = at(x0, y0).lerp(at(x1, y0), tx);
    let bottom = at(x0, y1).lerp(at(x1, y1), tx);
    top.lerp(bottom, ty)
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn texel_and_cell_centres_return_their_values_and_midpoints_interpolate() {
        let table = Linear {
            grid: DirectionGrid { z: 8, w: 4, s: 1 },
        };
        let dir = table.grid.direction(3, 2);
        let centre = interpolate(&table, Vec2::new(1.5 / 4.0, 2.5 / 3.0), dir);
        assert!(
            (centre - Vec3::new(21.0, 3.0, 2.0)).length() < 1e-3,
            "{centre}"
        );
        let mid = interpolate(&table, Vec2::new(2.0 / 4.0, 1.0 / 3.0), dir);
        assert!((mid.x - (1.5 + 5.0)).abs() < 1e-3, "{mid}");
        // Beyond the outermost centres the value clamps.
        let edge = interpolate(&table, Vec2::new(0.0, 0.0), dir);
        assert!((edge.x - 0.0).abs() < 1e-5);
    }

    #[test]
    fn azimuth_wraps_between_the_last_and_the_first_cell() {
        let table = Linear {
            grid: DirectionGrid { z: 8, w: 4, s: 1 },
        };
        // ξ1 = 0 (cell coordinate 0): halfway between cell 7 and cell 0.
        let dir = crate::math::latlong_direction(1e-6, 0.5 * (2.5 / 4.0) * 2.0);
        let v = interpolate(&table, Vec2::splat(0.5), dir);
        assert!((v.y - 3.5).abs() < 1e-2, "{v}");
    }

    #[test]
    fn a_one_by_one_grid_is_view_independent() {
        let table = Linear {
            grid: DirectionGrid { z: 1, w: 1, s: 1 },
        };
        let a = interpolate(&table, Vec2::splat(0.4), Vec3::Y);
        let b = interpolate(&table, Vec2::splat(0.4), Vec3::X);
        assert_eq!(a, b);
    }
}
