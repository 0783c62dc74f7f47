//! Placeholder with the final API (brute force), replaced by the BVH branch.

use glam::Vec3;

#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

#[derive(Clone, Copy, Debug)]
pub struct Hit {
    pub t: f32,
    pub prim: u32,
    pub u: f32,
    pub v: f32,
}

pub struct Bvh {
    triangles: Vec<[Vec3; 3]>,
}

impl Bvh {
    pub fn build(triangles: &[[Vec3; 3]]) -> Bvh {
        Bvh {
            triangles: triangles.to_vec(),
        }
    }
    pub fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for (i, [a, b, c]) in self.triangles.iter().enumerate() {
            let e1 = *b - *a;
            let e2 = *c - *a;
            let p = ray.dir.cross(e2);
            let det = e1.dot(p);
            if det.abs() < 1e-12 {
                continue;
            }
            let s = ray.origin - *a;
            let u = s.dot(p) / det;
            let q = s.cross(e1);
            let v = ray.dir.dot(q) / det;
            let t = e2.dot(q) / det;
            if u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > t_min && t < best.map_or(t_max, |h| h.t)
            {
                best = Some(Hit {
                    t,
                    prim: i as u32,
                    u,
                    v,
                });
            }
        }
        best
    }
    pub fn occluded(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool {
        self.intersect(ray, t_min, t_max).is_some()
    }
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }
}
