//! Every shader under `shaders_glsl/`, compiled to SPIR-V by `build.rs`, as a typed constant
//! in a module mirroring its folder: `shaders_glsl/selfcheck/copy_words.comp` is
//! [`selfcheck::COPY_WORDS_COMP`]. A renamed or deleted shader is a compile error here.
#![forbid(unsafe_code)]

use crate::gpu::{ShaderCode, ShaderStage};

include!(concat!(env!("OUT_DIR"), "/shaders.rs"));
