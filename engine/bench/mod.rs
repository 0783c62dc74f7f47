//! Benchmarks behind `slfvk bench …`: each scenario is a library function taking a `*Params`
//! value and returning a report whose `Display` is what a person reads. Timings are only ever
//! printed, never asserted; the scenes and inputs are procedural and deterministic, so two runs
//! measure the same work.
//!
//! The scenarios sit on [`crate::pipeline`] (scene loading, seeds, the cache key and
//! [`crate::pipeline::compress_file`], the same compression as `slfvk compress`) and never on
//! the command line: every scenario's *arguments* (clap) live in `app`, all of them, because
//! `app` is the only module that parses flags; here are only the `*Params` they fill. The
//! viewer sits above this layer, so `bench fps --window` is run by the command line too.
#![forbid(unsafe_code)]

pub mod accuracy;
pub mod chain;
pub mod cpca;
pub mod cpca_gpu;
pub mod fps;
pub mod highlight;
pub mod paths;
pub mod predict;
pub mod rays;
pub mod rd;
pub mod stages;
