//! Where everything of a raw bake lies: the header as stored, each shape's fixed chunk slots
//! (see "Why fixed chunk slots" in the [module docs](super)) and the 32-byte chunk headers.
#![forbid(unsafe_code)]

use std::fs::File;

use anyhow::{ensure, Context, Result};

use super::header::{
    decode_body, encode_body, stored_rows, validate_header, validate_part, RawHeader, RawPart,
    RawShapeInfo, FRAMING, MAGIC, PART_MAGIC, TRIPLE_BYTES,
};
use super::stats::{STATS_CRC_BYTES, STAT_BYTES};
use crate::slf::codec::le_u32;
use crate::slf::container::{frame, payload_start, MAX_HEADER_BYTES};

/// Target payload size of one chunk: big enough that the per-chunk fsync costs little, small
/// enough that a kill loses little work.
pub const CHUNK_TARGET_BYTES: u64 = 4 << 20;

const CHUNK_TAG: [u8; 4] = *b"CHNK";
pub(super) const CHUNK_HEADER_BYTES: u64 = 32;

/// Where one shape's chunks lie: everything follows from the header.
#[derive(Clone, Copy, Debug)]
pub(super) struct ShapeLayout {
    pub rows: u64,
    pub row_bytes: u64,
    /// Bytes of one row's cell statistics (0 without statistics: format version 1).
    pub stat_row_bytes: u64,
    pub chunk_rows: u64,
    pub chunks: u64,
    /// Offset of chunk 0's chunk header.
    pub start: u64,
}

impl ShapeLayout {
    /// The layout of `rows` stored rows of `info` (all its rows, or a shard's), each chunk
    /// with its cells' statistics when `stats`.
    pub fn new(
        info: &RawShapeInfo,
        rows: u64,
        chunk_rows: u32,
        start: u64,
        stats: bool,
    ) -> Result<ShapeLayout> {
        let row_bytes = info.columns() as u64 * TRIPLE_BYTES;
        let stat_row_bytes = if stats {
            info.columns() as u64 * STAT_BYTES
        } else {
            0
        };
        let chunk_rows = u64::from(chunk_rows);
        ensure!(
            (1..=rows.max(1)).contains(&chunk_rows),
            "shape '{}': chunk_rows {chunk_rows} is outside 1..={}",
            info.name,
            rows.max(1)
        );
        let layout = ShapeLayout {
            rows,
            row_bytes,
            stat_row_bytes,
            chunk_rows,
            chunks: rows.div_ceil(chunk_rows),
            start,
        };
        Ok(layout)
    }

    /// The canonical chunk height for `rows` stored rows of a shape: about
    /// [`CHUNK_TARGET_BYTES`], at least one row.
    pub fn canonical_chunk_rows(info: &RawShapeInfo, rows: u64) -> u32 {
        let row_bytes = info.columns() as u64 * TRIPLE_BYTES;
        let rows = (CHUNK_TARGET_BYTES / row_bytes).clamp(1, rows.max(1));
        // `rows` ≤ m ≤ u32::MAX, checked by `validate_shape`.
        u32::try_from(rows).unwrap_or(u32::MAX)
    }

    pub fn chunk_first_row(&self, chunk: u64) -> u64 {
        chunk * self.chunk_rows
    }

    pub fn chunk_row_count(&self, chunk: u64) -> u64 {
        self.chunk_rows.min(self.rows - self.chunk_first_row(chunk))
    }

    pub fn chunk_payload_len(&self, chunk: u64) -> u64 {
        self.chunk_row_count(chunk) * self.row_bytes
    }

    /// Whether every chunk carries its cells' statistics (format version 2).
    pub fn has_stats(&self) -> bool {
        self.stat_row_bytes > 0
    }

    /// Bytes after a chunk's payload: its statistics block and the block's CRC, if any.
    fn stats_block_bytes(&self, rows: u64) -> u64 {
        if self.has_stats() {
            rows * self.stat_row_bytes + STATS_CRC_BYTES
        } else {
            0
        }
    }

    /// Offset of the chunk header; every chunk but the last has the full size.
    pub fn chunk_offset(&self, chunk: u64) -> u64 {
        let slot = CHUNK_HEADER_BYTES
            + self.chunk_rows * self.row_bytes
            + self.stats_block_bytes(self.chunk_rows);
        self.start + chunk * slot
    }

    pub fn payload_offset(&self, chunk: u64) -> u64 {
        self.chunk_offset(chunk) + CHUNK_HEADER_BYTES
    }

    /// Offset of the chunk's statistics (right after its payload).
    pub fn stats_offset(&self, chunk: u64) -> u64 {
        self.payload_offset(chunk) + self.chunk_payload_len(chunk)
    }

    /// Bytes of the chunk's statistics (0 without).
    pub fn stats_len(&self, chunk: u64) -> u64 {
        self.chunk_row_count(chunk) * self.stat_row_bytes
    }

    /// Offset of the CRC-32 of the chunk's statistics (right after them).
    pub fn stats_crc_offset(&self, chunk: u64) -> u64 {
        self.stats_offset(chunk) + self.stats_len(chunk)
    }

    /// Where the chunk ends: the next chunk's header, or the end of the shape.
    pub fn chunk_end(&self, chunk: u64) -> u64 {
        self.stats_offset(chunk) + self.stats_block_bytes(self.chunk_row_count(chunk))
    }

    /// Bytes of the whole shape: every chunk.
    fn bytes(&self) -> u64 {
        self.rows * (self.row_bytes + self.stat_row_bytes)
            + self.chunks * (CHUNK_HEADER_BYTES + self.stats_block_bytes(0))
    }

    /// Rows `a..b` of chunk `chunk`, for messages.
    pub fn chunk_rows_text(&self, chunk: u64) -> String {
        let first = self.chunk_first_row(chunk);
        format!("{first}..{}", first + self.chunk_row_count(chunk))
    }
}

/// The header as it is stored, with the layout it implies.
pub(super) struct StoredHeader {
    pub header: RawHeader,
    /// Set for a shard file.
    pub part: Option<RawPart>,
    pub layouts: Vec<ShapeLayout>,
    /// The file length the header implies.
    pub total_len: u64,
}

impl StoredHeader {
    /// Validates `header` (and `part`) and fixes the chunk heights: the layout a new bake or
    /// shard gets.
    pub fn canonical(header: &RawHeader, part: Option<RawPart>) -> Result<StoredHeader> {
        validate_header(header)?;
        if let Some(part) = &part {
            validate_part(part, header)?;
        }
        let chunk_rows: Vec<u32> = header
            .shapes
            .iter()
            .enumerate()
            .map(|(shape, info)| {
                ShapeLayout::canonical_chunk_rows(info, stored_rows(info, part.as_ref(), shape))
            })
            .collect();
        let body_len = encode_body(header, part.as_ref(), &chunk_rows).len() as u64;
        ensure!(
            body_len <= MAX_HEADER_BYTES,
            "the header would be {body_len} bytes (limit {MAX_HEADER_BYTES})"
        );
        StoredHeader::with_layout(header.clone(), part, &chunk_rows, body_len)
    }

    fn with_layout(
        header: RawHeader,
        part: Option<RawPart>,
        chunk_rows: &[u32],
        body_len: u64,
    ) -> Result<StoredHeader> {
        let mut offset = payload_start(body_len);
        let mut layouts = Vec::with_capacity(header.shapes.len());
        let stats = header.adaptive.is_some();
        for (shape, (info, &chunk)) in header.shapes.iter().zip(chunk_rows).enumerate() {
            let rows = stored_rows(info, part.as_ref(), shape);
            let layout = ShapeLayout::new(info, rows, chunk, offset, stats)?;
            // Each shape is below 2^50 bytes, but 2^16 of them could overflow a u64.
            offset = offset
                .checked_add(layout.bytes())
                .context("the shapes' total size overflows a 64-bit offset")?;
            layouts.push(layout);
        }
        Ok(StoredHeader {
            header,
            part,
            layouts,
            total_len: offset,
        })
    }

    fn chunk_rows(&self) -> Vec<u32> {
        self.layouts
            .iter()
            .map(|layout| u32::try_from(layout.chunk_rows).unwrap_or(u32::MAX))
            .collect()
    }

    /// Preamble, body and header CRC: the first bytes of the file.
    pub fn encode(&self) -> Vec<u8> {
        let body = encode_body(&self.header, self.part.as_ref(), &self.chunk_rows());
        let magic = if self.part.is_some() {
            &PART_MAGIC
        } else {
            &MAGIC
        };
        frame(magic, self.header.version(), &body)
    }

    /// Reads and checks the preamble and header of `file` (`len` bytes long).
    pub fn read(file: &mut File, len: u64) -> Result<StoredHeader> {
        let framed = FRAMING.read(file, len)?;
        let is_part = framed.magic == PART_MAGIC;
        let (header, part, chunk_rows) =
            decode_body(framed.body(), is_part, framed.version).context("corrupt header")?;
        validate_header(&header).context("corrupt header")?;
        if let Some(part) = &part {
            validate_part(part, &header).context("corrupt header")?;
        }
        StoredHeader::with_layout(header, part, &chunk_rows, framed.body_len())
            .context("corrupt header")
    }
}

/// The 32-byte chunk header that precedes a payload.
pub(super) fn encode_chunk_header(
    shape: usize,
    layout: &ShapeLayout,
    chunk: u64,
    payload_crc: u32,
) -> [u8; 32] {
    let mut bytes = [0u8; 32];
    bytes[0..4].copy_from_slice(&CHUNK_TAG);
    // Shape and row indices fit in u32 (validated limits).
    bytes[4..8].copy_from_slice(&(shape as u32).to_le_bytes());
    bytes[8..12].copy_from_slice(&(layout.chunk_first_row(chunk) as u32).to_le_bytes());
    bytes[12..16].copy_from_slice(&(layout.chunk_row_count(chunk) as u32).to_le_bytes());
    bytes[16..24].copy_from_slice(&layout.chunk_payload_len(chunk).to_le_bytes());
    bytes[24..28].copy_from_slice(&payload_crc.to_le_bytes());
    let crc = crc32fast::hash(&bytes[..28]);
    bytes[28..32].copy_from_slice(&crc.to_le_bytes());
    bytes
}

/// Checks a stored chunk header against the layout; returns the payload CRC it records.
pub(super) fn check_chunk_header(
    bytes: &[u8; 32],
    shape: usize,
    layout: &ShapeLayout,
    chunk: u64,
) -> Result<u32> {
    let payload_crc = le_u32(&bytes[24..28]);
    let expected = encode_chunk_header(shape, layout, chunk, payload_crc);
    ensure!(
        *bytes == expected,
        "chunk {chunk} (rows {}) has a corrupt or missing chunk header",
        layout.chunk_rows_text(chunk)
    );
    Ok(payload_crc)
}

/// The shape and chunk that end beyond `len` bytes, for the error of a truncated file.
pub(super) fn cut_at(stored: &StoredHeader, len: u64) -> Option<String> {
    let (shape, layout) = stored
        .layouts
        .iter()
        .enumerate()
        .find(|(_, layout)| layout.chunks > 0 && layout.chunk_end(layout.chunks - 1) > len)?;
    let chunk = (0..layout.chunks).find(|&chunk| layout.chunk_end(chunk) > len)?;
    let part = if layout.has_stats() && layout.stats_offset(chunk) < len {
        "the statistics of "
    } else {
        ""
    };
    Some(format!(
        "shape {shape} '{}' is cut short in {part}chunk {chunk} (rows {})",
        stored.header.shapes[shape].name,
        layout.chunk_rows_text(chunk)
    ))
}

/// The error for a chunk payload whose CRC does not match, naming the chunk.
pub(super) fn corrupt_chunk(layout: &ShapeLayout, chunk: u64) -> String {
    format!(
        "chunk {chunk} (rows {}) is corrupt",
        layout.chunk_rows_text(chunk)
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slf::settings::{Compression, Grid, Sampling, ShapeSettings};

    fn shape(x: u32, y: u32, z: u32, w: u32) -> RawShapeInfo {
        RawShapeInfo {
            name: "shape".to_string(),
            settings: ShapeSettings {
                grid: Grid {
                    x,
                    y,
                    z,
                    w,
                    map: crate::math::DirectionMap::LatLong,
                },
                sampling: Sampling { s: 1, spp: 1 },
                compression: Compression { k: 1, clusters: 1 },
            },
        }
    }

    #[test]
    fn canonical_chunks_hold_about_four_mib_and_at_least_one_row() {
        // 64×32 directions: 24 KiB rows, ⌊4 MiB / 24 KiB⌋ = 170 rows.
        assert_eq!(
            ShapeLayout::canonical_chunk_rows(&shape(20, 20, 64, 32), 400),
            170
        );
        // 1×1 directions: the whole (small) shape is one chunk.
        assert_eq!(
            ShapeLayout::canonical_chunk_rows(&shape(37, 23, 1, 1), 851),
            851
        );
        // A 6 MiB row still gets a chunk of its own.
        assert_eq!(
            ShapeLayout::canonical_chunk_rows(&shape(2, 1, 1024, 512), 2),
            1
        );
    }

    #[test]
    fn chunk_slots_tile_the_shape_without_gaps() {
        let info = shape(20, 20, 64, 32);
        let layout = ShapeLayout::new(&info, 400, 170, 100, false).expect("layout");
        assert_eq!(layout.chunks, 3);
        assert_eq!(layout.chunk_row_count(2), 60);
        let slot = CHUNK_HEADER_BYTES + 170 * layout.row_bytes;
        assert_eq!(layout.chunk_offset(1), 100 + slot);
        assert_eq!(
            layout.payload_offset(2) + layout.chunk_payload_len(2),
            100 + 3 * CHUNK_HEADER_BYTES + 400 * layout.row_bytes
        );
        assert_eq!(layout.chunk_end(2), 100 + layout.bytes());
    }

    #[test]
    fn chunks_with_statistics_hold_them_after_the_payload() {
        let info = shape(20, 20, 64, 32);
        let layout = ShapeLayout::new(&info, 400, 170, 100, true).expect("layout");
        let (rows, stats) = (layout.row_bytes, layout.stat_row_bytes);
        assert_eq!(stats, 64 * 32 * 4);
        let slot = CHUNK_HEADER_BYTES + 170 * (rows + stats) + STATS_CRC_BYTES;
        assert_eq!(layout.chunk_offset(2), 100 + 2 * slot);
        assert_eq!(
            layout.stats_offset(1),
            layout.payload_offset(1) + 170 * rows
        );
        assert_eq!(
            layout.stats_crc_offset(2),
            layout.stats_offset(2) + 60 * stats
        );
        assert_eq!(layout.chunk_end(1), layout.chunk_offset(2));
        assert_eq!(layout.chunk_end(2), 100 + layout.bytes());
    }
}
