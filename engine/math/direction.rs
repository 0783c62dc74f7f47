//! The seed's world-space latitude–longitude direction map (Eq. 2.1/2.2, DESIGN §1) and the
//! Z×W grid of directions with s×s super-sampling.
//!
//! `θ = π(ξ1 − 1)` (azimuth), `φ = π ξ2` (polar angle from +Y),
//! `D = (sin φ sin θ, cos φ, −sin φ cos θ)` with ξ1 ∈ [0, 2], ξ2 ∈ [0, 1]; inverse
//! `ξ1 = 1 + atan2(Dx, −Dz)/π`, `ξ2 = arccos(Dy)/π`. Eq. 2.1 prints `πv` for `π ξ2`.
//!
//! Grid: Z cells along ξ1 (index `u`), W along ξ2 (index `v`); cell (u, v) has its main
//! direction at the cell centre `ξ = (2(u + ½)/Z, (v + ½)/W)`. The column of direction (u, v)
//! in the radiance matrix F is `v·Z + u` (azimuth fastest).

use glam::Vec3;
use std::f32::consts::PI;

/// The unit direction of lat-long coordinates (ξ1 ∈ [0, 2], ξ2 ∈ [0, 1]).
pub fn latlong_direction(xi1: f32, xi2: f32) -> Vec3 {
    let theta = PI * (xi1 - 1.0);
    let phi = PI * xi2;
    let (sin_phi, cos_phi) = phi.sin_cos();
    let (sin_theta, cos_theta) = theta.sin_cos();
    Vec3::new(sin_phi * sin_theta, cos_phi, -sin_phi * cos_theta)
}

/// The lat-long coordinates (ξ1 ∈ [0, 2], ξ2 ∈ [0, 1]) of a unit direction.
pub fn latlong_coords(d: Vec3) -> (f32, f32) {
    let xi1 = 1.0 + d.x.atan2(-d.z) / PI;
    let xi2 = d.y.clamp(-1.0, 1.0).acos() / PI;
    (xi1, xi2)
}

/// The Z×W grid of directions of one shape, with s×s sub-directions per cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DirectionGrid {
    /// Cells along ξ1 (azimuth).
    pub z: u32,
    /// Cells along ξ2 (polar angle).
    pub w: u32,
    /// Super-sampling: s×s sub-directions per cell, box-filtered.
    pub s: u32,
}

impl DirectionGrid {
    /// Number of directions (columns of F): Z·W.
    pub fn len(&self) -> usize {
        (self.z * self.w) as usize
    }

    /// Whether the grid has no directions.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Column of cell (u, v).
    pub fn column(&self, u: u32, v: u32) -> usize {
        (v * self.z + u) as usize
    }

    /// The main direction of cell (u, v): its centre.
    pub fn direction(&self, u: u32, v: u32) -> Vec3 {
        self.sub_direction(u, v, 0, 0, 1)
    }

    /// Sub-direction (a, b) ∈ [0, s)² of cell (u, v), at the centre of its sub-cell, for
    /// super-sampling factor `s`.
    pub fn sub_direction(&self, u: u32, v: u32, a: u32, b: u32, s: u32) -> Vec3 {
        let fu = (u as f32 + (a as f32 + 0.5) / s as f32) / self.z as f32;
        let fv = (v as f32 + (b as f32 + 0.5) / s as f32) / self.w as f32;
        latlong_direction(2.0 * fu, fv)
    }

    /// Continuous cell coordinates of a direction: (u, v) ∈ [0, Z) × [0, W), with cell
    /// centres at half-integers, for filtering between neighbouring directions.
    pub fn cell_coords(&self, d: Vec3) -> (f32, f32) {
        let (xi1, xi2) = latlong_coords(d);
        (0.5 * xi1 * self.z as f32, xi2 * self.w as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forward_then_inverse_is_the_identity_on_a_grid() {
        for i in 0..=40 {
            for j in 1..40 {
                let (xi1, xi2) = (2.0 * i as f32 / 40.0, j as f32 / 40.0);
                let d = latlong_direction(xi1, xi2);
                assert!((d.length() - 1.0).abs() < 1e-5);
                let (a, b) = latlong_coords(d);
                // ξ1 = 0 and ξ1 = 2 are the same meridian.
                let diff = (a - xi1).abs();
                let da = diff.min((diff - 2.0).abs());
                assert!(
                    da < 1e-4 && (b - xi2).abs() < 1e-4,
                    "({xi1}, {xi2}) → {d} → ({a}, {b})"
                );
            }
        }
    }

    #[test]
    fn inverse_then_forward_is_the_identity_on_the_sphere() {
        for i in 0..200 {
            let t = i as f32 * 0.7391;
            let d =
                Vec3::new(t.sin() * (3.1 * t).cos(), (1.7 * t).cos(), t.cos() + 0.3).normalize();
            let (a, b) = latlong_coords(d);
            assert!((0.0..=2.0).contains(&a) && (0.0..=1.0).contains(&b));
            assert!((latlong_direction(a, b) - d).length() < 1e-5, "{d}");
        }
    }

    #[test]
    fn the_poles_and_the_seam_are_where_the_formula_puts_them() {
        assert!((latlong_direction(1.0, 0.0) - Vec3::Y).length() < 1e-6);
        assert!((latlong_direction(1.0, 1.0) + Vec3::Y).length() < 1e-6);
        // ξ1 = 1 (θ = 0) on the equator looks down −Z.
        assert!((latlong_direction(1.0, 0.5) + Vec3::Z).length() < 1e-6);
    }

    #[test]
    fn grid_cell_centres_map_back_to_half_integer_cell_coordinates() {
        let grid = DirectionGrid { z: 16, w: 8, s: 3 };
        for v in 0..grid.w {
            for u in 0..grid.z {
                let (cu, cv) = grid.cell_coords(grid.direction(u, v));
                assert!(
                    (cu - (u as f32 + 0.5)).abs() < 1e-3 && (cv - (v as f32 + 0.5)).abs() < 1e-3
                );
            }
        }
        assert_eq!(grid.column(3, 2), 35);
        // Sub-directions stay inside their cell.
        let (cu, cv) = grid.cell_coords(grid.sub_direction(5, 4, 2, 0, 3));
        assert!((5.0..6.0).contains(&cu) && (4.0..5.0).contains(&cv));
    }
}
