//! The bake (seed §2.1, DESIGN §1, §4): position maps, the physically based CPU path tracer
//! and the radiance matrices F, as the planner decides.
#![forbid(unsafe_code)]

pub mod brdf;
pub mod integrator;
pub mod lights;
pub mod plan;
pub mod position_map;
pub mod probe;
pub mod run;
pub mod sampler;
pub mod shading;
pub mod shard;
pub mod tracer;
