//! Reading a finished raw bake (or a shard), one shape or row range at a time: "Reading
//! contract" in the [module docs](super).
#![forbid(unsafe_code)]

use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};

use super::header::{RawHeader, RawPart, FRAMING};
use super::layout::{check_chunk_header, corrupt_chunk, cut_at, ShapeLayout, StoredHeader};
use super::stats::{CellStats, STATS_CRC_BYTES};
use crate::slf::container::{self, check_crc, f32_from_le_in_place, read_at, SharedFile};

/// Reads a finished raw bake, one shape (or a row range) at a time.
pub struct RawReader {
    path: PathBuf,
    file: SharedFile,
    stored: StoredHeader,
    /// Per shape, per chunk: the payload CRC from its (verified) chunk header.
    payload_crcs: Vec<Vec<u32>>,
}

impl RawReader {
    /// Opens the whole bake `path`, validating the header, the file length it implies and every
    /// chunk header. Nothing is allocated from a number in the file before it is bounded by the
    /// file length. A shard file is refused with a hint to merge it.
    pub fn open(path: &Path) -> Result<RawReader> {
        let reader = Self::open_any(path)?;
        if let Some(part) = &reader.stored.part {
            bail!(
                "{} is {part} of a bake, not a whole bake: join the shards with `slfvk merge`",
                path.display()
            );
        }
        Ok(reader)
    }

    /// Opens the shard file `path` (checked as [`RawReader::open`] checks a bake); a whole
    /// bake is refused.
    pub fn open_shard(path: &Path) -> Result<RawReader> {
        let reader = Self::open_any(path)?;
        ensure!(
            reader.stored.part.is_some(),
            "{} is a whole bake, not a shard of one (made by `slfvk bake --shard I/N`)",
            path.display()
        );
        Ok(reader)
    }

    fn open_any(path: &Path) -> Result<RawReader> {
        let context = || format!("reading raw bake {}", path.display());
        let (mut file, len) = container::open(path).with_context(context)?;
        let stored = StoredHeader::read(&mut file, len).with_context(context)?;
        let checked = FRAMING.check_length(len, stored.total_len);
        let checked = match cut_at(&stored, len) {
            Some(where_) => checked.context(where_),
            None => checked,
        };
        checked.with_context(context)?;
        let mut payload_crcs = Vec::with_capacity(stored.layouts.len());
        for (shape, layout) in stored.layouts.iter().enumerate() {
            let name = &stored.header.shapes[shape].name;
            let crcs = (0..layout.chunks)
                .map(|chunk| {
                    let mut bytes = [0u8; 32];
                    read_at(&mut file, layout.chunk_offset(chunk), &mut bytes)?;
                    check_chunk_header(&bytes, shape, layout, chunk)
                })
                .collect::<Result<Vec<u32>>>()
                .with_context(|| format!("{}: shape {shape} '{name}'", context()))?;
            payload_crcs.push(crcs);
        }
        Ok(RawReader {
            path: path.to_path_buf(),
            file: SharedFile::new(file),
            stored,
            payload_crcs,
        })
    }

    /// The header: hashes, seed, quality and the shapes.
    pub fn header(&self) -> &RawHeader {
        &self.stored.header
    }

    /// The rows a shard holds (`None` for a whole bake).
    pub fn part(&self) -> Option<&RawPart> {
        self.stored.part.as_ref()
    }

    /// Stored rows of shape `shape`: all of its rows, or for a shard the rows it holds.
    pub fn stored_rows(&self, shape: usize) -> usize {
        self.stored
            .layouts
            .get(shape)
            .map_or(0, |l| l.rows as usize)
    }

    /// The file this reader reads.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Shape `shape`'s cell statistics (an adaptive bake, format version 2): batches and
    /// estimated relative error per cell, in the order of [`RawReader::read_shape`]'s values
    /// (one per RGB triple). `None` for a bake without statistics. Each chunk's statistics are
    /// checked against their CRC; a mismatch names the file, the shape and the chunk.
    pub fn cell_stats(&self, shape: usize) -> Result<Option<CellStats>> {
        let layout = self.shape_layout(shape)?;
        if !layout.has_stats() {
            return Ok(None);
        }
        self.read_stats(shape, 0, layout.rows as usize).map(Some)
    }

    /// The cell statistics of rows `first..first + count` of shape `shape` (stored rows, as
    /// [`RawReader::read_rows`] counts them); an error for a bake without statistics.
    pub fn read_stats(&self, shape: usize, first: usize, count: usize) -> Result<CellStats> {
        let (layout, end, context) = self.row_range(shape, first, count)?;
        ensure!(
            layout.has_stats(),
            "{context}: the bake has no cell statistics (format version 1: not adaptive)"
        );
        let mut stats = CellStats::default();
        if count == 0 {
            return Ok(stats);
        }
        let mut file = self.file.lock();
        let cell_bytes = layout.stat_row_bytes as usize;
        for chunk in first as u64 / layout.chunk_rows..=(end - 1) / layout.chunk_rows {
            let bytes = read_chunk_stats(&mut file, &layout, chunk).with_context(|| {
                format!("{}: statistics of {}", context, chunk_name(&layout, chunk))
            })?;
            let chunk_start = layout.chunk_first_row(chunk);
            let from = chunk_start.max(first as u64) - chunk_start;
            let to = (layout.chunk_first_row(chunk) + layout.chunk_row_count(chunk)).min(end)
                - chunk_start;
            stats.decode_into(&bytes[from as usize * cell_bytes..to as usize * cell_bytes]);
        }
        Ok(stats)
    }

    /// Shape `shape`'s whole matrix (a shard's: its stored rows): m·n·3 floats, row-major,
    /// checksums verified.
    pub fn read_shape(&self, shape: usize) -> Result<Vec<f32>> {
        let rows = self.shape_layout(shape)?.rows as usize;
        self.read_rows(shape, 0, rows)
    }

    /// Rows `first..first + count` of shape `shape` (count·3n floats). Every chunk that covers
    /// the range is read whole to check its CRC.
    pub fn read_rows(&self, shape: usize, first: usize, count: usize) -> Result<Vec<f32>> {
        let (layout, end, context) = self.row_range(shape, first, count)?;
        let row_floats = (layout.row_bytes / 4) as usize;
        let mut out = vec![0f32; count * row_floats];
        if count == 0 {
            return Ok(out);
        }
        let mut file = self.file.lock();
        let mut scratch = Vec::new();
        for chunk in first as u64 / layout.chunk_rows..=(end - 1) / layout.chunk_rows {
            let chunk_start = layout.chunk_first_row(chunk);
            let chunk_end = chunk_start + layout.chunk_row_count(chunk);
            let (from, to) = (chunk_start.max(first as u64), chunk_end.min(end));
            let out_range = (from - first as u64) as usize * row_floats
                ..(to - first as u64) as usize * row_floats;
            let whole = (from, to) == (chunk_start, chunk_end);
            let target = if whole {
                &mut out[out_range.clone()]
            } else {
                scratch.resize((chunk_end - chunk_start) as usize * row_floats, 0f32);
                &mut scratch[..]
            };
            self.read_chunk(&mut file, shape, chunk, target)
                .with_context(|| context.clone())?;
            if !whole {
                let skip = (from - chunk_start) as usize * row_floats;
                out[out_range.clone()].copy_from_slice(&scratch[skip..skip + out_range.len()]);
            }
        }
        f32_from_le_in_place(&mut out);
        Ok(out)
    }

    /// Shape `shape`'s layout, the end of rows `first..first + count` (checked against its
    /// rows) and the words naming the file and the shape in messages.
    fn row_range(
        &self,
        shape: usize,
        first: usize,
        count: usize,
    ) -> Result<(ShapeLayout, u64, String)> {
        let layout = self.shape_layout(shape)?;
        let name = &self.stored.header.shapes[shape].name;
        let context = format!("{}: shape {shape} '{name}'", self.path.display());
        let end = first as u64 + count as u64;
        ensure!(
            end <= layout.rows,
            "{context}: rows {first}..{end} exceed the shape's {} rows",
            layout.rows
        );
        Ok((layout, end, context))
    }

    fn shape_layout(&self, shape: usize) -> Result<ShapeLayout> {
        self.stored.layouts.get(shape).copied().with_context(|| {
            format!(
                "{}: shape {shape} does not exist ({} shapes)",
                self.path.display(),
                self.stored.layouts.len()
            )
        })
    }

    /// Reads one whole chunk payload into `target` (as little-endian bytes) and checks its CRC.
    fn read_chunk(
        &self,
        file: &mut File,
        shape: usize,
        chunk: u64,
        target: &mut [f32],
    ) -> Result<()> {
        let layout = &self.stored.layouts[shape];
        let bytes: &mut [u8] = bytemuck::cast_slice_mut(target);
        read_at(file, layout.payload_offset(chunk), bytes)
            .with_context(|| format!("reading chunk {chunk}"))?;
        check_crc(bytes, self.payload_crcs[shape][chunk as usize])
            .with_context(|| corrupt_chunk(layout, chunk))
    }
}

/// "chunk k (rows a..b)", for messages.
fn chunk_name(layout: &ShapeLayout, chunk: u64) -> String {
    format!("chunk {chunk} (rows {})", layout.chunk_rows_text(chunk))
}

/// Chunk `chunk`'s statistics block, checked against the CRC-32 that follows it.
fn read_chunk_stats(file: &mut File, layout: &ShapeLayout, chunk: u64) -> Result<Vec<u8>> {
    let len = layout.stats_len(chunk) as usize;
    let mut bytes = vec![0u8; len + STATS_CRC_BYTES as usize];
    read_at(file, layout.stats_offset(chunk), &mut bytes).context("reading them")?;
    let mut crc = [0u8; 4];
    crc.copy_from_slice(&bytes[len..]);
    bytes.truncate(len);
    check_crc(&bytes, u32::from_le_bytes(crc)).context("they are corrupt")?;
    Ok(bytes)
}
