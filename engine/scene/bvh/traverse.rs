//! The traversal: an explicit stack on the call stack, the nearest hit child visited next and
//! the others pushed far-to-near, entries beyond the closest hit dropped when popped.

use glam::Vec4;

use super::node::Node4;
use super::ray::RaySetup;
use super::{Bvh, Hit, Ray};

/// Traversal stack entries for any tree. Each 4-wide level pushes at most 3 entries net, and the
/// depth is at most `MEDIAN_SPLIT_DEPTH + 32` for `u32` primitive counts: `3·72 + 1 < 256`.
const LARGE_STACK: usize = 256;
/// The stack used when the tree is shallow enough (`3·depth + 1 ≤ 64`, i.e. depth ≤ 21, which
/// SAH trees of millions of triangles are): clearing 256 entries per ray cost a fifth of the
/// traversal time.
const SMALL_STACK: usize = 64;

impl Bvh {
    /// The closest hit with `t_min < t < t_max`, or `None`.
    pub fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
        let setup = RaySetup::new(ray)?;
        if self.stack_needed <= SMALL_STACK {
            self.closest_on_axis::<SMALL_STACK>(&setup, t_min, t_max)
        } else {
            self.closest_on_axis::<LARGE_STACK>(&setup, t_min, t_max)
        }
    }

    /// Whether any triangle is hit with `t_min < t < t_max`; stops at the first hit found.
    pub fn occluded(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool {
        let Some(setup) = RaySetup::new(ray) else {
            return false;
        };
        if self.stack_needed <= SMALL_STACK {
            self.any_on_axis::<SMALL_STACK>(&setup, t_min, t_max)
        } else {
            self.any_on_axis::<LARGE_STACK>(&setup, t_min, t_max)
        }
    }

    /// Dispatches to the traversal specialised for the ray's dominant axis.
    fn closest_on_axis<const STACK: usize>(
        &self,
        setup: &RaySetup,
        t_min: f32,
        t_max: f32,
    ) -> Option<Hit> {
        match setup.kz {
            0 => self.closest::<0, STACK>(setup, t_min, t_max),
            1 => self.closest::<1, STACK>(setup, t_min, t_max),
            _ => self.closest::<2, STACK>(setup, t_min, t_max),
        }
    }

    /// Dispatches to the traversal specialised for the ray's dominant axis.
    fn any_on_axis<const STACK: usize>(&self, setup: &RaySetup, t_min: f32, t_max: f32) -> bool {
        match setup.kz {
            0 => self.any::<0, STACK>(setup, t_min, t_max),
            1 => self.any::<1, STACK>(setup, t_min, t_max),
            _ => self.any::<2, STACK>(setup, t_min, t_max),
        }
    }

    /// Closest-hit traversal for rays whose dominant axis is `KZ`. The nearest hit child is
    /// visited next without a trip through the stack; the others wait on it, far to near.
    fn closest<const KZ: usize, const STACK: usize>(
        &self,
        ray: &RaySetup,
        t_min: f32,
        t_max: f32,
    ) -> Option<Hit> {
        let mut stack = [StackEntry::ROOT; STACK];
        let mut depth = 0;
        let mut current = StackEntry::ROOT;
        let mut t_far = t_max;
        let mut best: Option<(f32, usize, f32, f32)> = None;
        loop {
            if current.count > 0 {
                let first = current.child as usize;
                let leaf = first..first + current.count as usize;
                if let Some(hit) = self.closest_in_leaf::<KZ>(ray, leaf, t_min, t_far) {
                    t_far = hit.0;
                    best = Some(hit);
                }
            } else {
                let node = &self.nodes[current.child as usize];
                let (t_near, mask) = ray.slab_test(node, t_min, t_far);
                if let Some(nearest) = push_far_children(&mut stack, &mut depth, node, t_near, mask)
                {
                    current = nearest;
                    continue;
                }
            }
            match pop_within(&stack, &mut depth, t_far) {
                Some(next) => current = next,
                None => break,
            }
        }
        best.map(|(t, index, u, v)| Hit {
            t,
            prim: self.prim_ids[index],
            u,
            v,
        })
    }

    /// Any-hit traversal for rays whose dominant axis is `KZ`: the same near-first order as
    /// [`Bvh::closest`] (measured faster than unordered: the nearest child skips the stack, and
    /// near boxes are the likely blockers), returning at the first hit.
    fn any<const KZ: usize, const STACK: usize>(
        &self,
        ray: &RaySetup,
        t_min: f32,
        t_max: f32,
    ) -> bool {
        let mut stack = [StackEntry::ROOT; STACK];
        let mut depth = 0;
        let mut current = StackEntry::ROOT;
        loop {
            if current.count > 0 {
                let first = current.child as usize;
                let leaf = &self.triangles[first..first + current.count as usize];
                if leaf
                    .iter()
                    .any(|tri| ray.triangle::<KZ>(tri, t_min, t_max).is_some())
                {
                    return true;
                }
            } else {
                let node = &self.nodes[current.child as usize];
                let (t_near, mask) = ray.slab_test(node, t_min, t_max);
                if let Some(nearest) = push_far_children(&mut stack, &mut depth, node, t_near, mask)
                {
                    current = nearest;
                    continue;
                }
            }
            match pop_within(&stack, &mut depth, t_max) {
                Some(next) => current = next,
                None => return false,
            }
        }
    }

    /// The closest hit in one leaf as `(t, leaf-order index, u, v)`.
    #[inline]
    fn closest_in_leaf<const KZ: usize>(
        &self,
        ray: &RaySetup,
        leaf: std::ops::Range<usize>,
        t_min: f32,
        mut t_far: f32,
    ) -> Option<(f32, usize, f32, f32)> {
        let mut best = None;
        let first = leaf.start;
        for (offset, tri) in self.triangles[leaf].iter().enumerate() {
            if let Some((t, u, v)) = ray.triangle::<KZ>(tri, t_min, t_far) {
                t_far = t;
                best = Some((t, first + offset, u, v));
            }
        }
        best
    }
}

/// A traversal stack entry: a node (`count == 0`) or a leaf range, with the distance at which
/// the ray enters its box.
#[derive(Clone, Copy)]
struct StackEntry {
    child: u32,
    count: u32,
    t_near: f32,
}

impl StackEntry {
    /// The root node; all-zero bits, so clearing a stack of them is a `memset`.
    const ROOT: StackEntry = StackEntry {
        child: 0,
        count: 0,
        t_near: 0.0,
    };

    #[inline]
    fn slot(node: &Node4, slot: usize, t_near: f32) -> StackEntry {
        StackEntry {
            child: node.child[slot],
            count: node.count[slot],
            t_near,
        }
    }
}

/// For the hit slots in `mask`, returns the nearest and pushes the others far-to-near (so the
/// next nearest is popped first); `None` when nothing was hit.
#[inline]
fn push_far_children(
    stack: &mut [StackEntry],
    depth: &mut usize,
    node: &Node4,
    t_near: Vec4,
    mask: u32,
) -> Option<StackEntry> {
    if mask == 0 {
        return None;
    }
    let t_near = t_near.to_array();
    let first = mask.trailing_zeros() as usize;
    let rest = mask & (mask - 1);
    if rest == 0 {
        return Some(StackEntry::slot(node, first, t_near[first]));
    }
    // Two or more hits: insertion sort of the slots by descending distance.
    let mut order = [first; 4];
    let mut hits = 1;
    let mut remaining = rest;
    while remaining != 0 {
        let slot = remaining.trailing_zeros() as usize;
        remaining &= remaining - 1;
        let mut i = hits;
        while i > 0 && t_near[order[i - 1]] < t_near[slot] {
            order[i] = order[i - 1];
            i -= 1;
        }
        order[i] = slot;
        hits += 1;
    }
    for &slot in &order[..hits - 1] {
        stack[*depth] = StackEntry::slot(node, slot, t_near[slot]);
        *depth += 1;
    }
    let nearest = order[hits - 1];
    Some(StackEntry::slot(node, nearest, t_near[nearest]))
}

/// Pops entries until one starts before `t_far`; `None` when the stack runs out.
#[inline]
fn pop_within(stack: &[StackEntry], depth: &mut usize, t_far: f32) -> Option<StackEntry> {
    while *depth > 0 {
        *depth -= 1;
        let entry = stack[*depth];
        if entry.t_near <= t_far {
            return Some(entry);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;

    fn unit_triangle() -> [Vec3; 3] {
        [Vec3::ZERO, Vec3::X, Vec3::Y]
    }

    #[test]
    fn barycentrics_reconstruct_the_hit_point() {
        let tri = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 3.0, 0.0),
        ];
        let bvh = Bvh::build(&[tri]);
        let ray = Ray {
            origin: Vec3::new(0.5, 0.75, 2.0),
            dir: Vec3::new(0.0, 0.0, -2.0),
        };
        let hit = bvh.intersect(&ray, 0.0, f32::INFINITY).expect("hit");
        let p = (1.0 - hit.u - hit.v) * tri[0] + hit.u * tri[1] + hit.v * tri[2];
        assert!((p - Vec3::new(0.5, 0.75, 0.0)).length() < 1e-6, "{p}");
        assert!(
            (hit.t - 1.0).abs() < 1e-6,
            "t is in units of |dir|: {}",
            hit.t
        );
    }

    /// Corner triangles growing geometrically: every centroid but the largest falls in SAH's
    /// first bin, so SAH peels one triangle per level and the tree is as deep as the
    /// median-split fallback allows.
    fn nested_triangles(n: usize) -> Vec<[Vec3; 3]> {
        (0..n)
            .map(|i| {
                let s = 1.5f32.powi(i as i32);
                let z = 0.001 * i as f32;
                [
                    Vec3::new(0.0, 0.0, z),
                    Vec3::new(s, 0.0, z),
                    Vec3::new(0.0, s, z),
                ]
            })
            .collect()
    }

    /// The closest hit by testing every triangle on its own.
    fn brute_force(tris: &[[Vec3; 3]], ray: &Ray) -> Option<(f32, u32)> {
        tris.iter()
            .enumerate()
            .filter_map(|(i, tri)| {
                let hit = Bvh::build(&[*tri]).intersect(ray, 0.0, f32::INFINITY)?;
                Some((hit.t, i as u32))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0))
    }

    #[test]
    fn deep_trees_take_the_large_stack_and_still_find_the_closest_hit() {
        let tris = nested_triangles(120);
        let bvh = Bvh::build(&tris);
        assert!(bvh.stack_needed > SMALL_STACK, "{}", bvh.stack_needed);
        assert!(bvh.stack_needed <= LARGE_STACK, "{}", bvh.stack_needed);
        let mut hits = 0;
        for i in 0..50 {
            let x = 1.3f32.powi(i) * 0.1;
            for dir in [Vec3::Z, -Vec3::Z, Vec3::new(0.1, 0.05, 1.0)] {
                let origin = Vec3::new(x, 0.3 * x, if dir.z > 0.0 { -1.0 } else { 5.0 });
                let ray = Ray { origin, dir };
                let got = bvh
                    .intersect(&ray, 0.0, f32::INFINITY)
                    .map(|h| (h.t, h.prim));
                assert_eq!(got, brute_force(&tris, &ray));
                assert_eq!(bvh.occluded(&ray, 0.0, f32::INFINITY), got.is_some());
                hits += got.is_some() as usize;
            }
        }
        assert!(hits > 100, "{hits}");
    }

    #[test]
    fn degenerate_rays_hit_nothing() {
        let bvh = Bvh::build(&[unit_triangle()]);
        for dir in [Vec3::ZERO, Vec3::NAN, Vec3::new(0.0, 0.0, f32::INFINITY)] {
            let ray = Ray {
                origin: Vec3::new(0.2, 0.2, 1.0),
                dir,
            };
            assert!(bvh.intersect(&ray, 0.0, f32::INFINITY).is_none());
            assert!(!bvh.occluded(&ray, 0.0, f32::INFINITY));
        }
    }

    #[test]
    fn axis_parallel_rays_in_a_box_plane_still_hit() {
        // The triangle's box is flat in z and the ray runs inside that plane's edge.
        let bvh = Bvh::build(&[unit_triangle()]);
        let ray = Ray {
            origin: Vec3::new(-1.0, 0.0, 0.0),
            dir: Vec3::X,
        };
        // Grazing along an edge is a zero-determinant case: it must not panic; either answer
        // is acceptable, but a ray across the face must hit.
        let _ = bvh.intersect(&ray, 0.0, f32::INFINITY);
        let across = Ray {
            origin: Vec3::new(0.25, 0.25, -1.0),
            dir: Vec3::Z,
        };
        assert!(bvh.occluded(&across, 0.0, f32::INFINITY));
    }
}
