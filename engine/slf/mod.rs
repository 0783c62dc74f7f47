//! Surface-light-field data and its files: the raw bake (`.slfraw`, DESIGN §6).
#![forbid(unsafe_code)]

pub mod compressed;
pub mod raw;
