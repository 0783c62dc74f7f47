//! The axis-aligned box and the 4-wide node layout that the builder writes and the traversal
//! reads.

use glam::{Vec3, Vec4};

/// An axis-aligned box; the empty box has `min = +∞, max = -∞`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Aabb {
    pub(super) min: Vec3,
    pub(super) max: Vec3,
}

impl Aabb {
    pub(super) const EMPTY: Aabb = Aabb {
        min: Vec3::INFINITY,
        max: Vec3::NEG_INFINITY,
    };

    pub(super) fn of_triangle(tri: &[Vec3; 3]) -> Aabb {
        Aabb {
            min: tri[0].min(tri[1]).min(tri[2]),
            max: tri[0].max(tri[1]).max(tri[2]),
        }
    }

    pub(super) fn union(self, other: Aabb) -> Aabb {
        Aabb {
            min: self.min.min(other.min),
            max: self.max.max(other.max),
        }
    }

    pub(super) fn grow(self, p: Vec3) -> Aabb {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }

    /// Half the surface area (the SAH only compares ratios); 0 for the empty box.
    pub(super) fn half_area(self) -> f32 {
        let e = (self.max - self.min).max(Vec3::ZERO);
        e.x * e.y + e.y * e.z + e.z * e.x
    }
}

/// One 4-wide node. Slot `i` is a leaf when `count[i] > 0` (triangles
/// `child[i] .. child[i] + count[i]` of the leaf-ordered array), an inner node `child[i]` when
/// `count[i] == 0`, and unused when its box is empty (an empty box is never hit). The bounds are
/// glam `Vec4`s, i.e. SSE registers, one per plane; aligned to a cache line.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(64))]
pub(super) struct Node4 {
    pub(super) min_x: Vec4,
    pub(super) min_y: Vec4,
    pub(super) min_z: Vec4,
    pub(super) max_x: Vec4,
    pub(super) max_y: Vec4,
    pub(super) max_z: Vec4,
    pub(super) child: [u32; 4],
    pub(super) count: [u32; 4],
}

const _: () = assert!(std::mem::size_of::<Node4>() == 128);

impl Node4 {
    pub(super) const EMPTY: Node4 = Node4 {
        min_x: Vec4::INFINITY,
        min_y: Vec4::INFINITY,
        min_z: Vec4::INFINITY,
        max_x: Vec4::NEG_INFINITY,
        max_y: Vec4::NEG_INFINITY,
        max_z: Vec4::NEG_INFINITY,
        child: [0; 4],
        count: [0; 4],
    };

    pub(super) fn set_bounds(&mut self, slot: usize, b: Aabb) {
        self.min_x[slot] = b.min.x;
        self.min_y[slot] = b.min.y;
        self.min_z[slot] = b.min.z;
        self.max_x[slot] = b.max.x;
        self.max_y[slot] = b.max.y;
        self.max_z[slot] = b.max.z;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nodes_are_two_cache_lines() {
        assert_eq!(std::mem::size_of::<Node4>(), 128);
    }
}
