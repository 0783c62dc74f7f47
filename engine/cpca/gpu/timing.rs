//! Per-stage timing of the GPU work: wall-clock seconds around each submission and GPU
//! milliseconds from timestamp queries written between the stages of a recorder.

use crate::gpu::{Device, Recorder, TimestampQueries};
use anyhow::{bail, Result};
use std::cell::{Cell, RefCell};
use std::sync::Arc;
use std::time::Instant;

/// Timestamps one recorder can hold (one per stage boundary).
const MARKS_PER_RECORDER: u32 = 64;

/// Accumulated wall and GPU time per stage name, in first-seen order.
#[derive(Default)]
pub struct StageTimes {
    pub wall_seconds: Vec<(&'static str, f64)>,
    pub gpu_ms: Vec<(&'static str, f64)>,
}

fn add(list: &mut Vec<(&'static str, f64)>, name: &'static str, value: f64) {
    match list.iter_mut().find(|(n, _)| *n == name) {
        Some(entry) => entry.1 += value,
        None => list.push((name, value)),
    }
}

/// The timestamps of one recorder: [`Marks::stage`] closes the segment since the last mark.
pub struct Marks {
    queries: Option<TimestampQueries>,
    names: RefCell<Vec<&'static str>>,
    started: Cell<Instant>,
}

impl Marks {
    /// A pool for one recorder, or none when the queue has no timestamps.
    pub fn new(device: &Arc<Device>, name: &str) -> Result<Self> {
        let queries = match device.adapter().timestamp_period_ns {
            Some(_) => Some(TimestampQueries::new(device, MARKS_PER_RECORDER, name)?),
            None => None,
        };
        Ok(Self {
            queries,
            names: RefCell::new(Vec::new()),
            started: Cell::new(Instant::now()),
        })
    }

    /// Starts `rec`'s timeline (call first; a pool is reused by one recorder after another,
    /// each submitted before the next begins).
    pub fn begin<'a>(&'a self, rec: &mut Recorder<'a>) -> Result<()> {
        self.names.borrow_mut().clear();
        self.started.set(Instant::now());
        if let Some(q) = &self.queries {
            rec.reset_timestamps(q)?;
            rec.timestamp(q, 0)?;
        }
        Ok(())
    }

    /// Ends the segment called `name` (everything recorded since the previous mark).
    pub fn stage<'a>(&'a self, rec: &mut Recorder<'a>, name: &'static str) -> Result<()> {
        let mut names = self.names.borrow_mut();
        names.push(name);
        if let Some(q) = &self.queries {
            let index = names.len() as u32;
            if index >= MARKS_PER_RECORDER {
                bail!(
                    "more than {} stages in one recorder",
                    MARKS_PER_RECORDER - 1
                );
            }
            rec.timestamp(q, index)?;
        }
        Ok(())
    }

    /// Submits `rec`, waits, and adds its times to `times`; `wall` names the wall segment.
    /// Unused timestamps are written too, so the whole pool is available to read.
    pub fn submit<'a>(
        &'a self,
        device: &Device,
        mut rec: Recorder<'a>,
        wall: &'static str,
        times: &RefCell<StageTimes>,
    ) -> Result<()> {
        let names = self.names.borrow().clone();
        if let Some(q) = &self.queries {
            for index in names.len() as u32 + 1..MARKS_PER_RECORDER {
                rec.timestamp(q, index)?;
            }
        }
        let id = device.submit(rec)?;
        device.wait(id)?;
        let times = &mut *times.borrow_mut();
        add(
            &mut times.wall_seconds,
            wall,
            self.started.get().elapsed().as_secs_f64(),
        );
        if let Some(q) = &self.queries {
            let ns = q.read_ns()?;
            for (i, name) in names.iter().enumerate() {
                if i + 1 < ns.len() {
                    add(&mut times.gpu_ms, name, (ns[i + 1] - ns[i]) * 1e-6);
                }
            }
        }
        Ok(())
    }
}
