//! The bake (seed §2.1, DESIGN §1, §4): the planner, position maps, the radiance matrices F
//! (evaluated by the path tracer of [`crate::trace`]), the shards a bake is cut into, the
//! cells below each texel's surface (`horizon`), and what a plan predicts: its pilot,
//! predictions, budgets and the record kept beside a bake.
#![forbid(unsafe_code)]

pub mod adaptive;
pub mod budget;
pub mod denoise;
pub mod horizon;
pub mod pilot;
pub mod plan;
pub mod position_map;
pub mod predict;
pub mod record;
pub mod run;
pub mod shard;
pub mod view;
