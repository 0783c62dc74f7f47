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
//!
//! # Files
//!
//! `node` holds the box and the 4-wide node layout that both sides share; `build` the binned
//! SAH builder and the flattening into 4-wide nodes; `traverse` the stack traversal for closest
//! and any hits; `ray` the per-ray set-up, the slab test and the watertight triangle test.

use glam::Vec3;

mod build;
mod node;
mod ray;
mod traverse;

use node::Node4;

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
    /// Number of triangles given to [`Bvh::build`] (degenerate ones included).
    pub fn triangle_count(&self) -> usize {
        self.input_count
    }

    /// Number of 4-wide nodes (at least 1: an empty BVH has one empty root).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }
}
