//! What a slfvk file holds, told by its magic number (`slfvk info`): a raw bake or one shard
//! of it (`.slfraw`, its header and the rows stored per shape), or a compressed light field
//! (`.slf`, its header and every shape's grid and figures). The maps and rows themselves are
//! not read; an adaptive bake's cell statistics are (streamed, a million cells at a time, and
//! summarised per shape as the bake summarises them: [`AdaptiveSummary`]).
#![forbid(unsafe_code)]

use crate::bake::adaptive::AdaptiveSummary;
use crate::slf::compressed::{CompressedShapeInfo, ShapeFigures, SlfHeader, SlfReader};
use crate::slf::raw::{RawAdaptive, RawHeader, RawPart, RawReader, MAGIC, PART_MAGIC};
use anyhow::{Context, Result};
use std::path::Path;

/// The contents of a raw bake or a shard of one.
#[derive(Clone, Debug)]
pub struct RawFileInfo {
    pub header: RawHeader,
    /// Which shard this is (`None`: a whole bake).
    pub part: Option<RawPart>,
    /// Per shape of the header: the rows the file stores.
    pub stored_rows: Vec<usize>,
    /// An adaptive bake's statistics per shape of the header, over the cells sampled (cells
    /// with 0 batches, never sampled, are left out); empty for a bake without them.
    pub stats: Vec<AdaptiveSummary>,
}

/// Cells of statistics read at once.
const STATS_CELLS_PER_READ: usize = 1 << 20;

/// The summary of shape `shape`'s stored cell statistics under the stop rule `rule`.
fn shape_stats(reader: &RawReader, shape: usize, rule: &RawAdaptive) -> Result<AdaptiveSummary> {
    let columns = reader.header().shapes[shape].columns().max(1);
    let rows = reader.stored_rows(shape);
    let step = (STATS_CELLS_PER_READ / columns).max(1);
    let mut summary = AdaptiveSummary::default();
    for first in (0..rows).step_by(step) {
        let stats = reader.read_stats(shape, first, step.min(rows - first))?;
        for (&batches, &error) in stats.batches.iter().zip(&stats.relative_error) {
            if batches > 0 {
                let batches = u32::from(batches);
                let capped = batches >= rule.max_batches && error > rule.target;
                summary.add_cell(batches, error, capped);
            }
        }
    }
    Ok(summary)
}

/// The contents of a slfvk file.
#[derive(Clone, Debug)]
pub enum FileInfo {
    /// A `.slfraw` bake or shard.
    Raw(RawFileInfo),
    /// A compressed `.slf`: its header and every shape's grid and figures.
    Compressed {
        header: SlfHeader,
        shapes: Vec<(CompressedShapeInfo, ShapeFigures)>,
    },
}

/// Reads the headers of the slfvk file at `path`, whichever of the formats it is.
pub fn inspect(path: &Path) -> Result<FileInfo> {
    let mut magic = [0u8; 8];
    std::io::Read::read_exact(
        &mut std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?,
        &mut magic,
    )
    .with_context(|| format!("{}: too short for a slfvk file", path.display()))?;
    if magic == MAGIC || magic == PART_MAGIC {
        let reader = if magic == MAGIC {
            RawReader::open(path)?
        } else {
            RawReader::open_shard(path)?
        };
        let header = reader.header().clone();
        let stored_rows = (0..header.shapes.len())
            .map(|index| reader.stored_rows(index))
            .collect();
        let stats = match &header.adaptive {
            Some(rule) => (0..header.shapes.len())
                .map(|shape| shape_stats(&reader, shape, rule))
                .collect::<Result<Vec<_>>>()?,
            None => Vec::new(),
        };
        Ok(FileInfo::Raw(RawFileInfo {
            header,
            part: reader.part().cloned(),
            stored_rows,
            stats,
        }))
    } else {
        let reader = SlfReader::open(path)?;
        Ok(FileInfo::Compressed {
            header: reader.header().clone(),
            shapes: reader.shapes().to_vec(),
        })
    }
}
