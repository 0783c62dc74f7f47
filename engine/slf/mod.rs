//! Surface-light-field data and its files: the raw bake (`.slfraw`), the compressed shape
//! and its file (`.slf`, DESIGN §6), and radiance lookup with interpolation (DESIGN §3).
#![forbid(unsafe_code)]

mod codec;
pub mod compressed;
pub mod lookup;
pub mod merge;
mod model;
pub mod raw;

pub use model::Compressed;
