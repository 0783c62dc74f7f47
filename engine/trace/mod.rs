//! The CPU path tracer (DESIGN §1): the glTF metallic-roughness BSDF, light sampling, the
//! low-discrepancy sampler, shading-point set-up, ray queries against the scene's BVH, the
//! integrator that combines them, and point probes of L(x→ω). The bake evaluates its radiance
//! matrices with it; the offline and reference renderers and the benchmarks' ground truth use
//! the same integrator, so every radiance in slfvk comes from this one module.
#![forbid(unsafe_code)]

pub mod brdf;
pub mod caustics;
pub mod environment;
pub mod integrator;
pub mod lights;
pub mod probe;
pub mod sampler;
pub mod shading;
pub mod tracer;
