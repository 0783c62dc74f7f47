//! Rendering: the path-traced reference image (the ground truth later renders are compared
//! with) and image files.
#![forbid(unsafe_code)]

pub mod image_file;
pub mod offline;
pub mod reference;
