//! What a slfvk file holds, told by its magic number (`slfvk info`): a raw bake or one shard
//! of it (`.slfraw`, its header and the rows stored per shape), or a compressed light field
//! (`.slf`, its header and every shape's grid and figures). The maps and rows themselves are
//! not read.
#![forbid(unsafe_code)]

use crate::slf::compressed::{CompressedShapeInfo, ShapeFigures, SlfHeader, SlfReader};
use crate::slf::raw::{RawHeader, RawPart, RawReader, MAGIC, PART_MAGIC};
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
        Ok(FileInfo::Raw(RawFileInfo {
            header,
            part: reader.part().cloned(),
            stored_rows,
        }))
    } else {
        let reader = SlfReader::open(path)?;
        Ok(FileInfo::Compressed {
            header: reader.header().clone(),
            shapes: reader.shapes().to_vec(),
        })
    }
}
