//! The command line of `slfvk`: each subcommand's arguments (clap derive, the choices as
//! [`clap::ValueEnum`]s, see `values`), one call into the library per command, and the words
//! of its report, so the binary only parses and dispatches. The work itself is the library's:
//! [`crate::pipeline`] (scene, cache, compression, inspection, probes, images), the viewer and
//! the benchmarks; `app` is the only module that knows about flags, and nothing imports it.
//!
//! Shared conventions (DESIGN §5): the scene is the first positional argument (the built-in
//! scene when absent), `-o/--output` the output, `--width/--height`, `--spp`, `--camera`,
//! `--quality`; errors exit with code 1.
#![forbid(unsafe_code)]

mod args;
mod bench;
mod commands;
mod compress;
mod denoise;
mod planned;
mod predict;
mod render;
mod run;
mod values;

pub use args::{EnvArgs, PlanArgs};
pub use bench::*;
pub use commands::*;
pub use compress::{compress_command, info_command, CompressArgs, InfoArgs};
pub use denoise::{denoise_command, DenoiseArgs, DenoiseFlags, DenoiseSwitch};
pub use planned::{planned, Planned, TargetArgs};
pub use predict::{bench_predict_command, PredictArgs};
pub use render::{render_command, RenderArgs};
pub use run::{run_command, RunArgs};
pub use values::FrameTiming;
