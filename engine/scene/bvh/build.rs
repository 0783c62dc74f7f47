//! The builder: a binary tree by binned SAH (deterministic for any thread count), collapsed
//! into 4-wide nodes written depth-first with the triangles in leaf order.

use glam::Vec3;
use rayon::prelude::*;

use super::node::{Aabb, Node4};
use super::Bvh;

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

impl Bvh {
    /// Builds the BVH; a triangle's `prim` in a [`Hit`](super::Hit) is its position in `triangles`.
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
}
