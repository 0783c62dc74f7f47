//! Texel density by area: one scene-wide density ρ (texels per metre) from the preset's texel
//! budget, and each shape's X = Y from ρ, its world-space area and its lightmap-UV area.
//!
//! A shape's X×Y grid spans the whole lightmap square [0, 1]², of which its charts cover the
//! fraction `A_uv`; one unit of UV area therefore holds `A_world / A_uv` m² of surface. A side
//! of N texels gives a texel `sqrt(A_world / A_uv) / N` metres wide, so a density ρ needs
//! `N = ρ · sqrt(A_world / A_uv)`: texels per metre come out even across shapes whatever
//! their UV scale, and a shape of 4× the area gets 2× the side. The budget counts the texels
//! allocated (N², covered or not: that is what the bake traces and stores), so
//! `ρ = sqrt(budget / Σ A_world / A_uv)` over the shapes that are baked. N is rounded to a
//! multiple of [`ROUND`], at least [`MIN_SIDE`] (a shape must keep enough points for its
//! position map and its lookup), and at most what the position map
//! ([`MAX_AXIS`], [`MAX_TEXELS`]) allows. No shape's side exceeds sqrt(budget), rounded (128 at
//! draft, 256 at preview, 362 at final, within the texture rule's 4× cap of each preset), so
//! one large shape among small ones stays within the sizes the GPU upload and compression
//! already handle. The matrix-size limit needs no clamp here: a
//! whole budget (at most 2¹⁷ texels) on one shape of 64×32 directions is a 3 GiB matrix, well
//! within [`MAX_MATRIX_BYTES`](super::MAX_MATRIX_BYTES), which `limits` checks anyway. Excluded
//! shapes take no share; a textured shape may be raised above its share (the planner's
//! texture rule), which the budget does not count.
#![forbid(unsafe_code)]

use crate::bake::position_map::{MAX_AXIS, MAX_TEXELS};
use crate::scene::Shape;

/// The smallest side density gives a shape: below ~8 texels the position map of a curved
/// shape loses whole faces.
pub const MIN_SIDE: u32 = 8;
/// Sides are rounded to a multiple of this (keeps the draft plan's figures readable and the
/// grids aligned to the GPU's 4×4 work tiles).
pub const ROUND: u32 = 4;

/// A shape's world-space surface area [m²] and the area of its lightmap charts in UV² (the
/// fraction of [0, 1]² they cover, overlaps counted twice).
pub fn shape_areas(shape: &Shape) -> (f64, f64) {
    let uvs = shape.lightmap_uvs();
    let mut world = 0.0f64;
    let mut uv = 0.0f64;
    for t in &shape.triangles {
        let [a, b, c] = t.map(|v| shape.positions[v as usize].as_dvec3());
        world += 0.5 * (b - a).cross(c - a).length();
        let corner = |i: u32| uvs.get(i as usize).map(|p| p.as_dvec2());
        if let (Some(p), Some(q), Some(r)) = (corner(t[0]), corner(t[1]), corner(t[2])) {
            uv += 0.5 * (q - p).perp_dot(r - p).abs();
        }
    }
    (world, uv)
}

/// World area per unit of UV area, `A_world / A_uv`; `None` for a shape with no area on
/// either side (density cannot place it).
pub fn world_per_uv(shape: &Shape) -> Option<f64> {
    let (world, uv) = shape_areas(shape);
    (world > 0.0 && uv > 0.0 && world.is_finite() && uv.is_finite()).then(|| world / uv)
}

/// The scene-wide density ρ = sqrt(budget / Σ A_world / A_uv) in texels per metre, or `None`
/// when no shape has area.
pub fn scene_density(budget: u64, world_per_uv: impl IntoIterator<Item = f64>) -> Option<f64> {
    let total: f64 = world_per_uv.into_iter().sum();
    (total > 0.0).then(|| (budget as f64 / total).sqrt())
}

/// The side N = ρ · sqrt(A_world / A_uv), rounded to a multiple of [`ROUND`] and clamped to
/// [[`MIN_SIDE`], the position map's limits].
pub fn side(density: f64, world_per_uv: f64) -> u32 {
    let max = MAX_AXIS.min((MAX_TEXELS as f64).sqrt() as u32);
    let raw = density * world_per_uv.sqrt();
    let rounded = (raw / f64::from(ROUND)).round() * f64::from(ROUND);
    (rounded.min(f64::from(max)) as u32).max(MIN_SIDE)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Vec2, Vec3};

    fn square(side_m: f32, uv_scale: f32) -> Shape {
        let p = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        Shape {
            positions: p.iter().map(|v| *v * side_m).collect(),
            uv0: p.iter().map(|v| Vec2::new(v.x, v.y) * uv_scale).collect(),
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            ..Default::default()
        }
    }

    #[test]
    fn areas_are_world_and_uv_areas() {
        let (w, uv) = shape_areas(&square(2.0, 0.5));
        assert!(
            (w - 4.0).abs() < 1e-9 && (uv - 0.25).abs() < 1e-9,
            "{w} {uv}"
        );
    }

    #[test]
    fn four_times_the_area_gets_twice_the_side_and_uv_scale_keeps_the_density() {
        let small = world_per_uv(&square(1.0, 1.0)).unwrap();
        let big = world_per_uv(&square(2.0, 1.0)).unwrap();
        let rho = scene_density(16384, [small, big]).unwrap();
        let (a, b) = (side(rho, small), side(rho, big));
        assert!(b.abs_diff(2 * a) <= ROUND, "{a} {b}");
        // The same square with charts on a quarter of the UV square needs twice the side
        // for the same texels per metre on the surface.
        let quarter = world_per_uv(&square(1.0, 0.5)).unwrap();
        assert!(side(rho, quarter).abs_diff(2 * a) <= ROUND);
        // The allocated texels use the budget, within rounding.
        let total = a * a + b * b;
        assert!((total as f64 / 16384.0 - 1.0).abs() < 0.15, "{total}");
    }

    #[test]
    fn sides_are_rounded_and_clamped() {
        assert_eq!(side(1.0, 1.0), MIN_SIDE);
        assert_eq!(side(10.0, 1.0) % ROUND, 0);
        assert_eq!(side(1e9, 1.0), 8192);
        assert!(world_per_uv(&Shape::default()).is_none());
        assert!(scene_density(100, []).is_none());
    }
}
