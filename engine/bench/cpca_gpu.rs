//! `slfvk bench cpca --backend gpu`: the GPU CPCA ([`crate::cpca::gpu`]) on the same synthetic
//! matrix as `bench cpca` ([`super::cpca::synthetic_slf`], the same defaults), printing each
//! stage's wall seconds and GPU milliseconds (timestamp queries between the stages of each
//! submission, summed over submissions), the iteration counts and the error, so a real GPU's
//! stages can be read beside the CPU's. A file of its own so that the CPU bench
//! (`bench/cpca.rs`) stays one scenario. On a CPU device (lavapipe) the GPU times measure the
//! CPU running compute shaders, which the report says; there it is run at small sizes only.
//! Timings are printed, never asserted.
//!
//! Not yet measured: the fraction of the device's memory bandwidth the bandwidth-bound passes
//! reach (Vulkan does not report the bandwidth; it needs a table per device or a copy test).
#![forbid(unsafe_code)]

use super::cpca::CpcaBenchParams;
use crate::cpca::cpu::{error_stats, ErrorStats};
use crate::cpca::gpu::{compress, GpuReport};
use crate::gpu::{Device, DeviceType};
use anyhow::Result;
use std::fmt;
use std::sync::Arc;
use std::time::Instant;

/// What one GPU benchmark run measured.
#[derive(Clone, Debug)]
pub struct GpuCpcaBenchReport {
    pub params: CpcaBenchParams,
    /// The device's name and whether it is a CPU implementation.
    pub device: String,
    pub cpu_device: bool,
    /// Seconds to generate the matrix.
    pub generate_seconds: f64,
    /// Seconds of the whole compression.
    pub total_seconds: f64,
    pub gpu: GpuReport,
    pub error: ErrorStats,
}

/// Runs the GPU CPCA of `params`' synthetic matrix on `device`.
pub fn gpu_cpca_benchmark(
    params: &CpcaBenchParams,
    device: &Arc<Device>,
) -> Result<GpuCpcaBenchReport> {
    let (data, generate_seconds) = params.matrix();
    let matrix = params.shape(&data);
    let clock = Instant::now();
    let (compressed, gpu) = compress(device, &matrix, &params.cpca)?;
    let total_seconds = clock.elapsed().as_secs_f64();
    let adapter = device.adapter();
    Ok(GpuCpcaBenchReport {
        params: params.clone(),
        device: adapter.name.clone(),
        cpu_device: adapter.device_type == DeviceType::Cpu,
        generate_seconds,
        total_seconds,
        error: error_stats(&matrix, &compressed),
        gpu,
    })
}

impl fmt::Display for GpuCpcaBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = &self.params;
        writeln!(
            f,
            "bench cpca --backend gpu on {}: {} points × {} directions × RGB, k = {}, η = {} \
             (matrix generated in {:.2} s)",
            self.device, p.rows, p.columns, p.cpca.terms, p.cpca.clusters, self.generate_seconds
        )?;
        if self.cpu_device {
            writeln!(
                f,
                "  {} is a CPU device: these GPU times measure the CPU running compute shaders",
                self.device
            )?;
        }
        writeln!(f, "  wall seconds per submission kind:")?;
        for (stage, seconds) in &self.gpu.stage_seconds {
            writeln!(f, "    {stage:<28} {seconds:>10.3} s")?;
        }
        if self.gpu.gpu_ms.is_empty() {
            writeln!(f, "  GPU ms per stage: none (the queue has no timestamps)")?;
        } else {
            writeln!(f, "  GPU ms per stage (timestamps):")?;
            for (stage, ms) in &self.gpu.gpu_ms {
                writeln!(f, "    {stage:<28} {ms:>10.3} ms")?;
            }
        }
        writeln!(
            f,
            "  total {:.3} s; Lloyd assignments {}, block power iterations {}",
            self.total_seconds, self.gpu.iterations, self.gpu.power_iterations
        )?;
        for warning in &self.gpu.warnings {
            writeln!(f, "  warning: {warning}")?;
        }
        write!(
            f,
            "  Eq. 2.4 error {:.4e}, relative RMSE {:.3e}, PSNR {:.1} dB",
            self.error.eq24_error, self.error.relative_rmse, self.error.psnr_db
        )
    }
}
