//! Surface-light-field data and its files: the settings vocabulary every stage shares
//! ([`settings`]), the raw bake (`.slfraw`), the compressed shape and its file (`.slf`,
//! DESIGN §6), and radiance lookup with interpolation (DESIGN §3).
//!
//! Both files are one container (`container.rs`: framing, checksums, positioned reads) with
//! the field encoding of `codec.rs`; `raw` and `compressed` hold only what their header says
//! and how their payload is cut.
#![forbid(unsafe_code)]

mod codec;
pub mod compressed;
mod container;
pub mod lookup;
pub mod merge;
mod model;
pub mod raw;
pub mod settings;

pub use model::Compressed;
