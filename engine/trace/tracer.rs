//! Rays against the scene: one BVH over every shape's triangles, and the surface
//! description at a hit (position, normals, texture coordinates) shared by the path tracer,
//! the position maps' sample points and the probe.
//!
//! Alpha ([`AlphaMode`]): hits on a MASK or BLEND shape are alpha-tested, both for the closest
//! hit and for shadow rays, by tracing on past a hit that does not cover (the next hit lies
//! strictly farther along the ray, so the walk ends). A scene without such shapes keeps the
//! BVH's any-hit query for shadow rays. BLEND coverage is a hash of the ray (origin and
//! direction bits) and the triangle: the same ray always gets the same answer, and the ray is
//! itself a pure function of (seed, point, direction, sample, dimension).

use crate::math::{hash_words, unit_f32};
use crate::scene::bvh::{Bvh, Ray};
use crate::scene::{AlphaMode, Scene, Shape};
use glam::{Vec2, Vec3, Vec4};

/// A point on a shape's surface.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceHit {
    pub shape: u32,
    pub triangle: u32,
    /// Weights of vertices 1 and 2.
    pub barycentric: Vec2,
    pub position: Vec3,
    /// Unit normal of the triangle's winding (counter-clockwise front).
    pub geometric_normal: Vec3,
    /// Unit interpolated shading normal, flipped to the geometric normal's side.
    pub shading_normal: Vec3,
    pub uv0: Vec2,
    pub uv1: Vec2,
    /// Interpolated tangent with handedness, when the shape has tangents.
    pub tangent: Option<Vec4>,
    /// Distance along the ray that found it (0 for points not found by a ray).
    pub t: f32,
}

impl SurfaceHit {
    /// The hit's coordinate in the lightmap UV set the bake parameterises over
    /// ([`Shape::lightmap_uvs`]: `TEXCOORD_1` if the shape has it, else `TEXCOORD_0`), where
    /// light-field lookups address the shape's maps. `shape` is the hit's shape.
    pub fn lightmap_uv(&self, shape: &Shape) -> Vec2 {
        if shape.uv1.is_empty() {
            self.uv0
        } else {
            self.uv1
        }
    }
}

/// The scene with its BVH; `prims[i]` is the (shape, triangle) of BVH primitive `i`.
pub struct Tracer<'s> {
    pub scene: &'s Scene,
    bvh: Bvh,
    prims: Vec<(u32, u32)>,
    /// Per shape: whether its material's alpha mode is MASK or BLEND (hits are alpha-tested).
    cutout: Vec<bool>,
    /// Whether any shape is alpha-tested (else shadow rays use the BVH's any-hit query).
    any_cutout: bool,
    /// Ray-origin offset scale: 1e-5 of the scene's extent (at least 1e-6).
    epsilon: f32,
}

impl<'s> Tracer<'s> {
    pub fn new(scene: &'s Scene) -> Self {
        let mut triangles = Vec::new();
        let mut prims = Vec::new();
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for (s, shape) in scene.shapes.iter().enumerate() {
            for t in 0..shape.triangles.len() {
                let tri = shape.triangle(t);
                for p in tri {
                    lo = lo.min(p);
                    hi = hi.max(p);
                }
                triangles.push(tri);
                prims.push((s as u32, t as u32));
            }
        }
        let extent = if prims.is_empty() {
            1.0
        } else {
            (hi - lo).max_element()
        };
        let cutout: Vec<bool> = scene
            .shapes
            .iter()
            .map(|s| scene.materials[s.material].alpha_mode != AlphaMode::Opaque)
            .collect();
        let any_cutout = cutout.contains(&true);
        Self {
            scene,
            bvh: Bvh::build(&triangles),
            prims,
            cutout,
            any_cutout,
            epsilon: (extent * 1e-5).max(1e-6),
        }
    }

    /// The scene's ray-offset scale (see [`Self::spawn`]).
    pub fn epsilon(&self) -> f32 {
        self.epsilon
    }

    /// The closest surface along `ray` within (0, t_max) that covers the ray (alpha, module
    /// docs).
    pub fn intersect(&self, ray: &Ray, t_max: f32) -> Option<SurfaceHit> {
        let mut t_min = 0.0;
        loop {
            let hit = self.bvh.intersect(ray, t_min, t_max)?;
            let (shape, triangle) = self.prims[hit.prim as usize];
            let mut surface = self.surface(shape, triangle, Vec2::new(hit.u, hit.v));
            surface.t = hit.t;
            if !self.cutout[shape as usize] || self.covers(ray, &surface) {
                return Some(surface);
            }
            t_min = hit.t;
        }
    }

    /// Whether anything blocks the segment from `from` (a surface point, offset already) to
    /// `to`, excluding its ends; holes in MASK and BLEND shapes let the ray through.
    pub fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        if self.any_cutout {
            self.intersect(ray, t_max).is_some()
        } else {
            self.bvh.occluded(ray, 0.0, t_max)
        }
    }

    /// Whether the alpha-tested `hit` covers `ray`: base-colour alpha (factor × texture)
    /// against the cutoff (MASK) or a hash of the ray and triangle (BLEND).
    fn covers(&self, ray: &Ray, hit: &SurfaceHit) -> bool {
        let m = &self.scene.materials[self.scene.shapes[hit.shape as usize].material];
        let texture = m.base_color_texture.map_or(1.0, |t| {
            self.scene.textures[t.texture]
                .sample(t.uv(hit.uv0, hit.uv1))
                .w
        });
        let alpha = m.base_color.w * texture;
        match m.alpha_mode {
            AlphaMode::Opaque => true,
            AlphaMode::Mask(cutoff) => alpha >= cutoff,
            AlphaMode::Blend => {
                let bits = |v: Vec3| v.to_array().map(|c| u64::from(c.to_bits()));
                let [ox, oy, oz] = bits(ray.origin);
                let [dx, dy, dz] = bits(ray.dir);
                let h = hash_words(&[
                    ox,
                    oy,
                    oz,
                    dx,
                    dy,
                    dz,
                    hit.shape.into(),
                    hit.triangle.into(),
                ]);
                unit_f32(h) < alpha
            }
        }
    }

    /// A ray leaving surface point `hit` in direction `dir`, its origin offset along the
    /// geometric normal to the side `dir` goes, so it does not hit its own triangle.
    pub fn spawn(&self, hit: &SurfaceHit, dir: Vec3) -> Ray {
        let side = if dir.dot(hit.geometric_normal) >= 0.0 {
            1.0
        } else {
            -1.0
        };
        let scale = self.epsilon * (1.0 + hit.position.abs().max_element() * 1e-2);
        Ray {
            origin: hit.position + hit.geometric_normal * (side * scale),
            dir,
        }
    }

    /// The surface of triangle `triangle` of shape `shape` at barycentric (u, v).
    pub fn surface(&self, shape: u32, triangle: u32, barycentric: Vec2) -> SurfaceHit {
        let s = &self.scene.shapes[shape as usize];
        let [i0, i1, i2] = s.triangles[triangle as usize].map(|i| i as usize);
        let (u, v) = (barycentric.x, barycentric.y);
        let w = 1.0 - u - v;
        let lerp3 = |a: &[Vec3]| a[i0] * w + a[i1] * u + a[i2] * v;
        let lerp2 = |a: &[Vec2]| {
            if a.is_empty() {
                Vec2::ZERO
            } else {
                a[i0] * w + a[i1] * u + a[i2] * v
            }
        };
        let position = lerp3(&s.positions);
        let [p0, p1, p2] = [i0, i1, i2].map(|i| s.positions[i]);
        let geometric_normal = (p1 - p0).cross(p2 - p0).normalize_or_zero();
        let mut shading_normal = lerp3(&s.normals).normalize_or(geometric_normal);
        if shading_normal.dot(geometric_normal) < 0.0 {
            shading_normal = -shading_normal;
        }
        let tangent = (!s.tangents.is_empty())
            .then(|| s.tangents[i0] * w + s.tangents[i1] * u + s.tangents[i2] * v);
        SurfaceHit {
            shape,
            triangle,
            barycentric,
            position,
            geometric_normal,
            shading_normal,
            uv0: lerp2(&s.uv0),
            uv1: lerp2(&s.uv1),
            tangent,
            t: 0.0,
        }
    }
}
