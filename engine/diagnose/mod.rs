//! GPU diagnostics: the device listing (`slfvk devices`) and the self-check (`slfvk
//! selfcheck`), which runs small GPU jobs with known answers and compares them texel by
//! texel. The GPU tests of the suite run the same checks, so the command a user runs on a
//! new machine and the tests share one definition of "the GPU works".
#![forbid(unsafe_code)]

mod devices;
mod selfcheck;

pub use devices::devices_report;
pub use selfcheck::{
    check_buffer_roundtrip, check_image_3d, check_raster, check_sampled_3d, run_selfcheck,
    selfcheck_report, CheckReport,
};
