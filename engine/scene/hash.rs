//! A content hash of everything in a scene that changes its light: geometry, materials,
//! textures, lights and the environment (not names or cameras). Bakes record it so a resumed or merged bake, or
//! a cached `.slf`, is refused for a different scene.

use super::{AlphaMode, Material, Scene, TextureRef};
use crate::math::hash_words;

/// Accumulates words into one order-sensitive hash.
struct Hasher(u64);

impl Hasher {
    fn word(&mut self, w: u64) {
        self.0 = hash_words(&[self.0, w]);
    }
    fn f32s(&mut self, values: impl IntoIterator<Item = f32>) {
        for v in values {
            self.word(u64::from(v.to_bits()));
        }
    }
    fn texture_ref(&mut self, t: &Option<TextureRef>) {
        match t {
            None => self.word(u64::MAX),
            Some(t) => {
                self.word(t.texture as u64);
                self.word(u64::from(t.texcoord));
                self.f32s(t.transform.to_cols_array());
            }
        }
    }
    fn material(&mut self, m: &Material) {
        self.f32s(m.base_color.to_array());
        self.f32s([
            m.metallic,
            m.roughness,
            m.normal_scale,
            m.ior,
            m.specular,
            m.transmission,
        ]);
        self.f32s(m.emissive.to_array());
        self.f32s(m.specular_color.to_array());
        self.word(u64::from(m.double_sided));
        // Opaque adds nothing, so the hashes of scenes without alpha stay what they were.
        match m.alpha_mode {
            AlphaMode::Opaque => {}
            AlphaMode::Mask(cutoff) => {
                self.word(1);
                self.f32s([cutoff]);
            }
            AlphaMode::Blend => self.word(2),
        }
        for t in m.textures() {
            self.texture_ref(t);
        }
    }
}

impl Scene {
    /// The content hash (see the module docs).
    pub fn content_hash(&self) -> u64 {
        let mut h = Hasher(0x5346_4C56_4B00_0001);
        for s in &self.shapes {
            h.word(s.material as u64);
            h.f32s(s.positions.iter().flat_map(|p| p.to_array()));
            h.f32s(s.normals.iter().flat_map(|p| p.to_array()));
            h.f32s(s.tangents.iter().flat_map(|p| p.to_array()));
            h.f32s(s.uv0.iter().flat_map(|p| p.to_array()));
            h.f32s(s.uv1.iter().flat_map(|p| p.to_array()));
            for t in &s.triangles {
                h.word(u64::from(t[0]) | u64::from(t[1]) << 32);
                h.word(u64::from(t[2]));
            }
        }
        for m in &self.materials {
            h.material(m);
        }
        for t in &self.textures {
            h.word(u64::from(t.width) << 32 | u64::from(t.height));
            h.f32s(t.texels.iter().flat_map(|p| p.to_array()));
            h.word(u64::from(t.linear));
            h.word(t.wrap.iter().fold(0, |a, w| a * 4 + *w as u64));
        }
        for l in &self.lights {
            h.word(match l.kind {
                super::LightKind::Point => 1,
                super::LightKind::Spot { .. } => 2,
                super::LightKind::Directional => 3,
            });
            if let super::LightKind::Spot {
                inner_cone,
                outer_cone,
            } = l.kind
            {
                h.f32s([inner_cone, outer_cone]);
            }
            h.f32s(l.position.to_array());
            h.f32s(l.direction.to_array());
            h.f32s(l.intensity.to_array());
            h.f32s([l.range.unwrap_or(-1.0)]);
        }
        // Only a scene with an environment hashes one, so every scene without keeps the hash
        // (and the cache keys and bakes) it had before environments existed.
        match &self.environment {
            None => {}
            Some(super::Environment::Uniform(l)) => {
                h.word(0xE1);
                h.f32s(l.to_array());
            }
            Some(super::Environment::Map(m)) => {
                h.word(0xE2);
                h.word(u64::from(m.width) << 32 | u64::from(m.height));
                h.f32s(m.texels.iter().flat_map(|t| t.to_array()));
            }
        }
        h.0
    }
}
