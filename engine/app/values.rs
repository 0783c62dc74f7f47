//! The choices of the command line as [`clap::ValueEnum`]s: clap parses them, lists the
//! allowed values in `--help`, and names them in the error for a value it does not know (exit
//! code 1, like every other error the user can fix).
//!
//! The enums themselves live where they mean something ([`Quality`] in the planner,
//! [`Precision`] in the file format, [`Backend`] in the pipeline), free of clap; the command
//! line's spelling of each is implemented here, beside the only code that parses arguments.
//! Each spelling is the one the type already prints (`Quality::name`, `Precision`'s
//! `Display`, `Backend::name`), and a test keeps them the same.

use crate::bake::plan::Quality;
use crate::pipeline::{Backend, BackendRequest};
use crate::slf::compressed::Precision;
use clap::builder::PossibleValue;
use clap::ValueEnum;

impl ValueEnum for Quality {
    fn value_variants<'a>() -> &'a [Self] {
        &[
            Quality::Draft,
            Quality::Preview,
            Quality::Final,
            Quality::Paper,
        ]
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        let value = PossibleValue::new(self.name());
        Some(match self {
            Quality::Paper => value.help("the seed's Table 3.1"),
            _ => value,
        })
    }
}

impl ValueEnum for Precision {
    fn value_variants<'a>() -> &'a [Self] {
        &[Precision::F32, Precision::F16]
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(match self {
            Precision::F32 => PossibleValue::new("f32"),
            Precision::F16 => PossibleValue::new("f16"),
        })
    }
}

impl ValueEnum for Backend {
    fn value_variants<'a>() -> &'a [Self] {
        &[Backend::Gpu, Backend::Cpu]
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.name()).help(match self {
            Backend::Gpu => "Vulkan compute",
            Backend::Cpu => "the CPU reference",
        }))
    }
}

impl ValueEnum for BackendRequest {
    fn value_variants<'a>() -> &'a [Self] {
        &[
            BackendRequest::Auto,
            BackendRequest::Cpu,
            BackendRequest::Gpu,
        ]
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.name()).help(match self {
            BackendRequest::Auto => {
                "Vulkan compute on a GPU, the CPU reference on a CPU device (lavapipe) or without one"
            }
            BackendRequest::Gpu => "Vulkan compute, on any device",
            BackendRequest::Cpu => "the CPU reference",
        }))
    }
}

/// Where `bench accuracy` times its frames: a backend, or the GPU when a device opens.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FrameTiming {
    /// The GPU raster renderer when a Vulkan device opens, else the CPU offline renderer.
    Auto,
    /// The GPU raster renderer.
    Gpu,
    /// The CPU offline renderer.
    Cpu,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn name<T: ValueEnum>(value: &T) -> String {
        value
            .to_possible_value()
            .map(|v| v.get_name().to_string())
            .unwrap_or_default()
    }

    #[test]
    fn command_line_spellings_are_the_ones_the_types_print() {
        for quality in Quality::value_variants() {
            assert_eq!(name(quality), quality.name());
        }
        for precision in Precision::value_variants() {
            assert_eq!(name(precision), precision.to_string());
        }
        for backend in Backend::value_variants() {
            assert_eq!(Backend::from_str(backend.name(), false), Ok(*backend));
        }
        for request in BackendRequest::value_variants() {
            assert_eq!(name(request), request.name());
        }
    }
}
