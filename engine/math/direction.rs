//! Direction maps: how the Z×W grid of a shape's directions (the columns of its matrix F)
//! covers the outgoing directions ω of a point, with s×s super-sampling per cell (DESIGN §1).
//!
//! One map per shape ([`DirectionMap`]), one implementation of each, shared by the bake (the
//! directions a cell box-filters), the CPU lookup (`slf::lookup`) and the GLSL reconstruction
//! (`shaders_glsl/raster/reconstruct.glsl`, parity-tested):
//!
//! - [`DirectionMap::LatLong`], the seed's reference (Eq. 2.1/2.2, world space, full sphere):
//!   `θ = π(ξ1 − 1)` (azimuth), `φ = π ξ2` (polar angle from +Y),
//!   `D = (sin φ sin θ, cos φ, −sin φ cos θ)` with ξ1 ∈ [0, 2], ξ2 ∈ [0, 1]; inverse
//!   `ξ1 = 1 + atan2(Dx, −Dz)/π`, `ξ2 = arccos(Dy)/π`. Eq. 2.1 prints `πv` for `π ξ2`. Azimuth
//!   wraps, the polar angle clamps. An opaque shape's cells below its surface hold zero: half
//!   of every row.
//! - [`DirectionMap::Hemisphere`]: ω in the point's tangent frame ([`tangent_frame`] of its
//!   normal), on the octahedral map of the upper hemisphere (the diamond |x| + |y| ≤ 1 turned
//!   45° to fill the square), so every cell lies above the surface and cells differ in solid
//!   angle by less than 4× (lat-long: unboundedly, towards the pole). The horizon is the square's border;
//!   both axes clamp.
//! - [`DirectionMap::Reflected`]: the mirror direction `r = 2(n·ω)n − ω` of ω about the point's
//!   normal, in world space on the full-sphere octahedral map (centre +Y, the folded half −Y).
//!   A distant light's highlight, or the room a metal sphere reflects, sits at the same r at
//!   every point, so it stays in the same cells from texel to texel and a low-rank basis follows
//!   it (Wood et al. 2000 re-parameterise lumispheres about the reflected direction for this
//!   reason). Each point fills half the sphere of r (those above its surface); the other half
//!   is never looked up but must hold something: compression fills it (`pipeline::compress`).
//!   Borders fold onto themselves, as the octahedron's edges do: cell (−1, j) is cell
//!   (0, W − 1 − j), and so on ([`DirectionGrid::cell`]).
//!
//! The normal a map uses is the point's smooth (interpolated vertex) shading normal: the bake
//! takes the texel's, a lookup the looked-up point's (the fragment's), so for the reflected map
//! the reflection is computed at the point drawn, not at the texel centres around it.
//!
//! Grid: Z cells along the map's first coordinate (index `u`), W along the second (`v`); cell
//! (u, v) has its main direction at its centre `((u + ½)/Z, (v + ½)/W)` in the unit square. The
//! column of cell (u, v) in F is `v·Z + u` (u fastest).

use glam::{Vec2, Vec3};
use std::f32::consts::PI;

/// How a shape's direction grid covers the outgoing directions of its points (module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum DirectionMap {
    /// The seed's world-space latitude–longitude map (the reference).
    #[default]
    LatLong,
    /// The octahedral map of the upper hemisphere in the point's tangent frame.
    Hemisphere,
    /// The full-sphere octahedral map, in world space, of the mirror direction about the
    /// point's normal.
    Reflected,
}

impl DirectionMap {
    /// Every map, in the order of their ids.
    pub const ALL: [DirectionMap; 3] = [
        DirectionMap::LatLong,
        DirectionMap::Hemisphere,
        DirectionMap::Reflected,
    ];

    /// The map's name, as `--map` and `extras.slf` spell it.
    pub fn name(self) -> &'static str {
        match self {
            DirectionMap::LatLong => "latlong",
            DirectionMap::Hemisphere => "hemisphere",
            DirectionMap::Reflected => "reflected",
        }
    }

    /// The map called `name` ([`DirectionMap::name`]).
    pub fn from_name(name: &str) -> Option<DirectionMap> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// The map's number in both file formats and in GLSL (`SLF_MAP_*` of
    /// `engine/shader_constants.rs`).
    pub fn id(self) -> u32 {
        match self {
            DirectionMap::LatLong => crate::shader_constants::SLF_MAP_LATLONG,
            DirectionMap::Hemisphere => crate::shader_constants::SLF_MAP_HEMISPHERE,
            DirectionMap::Reflected => crate::shader_constants::SLF_MAP_REFLECTED,
        }
    }

    /// The map numbered `id` ([`DirectionMap::id`]).
    pub fn from_id(id: u32) -> Option<DirectionMap> {
        Self::ALL.into_iter().find(|m| m.id() == id)
    }

    /// Whether the map holds directions below the surface: the full-sphere maps do (zero for
    /// an opaque shape: lat-long; filled by compression: reflected), the hemisphere does not,
    /// so it cannot hold a transmissive shape.
    pub fn full_sphere(self) -> bool {
        self != DirectionMap::Hemisphere
    }

    /// The point of the unit square where unit direction `dir` leaves a point of unit normal
    /// `normal` (lat-long ignores the normal).
    pub fn coords(self, dir: Vec3, normal: Vec3) -> Vec2 {
        match self {
            DirectionMap::LatLong => {
                let (xi1, xi2) = latlong_coords(dir);
                Vec2::new(0.5 * xi1, xi2)
            }
            DirectionMap::Hemisphere => {
                let (t, b) = tangent_frame(normal);
                hemi_octahedral_coords(Vec3::new(dir.dot(t), dir.dot(b), dir.dot(normal)))
            }
            DirectionMap::Reflected => octahedral_coords(reflect(dir, normal)),
        }
    }

    /// The unit outgoing direction at point `p` of the unit square, for a point of unit normal
    /// `normal`: the inverse of [`DirectionMap::coords`].
    pub fn direction(self, p: Vec2, normal: Vec3) -> Vec3 {
        match self {
            DirectionMap::LatLong => latlong_direction(2.0 * p.x, p.y),
            DirectionMap::Hemisphere => {
                let (t, b) = tangent_frame(normal);
                let l = hemi_octahedral_direction(p);
                (t * l.x + b * l.y + normal * l.z).normalize()
            }
            DirectionMap::Reflected => reflect(octahedral_direction(p), normal),
        }
    }
}

impl std::fmt::Display for DirectionMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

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

/// The mirror direction of unit `dir` about unit `normal`: `2(n·d)n − d` (both pointing away
/// from the surface; its own inverse).
pub fn reflect(dir: Vec3, normal: Vec3) -> Vec3 {
    2.0 * dir.dot(normal) * normal - dir
}

/// A right-handed tangent frame (t, b) of unit `n` (t × b = n), continuous in n everywhere but
/// at n = −Z (Frisvad 2012): the hemisphere map's azimuth reference. GLSL has the same formula.
pub fn tangent_frame(n: Vec3) -> (Vec3, Vec3) {
    if n.z < -0.999_999_9 {
        return (Vec3::new(0.0, -1.0, 0.0), Vec3::new(-1.0, 0.0, 0.0));
    }
    let a = 1.0 / (1.0 + n.z);
    let c = -n.x * n.y * a;
    (
        Vec3::new(1.0 - n.x * n.x * a, c, -n.x),
        Vec3::new(c, 1.0 - n.y * n.y * a, -n.y),
    )
}

/// −1 for negative values, +1 otherwise (0 included: the octahedral fold needs a side).
fn side(v: f32) -> f32 {
    if v < 0.0 {
        -1.0
    } else {
        1.0
    }
}

/// The full-sphere octahedral coordinates in [0, 1]² of unit `d`: centre +Y, the square's axes
/// along X and Z, the lower half folded into the corners.
pub fn octahedral_coords(d: Vec3) -> Vec2 {
    let p = Vec2::new(d.x, d.z) / (d.x.abs() + d.y.abs() + d.z.abs());
    let p = if d.y < 0.0 {
        Vec2::new((1.0 - p.y.abs()) * side(p.x), (1.0 - p.x.abs()) * side(p.y))
    } else {
        p
    };
    p * 0.5 + Vec2::splat(0.5)
}

/// The unit direction at full-sphere octahedral coordinates `q` ∈ [0, 1]².
pub fn octahedral_direction(q: Vec2) -> Vec3 {
    let p = q * 2.0 - Vec2::ONE;
    let y = 1.0 - p.x.abs() - p.y.abs();
    let (x, z) = if y < 0.0 {
        ((1.0 - p.y.abs()) * side(p.x), (1.0 - p.x.abs()) * side(p.y))
    } else {
        (p.x, p.y)
    };
    Vec3::new(x, y, z).normalize()
}

/// The hemisphere's octahedral coordinates in [0, 1]² of a local direction `l` (z up; below
/// the horizon it is taken on the horizon): the diamond |x| + |y| ≤ 1 turned 45° to the square.
pub fn hemi_octahedral_coords(l: Vec3) -> Vec2 {
    let z = l.z.max(0.0);
    let p = Vec2::new(l.x, l.y) / (l.x.abs() + l.y.abs() + z);
    Vec2::new(p.x + p.y, p.x - p.y) * 0.5 + Vec2::splat(0.5)
}

/// The unit local direction (z up) at hemisphere octahedral coordinates `q` ∈ [0, 1]².
pub fn hemi_octahedral_direction(q: Vec2) -> Vec3 {
    let a = q * 2.0 - Vec2::ONE;
    let p = Vec2::new(a.x + a.y, a.x - a.y) * 0.5;
    Vec3::new(p.x, p.y, 1.0 - p.x.abs() - p.y.abs()).normalize()
}

/// The Z×W grid of directions of one shape on its map, with s×s sub-directions per cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DirectionGrid {
    /// Cells along the map's first coordinate (lat-long: azimuth).
    pub z: u32,
    /// Cells along its second (lat-long: polar angle).
    pub w: u32,
    /// Super-sampling: s×s sub-directions per cell, box-filtered.
    pub s: u32,
    /// The map the grid lies on.
    pub map: DirectionMap,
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

    /// The main direction of cell (u, v) at a point of unit normal `normal`: its centre.
    pub fn direction(&self, u: u32, v: u32, normal: Vec3) -> Vec3 {
        self.sub_direction(u, v, 0, 0, 1, normal)
    }

    /// Sub-direction (a, b) ∈ [0, s)² of cell (u, v), at the centre of its sub-cell, for
    /// super-sampling factor `s`, at a point of unit normal `normal`.
    pub fn sub_direction(&self, u: u32, v: u32, a: u32, b: u32, s: u32, normal: Vec3) -> Vec3 {
        let fu = (u as f32 + (a as f32 + 0.5) / s as f32) / self.z as f32;
        let fv = (v as f32 + (b as f32 + 0.5) / s as f32) / self.w as f32;
        self.map.direction(Vec2::new(fu, fv), normal)
    }

    /// Continuous cell coordinates of direction `d` leaving a point of unit normal `normal`:
    /// (u, v) ∈ [0, Z] × [0, W], cell centres at half-integers, for filtering between
    /// neighbouring cells.
    pub fn cell_coords(&self, d: Vec3, normal: Vec3) -> (f32, f32) {
        let p = self.map.coords(d, normal);
        (p.x * self.z as f32, p.y * self.w as f32)
    }

    /// The cell that integer cell index (i, j) stands for, within one cell beyond the grid: the
    /// map's border rule (lat-long: the first axis wraps, the second clamps; hemisphere: both
    /// clamp; reflected: both fold, as the octahedron's edges do). Filtering near a border
    /// and the GPU atlas's gutters both use it, so they agree.
    pub fn cell(&self, i: i64, j: i64) -> (u32, u32) {
        let (z, w) = (i64::from(self.z), i64::from(self.w));
        let (i, j) = match self.map {
            DirectionMap::LatLong => (i.rem_euclid(z), j.clamp(0, w - 1)),
            DirectionMap::Hemisphere => (i.clamp(0, z - 1), j.clamp(0, w - 1)),
            DirectionMap::Reflected => {
                let (mut i, mut j) = (i.clamp(-1, z), j.clamp(-1, w));
                if i < 0 || i >= z {
                    (i, j) = (i.clamp(0, z - 1), w - 1 - j);
                }
                if j < 0 || j >= w {
                    (i, j) = (z - 1 - i, j.clamp(0, w - 1));
                }
                (i, j)
            }
        };
        (i as u32, j as u32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Unit normals spread over the sphere (none at the hemisphere frame's pole −Z).
    fn normals() -> Vec<Vec3> {
        (0..40)
            .map(|i| {
                let t = i as f32 * 0.7391;
                Vec3::new(t.sin() * (3.1 * t).cos(), (1.7 * t).cos(), t.cos() + 0.3).normalize()
            })
            .chain([Vec3::Y, Vec3::NEG_Y, Vec3::X, Vec3::Z, Vec3::NEG_Z])
            .collect()
    }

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
    fn the_poles_and_the_seam_are_where_the_formula_puts_them() {
        assert!((latlong_direction(1.0, 0.0) - Vec3::Y).length() < 1e-6);
        assert!((latlong_direction(1.0, 1.0) + Vec3::Y).length() < 1e-6);
        // ξ1 = 1 (θ = 0) on the equator looks down −Z.
        assert!((latlong_direction(1.0, 0.5) + Vec3::Z).length() < 1e-6);
        assert!((octahedral_direction(Vec2::splat(0.5)) - Vec3::Y).length() < 1e-6);
        assert!((octahedral_direction(Vec2::ZERO) + Vec3::Y).length() < 1e-6);
        assert!((hemi_octahedral_direction(Vec2::splat(0.5)) - Vec3::Z).length() < 1e-6);
    }

    #[test]
    fn every_map_inverts_its_coordinates_on_the_directions_it_holds() {
        for map in DirectionMap::ALL {
            for n in normals() {
                for i in 0..300 {
                    let t = i as f32 * 1.9131 + 0.2;
                    let d = Vec3::new(t.cos() * (2.3 * t).sin(), (0.9 * t).sin(), t.sin() + 0.1)
                        .normalize();
                    // The hemisphere holds the directions above the surface only.
                    if map == DirectionMap::Hemisphere && d.dot(n) <= 1e-3 {
                        continue;
                    }
                    let p = map.coords(d, n);
                    assert!(
                        (0.0..=1.0).contains(&p.x) && (0.0..=1.0).contains(&p.y),
                        "{map}: {d} at normal {n} → {p}"
                    );
                    let back = map.direction(p, n);
                    assert!(
                        (back - d).length() < 2e-4,
                        "{map}: {d} → {p} → {back} (n {n})"
                    );
                }
            }
        }
    }

    #[test]
    fn tangent_frames_are_orthonormal_and_right_handed() {
        for n in normals() {
            let (t, b) = tangent_frame(n);
            assert!((t.length() - 1.0).abs() < 1e-5 && (b.length() - 1.0).abs() < 1e-5);
            assert!(t.dot(n).abs() < 1e-5 && b.dot(n).abs() < 1e-5 && t.dot(b).abs() < 1e-5);
            assert!((t.cross(b) - n).length() < 1e-5, "{n}");
        }
    }

    #[test]
    fn the_hemisphere_has_every_cell_above_the_surface_and_even_cells() {
        let grid = DirectionGrid {
            z: 12,
            w: 12,
            s: 1,
            map: DirectionMap::Hemisphere,
        };
        for n in normals() {
            let mut areas = Vec::new();
            for v in 0..grid.w {
                for u in 0..grid.z {
                    assert!(grid.direction(u, v, n).dot(n) > 0.0);
                    // Solid angle of the cell from its corners (two spherical triangles).
                    let corner = |a: f32, b: f32| {
                        let p = Vec2::new((u as f32 + a) / 12.0, (v as f32 + b) / 12.0);
                        grid.map.direction(p, n)
                    };
                    let [c0, c1, c2, c3] =
                        [(0., 0.), (1., 0.), (1., 1.), (0., 1.)].map(|(a, b)| corner(a, b));
                    let tri = |a: Vec3, b: Vec3, c: Vec3| {
                        2.0 * a
                            .dot(b.cross(c))
                            .abs()
                            .atan2(1.0 + a.dot(b) + b.dot(c) + c.dot(a))
                    };
                    areas.push(tri(c0, c1, c2) + tri(c0, c2, c3));
                }
            }
            let total: f32 = areas.iter().sum();
            assert!((total - 2.0 * PI).abs() < 1e-3, "{total}");
            let (lo, hi) = areas
                .iter()
                .fold((f32::MAX, 0f32), |(l, h), &a| (l.min(a), h.max(a)));
            assert!(hi / lo < 4.0, "cells from {lo} to {hi} sr");
        }
    }

    #[test]
    fn a_distant_direction_reflects_into_one_cell_at_every_normal() {
        // The highlight of a light in direction `l` is seen along reflect(l) about the normal;
        // the reflected map puts it at the same coordinates for every normal.
        let l = Vec3::new(0.2, 1.0, -0.3).normalize();
        let want = octahedral_coords(l);
        for n in normals().into_iter().filter(|n| n.dot(l) > 0.05) {
            let p = DirectionMap::Reflected.coords(reflect(l, n), n);
            assert!((p - want).length() < 1e-5, "{n}: {p} against {want}");
        }
    }

    #[test]
    fn grid_cell_centres_map_back_to_half_integer_cell_coordinates() {
        for map in DirectionMap::ALL {
            let grid = DirectionGrid {
                z: 16,
                w: 8,
                s: 3,
                map,
            };
            let n = Vec3::new(0.3, 0.8, 0.2).normalize();
            for v in 0..grid.w {
                for u in 0..grid.z {
                    let (cu, cv) = grid.cell_coords(grid.direction(u, v, n), n);
                    assert!(
                        (cu - (u as f32 + 0.5)).abs() < 2e-3
                            && (cv - (v as f32 + 0.5)).abs() < 2e-3,
                        "{map} ({u}, {v}) → ({cu}, {cv})"
                    );
                }
            }
            assert_eq!(grid.column(3, 2), 35);
            // Sub-directions stay inside their cell.
            let (cu, cv) = grid.cell_coords(grid.sub_direction(5, 4, 2, 0, 3, n), n);
            assert!(
                (5.0..6.0).contains(&cu) && (4.0..5.0).contains(&cv),
                "{map}"
            );
        }
    }

    #[test]
    fn border_rules_wrap_clamp_and_fold() {
        let at = |map| DirectionGrid {
            z: 4,
            w: 3,
            s: 1,
            map,
        };
        let latlong = at(DirectionMap::LatLong);
        assert_eq!(latlong.cell(-1, -1), (3, 0));
        assert_eq!(latlong.cell(4, 3), (0, 2));
        let hemisphere = at(DirectionMap::Hemisphere);
        assert_eq!(hemisphere.cell(-1, 3), (0, 2));
        let reflected = at(DirectionMap::Reflected);
        assert_eq!(reflected.cell(-1, 0), (0, 2));
        assert_eq!(reflected.cell(4, 2), (3, 0));
        assert_eq!(reflected.cell(1, -1), (2, 0));
        assert_eq!(reflected.cell(0, 3), (3, 2));
        assert_eq!(reflected.cell(-1, -1), (3, 2));
        assert_eq!(reflected.cell(4, 3), (0, 0));
        for map in DirectionMap::ALL {
            assert_eq!(at(map).cell(2, 1), (2, 1));
        }
    }

    #[test]
    fn names_and_ids_round_trip() {
        for map in DirectionMap::ALL {
            assert_eq!(DirectionMap::from_name(map.name()), Some(map));
            assert_eq!(DirectionMap::from_id(map.id()), Some(map));
        }
        assert_eq!(DirectionMap::from_id(7), None);
    }
}
