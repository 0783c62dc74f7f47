//! What a ray precomputes once: the splatted origin and inverse direction for the 4-wide slab
//! test, and Woop's permutation and shear for the watertight triangle test.

use glam::{Vec3, Vec4};

use super::node::Node4;
use super::Ray;

/// `1 + 2γ₃` with `γₙ = nε/(1-nε)`: widening the far box distance by this keeps the slab test
/// conservative under f32 rounding (Ize, "Robust BVH Ray Traversal", JCGT 2013).
const FAR_WIDENING: f32 = 1.0 + 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);

/// Everything about a ray that the traversal precomputes once.
pub(super) struct RaySetup {
    origin: Vec3,
    /// Origin and `1 / dir` (infinite where a component is zero), per axis in all four lanes.
    origin_splat: [Vec4; 3],
    inv_dir_splat: [Vec4; 3],
    /// Whether `inv_dir` is negative per axis, i.e. the near plane is the box's max.
    negative: [bool; 3],
    /// Woop's dominant axis and shear constants: `S = (-d_x/d_z, -d_y/d_z, 1/d_z)` in the
    /// permuted frame.
    pub(super) kz: usize,
    shear: Vec3,
}

impl RaySetup {
    /// `None` for a zero or non-finite direction, which hits nothing.
    pub(super) fn new(ray: &Ray) -> Option<RaySetup> {
        let d = ray.dir;
        if !d.is_finite() || !ray.origin.is_finite() || d == Vec3::ZERO {
            return None;
        }
        let kz = d.abs().max_position();
        let kx = (kz + 1) % 3;
        let ky = (kx + 1) % 3;
        let inv_dir = d.recip();
        Some(RaySetup {
            origin: ray.origin,
            origin_splat: ray.origin.to_array().map(Vec4::splat),
            inv_dir_splat: inv_dir.to_array().map(Vec4::splat),
            negative: [inv_dir.x < 0.0, inv_dir.y < 0.0, inv_dir.z < 0.0],
            kz,
            shear: Vec3::new(-d[kx] / d[kz], -d[ky] / d[kz], 1.0 / d[kz]),
        })
    }

    /// Entry distance into each of the node's four boxes, and a bit mask of the boxes that are
    /// entered within `[t_min, t_far]`. Four boxes at once in SSE registers. `candidate.max(acc)`
    /// keeps `acc` when `candidate` is NaN (SSE `maxps` returns its second operand then, as
    /// `f32::max` returns the non-NaN one), which is how a `0 · ∞` axis is ignored.
    #[inline]
    pub(super) fn slab_test(&self, node: &Node4, t_min: f32, t_far: f32) -> (Vec4, u32) {
        let (near_x, far_x) = near_far(self.negative[0], &node.min_x, &node.max_x);
        let (near_y, far_y) = near_far(self.negative[1], &node.min_y, &node.max_y);
        let (near_z, far_z) = near_far(self.negative[2], &node.min_z, &node.max_z);
        let o = self.origin_splat;
        let inv = self.inv_dir_splat;
        let t0x = (*near_x - o[0]) * inv[0];
        let t0y = (*near_y - o[1]) * inv[1];
        let t0z = (*near_z - o[2]) * inv[2];
        let t1x = (*far_x - o[0]) * inv[0];
        let t1y = (*far_y - o[1]) * inv[1];
        let t1z = (*far_z - o[2]) * inv[2];
        let enter = t0z.max(t0y.max(t0x.max(Vec4::splat(t_min))));
        let exit = t1z.min(t1y.min(t1x.min(Vec4::splat(t_far)))) * FAR_WIDENING;
        (enter, enter.cmple(exit).bitmask())
    }

    /// Woop–Benthin–Wald watertight test against one triangle: `(t, u, v)` for a hit with
    /// `t_min < t < t_max`.
    #[inline]
    pub(super) fn triangle<const KZ: usize>(
        &self,
        tri: &[Vec3; 3],
        t_min: f32,
        t_max: f32,
    ) -> Option<(f32, f32, f32)> {
        let a = self.sheared::<KZ>(tri[0]);
        let b = self.sheared::<KZ>(tri[1]);
        let c = self.sheared::<KZ>(tri[2]);
        let mut e0 = c.x * b.y - c.y * b.x;
        let mut e1 = a.x * c.y - a.y * c.x;
        let mut e2 = b.x * a.y - b.y * a.x;
        if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
            return None;
        }
        if e0 == 0.0 || e1 == 0.0 || e2 == 0.0 {
            [e0, e1, e2] = edges_f64(a, b, c);
            if (e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0) {
                return None;
            }
        }
        let det = e0 + e1 + e2;
        if det == 0.0 {
            return None;
        }
        let t_scaled = e0 * a.z + e1 * b.z + e2 * c.z;
        let inv_det = 1.0 / det;
        let t = t_scaled * inv_det;
        if t > t_min && t < t_max {
            Some((t, e1 * inv_det, e2 * inv_det))
        } else {
            None
        }
    }

    /// A vertex in the ray's frame: translated to the origin, permuted so the dominant axis is
    /// z, sheared so the ray runs along +z, and z scaled so it measures `t`.
    #[inline]
    fn sheared<const KZ: usize>(&self, p: Vec3) -> Vec3 {
        let (x, y, z) = permute::<KZ>(p - self.origin);
        Vec3::new(x + self.shear.x * z, y + self.shear.y * z, self.shear.z * z)
    }
}

/// The three edge functions with exact products (f32 × f32 is exact in f64), for the cases
/// where the f32 ones round to zero. They take the same sheared f32 vertices as the f32 path:
/// the signs are then exact, which is what makes the test watertight at edges and vertices.
#[cold]
fn edges_f64(a: Vec3, b: Vec3, c: Vec3) -> [f32; 3] {
    let [a, b, c] = [a, b, c].map(|p| p.as_dvec3());
    [
        (c.x * b.y - c.y * b.x) as f32,
        (a.x * c.y - a.y * c.x) as f32,
        (b.x * a.y - b.y * a.x) as f32,
    ]
}

/// `(near, far)` planes of four boxes along one axis for a ray going in that axis' direction.
#[inline]
fn near_far<'a>(negative: bool, min: &'a Vec4, max: &'a Vec4) -> (&'a Vec4, &'a Vec4) {
    if negative {
        (max, min)
    } else {
        (min, max)
    }
}

/// The coordinates of `p` as `(x, y, z)` with `KZ` moved to z and the cyclic order kept.
#[inline]
fn permute<const KZ: usize>(p: Vec3) -> (f32, f32, f32) {
    match KZ {
        0 => (p.y, p.z, p.x),
        1 => (p.z, p.x, p.y),
        _ => (p.x, p.y, p.z),
    }
}
