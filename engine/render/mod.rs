//! Rendering: the path-traced reference image (the ground truth later renders are compared
//! with), image files and the viewer.
#![forbid(unsafe_code)]

pub mod image_file;
pub mod raster;
pub mod reference;
pub mod viewer;
