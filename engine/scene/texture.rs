//! Texture lookup as glTF defines it, so the bake, the offline renderer and the tests agree on
//! what a material's texture holds at a UV.
//!
//! Conventions: UV (0,0) is the top-left corner of the image (its first row); texel `(i, j)`
//! covers `[i, i+1] × [j, j+1]` in texel units, so its centre sits at half-integers. Bilinear
//! lookup blends the four texels whose centres surround the point, wrapping each axis by its own
//! mode; nearest lookup takes the texel that contains the point. There are no mipmaps: the bake
//! samples textures at their own resolution or finer.
//!
//! Colour textures are stored sRGB-decoded (exact sRGB EOTF, [`srgb_to_linear`]); the exporter
//! encodes them again with [`linear_to_srgb`].

use glam::{Vec2, Vec4};

use super::{Texture, TextureRef, Wrap};

impl Texture {
    /// The filtered texel value at `uv` (texture coordinates after any transform), by the
    /// texture's filter and wrap modes. A texture without texels reads as opaque white, the
    /// neutral value for every factor it multiplies.
    pub fn sample(&self, uv: Vec2) -> Vec4 {
        if self.width == 0 || self.height == 0 || self.texels.is_empty() {
            return Vec4::ONE;
        }
        let x = uv.x * self.width as f32;
        let y = uv.y * self.height as f32;
        if self.linear {
            self.sample_bilinear(x, y)
        } else {
            self.texel(x.floor() as i64, y.floor() as i64)
        }
    }

    /// Bilinear blend of the four texels around texel-space point `(x, y)`.
    fn sample_bilinear(&self, x: f32, y: f32) -> Vec4 {
        let (x, y) = (x - 0.5, y - 0.5);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        // `as` saturates huge and maps NaN to 0; saturating steps keep that panic-free.
        let (i, j) = (x0 as i64, y0 as i64);
        let (i1, j1) = (i.saturating_add(1), j.saturating_add(1));
        let top = self.texel(i, j).lerp(self.texel(i1, j), fx);
        let bottom = self.texel(i, j1).lerp(self.texel(i1, j1), fx);
        top.lerp(bottom, fy)
    }

    /// The texel at integer coordinates, wrapped per axis.
    fn texel(&self, i: i64, j: i64) -> Vec4 {
        let column = wrap_index(i, self.width, self.wrap[0]);
        let row = wrap_index(j, self.height, self.wrap[1]);
        self.texels
            .get(row * self.width as usize + column)
            .copied()
            .unwrap_or(Vec4::ONE)
    }
}

/// Maps an integer texel coordinate into `0..size` by the wrap mode (`size > 0`).
fn wrap_index(i: i64, size: u32, wrap: Wrap) -> usize {
    let n = i64::from(size);
    let wrapped = match wrap {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::ClampToEdge => i.clamp(0, n - 1),
        Wrap::MirroredRepeat => {
            let period = i.rem_euclid(2 * n);
            if period < n {
                period
            } else {
                2 * n - 1 - period
            }
        }
    };
    wrapped as usize
}

impl TextureRef {
    /// The texture coordinates for a point with UV sets `uv0` and `uv1`: picks the set named by
    /// `texcoord` (set 1 when it is 1, else set 0) and applies the `KHR_texture_transform`.
    pub fn uv(&self, uv0: Vec2, uv1: Vec2) -> Vec2 {
        let uv = if self.texcoord == 1 { uv1 } else { uv0 };
        self.transform.transform_point2(uv)
    }
}

/// The exact sRGB EOTF: encoded value in [0, 1] → linear.
pub fn srgb_to_linear(encoded: f32) -> f32 {
    if encoded <= 0.04045 {
        encoded / 12.92
    } else {
        ((encoded + 0.055) / 1.055).powf(2.4)
    }
}

/// The inverse of [`srgb_to_linear`]: linear value → encoded value (clamped to [0, 1]).
pub fn linear_to_srgb(linear: f32) -> f32 {
    let linear = linear.clamp(0.0, 1.0);
    if linear <= 0.0031308 {
        linear * 12.92
    } else {
        1.055 * linear.powf(1.0 / 2.4) - 0.055
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Affine2;

    fn texture_2x2(linear: bool, wrap: Wrap) -> Texture {
        Texture {
            name: "t".into(),
            width: 2,
            height: 2,
            texels: vec![
                Vec4::splat(0.0),
                Vec4::splat(1.0),
                Vec4::splat(2.0),
                Vec4::splat(3.0),
            ],
            wrap: [wrap; 2],
            linear,
        }
    }

    #[test]
    fn texel_centres_return_texels() {
        let t = texture_2x2(true, Wrap::ClampToEdge);
        assert_eq!(t.sample(Vec2::new(0.25, 0.25)), Vec4::splat(0.0));
        assert_eq!(t.sample(Vec2::new(0.75, 0.25)), Vec4::splat(1.0));
        assert_eq!(t.sample(Vec2::new(0.25, 0.75)), Vec4::splat(2.0));
        assert_eq!(t.sample(Vec2::new(0.75, 0.75)), Vec4::splat(3.0));
    }

    #[test]
    fn bilinear_blends_between_centres() {
        let t = texture_2x2(true, Wrap::ClampToEdge);
        assert_eq!(t.sample(Vec2::new(0.5, 0.5)), Vec4::splat(1.5));
        assert_eq!(t.sample(Vec2::new(0.5, 0.25)), Vec4::splat(0.5));
        // Clamped beyond the last centre.
        assert_eq!(t.sample(Vec2::new(0.0, 0.0)), Vec4::splat(0.0));
        assert_eq!(t.sample(Vec2::new(1.0, 1.0)), Vec4::splat(3.0));
    }

    #[test]
    fn repeat_blends_across_the_edge() {
        let t = texture_2x2(true, Wrap::Repeat);
        // Halfway between texel 1 (right) and texel 0 (wrapped left) on the top row.
        assert_eq!(t.sample(Vec2::new(1.0, 0.25)), Vec4::splat(0.5));
        assert_eq!(t.sample(Vec2::new(1.25, 0.25)), Vec4::splat(0.0));
    }

    #[test]
    fn wrap_modes_map_indices() {
        assert_eq!(wrap_index(-1, 4, Wrap::Repeat), 3);
        assert_eq!(wrap_index(5, 4, Wrap::Repeat), 1);
        assert_eq!(wrap_index(-1, 4, Wrap::ClampToEdge), 0);
        assert_eq!(wrap_index(9, 4, Wrap::ClampToEdge), 3);
        assert_eq!(wrap_index(4, 4, Wrap::MirroredRepeat), 3);
        assert_eq!(wrap_index(-1, 4, Wrap::MirroredRepeat), 0);
        assert_eq!(wrap_index(8, 4, Wrap::MirroredRepeat), 0);
    }

    #[test]
    fn extreme_coordinates_do_not_panic() {
        for linear in [true, false] {
            let t = texture_2x2(linear, Wrap::MirroredRepeat);
            for uv in [
                Vec2::splat(f32::MAX),
                Vec2::splat(f32::MIN),
                Vec2::splat(f32::NAN),
            ] {
                t.sample(uv);
            }
        }
    }

    #[test]
    fn nearest_takes_the_containing_texel() {
        let t = texture_2x2(false, Wrap::Repeat);
        assert_eq!(t.sample(Vec2::new(0.49, 0.51)), Vec4::splat(2.0));
        assert_eq!(t.sample(Vec2::new(0.51, 0.49)), Vec4::splat(1.0));
        assert_eq!(t.sample(Vec2::new(-0.25, 0.25)), Vec4::splat(1.0));
    }

    #[test]
    fn srgb_known_values() {
        assert_eq!(srgb_to_linear(0.0), 0.0);
        assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-6);
        assert!((srgb_to_linear(0.04045) - 0.04045 / 12.92).abs() < 1e-9);
        // sRGB 128/255 is 0.2158605 linear.
        assert!((srgb_to_linear(128.0 / 255.0) - 0.215_860_5).abs() < 1e-6);
        assert!((srgb_to_linear(0.5) - 0.214_041_1).abs() < 1e-6);
        for k in 0..=255 {
            let encoded = k as f32 / 255.0;
            assert!((linear_to_srgb(srgb_to_linear(encoded)) - encoded).abs() < 1e-5);
        }
    }

    #[test]
    fn texture_ref_picks_the_set_and_transforms() {
        let r = TextureRef {
            texture: 0,
            texcoord: 1,
            transform: Affine2::from_translation(Vec2::new(0.5, 0.0)),
        };
        let uv = r.uv(Vec2::ZERO, Vec2::new(0.25, 0.5));
        assert_eq!(uv, Vec2::new(0.75, 0.5));
    }
}
