//! The shape table of a compressed file: every shape's settings, figures and block entries,
//! its encoding, and the canonical back-to-back placement of the blocks that a reader
//! demands (see the [module docs](super)).
#![forbid(unsafe_code)]

use std::fs::File;

use anyhow::{bail, ensure, Context, Result};

use super::checks::{
    validate_figures, validate_info, MAX_BACKEND_BYTES, MAX_STAGES, MAX_STAGE_NAME_BYTES,
};
use super::info::{
    CompressedShapeInfo, Precision, ShapeFigures, SlfHeader, FRAMING, MAGIC, MAPS_VERSION,
};
use super::maps::{BlockEntry, MAPS};
use crate::math::DirectionMap;
use crate::slf::codec::{put_string, put_u32, put_u64, Cursor, MAX_NAME_BYTES, MAX_SHAPES};
use crate::slf::container::{frame, payload_start, MAX_HEADER_BYTES};
use crate::slf::settings::{Compression, Grid, Sampling, ShapeSettings};

/// The smallest table entry of one shape (empty strings, no stages): bounds the shape count
/// by the table length before anything is allocated.
const MIN_ENTRY_BYTES: usize = 4 + 8 * 4 + 2 * 8 + 4 * 8 + 4 + 8 + 4 + 4 + 4 * BLOCK_ENTRY_BYTES;
const BLOCK_ENTRY_BYTES: usize = 8 + 8 + 4;
/// The smallest stage entry: empty name, seconds.
const MIN_STAGE_BYTES: usize = 4 + 8;

/// One shape's entry in the shape table.
#[derive(Clone, Debug)]
pub(super) struct TableEntry {
    pub info: CompressedShapeInfo,
    pub figures: ShapeFigures,
    pub blocks: [BlockEntry; 4],
}

/// The shape table: the header and every shape's entry.
pub(super) struct Table {
    pub header: SlfHeader,
    pub entries: Vec<TableEntry>,
}

impl Table {
    /// Preamble, table and table CRC: the first bytes of the file.
    pub fn encode(&self) -> Vec<u8> {
        // Bounded by MAX_HEADER_BYTES in `validate_table_len`.
        frame(&MAGIC, self.version(), &self.encode_body())
    }

    /// The file's format version: 2 with a shape on a direction map other than lat-long,
    /// else 1 (so lat-long files keep their bytes).
    pub fn version(&self) -> u32 {
        let maps = self.entries.iter().map(|e| e.info.settings.grid.map);
        if maps.into_iter().any(|m| m != DirectionMap::LatLong) {
            MAPS_VERSION
        } else {
            1
        }
    }

    pub fn encode_body(&self) -> Vec<u8> {
        let header = &self.header;
        let mut out = Vec::new();
        put_u64(&mut out, header.scene_hash);
        put_u64(&mut out, header.settings_hash);
        put_u32(&mut out, header.precision.code());
        put_u32(&mut out, header.shape_count);
        for entry in &self.entries {
            encode_entry(&mut out, entry);
        }
        if self.version() >= MAPS_VERSION {
            for entry in &self.entries {
                put_u32(&mut out, entry.info.settings.grid.map.id());
            }
        }
        out
    }

    /// The offset of the first map block: right after the table CRC.
    pub fn blocks_start(body_len: u64) -> u64 {
        payload_start(body_len)
    }

    /// Sets every block's offset and length to the canonical back-to-back placement starting
    /// at `start`; returns the file length it implies. CRCs are left as they are.
    pub fn place_blocks(&mut self, start: u64) -> Result<u64> {
        let precision = self.header.precision;
        let mut offset = start;
        for entry in &mut self.entries {
            for (block, map) in entry.blocks.iter_mut().zip(MAPS) {
                block.offset = offset;
                block.len = map.block_bytes(&entry.info, precision)?;
                offset = offset
                    .checked_add(block.len)
                    .context("the blocks' total size overflows a 64-bit offset")?;
            }
        }
        Ok(offset)
    }

    /// Checks every limit and the consistency a file must have, whoever wrote it.
    pub fn validate(&self) -> Result<()> {
        ensure!(
            self.entries.len() <= MAX_SHAPES,
            "{} shapes (limit {MAX_SHAPES})",
            self.entries.len()
        );
        ensure!(
            self.header.shape_count as usize == self.entries.len(),
            "the header counts {} shapes, the table holds {}",
            self.header.shape_count,
            self.entries.len()
        );
        let mut names: Vec<&str> = self.entries.iter().map(|e| e.info.name.as_str()).collect();
        names.sort_unstable();
        if let Some(pair) = names.windows(2).find(|pair| pair[0] == pair[1]) {
            bail!(
                "two shapes are named {:?}; shape names must be unique",
                pair[0]
            );
        }
        for (index, entry) in self.entries.iter().enumerate() {
            validate_info(&entry.info)
                .and_then(|()| validate_figures(&entry.figures))
                .with_context(|| format!("shape {index} '{}'", entry.info.name))?;
        }
        Ok(())
    }
}

fn encode_entry(out: &mut Vec<u8>, entry: &TableEntry) {
    let (info, figures) = (&entry.info, &entry.figures);
    put_string(out, &info.name);
    let ShapeSettings {
        grid: g,
        sampling: s,
        compression: c,
    } = info.settings;
    // The on-disk order: x, y, z, w, s, spp, terms, clusters.
    for value in [g.x, g.y, g.z, g.w, s.s, s.spp, c.k, c.clusters] {
        put_u32(out, value);
    }
    put_u64(out, figures.memory_bytes);
    put_u64(out, figures.raw_bytes);
    for value in [
        figures.compression_ratio,
        figures.eq24_error,
        figures.relative_rmse,
        figures.psnr_db,
    ] {
        put_u64(out, value.to_bits());
    }
    put_u32(out, u32::from(figures.f16_relative_rmse.is_some()));
    put_u64(out, figures.f16_relative_rmse.unwrap_or(0.0).to_bits());
    put_string(out, &figures.backend);
    // Bounded by MAX_STAGES in `validate_figures`.
    put_u32(out, figures.stage_seconds.len() as u32);
    for (stage, seconds) in &figures.stage_seconds {
        put_string(out, stage);
        put_u64(out, seconds.to_bits());
    }
    for block in &entry.blocks {
        put_u64(out, block.offset);
        put_u64(out, block.len);
        put_u32(out, block.crc);
    }
}

pub(super) fn validate_table_len(body_len: usize) -> Result<()> {
    ensure!(
        body_len as u64 <= MAX_HEADER_BYTES,
        "the shape table would be {body_len} bytes (limit {MAX_HEADER_BYTES})"
    );
    Ok(())
}

/// Reads and checks the preamble and the shape table of `file` (`len` bytes long), and that
/// the blocks it places fill the rest of the file exactly.
pub(super) fn read_table(file: &mut File, len: u64) -> Result<Table> {
    let framed = FRAMING.read(file, len)?;
    let table = decode_body(framed.body(), framed.version).context("corrupt shape table")?;
    table.validate().context("corrupt shape table")?;
    check_placement(table, framed.end(), len)
}

/// Checks that every stored block entry has the canonical offset and length and that the
/// blocks end exactly at the end of the file.
fn check_placement(table: Table, blocks_start: u64, len: u64) -> Result<Table> {
    let mut canonical = Table {
        header: table.header.clone(),
        entries: table.entries.clone(),
    };
    let end = canonical
        .place_blocks(blocks_start)
        .context("corrupt shape table")?;
    for (index, (stored, expected)) in table.entries.iter().zip(&canonical.entries).enumerate() {
        for ((got, want), map) in stored.blocks.iter().zip(&expected.blocks).zip(MAPS) {
            ensure!(
                (got.offset, got.len) == (want.offset, want.len),
                "corrupt shape table: shape {index} '{}': the {} is placed at {}+{} bytes, its \
                 dimensions place it at {}+{}",
                stored.info.name,
                map.name(),
                got.offset,
                got.len,
                want.offset,
                want.len
            );
        }
    }
    FRAMING.check_length(len, end)?;
    Ok(table)
}

/// The table of format `version` (2: each shape's direction map after the entries).
fn decode_body(body: &[u8], version: u32) -> Result<Table> {
    let mut cursor = Cursor::new(body, "the table");
    let scene_hash = cursor.u64("scene_hash")?;
    let settings_hash = cursor.u64("settings_hash")?;
    let precision = Precision::from_code(cursor.u32("precision")?)?;
    let shape_count = cursor.u32("shape count")?;
    let count = shape_count as usize;
    ensure!(
        count <= MAX_SHAPES && count <= cursor.remaining() / MIN_ENTRY_BYTES,
        "shape count {count} does not fit the {}-byte table",
        body.len()
    );
    let mut entries = Vec::with_capacity(count);
    for index in 0..count {
        let entry = decode_entry(&mut cursor).with_context(|| format!("shape {index}"))?;
        entries.push(entry);
    }
    if version >= MAPS_VERSION {
        for (index, entry) in entries.iter_mut().enumerate() {
            let name = &entry.info.name;
            let id = cursor.u32(&format!("shape {index} '{name}' map"))?;
            entry.info.settings.grid.map = DirectionMap::from_id(id)
                .with_context(|| format!("shape {index} '{name}': unknown direction map {id}"))?;
        }
    }
    ensure!(
        cursor.remaining() == 0,
        "{} unexpected bytes after the last shape",
        cursor.remaining()
    );
    let header = SlfHeader {
        scene_hash,
        settings_hash,
        precision,
        shape_count,
    };
    Ok(Table { header, entries })
}

fn decode_entry(cursor: &mut Cursor<'_>) -> Result<TableEntry> {
    let info = decode_info(cursor)?;
    let figures = decode_figures(cursor)?;
    let mut blocks = [BlockEntry::default(); 4];
    for block in &mut blocks {
        *block = BlockEntry {
            offset: cursor.u64("block offset")?,
            len: cursor.u64("block length")?,
            crc: cursor.u32("block crc")?,
        };
    }
    Ok(TableEntry {
        info,
        figures,
        blocks,
    })
}

/// The name and the eight settings, in their on-disk order.
fn decode_info(cursor: &mut Cursor<'_>) -> Result<CompressedShapeInfo> {
    let name = cursor.string(MAX_NAME_BYTES, "name")?;
    let mut dimensions = [0u32; 8];
    for value in &mut dimensions {
        *value = cursor.u32("dimensions")?;
    }
    let [x, y, z, w, s, spp, k, clusters] = dimensions;
    let settings = ShapeSettings {
        grid: Grid {
            x,
            y,
            z,
            w,
            map: DirectionMap::LatLong,
        },
        sampling: Sampling { s, spp },
        compression: Compression { k, clusters },
    };
    Ok(CompressedShapeInfo { name, settings })
}

fn decode_figures(cursor: &mut Cursor<'_>) -> Result<ShapeFigures> {
    let memory_bytes = cursor.u64("memory_bytes")?;
    let raw_bytes = cursor.u64("raw_bytes")?;
    let compression_ratio = cursor.f64("compression_ratio")?;
    let eq24_error = cursor.f64("eq24_error")?;
    let relative_rmse = cursor.f64("relative_rmse")?;
    let psnr_db = cursor.f64("psnr_db")?;
    let f16_flag = cursor.u32("f16 flag")?;
    let f16_value = cursor.f64("f16_relative_rmse")?;
    let f16_relative_rmse = match f16_flag {
        0 => None,
        1 => Some(f16_value),
        _ => bail!("f16 flag {f16_flag} is neither 0 nor 1"),
    };
    let backend = cursor.string(MAX_BACKEND_BYTES, "backend")?;
    let stages = cursor.u32("stage count")? as usize;
    ensure!(
        stages <= MAX_STAGES && stages <= cursor.remaining() / MIN_STAGE_BYTES,
        "stage count {stages} exceeds {MAX_STAGES} or the table"
    );
    let mut stage_seconds = Vec::with_capacity(stages);
    for _ in 0..stages {
        let stage = cursor.string(MAX_STAGE_NAME_BYTES, "stage name")?;
        stage_seconds.push((stage, cursor.f64("stage seconds")?));
    }
    Ok(ShapeFigures {
        memory_bytes,
        raw_bytes,
        compression_ratio,
        eq24_error,
        relative_rmse,
        psnr_db,
        f16_relative_rmse,
        backend,
        stage_seconds,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_entry_bytes_is_an_empty_entry() {
        let mut out = Vec::new();
        let entry = TableEntry {
            info: CompressedShapeInfo {
                name: String::new(),
                settings: ShapeSettings {
                    grid: Grid {
                        x: 1,
                        y: 1,
                        z: 1,
                        w: 1,
                        map: DirectionMap::LatLong,
                    },
                    sampling: Sampling { s: 1, spp: 1 },
                    compression: Compression { k: 1, clusters: 1 },
                },
            },
            figures: ShapeFigures {
                memory_bytes: 0,
                raw_bytes: 0,
                compression_ratio: 0.0,
                eq24_error: 0.0,
                relative_rmse: 0.0,
                psnr_db: 0.0,
                f16_relative_rmse: None,
                backend: String::new(),
                stage_seconds: Vec::new(),
            },
            blocks: [BlockEntry::default(); 4],
        };
        encode_entry(&mut out, &entry);
        assert_eq!(out.len(), MIN_ENTRY_BYTES);
    }
}
