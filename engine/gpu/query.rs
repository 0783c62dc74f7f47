//! Timestamp queries: GPU time between points of a command buffer.

use super::device::{Device, Retired};
use super::error::vk_error;
use anyhow::{bail, Context, Result};
use ash::vk;
use std::sync::Arc;

/// A pool of `count` timestamps. Reset it in a recorder, write timestamps, submit, wait,
/// then read them with [`TimestampQueries::read_ns`].
pub struct TimestampQueries {
    pub(crate) raw: vk::QueryPool,
    pub(crate) count: u32,
    period_ns: f64,
    device: Arc<Device>,
}

impl TimestampQueries {
    pub fn new(device: &Arc<Device>, count: u32, name: &str) -> Result<Self> {
        let Some(period_ns) = device.adapter.timestamp_period_ns else {
            bail!(
                "{:?} has no timestamp queries on its queue",
                device.adapter.name
            );
        };
        if count == 0 {
            bail!("timestamp pool {name:?} with 0 queries");
        }
        let info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(count);
        // SAFETY: valid device and create info.
        let raw = unsafe { device.raw.create_query_pool(&info, None) }
            .map_err(vk_error)
            .with_context(|| format!("creating timestamp pool {name:?}"))?;
        device.set_name(raw, name);
        Ok(Self {
            raw,
            count,
            period_ns: f64::from(period_ns),
            device: device.clone(),
        })
    }

    /// Every timestamp in nanoseconds on the GPU's clock (differences are durations). Fails
    /// when a query is not yet available: wait for the submission that wrote them first.
    pub fn read_ns(&self) -> Result<Vec<f64>> {
        let mut ticks = vec![0u64; self.count as usize];
        // SAFETY: the pool belongs to this device; the slice holds `count` 64-bit results.
        let result = unsafe {
            self.device.raw.get_query_pool_results(
                self.raw,
                0,
                &mut ticks,
                vk::QueryResultFlags::TYPE_64,
            )
        };
        match result {
            Ok(()) => Ok(ticks.iter().map(|&t| t as f64 * self.period_ns).collect()),
            Err(vk::Result::NOT_READY) => {
                bail!("timestamps not available yet: wait for the submission that wrote them")
            }
            Err(e) => Err(vk_error(e)).context("reading timestamps"),
        }
    }
}

impl Drop for TimestampQueries {
    fn drop(&mut self) {
        self.device.retire(Retired::QueryPool(self.raw));
    }
}
