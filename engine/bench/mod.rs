//! Benchmarks behind `slfvk bench …`: each scenario is a library function taking a `*Params`
//! value and returning a report whose `Display` is what a person reads. Timings are only ever
//! printed, never asserted; the scenes and inputs are procedural and deterministic, so two runs
//! measure the same work.
#![forbid(unsafe_code)]

pub mod accuracy;
pub mod cpca;
pub mod fps;
pub mod paths;
pub mod rays;
pub mod stages;
