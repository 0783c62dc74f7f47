//! What a material's metallic-roughness texture says about view dependence: the planner's
//! rules read one metallic and one roughness, and a texture can make a surface glossy where
//! its factors alone (roughness factor 1, say) look diffuse.
//!
//! The texels are combined with the factors as the shader does (roughness = factor × G,
//! metallic = factor × B) and summarised so that the glossy part of the surface decides:
//! - metallic: the [`METAL_QUANTILE`] quantile of the texels' metalness, so a surface counts
//!   as metal once ~1% of its texels are (a few metal rivets still reflect the room);
//! - roughness: the [`ROUGH_QUANTILE`] quantile of the texels' roughness, over the texels
//!   that reflect specularly (all of them when `specular` > 0, else the metallic ones), so
//!   the sharpest 10% of the lobes set the direction grid.
//!
//! Texels count equally (texture space, not surface area: a texture's layout is close enough
//! to its area for a choice between "one direction" and "a grid"). The result is a copy of
//! the material with those two values and a note for the plan.
#![forbid(unsafe_code)]

use crate::scene::{Material, Scene};

/// Quantile of the texels' metalness taken as the material's metallic.
pub const METAL_QUANTILE: f64 = 0.99;
/// Quantile of the specular texels' roughness taken as the material's roughness.
pub const ROUGH_QUANTILE: f64 = 0.10;

/// `m` with the metallic and roughness its metallic-roughness texture gives (module docs),
/// and a note saying so; `m` itself and `None` when it has no such texture.
pub fn effective(scene: &Scene, m: &Material) -> (Material, Option<String>) {
    let Some(texture) = m
        .metallic_roughness_texture
        .and_then(|t| scene.textures.get(t.texture))
    else {
        return (m.clone(), None);
    };
    if texture.texels.is_empty() {
        return (m.clone(), None);
    }
    let mut metal: Vec<f32> = texture.texels.iter().map(|t| m.metallic * t.z).collect();
    let metallic = quantile(&mut metal, METAL_QUANTILE);
    let mut rough: Vec<f32> = texture
        .texels
        .iter()
        .filter(|t| m.specular > 0.0 || m.metallic * t.z > 0.0)
        .map(|t| m.roughness * t.y)
        .collect();
    let roughness = if rough.is_empty() {
        m.roughness
    } else {
        quantile(&mut rough, ROUGH_QUANTILE)
    };
    let note = format!(
        "metallic {metallic:.3}, roughness {roughness:.3} from the metallic-roughness texture \
         {:?} ({}th percentile of metalness, {}th of the specular texels' roughness; factors {} \
         and {})",
        texture.name,
        (METAL_QUANTILE * 100.0).round(),
        (ROUGH_QUANTILE * 100.0).round(),
        m.metallic,
        m.roughness
    );
    let effective = Material {
        metallic,
        roughness,
        ..m.clone()
    };
    (effective, Some(note))
}

/// The `q` quantile (nearest rank) of `values`, which must not be empty; NaN sorts last.
/// Linear time (a selection, not a sort): a 4096² texture has 16M texels.
fn quantile(values: &mut [f32], q: f64) -> f32 {
    let rank = (((values.len() - 1) as f64 * q).round() as usize).min(values.len() - 1);
    *values.select_nth_unstable_by(rank, |a, b| a.total_cmp(b)).1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_nearest_rank() {
        let mut v: Vec<f32> = (0..=100).rev().map(|i| i as f32).collect();
        assert_eq!(quantile(&mut v, 0.1), 10.0);
        assert_eq!(quantile(&mut v, 0.99), 99.0);
        assert_eq!(quantile(&mut [3.0], 0.5), 3.0);
    }

    #[test]
    fn a_material_without_the_texture_is_left_as_it_is() {
        let m = Material::default();
        let (e, note) = effective(&Scene::default(), &m);
        assert!(note.is_none() && e.roughness == m.roughness && e.metallic == m.metallic);
    }
}
