//! The `slfvk` command line: parses arguments and calls one library function per subcommand.
#![forbid(unsafe_code)]

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// slfvk: surface light fields: a CPU path-traced bake, Vulkan CPCA compression, real-time
/// Vulkan rendering.
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the Vulkan devices, their drivers and API versions, and the one slfvk would use
    /// (SLFVK_DEVICE=<name substring> overrides the choice).
    Devices,
    /// Run small GPU jobs with known answers (3D images, sampling, buffers, rasterisation) on
    /// the chosen device and compare every value; fails on any mismatch or validation message
    /// (SLFVK_VALIDATION=required|sync|0 controls the validation layer).
    Selfcheck,
}

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Devices => slfvk::diagnose::devices_report(),
        Command::Selfcheck => slfvk::diagnose::selfcheck_report(),
    };
    match result {
        Ok(report) => {
            print!("{report}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
