//! The BVH that every ray of the bake is traced against: a 4-wide bounding volume hierarchy over
//! triangles, built by binned SAH and traversed with a watertight ray–triangle test.
//!
//! Design, and why:
//! - **Build**: a binary tree by binned SAH (`SAH_BINS` bins over the centroid bounds of each
//!   node, all three axes, leaves of at most `MAX_LEAF_PRIMS`), split recursively with
//!   `rayon::join` above `PARALLEL_MIN_PRIMS` primitives. Every decision depends on the
//!   primitives only (partitions are stable, ties broken by input index), and the subtrees are
//!   flattened serially afterwards, so the result is bit-identical for any thread count.
//!   From depth `MEDIAN_SPLIT_DEPTH` on the builder stops trusting SAH and splits at the object
//!   median, which bounds the depth (and so the fixed traversal stack) for any input.
//! - **Layout**: the binary tree is collapsed into 4-wide nodes (128 bytes, cache-line aligned)
//!   whose child boxes are stored as structure-of-arrays in glam `Vec4`s, so one node visit
//!   tests four boxes with SSE operations (safe code: glam owns the intrinsics). Leaves live in
//!   the parent's child slots; their triangles are copied into one contiguous array in leaf
//!   order, so a leaf is one linear read. Nodes are stored depth-first from the root at index 0.
//! - **Traversal**: an explicit stack on the call stack (no allocation per ray; 64 entries
//!   unless the tree is unusually deep, because clearing the stack is a per-ray cost). The
//!   nearest hit child is visited next, the others are pushed far-to-near, and entries whose
//!   entry distance is beyond the current closest hit are dropped when popped. Box tests select near/far planes by the sign
//!   of the inverse direction and widen the far distance by `1 + 2γ₃` (Ize 2013), so rounding
//!   never culls a box that a grazing ray touches. A zero direction component gives an infinite
//!   inverse; the one NaN that can then appear (`0 · ∞`, a ray lying in a box's face plane) is
//!   dropped by `f32::min`/`max`, which return the other operand, so that axis does not cull.
//!   (Replacing zeros by a tiny value instead would cull boxes whose face contains the ray, and
//!   leak rays along axis-aligned edges.)
//! - **Triangles**: the watertight test of Woop, Benthin and Wald (JCGT 2013): vertices are
//!   translated to the ray origin, sheared and permuted so the ray is the +z axis, and the three
//!   2D edge functions decide the hit; a shared edge gets exactly negated edge values in both
//!   triangles, and the sign of each is exact (or zero, which is then recomputed with exact f64
//!   products of the same sheared f32 coordinates, as the paper prescribes), so a ray through an
//!   edge or a vertex can never pass between the triangles that share it. Rust never contracts
//!   `a·b - c·d` into an FMA, which this relies on. The permutation axis is a const
//!   generic, so the permutation is free in the inner loop.
//! - **Bad input**: triangles with a non-finite vertex or exactly zero area are left out at build
//!   time (they could never be hit in exact arithmetic), so they never hit and never crash.
//!   Rays with a zero or non-finite direction hit nothing.
//!
//! Why not the `obvhs` crate (CWBVH): its triangle test is Möller–Trumbore, which is not
//! watertight (its source says so), and on the `bench rays` scene (102k triangles, incoherent
//! rays, one thread, same process, same rays) this BVH measured 3.6–4.0 Mrays per CPU-second
//! against obvhs 0.4's 3.3–3.6 on this shared 2-core machine, so wrapping it would buy nothing.

use glam::{Vec3, Vec4};
use rayon::prelude::*;

/// A ray `origin + t·dir`; `dir` need not be unit length (then `t` is in units of `|dir|`).
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

/// A ray–triangle hit: distance `t` along the ray, the triangle's index in the slice given to
/// [`Bvh::build`], and barycentrics with `P = (1-u-v)·v0 + u·v1 + v·v2`.
#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f32,
    pub prim: u32,
    pub u: f32,
    pub v: f32,
}

/// SAH bins per axis and node.
const SAH_BINS: usize = 16;
/// SAH cost of one node visit, relative to one triangle test.
const SAH_TRAVERSAL_COST: f32 = 1.0;
/// Largest leaf the SAH may choose; larger sets are always split.
const MAX_LEAF_PRIMS: usize = 4;
/// Nodes with at least this many primitives build their two subtrees in parallel.
const PARALLEL_MIN_PRIMS: usize = 4096;
/// From this depth on the builder splits at the object median, so the tree depth stays below
/// `MEDIAN_SPLIT_DEPTH + log2(n)`.
const MEDIAN_SPLIT_DEPTH: usize = 40;
/// Traversal stack entries for any tree. Each 4-wide level pushes at most 3 entries net, and the
/// depth is at most `MEDIAN_SPLIT_DEPTH + 32` for `u32` primitive counts: `3·72 + 1 < 256`.
const LARGE_STACK: usize = 256;
/// The stack used when the tree is shallow enough (`3·depth + 1 ≤ 64`, i.e. depth ≤ 21, which
/// SAH trees of millions of triangles are): clearing 256 entries per ray cost a fifth of the
/// traversal time.
const SMALL_STACK: usize = 64;
/// `1 + 2γ₃` with `γₙ = nε/(1-nε)`: widening the far box distance by this keeps the slab test
/// conservative under f32 rounding (Ize, "Robust BVH Ray Traversal", JCGT 2013).
const FAR_WIDENING: f32 = 1.0 + 2.0 * (3.0 * f32::EPSILON * 0.5) / (1.0 - 3.0 * f32::EPSILON * 0.5);

/// An axis-aligned box; the empty box has `min = +∞, max = -∞`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Aabb {
    min: Vec3,
    max: Vec3,
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        min: Vec3::INFINITY,
        max: Vec3::NEG_INFINITY,
    };

    fn of_triangle(tri: &[Vec3; 3]) -> Aabb {
        Aabb {
            min: tri[0].min(tri[1]).min(tri[2]),
            max: tri[0].max(tri[1]).max(tri[2]),
        }
    }

    fn union(self, other: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    fn grow(self, p: Vec3) -> Aabb {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// Half the surface area (the SAH only compares ratios); 0 for the empty box.
    fn half_area(self) -> f32 {
        let e = (self.max - self.min).max(Vec3::ZERO);
        e.x * e.y + e.y * e.z + e.z * e.x
    }
}

/// A triangle as the builder sees it: bounds, centroid and its index in the input.
#[derive(Clone, Copy, Debug)]
struct PrimRef {
    bounds: Aabb,
    centroid: Vec3,
    prim: u32,
}

/// The binary tree the builder produces before it is collapsed into 4-wide nodes.
enum BuildNode {
    /// `prims` is the range of the builder's primitive array (which ends in leaf order).
    Leaf {
        bounds: Aabb,
        prims: std::ops::Range<usize>,
    },
    Inner {
        bounds: Aabb,
        children: Box<[BuildNode; 2]>,
    },
}

impl BuildNode {
    fn bounds(&self) -> Aabb {
        match self {
            BuildNode::Leaf { bounds, .. } | BuildNode::Inner { bounds, .. } => *bounds,
        }
    }
}

/// One 4-wide node. Slot `i` is a leaf when `count[i] > 0` (triangles
/// `child[i] .. child[i] + count[i]` of the leaf-ordered array), an inner node `child[i]` when
/// `count[i] == 0`, and unused when its box is empty (an empty box is never hit). The bounds are
/// glam `Vec4`s, i.e. SSE registers, one per plane; aligned to a cache line.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
struct Node4 {
    min_x: Vec4,
    min_y: Vec4,
    min_z: Vec4,
    max_x: Vec4,
    max_y: Vec4,
    max_z: Vec4,
    child: [u32; 4],
    count: [u32; 4],
}

const _: () = assert!(std::mem::size_of::<Node4>() == 128);

impl Node4 {
    const EMPTY: Node4 = Node4 {
        min_x: Vec4::INFINITY,
        min_y: Vec4::INFINITY,
        min_z: Vec4::INFINITY,
        max_x: Vec4::NEG_INFINITY,
        max_y: Vec4::NEG_INFINITY,
        max_z: Vec4::NEG_INFINITY,
        child: [0; 4],
        count: [0; 4],
    };

    fn set_bounds(&mut self, slot: usize, b: Aabb) {
        self.min_x[slot] = b.min.x;
        self.min_y[slot] = b.min.y;
        self.min_z[slot] = b.min.z;
        self.max_x[slot] = b.max.x;
        self.max_y[slot] = b.max.y;
        self.max_z[slot] = b.max.z;
    }
}

/// A 4-wide BVH over triangles; see the module docs for the design.
pub struct Bvh {
    nodes: Vec<Node4>,
    /// Triangle vertices in leaf order.
    triangles: Vec<[Vec3; 3]>,
    /// Input index of each triangle in `triangles`.
    prim_ids: Vec<u32>,
    /// Number of triangles given to [`Bvh::build`], degenerate ones included.
    input_count: usize,
    /// Stack entries a traversal can need: `3·depth + 1` for `depth` levels of 4-wide nodes.
    stack_needed: usize,
}

impl Bvh {
    /// Builds the BVH; a triangle's `prim` in a [`Hit`] is its position in `triangles`.
    /// Degenerate triangles (zero area or a non-finite vertex) are accepted and never hit.
    pub fn build(triangles: &[[Vec3; 3]]) -> Bvh {
        let mut prims = valid_prim_refs(triangles);
        let root = if prims.is_empty() {
            None
        } else {
            Some(build_subtree(&mut prims, 0, 0))
        };
        let mut flat = Flattener {
            prims: &prims,
            input: triangles,
            nodes: Vec::new(),
            triangles: Vec::with_capacity(prims.len()),
            prim_ids: Vec::with_capacity(prims.len()),
            max_depth: 1,
        };
        match &root {
            Some(BuildNode::Inner { children, .. }) => {
                flat.emit(&collect_wide_children(children), 1);
            }
            Some(leaf) => {
                flat.emit(&[leaf], 1);
            }
            None => flat.nodes.push(Node4::EMPTY),
        }
        Bvh {
            nodes: flat.nodes,
            triangles: flat.triangles,
            prim_ids: flat.prim_ids,
            input_count: triangles.len(),
            stack_needed: 3 * flat.max_depth + 1,
        }
    }

    /// Number of triangles given to [`Bvh::build`] (degenerate ones included).
    pub fn triangle_count(&self) -> usize {
        self.input_count
    }

    /// Number of 4-wide nodes (at least 1: an empty BVH has one empty root).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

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

/// Everything about a ray that the traversal precomputes once.
struct RaySetup {
    origin: Vec3,
    /// Origin and `1 / dir` (infinite where a component is zero), per axis in all four lanes.
    origin_splat: [Vec4; 3],
    inv_dir_splat: [Vec4; 3],
    /// Whether `inv_dir` is negative per axis, i.e. the near plane is the box's max.
    negative: [bool; 3],
    /// Woop's dominant axis and shear constants: `S = (-d_x/d_z, -d_y/d_z, 1/d_z)` in the
    /// permuted frame.
    kz: usize,
    shear: Vec3,
}

impl RaySetup {
    /// `None` for a zero or non-finite direction, which hits nothing.
    fn new(ray: &Ray) -> Option<RaySetup> {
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
    fn slab_test(&self, node: &Node4, t_min: f32, t_far: f32) -> (Vec4, u32) {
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
    fn triangle<const KZ: usize>(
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

/// Primitive references for every triangle that can be hit: finite vertices, non-zero area.
fn valid_prim_refs(triangles: &[[Vec3; 3]]) -> Vec<PrimRef> {
    triangles
        .par_iter()
        .enumerate()
        .filter(|(_, tri)| is_hittable(tri))
        .map(|(index, tri)| {
            let bounds = Aabb::of_triangle(tri);
            PrimRef {
                bounds,
                centroid: (bounds.min + bounds.max) * 0.5,
                prim: index as u32,
            }
        })
        .collect()
}

/// Whether a triangle has finite vertices and a non-zero area (in f32).
fn is_hittable(tri: &[Vec3; 3]) -> bool {
    tri.iter().all(|v| v.is_finite()) && (tri[1] - tri[0]).cross(tri[2] - tri[0]) != Vec3::ZERO
}

/// Builds the binary subtree over `prims` (which it reorders into leaf order); `offset` is the
/// position of `prims[0]` in the whole primitive array.
fn build_subtree(prims: &mut [PrimRef], offset: usize, depth: usize) -> BuildNode {
    let bounds = prims.iter().fold(Aabb::EMPTY, |b, p| b.union(p.bounds));
    let leaf = || BuildNode::Leaf {
        bounds,
        prims: offset..offset + prims.len(),
    };
    if prims.len() == 1 {
        return leaf();
    }
    let left_len = match choose_split(prims, bounds, depth) {
        Split::Leaf => return leaf(),
        Split::Sah(split) => match partition(prims, |p| split.goes_left(p)) {
            // Only when the costs were not finite (overflowing areas); never leave a side empty.
            0 => median_split(prims, split.axis),
            n if n == prims.len() => median_split(prims, split.axis),
            n => n,
        },
        Split::Median(axis) => median_split(prims, axis),
    };
    let (left, right) = prims.split_at_mut(left_len);
    let right_offset = offset + left_len;
    let (left, right) = if left.len() + right.len() >= PARALLEL_MIN_PRIMS {
        rayon::join(
            || build_subtree(left, offset, depth + 1),
            || build_subtree(right, right_offset, depth + 1),
        )
    } else {
        (
            build_subtree(left, offset, depth + 1),
            build_subtree(right, right_offset, depth + 1),
        )
    };
    BuildNode::Inner {
        bounds,
        children: Box::new([left, right]),
    }
}

/// How the builder divides a node.
enum Split {
    Leaf,
    Sah(SahSplit),
    /// Object median along the axis (for deep nodes and for nodes whose centroids coincide).
    Median(usize),
}

/// An SAH split: primitives whose centroid falls in bins `< bin` along `axis` go left.
#[derive(Clone, Copy)]
struct SahSplit {
    axis: usize,
    bin: usize,
    centroid_min: f32,
    bin_scale: f32,
}

impl SahSplit {
    #[inline]
    fn goes_left(&self, p: &PrimRef) -> bool {
        bin_index(p.centroid[self.axis], self.centroid_min, self.bin_scale) < self.bin
    }
}

/// The bin of a centroid coordinate; the same function bins and partitions, so both agree.
#[inline]
fn bin_index(c: f32, min: f32, scale: f32) -> usize {
    (((c - min) * scale) as usize).min(SAH_BINS - 1)
}

/// Chooses how to divide `prims` (at least two): the cheapest binned-SAH split, or a leaf when
/// that is cheaper and small enough, or the median where SAH is not to be trusted.
fn choose_split(prims: &[PrimRef], bounds: Aabb, depth: usize) -> Split {
    let centroids = prims.iter().fold(Aabb::EMPTY, |b, p| b.grow(p.centroid));
    let extent = centroids.max - centroids.min;
    let widest = extent.max_position();
    if depth >= MEDIAN_SPLIT_DEPTH || extent[widest] <= 0.0 {
        return if prims.len() <= MAX_LEAF_PRIMS {
            Split::Leaf
        } else {
            Split::Median(widest)
        };
    }
    let mut best: Option<(f32, SahSplit)> = None;
    for axis in 0..3 {
        if extent[axis] <= 0.0 {
            continue;
        }
        let bin_scale = SAH_BINS as f32 / extent[axis] * (1.0 - f32::EPSILON);
        let (bin, cost) = best_bin_on_axis(prims, axis, centroids.min[axis], bin_scale);
        if best.is_none_or(|(best_cost, _)| cost < best_cost) {
            let split = SahSplit {
                axis,
                bin,
                centroid_min: centroids.min[axis],
                bin_scale,
            };
            best = Some((cost, split));
        }
    }
    let Some((split_area_cost, split)) = best else {
        return Split::Median(widest);
    };
    let split_cost =
        SAH_TRAVERSAL_COST + split_area_cost / bounds.half_area().max(f32::MIN_POSITIVE);
    if prims.len() <= MAX_LEAF_PRIMS && prims.len() as f32 <= split_cost {
        Split::Leaf
    } else {
        Split::Sah(split)
    }
}

/// Bins the centroids along `axis` and sweeps the bin boundaries; returns the best boundary
/// (1..SAH_BINS) and its cost `A_left·n_left + A_right·n_right`.
fn best_bin_on_axis(prims: &[PrimRef], axis: usize, min: f32, scale: f32) -> (usize, f32) {
    let mut bin_bounds = [Aabb::EMPTY; SAH_BINS];
    let mut bin_counts = [0u32; SAH_BINS];
    for p in prims {
        let bin = bin_index(p.centroid[axis], min, scale);
        bin_bounds[bin] = bin_bounds[bin].union(p.bounds);
        bin_counts[bin] += 1;
    }
    // right_cost[i]: cost of bins i.. on the right side.
    let mut right_cost = [0.0f32; SAH_BINS];
    let (mut acc_bounds, mut acc_count) = (Aabb::EMPTY, 0u32);
    for i in (1..SAH_BINS).rev() {
        acc_bounds = acc_bounds.union(bin_bounds[i]);
        acc_count += bin_counts[i];
        right_cost[i] = acc_bounds.half_area() * acc_count as f32;
    }
    let (mut acc_bounds, mut acc_count) = (Aabb::EMPTY, 0u32);
    let mut best = (1, f32::INFINITY);
    for i in 1..SAH_BINS {
        acc_bounds = acc_bounds.union(bin_bounds[i - 1]);
        acc_count += bin_counts[i - 1];
        let cost = acc_bounds.half_area() * acc_count as f32 + right_cost[i];
        let both_sides_used = acc_count > 0 && (acc_count as usize) < prims.len();
        if both_sides_used && cost < best.1 {
            best = (i, cost);
        }
    }
    best
}

/// Moves the primitives for which `goes_left` holds to the front (keeping a deterministic
/// order) and returns how many there are.
fn partition(prims: &mut [PrimRef], goes_left: impl Fn(&PrimRef) -> bool) -> usize {
    let mut left = 0;
    for i in 0..prims.len() {
        if goes_left(&prims[i]) {
            prims.swap(left, i);
            left += 1;
        }
    }
    left
}

/// Splits at the object median along `axis` (ties broken by input index) and returns the left
/// size.
fn median_split(prims: &mut [PrimRef], axis: usize) -> usize {
    let mid = prims.len() / 2;
    prims.select_nth_unstable_by(mid, |a, b| {
        a.centroid[axis]
            .total_cmp(&b.centroid[axis])
            .then(a.prim.cmp(&b.prim))
    });
    mid
}

/// Up to four nodes that replace a binary inner node's two children in the 4-wide tree: the
/// inner child with the largest surface area is opened until there are four.
fn collect_wide_children(children: &[BuildNode; 2]) -> Vec<&BuildNode> {
    let mut wide: Vec<&BuildNode> = children.iter().collect();
    while wide.len() < 4 {
        let largest_inner = wide
            .iter()
            .enumerate()
            .filter(|(_, n)| matches!(n, BuildNode::Inner { .. }))
            .max_by(|(_, a), (_, b)| a.bounds().half_area().total_cmp(&b.bounds().half_area()))
            .map(|(i, _)| i);
        let Some(index) = largest_inner else { break };
        let BuildNode::Inner { children, .. } = wide.remove(index) else {
            break;
        };
        wide.splice(index..index, children.iter());
    }
    wide
}

/// Writes the 4-wide nodes depth-first and the triangles in leaf order.
struct Flattener<'a> {
    prims: &'a [PrimRef],
    input: &'a [[Vec3; 3]],
    nodes: Vec<Node4>,
    triangles: Vec<[Vec3; 3]>,
    prim_ids: Vec<u32>,
    /// Levels of 4-wide nodes seen so far (the root is level 1).
    max_depth: usize,
}

impl Flattener<'_> {
    /// Emits one 4-wide node at level `depth` over `children` (at most four) and returns its
    /// index.
    fn emit(&mut self, children: &[&BuildNode], depth: usize) -> u32 {
        self.max_depth = self.max_depth.max(depth);
        let index = self.nodes.len();
        self.nodes.push(Node4::EMPTY);
        let mut node = Node4::EMPTY;
        for (slot, child) in children.iter().enumerate() {
            node.set_bounds(slot, child.bounds());
            match child {
                BuildNode::Leaf { prims, .. } => {
                    node.child[slot] = self.triangles.len() as u32;
                    node.count[slot] = prims.len() as u32;
                    for p in &self.prims[prims.clone()] {
                        self.triangles.push(self.input[p.prim as usize]);
                        self.prim_ids.push(p.prim);
                    }
                }
                BuildNode::Inner { children, .. } => {
                    node.child[slot] = self.emit(&collect_wide_children(children), depth + 1);
                }
            }
        }
        self.nodes[index] = node;
        index as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_triangle() -> [Vec3; 3] {
        [Vec3::ZERO, Vec3::X, Vec3::Y]
    }

    #[test]
    fn nodes_are_two_cache_lines() {
        assert_eq!(std::mem::size_of::<Node4>(), 128);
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
    fn node_arrays_are_identical_for_any_thread_count() {
        let tris: Vec<[Vec3; 3]> = (0..20_000)
            .map(|i| {
                let h = |d: u64| crate::math::unit_f32(crate::math::hash_words(&[i, d]));
                let c = Vec3::new(h(0), h(1), h(2)) * 10.0;
                [
                    c,
                    c + Vec3::new(h(3), 0.0, h(4)),
                    c + Vec3::new(0.0, h(5), h(6)),
                ]
            })
            .collect();
        let build_on = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("thread pool");
            pool.install(|| Bvh::build(&tris))
        };
        let (one, two) = (build_on(1), build_on(2));
        assert!(one.nodes.len() > 1000);
        assert!(one.nodes == two.nodes, "node arrays differ");
        assert_eq!(one.prim_ids, two.prim_ids);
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
