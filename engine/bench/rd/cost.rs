//! What one compressed shape costs the raster renderer: the bytes of the images it holds on
//! the GPU and the texture fetches of one pixel's reconstruction.
//!
//! The bytes are counted from [`ShapeLayout`], the CPU side of exactly what
//! [`ShapeTextures::upload`](crate::render::raster::textures::ShapeTextures::upload) creates
//! (the surface map, the view atlas with its gutters and unused tiles, the mean map, the
//! cluster ids and the tile corners), each image at its format's texel size: RGBA16F (8 B) or
//! RGBA32F (16 B) for the float maps by the stored precision, R32UI (4 B) for the two integer
//! maps. So a change of layout (a wider gutter, a packed atlas) changes these figures without
//! a formula here to keep in step. A mean-only shape binds shared 1×1×1 placeholders for the
//! surface map and the atlas; they are the scene's, not the shape's, and are not counted.
//!
//! The fetches are those of `shaders_glsl/raster/reconstruct.glsl`: for each of the 4 spatial
//! neighbours, the mean, the cluster id, the cluster's tile corner and, per term, one surface
//! texel and one (hardware-filtered) atlas sample: 4·(3 + 2k); a mean-only shape fetches the
//! mean alone, 4 per pixel.
#![forbid(unsafe_code)]

use crate::gpu::{Format, ImageDesc};
use crate::render::raster::textures::{map_format, ShapeLayout};
use crate::slf::compressed::Precision;

/// The images the raster renderer creates for `layout` stored at `precision`, with the names
/// it gives them.
pub fn shape_images(layout: &ShapeLayout, precision: Precision) -> Vec<(&'static str, ImageDesc)> {
    let format = map_format(precision);
    let [x, y] = layout.spatial;
    let t = layout.tiles_per_side;
    let mut images = vec![
        ("mean map", ImageDesc::new_2d(format, [x, y])),
        ("cluster ids", ImageDesc::new_2d(Format::R32Uint, [x, y])),
        ("cluster map", ImageDesc::new_2d(Format::R32Uint, [t, t])),
    ];
    if !layout.mean_only {
        images.push((
            "surface map",
            ImageDesc::new_3d(format, layout.surface_extent()),
        ));
        images.push((
            "view atlas",
            ImageDesc::new_3d(format, layout.atlas_extent()),
        ));
    }
    images
}

/// Bytes on the GPU of the shape `layout` stored at `precision` (module docs).
pub fn gpu_bytes(layout: &ShapeLayout, precision: Precision) -> u64 {
    shape_images(layout, precision)
        .iter()
        .map(|(_, desc)| desc.byte_size())
        .sum()
}

/// Texture fetches of one pixel's reconstruction of the shape `layout` (module docs).
pub fn fetches_per_pixel(layout: &ShapeLayout) -> u32 {
    const NEIGHBOURS: u32 = 4;
    if layout.mean_only {
        return NEIGHBOURS;
    }
    // Mean, cluster id, tile corner; then a surface texel and an atlas sample per term.
    NEIGHBOURS * (3 + 2 * layout.terms)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout(terms: u32, clusters: u32, mean_only: bool) -> ShapeLayout {
        ShapeLayout {
            spatial: [8, 4],
            grid: [6, 3],
            map: crate::math::DirectionMap::Reflected,
            terms,
            tiles_per_side: crate::render::raster::textures::tiles_per_side(clusters),
            mean_only,
            mean: Vec::new(),
            cluster_ids: Vec::new(),
            surface: Vec::new(),
            atlas: Vec::new(),
            tile_corners: Vec::new(),
        }
    }

    #[test]
    fn bytes_are_the_layouts_images_at_their_texel_sizes() {
        // η 5 → 3×3 tiles of (6 + 2)×(3 + 2) texels, k 2 slices.
        let l = layout(2, 5, false);
        let floats = 8 * 4 + 8 * 4 * 2 + (3 * 8) * (3 * 5) * 2;
        let ints = 8 * 4 + 3 * 3;
        assert_eq!(gpu_bytes(&l, Precision::F32), floats * 16 + ints * 4);
        assert_eq!(gpu_bytes(&l, Precision::F16), floats * 8 + ints * 4);
        let mean_only = layout(0, 1, true);
        assert_eq!(
            gpu_bytes(&mean_only, Precision::F16),
            8 * 4 * 8 + (8 * 4 + 1) * 4
        );
    }

    #[test]
    fn fetches_follow_the_reconstruction() {
        assert_eq!(fetches_per_pixel(&layout(1, 4, false)), 20);
        assert_eq!(fetches_per_pixel(&layout(8, 4, false)), 76);
        assert_eq!(fetches_per_pixel(&layout(0, 1, true)), 4);
    }
}
