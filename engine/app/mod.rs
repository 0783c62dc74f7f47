//! The subcommands of `slfvk`: their arguments (clap) and one function each, so the binary
//! only parses and dispatches. Shared conventions (DESIGN §5): the scene is the first
//! positional argument (the built-in scene when absent), `-o/--output` the output,
//! `--width/--height`, `--spp`, `--camera`, `--quality`; errors exit with code 1.
#![forbid(unsafe_code)]

mod commands;
mod compress;
mod render;
mod run;

pub use commands::*;
pub use compress::{compress_command, info_command, CompressArgs, InfoArgs};
pub use render::{render_command, RenderArgs};
pub use run::{
    cache_dir, find_or_build_slf, raw_beside, run_command, slf_candidates, RunArgs, SlfKey,
    SlfSource,
};
