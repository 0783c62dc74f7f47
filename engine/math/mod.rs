//! Small numeric building blocks shared by every stage: the direction maps (the seed's
//! lat-long, the octahedral hemisphere, the reflected map) and the Z×W direction grid,
//! orthonormal frames, deterministic hashing for seeds, and error statistics (RMSE, PSNR).
#![forbid(unsafe_code)]

mod direction;
mod frame;
mod hash;
mod stats;

pub use direction::{
    latlong_coords, latlong_direction, reflect, tangent_frame, DirectionGrid, DirectionMap,
};
pub use frame::Frame;
pub use hash::{hash_u64, hash_words, unit_f32};
pub use stats::{psnr, relative_rmse, rmse};
