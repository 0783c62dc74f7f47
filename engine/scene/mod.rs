//! The scene: the model every stage reads ([`Scene`]), glTF import and export, the built-in
//! scene, the environment (and the analytic sky), texture lookup, and the BVH that rays are traced against.
#![forbid(unsafe_code)]

pub mod builtin;
pub mod bvh;
mod camera;
pub mod environment;
pub mod export;
mod hash;
pub mod import;
mod model;
pub mod sky;
pub mod texture;

pub use environment::{Environment, EnvironmentMap};
pub use model::*;
