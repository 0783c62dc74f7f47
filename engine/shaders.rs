//! Every shader under `shaders_glsl/`, compiled to SPIR-V by `build.rs`, as a typed constant
//! in a module mirroring its folder: `shaders_glsl/selfcheck/xor_words.comp` is
//! [`selfcheck::XOR_WORDS_COMP`]. A renamed or deleted shader is a compile error here.
#![forbid(unsafe_code)]

use crate::gpu::{ShaderCode, ShaderStage};

include!(concat!(env!("OUT_DIR"), "/shaders.rs"));

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shader_is_spirv_of_the_stage_its_extension_names() {
        assert!(!ALL.is_empty());
        for shader in ALL {
            assert_eq!(
                shader.spirv.first(),
                Some(&0x0723_0203),
                "{}: SPIR-V magic",
                shader.path
            );
            let stage = match shader.path.rsplit('.').next() {
                Some("comp") => ShaderStage::Compute,
                Some("vert") => ShaderStage::Vertex,
                Some("frag") => ShaderStage::Fragment,
                other => panic!("{}: unexpected extension {other:?}", shader.path),
            };
            assert_eq!(shader.stage, stage, "{}", shader.path);
        }
    }
}
