//! Writing a compressed file: "Writing" in the [module docs](super).
#![forbid(unsafe_code)]

use std::io::{Seek, SeekFrom, Write};
use std::path::Path;

use anyhow::{Context, Result};
use half::f16;
use half::slice::HalfFloatSliceExt;

use super::checks::validate_shape_data;
use super::info::{Precision, SlfHeader, SlfShape};
use super::maps::{BlockEntry, Map, MAPS};
use super::table::{validate_table_len, Table, TableEntry};
use crate::files::write_atomically;
use crate::slf::container::f32_le_bytes;
use crate::slf::Compressed;

/// Values encoded per piece while writing (1 MiB of f32).
const PIECE_VALUES: usize = 1 << 18;

/// Rounds every map of `c` through f16 (what F16 storage does), for measuring its error.
/// Cluster ids are unchanged; a value beyond ±65504 becomes infinite (which [`write_slf`]
/// refuses).
pub fn quantize_f16(c: &Compressed) -> Compressed {
    let round = |values: &[f32]| -> Vec<f32> {
        // The writer's conversion, so the rounding is the same bit for bit.
        let mut halves = vec![f16::ZERO; values.len()];
        halves.convert_from_f32_slice(values);
        let mut out = vec![0f32; values.len()];
        halves.convert_to_f32_slice(&mut out);
        out
    };
    Compressed {
        mean: round(&c.mean),
        surface: round(&c.surface),
        view: round(&c.view),
        ..c.clone()
    }
}

/// Writes `shapes` to `path` atomically in the layout of the module docs. Refuses (before
/// writing anything) maps whose dimensions disagree with their info, cluster ids ≥ η,
/// non-finite values, duplicate names and, for [`Precision::F16`], values beyond ±65504; every
/// error names the shape.
pub fn write_slf(
    path: &Path,
    scene_hash: u64,
    settings_hash: u64,
    precision: Precision,
    shapes: &[SlfShape],
) -> Result<()> {
    let context = || format!("writing compressed SLF {}", path.display());
    let mut table = Table {
        header: SlfHeader {
            scene_hash,
            settings_hash,
            precision,
            shape_count: u32::try_from(shapes.len()).unwrap_or(u32::MAX),
        },
        entries: shapes
            .iter()
            .map(|shape| TableEntry {
                info: shape.info.clone(),
                figures: shape.figures.clone(),
                blocks: [BlockEntry::default(); 4],
            })
            .collect(),
    };
    table.validate().with_context(context)?;
    let body_len = table.encode_body().len();
    validate_table_len(body_len).with_context(context)?;
    table
        .place_blocks(Table::blocks_start(body_len as u64))
        .with_context(context)?;
    for (index, shape) in shapes.iter().enumerate() {
        validate_shape_data(shape, precision)
            .with_context(|| format!("{}: shape {index} '{}'", context(), shape.info.name))?;
    }
    write_atomically(path, |out| {
        out.write_all(&table.encode())?;
        for (entry, shape) in table.entries.iter_mut().zip(shapes) {
            for (block, map) in entry.blocks.iter_mut().zip(MAPS) {
                block.crc = write_block(out, &shape.data, map, precision).with_context(|| {
                    format!("writing the {} of shape '{}'", map.name(), entry.info.name)
                })?;
            }
        }
        out.seek(SeekFrom::Start(0))?;
        out.write_all(&table.encode())?;
        Ok(())
    })
}

/// Writes one map block in pieces; returns its CRC-32.
fn write_block(
    out: &mut impl Write,
    data: &Compressed,
    map: Map,
    precision: Precision,
) -> Result<u32> {
    let mut hasher = crc32fast::Hasher::new();
    let mut bytes = Vec::new();
    let mut halves = Vec::new();
    let mut emit = |bytes: &[u8]| -> Result<()> {
        hasher.update(bytes);
        out.write_all(bytes)?;
        Ok(())
    };
    match (map.floats(data), precision) {
        (None, _) => {
            for piece in Map::stored_ids(data).chunks(PIECE_VALUES) {
                bytes.clear();
                bytes.extend(piece.iter().flat_map(|id| id.to_le_bytes()));
                emit(&bytes)?;
            }
        }
        (Some(values), Precision::F32) => {
            for piece in values.chunks(PIECE_VALUES) {
                emit(&f32_le_bytes(piece))?;
            }
        }
        (Some(values), Precision::F16) => {
            for piece in values.chunks(PIECE_VALUES) {
                halves.resize(piece.len(), f16::ZERO);
                halves.convert_from_f32_slice(piece);
                bytes.clear();
                bytes.extend(halves.iter().flat_map(|h| h.to_le_bytes()));
                emit(&bytes)?;
            }
        }
    }
    Ok(hasher.finalize())
}
