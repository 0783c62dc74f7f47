//! The bake (seed §2.1, DESIGN §1, §4): the planner, position maps, the radiance matrices F
//! (evaluated by the path tracer of [`crate::trace`]) and the shards a bake is cut into.
#![forbid(unsafe_code)]

pub mod adaptive;
pub mod denoise;
pub mod plan;
pub mod position_map;
pub mod run;
pub mod shard;
