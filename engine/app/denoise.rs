//! `slfvk denoise`: a raw bake written again denoised ([`crate::bake::denoise`]), to look at
//! (`slfvk render --slfraw`) or compare with the bake it came from; and the `--denoise on|off`
//! value `compress` and `run` share.
#![forbid(unsafe_code)]

use super::args::EnvArgs;
use crate::bake::denoise::{denoise_raw_file, DenoiseParams};
use anyhow::Result;
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

/// `--denoise on|off`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum DenoiseSwitch {
    On,
    Off,
}

/// The filter's settings from the command line.
#[derive(Args, Clone, Debug)]
pub struct DenoiseFlags {
    /// À-trous levels of the denoiser (level i reaches 2^(i+1) texels).
    #[arg(long, default_value_t = DenoiseParams::default().levels)]
    pub denoise_levels: u32,
    /// How many standard deviations of noise a neighbour's luminance may differ by and still
    /// be averaged in.
    #[arg(long, default_value_t = DenoiseParams::default().sigma_luminance)]
    pub denoise_sigma: f32,
    /// Filter the radiance itself, not the radiance divided by the surface albedo.
    #[arg(long)]
    pub denoise_no_demodulate: bool,
    /// Denoise view-dependent (glossy) shapes too, not only the diffuse ones.
    #[arg(long)]
    pub denoise_view_dependent: bool,
}

impl DenoiseFlags {
    /// The filter settings these flags give (the rest at their defaults).
    pub fn params(&self) -> DenoiseParams {
        DenoiseParams {
            levels: self.denoise_levels,
            sigma_luminance: self.denoise_sigma,
            demodulate: !self.denoise_no_demodulate,
            view_dependent: self.denoise_view_dependent,
            ..DenoiseParams::default()
        }
    }
}

/// `slfvk denoise` arguments.
#[derive(Args, Clone, Debug)]
pub struct DenoiseArgs {
    /// The raw bake (`.slfraw`).
    pub input: PathBuf,
    /// Output raw bake, denoised.
    #[arg(short, long)]
    pub output: PathBuf,
    /// The glTF scene it was baked from (its position maps and albedo guide the filter); the
    /// built-in scene when absent.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    #[command(flatten)]
    pub env: EnvArgs,
    #[command(flatten)]
    pub flags: DenoiseFlags,
}

/// `slfvk denoise`: writes the denoised bake; stops before the next shape once `cancel` is
/// set, without writing it.
pub fn denoise_command(args: &DenoiseArgs, cancel: &AtomicBool) -> Result<String> {
    let scene = args.env.load(args.scene.as_deref())?;
    let params = args.flags.params();
    let seconds = denoise_raw_file(&scene, &args.input, &args.output, &params, cancel)?;
    Ok(format!(
        "denoised {} into {} in {seconds:.2} s ({} levels, σ_ℓ {}, {})\n",
        args.input.display(),
        args.output.display(),
        params.levels,
        params.sigma_luminance,
        if params.demodulate {
            "radiance over albedo"
        } else {
            "radiance as baked"
        }
    ))
}
