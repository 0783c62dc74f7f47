//! Materials evaluated at a surface point: textures applied to the glTF factors, the normal
//! map applied to the shading frame, giving the BSDF parameters and the emitted radiance.
//!
//! Both sides of every surface scatter light (the frame faces the side the outgoing direction
//! is on); emission leaves the front side only, or both for double-sided materials. This keeps
//! closed meshes and single quads (the Cornell box walls) free of light leaks.

use super::brdf::BsdfParams;
use super::tracer::SurfaceHit;
use crate::math::Frame;
use crate::scene::{Scene, TextureRef};
use glam::{Vec2, Vec3, Vec4};

/// What the path tracer needs at one surface point seen from direction `wo`.
#[derive(Clone, Copy, Debug)]
pub struct Shading {
    /// Shading frame, its normal on the side of `wo`.
    pub frame: Frame,
    /// Geometric normal on the side of `wo`.
    pub geometric_normal: Vec3,
    pub bsdf: BsdfParams,
    /// Radiance emitted towards `wo`.
    pub emitted: Vec3,
}

fn texel(scene: &Scene, texture: &Option<TextureRef>, uv0: Vec2, uv1: Vec2) -> Vec4 {
    match texture {
        Some(t) => scene.textures[t.texture].sample(t.uv(uv0, uv1)),
        None => Vec4::ONE,
    }
}

/// Evaluates the material of `hit` for outgoing direction `wo` (unit, world space).
pub fn shade(scene: &Scene, hit: &SurfaceHit, wo: Vec3) -> Shading {
    let shape = &scene.shapes[hit.shape as usize];
    let m = &scene.materials[shape.material];
    let (uv0, uv1) = (hit.uv0, hit.uv1);
    let front = wo.dot(hit.geometric_normal) >= 0.0;
    let flip = if front { 1.0 } else { -1.0 };
    let ng = hit.geometric_normal * flip;
    let mut n = hit.shading_normal * flip;
    if let (Some(normal_map), Some(tangent)) = (&m.normal_texture, hit.tangent) {
        let raw = texel(scene, &Some(*normal_map), uv0, uv1);
        n = apply_normal_map(raw, m.normal_scale, n, tangent * flip);
    }
    let base = m.base_color * texel(scene, &m.base_color_texture, uv0, uv1);
    let mr = texel(scene, &m.metallic_roughness_texture, uv0, uv1);
    let specular = m.specular * texel(scene, &m.specular_texture, uv0, uv1).w;
    let specular_color =
        m.specular_color * texel(scene, &m.specular_color_texture, uv0, uv1).truncate();
    let transmission = m.transmission * texel(scene, &m.transmission_texture, uv0, uv1).x;
    let emits = front || m.double_sided;
    let emitted = if emits && m.is_emissive() {
        m.emissive * texel(scene, &m.emissive_texture, uv0, uv1).truncate()
    } else {
        Vec3::ZERO
    };
    Shading {
        frame: Frame::from_normal(n),
        geometric_normal: ng,
        bsdf: BsdfParams {
            base_color: base.truncate(),
            metallic: (m.metallic * mr.z).clamp(0.0, 1.0),
            roughness: (m.roughness * mr.y).clamp(0.0, 1.0),
            ior: m.ior,
            specular: specular.clamp(0.0, 1.0),
            specular_color,
            transmission: transmission.clamp(0.0, 1.0),
        },
        emitted,
    }
}

/// Perturbs the shading normal `n` by a tangent-space normal-map texel (glTF: RGB in [0,1] →
/// [−1,1], x and y scaled by `scale`, bitangent = w · (n × t); `tangent` already flipped with
/// the frame).
fn apply_normal_map(raw: Vec4, scale: f32, n: Vec3, tangent: Vec4) -> Vec3 {
    let t = (tangent.truncate() - n * n.dot(tangent.truncate())).normalize_or_zero();
    if t == Vec3::ZERO {
        return n;
    }
    let b = n.cross(t) * tangent.w.signum();
    let local = Vec3::new(
        (2.0 * raw.x - 1.0) * scale,
        (2.0 * raw.y - 1.0) * scale,
        2.0 * raw.z - 1.0,
    );
    (t * local.x + b * local.y + n * local.z).normalize_or(n)
}
