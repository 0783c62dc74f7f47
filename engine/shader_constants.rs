//! Constants shared by Rust and GLSL, declared once.
//!
//! `build.rs` includes this file as a module and passes every entry of [`ALL`] to shaderc as
//! `#define NAME VALUE`, so a workgroup size or a table length cannot drift between the
//! shader and the code that dispatches it. This file must stay free of crate dependencies:
//! the build script compiles it on its own.
#![forbid(unsafe_code)]

/// A value that GLSL sees as a literal of the matching type (`4u`). Variants are named after
/// the Rust type so the declaration macro below can pick them; add one when a shared constant
/// of a new type appears.
#[allow(non_camel_case_types)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ShaderConstant {
    u32(u32),
}

impl ShaderConstant {
    /// The GLSL literal for this value.
    pub fn glsl_literal(self) -> String {
        match self {
            ShaderConstant::u32(v) => format!("{v}u"),
        }
    }
}

macro_rules! shader_constants {
    ($($(#[$doc:meta])* $name:ident: $ty:ident = $value:expr;)*) => {
        $($(#[$doc])* pub const $name: $ty = $value;)*
        /// Every shared constant with its name, in declaration order.
        pub const ALL: &[(&str, ShaderConstant)] = &[$((stringify!($name), ShaderConstant::$ty($name)),)*];
    };
}

shader_constants! {
    /// Workgroup edge of the self-check's 3D-image compute shader (a cube of this size).
    SELFCHECK_LOCAL_SIZE_3D: u32 = 4;
    /// Workgroup size of the self-check's buffer compute shader.
    SELFCHECK_LOCAL_SIZE_1D: u32 = 64;
    /// Tile edge of the CPCA tiled kernels (k-means distances, Gram matrices): a
    /// `CPCA_TILE × CPCA_TILE` workgroup.
    CPCA_TILE: u32 = 16;
    /// Workgroup size of the CPCA element-wise kernels.
    CPCA_LOCAL_SIZE_1D: u32 = 64;
    /// Workgroup size of the CPCA reduction kernels (power of two).
    CPCA_REDUCE_SIZE: u32 = 256;
    /// Geometry-pass mode (`SurfacePush::params.y`): the reconstructed radiance.
    RASTER_MODE_RADIANCE: u32 = 0;
    /// Geometry-pass mode: a stable colour per cluster id of the nearest texel.
    RASTER_MODE_CLUSTERS: u32 = 1;
    /// Geometry-pass mode: the relative error against the attached raw bake, as a heat map.
    RASTER_MODE_ERROR: u32 = 2;
    /// Direction map of a shape (`math::DirectionMap::id`, both file formats, and bits 8..16
    /// of `SurfacePush::params.z`): the seed's world lat-long map.
    SLF_MAP_LATLONG: u32 = 0;
    /// Direction map: the octahedral hemisphere in the point's tangent frame.
    SLF_MAP_HEMISPHERE: u32 = 1;
    /// Direction map: the world octahedral sphere of the mirror direction about the normal.
    SLF_MAP_REFLECTED: u32 = 2;
    /// Geometry-pass shape kind (`SurfacePush::params.z`): a shape drawn from its SLF maps.
    RASTER_KIND_SLF: u32 = 0;
    /// Geometry-pass shape kind: a shape without SLF maps, drawn in one colour.
    RASTER_KIND_PLAIN: u32 = 1;
    /// Alpha mode of a shape's material (`render::raster::material`): α ignored.
    RASTER_ALPHA_OPAQUE: u32 = 0;
    /// Alpha mode: discarded where α < the cutoff.
    RASTER_ALPHA_MASK: u32 = 1;
    /// Alpha mode: hashed alpha test, kept where a per-fragment hash < α.
    RASTER_ALPHA_BLEND: u32 = 2;
    /// Texture wrap of the alpha test: repeat.
    RASTER_WRAP_REPEAT: u32 = 0;
    /// Texture wrap: mirrored repeat.
    RASTER_WRAP_MIRROR: u32 = 1;
    /// Texture wrap: clamp to edge.
    RASTER_WRAP_CLAMP: u32 = 2;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_constant_is_listed_with_its_glsl_literal() {
        assert!(ALL.contains(&(
            "SELFCHECK_LOCAL_SIZE_3D",
            ShaderConstant::u32(SELFCHECK_LOCAL_SIZE_3D)
        )));
        assert_eq!(ShaderConstant::u32(64).glsl_literal(), "64u");
        let mut names: Vec<&str> = ALL.iter().map(|(n, _)| *n).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), ALL.len(), "duplicate shared constant names");
    }
}
