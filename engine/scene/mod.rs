//! The scene: the model every stage reads ([`Scene`]), glTF import and export, the built-in
//! scene, the environment (and the analytic sky), texture lookup, lightmap UVs generated for
//! shapes without a usable set, and the BVH that rays are traced against.
#![forbid(unsafe_code)]

pub mod builtin;
pub mod bvh;
mod camera;
pub mod environment;
pub mod export;
mod hash;
pub mod import;
pub mod lightmap;
mod model;
pub mod sky;
pub mod texture;

pub use environment::{Environment, EnvironmentMap};
pub use model::*;
