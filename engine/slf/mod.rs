//! Surface-light-field data and its files: the raw bake (`.slfraw`) and the compressed file
//! (`.slf`), DESIGN §6.
#![forbid(unsafe_code)]

pub mod compressed;
pub mod raw;
