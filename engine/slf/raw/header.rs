//! What a raw bake says about itself: the header's types, its body's encoding and the limits
//! every header is checked against, whoever wrote it (see the [module docs](super)).
#![forbid(unsafe_code)]

use std::ops::Range;

use anyhow::{bail, ensure, Context, Result};

use crate::math::DirectionMap;
use crate::slf::codec::{
    check_grid_axes, put_string, put_u32, Cursor, MAX_COLUMNS, MAX_NAME_BYTES, MAX_PARAM,
    MAX_SHAPES,
};
use crate::slf::container::{Framing, MAX_HEADER_BYTES};
use crate::slf::settings::{Compression, Grid, Sampling, ShapeSettings};

/// The first 8 bytes of every raw bake.
pub const MAGIC: [u8; 8] = *b"SLFRAW\0\0";
/// The first 8 bytes of a shard of a bake (see the module docs).
pub const PART_MAGIC: [u8; 8] = *b"SLFPART\0";
/// The newest format version this build reads: 3, the version of bakes on a direction map other
/// than the seed's.
pub const FORMAT_VERSION: u32 = 3;
/// The version of a bake without per-cell statistics (every non-adaptive bake): its bytes are
/// those of the first format, so older readers keep reading it.
pub const PLAIN_VERSION: u32 = 1;
/// The version of an adaptive bake: its header records the stop rule and every chunk carries
/// its cells' statistics (see the module docs).
pub const STATS_VERSION: u32 = 2;
/// The version of a bake with a shape on a direction map other than lat-long: after the shapes
/// a flag (1: the adaptive stop rule follows, and the chunks carry statistics as in version 2),
/// then each shape's map id (see the module docs).
pub const MAPS_VERSION: u32 = 3;
/// Most shards one bake may be cut into.
pub const MAX_SHARDS: u32 = 1 << 16;

/// How the raw format names its parts.
pub(super) const FRAMING: Framing = Framing {
    magics: &[MAGIC, PART_MAGIC],
    version: FORMAT_VERSION,
    file: "raw bake",
    header: "header",
    short: "header",
    last_piece: "chunk",
};

const MAX_QUALITY_BYTES: usize = 64;
/// Largest matrix of one shape in bytes (256 TiB), so that every offset sum fits in a u64.
const MAX_SHAPE_BYTES: u64 = 1 << 48;
/// Bytes of one f32 RGB triple.
pub(super) const TRIPLE_BYTES: u64 = 12;
/// The fewest bytes one shape's entry takes (empty name): bounds the shape count.
const MIN_SHAPE_ENTRY_BYTES: usize = 40;

/// One shape's entry in the header: its grid and sampling, and the compression planned.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawShapeInfo {
    /// The shape's name (mesh/primitive), for messages.
    pub name: String,
    /// The shape's settings as planned (k and η for the compression to come).
    pub settings: ShapeSettings,
}

impl RawShapeInfo {
    /// m = X·Y, the number of points (matrix rows).
    pub fn rows(&self) -> usize {
        self.settings.grid.rows() as usize
    }

    /// n = Z·W, the number of directions (matrix columns).
    pub fn columns(&self) -> usize {
        self.settings.grid.columns() as usize
    }

    /// Floats in one stored row: 3·n (RGB per direction).
    pub fn row_floats(&self) -> usize {
        3 * self.columns()
    }
}

/// The stop rule of an adaptive bake (`bake::adaptive`), as its version-2 header records it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawAdaptive {
    /// Relative standard error a cell stops at (0.01 = 1%), in (0, 1].
    pub target: f32,
    /// Radiance under which the target is relative to this floor instead (≥ 0).
    pub floor: f32,
    /// Batches every cell takes before it may stop (≥ 1).
    pub min_batches: u32,
    /// Batches at most per cell (the cap), `min_batches..=`[`MAX_STORED_BATCHES`].
    pub max_batches: u32,
    /// Fewest paths one batch holds (≥ 1).
    pub min_batch_paths: u32,
}

// Validated finite (never NaN), so equality is reflexive.
impl Eq for RawAdaptive {}

/// Most batches a cell may record: its count is stored as a u16.
pub const MAX_STORED_BATCHES: u32 = u16::MAX as u32;

/// Everything a raw bake says about itself before its matrices.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawHeader {
    /// Hash of the scene content the bake was made from.
    pub scene_hash: u64,
    /// Hash of the bake settings (everything but the seed that affects the radiance).
    pub settings_hash: u64,
    /// The bake's random seed.
    pub seed: u64,
    /// The quality preset name (`draft`, `preview`, `final`, `paper`).
    pub quality: String,
    /// The shapes, in the order their chunks appear.
    pub shapes: Vec<RawShapeInfo>,
    /// An adaptive bake's stop rule (`None`: a fixed-sample bake, format version 1). With it
    /// the file is version 2 and stores every cell's statistics ([`crate::slf::raw::CellStats`]).
    pub adaptive: Option<RawAdaptive>,
}

impl RawHeader {
    /// The format version a file with this header has: 3 with a shape on a map other than
    /// lat-long, else 2 with statistics, else 1 (so lat-long bakes keep their bytes).
    pub fn version(&self) -> u32 {
        if self
            .shapes
            .iter()
            .any(|s| s.settings.grid.map != DirectionMap::LatLong)
        {
            MAPS_VERSION
        } else if self.adaptive.is_some() {
            STATS_VERSION
        } else {
            PLAIN_VERSION
        }
    }
}

/// Which rows of each shape a shard file holds (see the module docs).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawPart {
    /// This shard's index, `0..count`.
    pub index: u32,
    /// How many shards the bake is cut into.
    pub count: u32,
    /// Per shape of the header: the row ranges held, ascending and disjoint (maybe none).
    pub ranges: Vec<Vec<Range<u32>>>,
}

impl RawPart {
    /// Rows of shape `shape` this shard holds (its stored rows).
    pub fn rows(&self, shape: usize) -> u64 {
        self.ranges.get(shape).map_or(0, |ranges| {
            ranges
                .iter()
                .map(|r| u64::from(r.end.saturating_sub(r.start)))
                .sum()
        })
    }
}

impl std::fmt::Display for RawPart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "shard {}/{}", self.index, self.count)
    }
}

/// Rows of shape `shape` a file stores: all of them, or a shard's.
pub(super) fn stored_rows(info: &RawShapeInfo, part: Option<&RawPart>, shape: usize) -> u64 {
    part.map_or(info.rows() as u64, |part| part.rows(shape))
}

pub(super) fn validate_header(header: &RawHeader) -> Result<()> {
    ensure!(
        header.quality.len() <= MAX_QUALITY_BYTES,
        "quality name is {} bytes long (limit {MAX_QUALITY_BYTES})",
        header.quality.len()
    );
    ensure!(
        header.shapes.len() <= MAX_SHAPES,
        "{} shapes (limit {MAX_SHAPES})",
        header.shapes.len()
    );
    for (index, info) in header.shapes.iter().enumerate() {
        validate_shape(info).with_context(|| format!("shape {index} '{}'", info.name))?;
    }
    if let Some(adaptive) = &header.adaptive {
        validate_adaptive(adaptive)?;
    }
    let body_len = encode_body(header, None, &vec![0; header.shapes.len()]).len() as u64;
    ensure!(
        body_len <= MAX_HEADER_BYTES,
        "the header would be {body_len} bytes (limit {MAX_HEADER_BYTES})"
    );
    Ok(())
}

fn validate_shape(info: &RawShapeInfo) -> Result<()> {
    ensure!(
        info.name.len() <= MAX_NAME_BYTES,
        "name is {} bytes long (limit {MAX_NAME_BYTES})",
        info.name.len()
    );
    let grid = info.settings.grid;
    check_grid_axes(&grid)?;
    let (sampling, compression) = (info.settings.sampling, info.settings.compression);
    for (field, value) in [
        ("s", sampling.s),
        ("k", compression.k),
        ("clusters", compression.clusters),
        ("spp", sampling.spp),
    ] {
        ensure!(
            (1..=MAX_PARAM).contains(&value),
            "{field} = {value} is outside 1..={MAX_PARAM}"
        );
    }
    let rows = grid.rows();
    ensure!(
        rows <= u64::from(u32::MAX),
        "X·Y = {rows} rows exceed {}",
        u32::MAX
    );
    let columns = grid.columns();
    ensure!(
        columns <= MAX_COLUMNS,
        "Z·W = {columns} directions exceed {MAX_COLUMNS}"
    );
    let bytes = rows * columns * TRIPLE_BYTES;
    ensure!(
        bytes <= MAX_SHAPE_BYTES,
        "the matrix would be {bytes} bytes (limit {MAX_SHAPE_BYTES})"
    );
    Ok(())
}

fn validate_adaptive(a: &RawAdaptive) -> Result<()> {
    ensure!(
        a.target.is_finite() && a.target > 0.0 && a.target <= 1.0,
        "adaptive target {} is outside (0, 1]",
        a.target
    );
    ensure!(
        a.floor.is_finite() && a.floor >= 0.0,
        "adaptive floor {} is not a finite radiance ≥ 0",
        a.floor
    );
    ensure!(
        a.min_batches >= 1 && a.min_batches <= a.max_batches && a.max_batches <= MAX_STORED_BATCHES,
        "adaptive batches {}..={} are not within 1..={MAX_STORED_BATCHES}",
        a.min_batches,
        a.max_batches
    );
    ensure!(
        (1..=MAX_PARAM).contains(&a.min_batch_paths),
        "adaptive batch size {} paths is outside 1..={MAX_PARAM}",
        a.min_batch_paths
    );
    Ok(())
}

/// A shard's ranges: one list per shape, each range non-empty, inside the shape, ascending
/// and disjoint.
pub(super) fn validate_part(part: &RawPart, header: &RawHeader) -> Result<()> {
    ensure!(
        (1..=MAX_SHARDS).contains(&part.count),
        "shard count {} is outside 1..={MAX_SHARDS}",
        part.count
    );
    ensure!(
        part.index < part.count,
        "shard index {} is not below the shard count {}",
        part.index,
        part.count
    );
    ensure!(
        part.ranges.len() == header.shapes.len(),
        "the shard lists rows of {} shapes, the header has {}",
        part.ranges.len(),
        header.shapes.len()
    );
    for (shape, (ranges, info)) in part.ranges.iter().zip(&header.shapes).enumerate() {
        let mut end = 0u64;
        for range in ranges {
            ensure!(
                u64::from(range.start) >= end
                    && range.start < range.end
                    && u64::from(range.end) <= info.rows() as u64,
                "shape {shape} '{}': shard rows {}..{} are empty, out of order or beyond its {} rows",
                info.name,
                range.start,
                range.end,
                info.rows()
            );
            end = u64::from(range.end);
        }
    }
    Ok(())
}

/// The header body: the bake's fields, each shape's entry with its chunk height, and for a
/// shard its rows.
pub(super) fn encode_body(
    header: &RawHeader,
    part: Option<&RawPart>,
    chunk_rows: &[u32],
) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(&header.scene_hash.to_le_bytes());
    out.extend_from_slice(&header.settings_hash.to_le_bytes());
    out.extend_from_slice(&header.seed.to_le_bytes());
    put_string(&mut out, &header.quality);
    put_u32(&mut out, header.shapes.len() as u32);
    for (info, &rows) in header.shapes.iter().zip(chunk_rows) {
        put_string(&mut out, &info.name);
        let ShapeSettings {
            grid: g,
            sampling: s,
            compression: c,
        } = info.settings;
        for value in [g.x, g.y, g.z, g.w, s.s, c.k, c.clusters, s.spp, rows] {
            put_u32(&mut out, value);
        }
    }
    let version = header.version();
    if version >= MAPS_VERSION {
        put_u32(&mut out, u32::from(header.adaptive.is_some()));
    }
    if let Some(a) = &header.adaptive {
        for value in [a.target.to_bits(), a.floor.to_bits()] {
            put_u32(&mut out, value);
        }
        for value in [a.min_batches, a.max_batches, a.min_batch_paths] {
            put_u32(&mut out, value);
        }
    }
    if version >= MAPS_VERSION {
        for info in &header.shapes {
            put_u32(&mut out, info.settings.grid.map.id());
        }
    }
    if let Some(part) = part {
        put_u32(&mut out, part.index);
        put_u32(&mut out, part.count);
        for ranges in &part.ranges {
            // Bounded by the header size limit, checked by the caller.
            put_u32(&mut out, ranges.len() as u32);
            for range in ranges {
                put_u32(&mut out, range.start);
                put_u32(&mut out, range.end);
            }
        }
    }
    out
}

/// A decoded header body: the header, a shard's rows, each shape's chunk height.
pub(super) type DecodedBody = (RawHeader, Option<RawPart>, Vec<u32>);

/// Decodes a header body of format `version` (2: with the adaptive stop rule after the shapes;
/// 3: a flag saying whether it follows, then the shapes' maps).
pub(super) fn decode_body(body: &[u8], is_part: bool, version: u32) -> Result<DecodedBody> {
    let mut cursor = Cursor::new(body, "header body");
    let scene_hash = cursor.u64("scene_hash")?;
    let settings_hash = cursor.u64("settings_hash")?;
    let seed = cursor.u64("seed")?;
    let quality = cursor.string(MAX_QUALITY_BYTES, "quality")?;
    let count = cursor.u32("shape count")? as usize;
    ensure!(
        count <= MAX_SHAPES && count <= cursor.remaining() / MIN_SHAPE_ENTRY_BYTES,
        "shape count {count} does not fit the {}-byte header",
        body.len()
    );
    let mut shapes = Vec::with_capacity(count);
    let mut chunk_rows = Vec::with_capacity(count);
    for index in 0..count {
        let (info, rows) = decode_shape(&mut cursor, index)?;
        shapes.push(info);
        chunk_rows.push(rows);
    }
    let adaptive_follows = match version {
        PLAIN_VERSION => false,
        STATS_VERSION => true,
        _ => match cursor.u32("adaptive flag")? {
            0 => false,
            1 => true,
            flag => bail!("adaptive flag {flag} is neither 0 nor 1"),
        },
    };
    let adaptive = if adaptive_follows {
        Some(decode_adaptive(&mut cursor)?)
    } else {
        None
    };
    if version >= MAPS_VERSION {
        for (index, info) in shapes.iter_mut().enumerate() {
            let id = cursor.u32(&format!("shape {index} '{}' map", info.name))?;
            info.settings.grid.map = DirectionMap::from_id(id).with_context(|| {
                format!("shape {index} '{}': unknown direction map {id}", info.name)
            })?;
        }
    }
    let part = if is_part {
        Some(decode_part(&mut cursor, count)?)
    } else {
        None
    };
    ensure!(
        cursor.remaining() == 0,
        "{} unexpected bytes after the last shape",
        cursor.remaining()
    );
    let header = RawHeader {
        scene_hash,
        settings_hash,
        seed,
        quality,
        shapes,
        adaptive,
    };
    Ok((header, part, chunk_rows))
}

/// The adaptive stop rule of a version-2 header.
fn decode_adaptive(cursor: &mut Cursor) -> Result<RawAdaptive> {
    let target = f32::from_bits(cursor.u32("adaptive target")?);
    let floor = f32::from_bits(cursor.u32("adaptive floor")?);
    Ok(RawAdaptive {
        target,
        floor,
        min_batches: cursor.u32("adaptive minimum batches")?,
        max_batches: cursor.u32("adaptive maximum batches")?,
        min_batch_paths: cursor.u32("adaptive batch size")?,
    })
}

/// Shape `index`'s entry: its info and chunk height.
fn decode_shape(cursor: &mut Cursor, index: usize) -> Result<(RawShapeInfo, u32)> {
    let name = cursor.string(MAX_NAME_BYTES, &format!("shape {index} name"))?;
    let mut fields = [0u32; 9];
    for field in &mut fields {
        *field = cursor.u32(&format!("shape {index} '{name}'"))?;
    }
    let [x, y, z, w, s, k, clusters, spp, rows] = fields;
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
    Ok((RawShapeInfo { name, settings }, rows))
}

/// The shard section at the end of a shard's header body.
fn decode_part(cursor: &mut Cursor, shapes: usize) -> Result<RawPart> {
    let index = cursor.u32("shard index")?;
    let count = cursor.u32("shard count")?;
    let mut ranges = Vec::with_capacity(shapes);
    for shape in 0..shapes {
        let n = cursor.u32(&format!("shape {shape} shard range count"))? as usize;
        ensure!(
            n <= cursor.remaining() / 8,
            "shape {shape}: {n} shard ranges do not fit the header"
        );
        let mut list = Vec::with_capacity(n);
        for _ in 0..n {
            let start = cursor.u32(&format!("shape {shape} shard range"))?;
            let end = cursor.u32(&format!("shape {shape} shard range"))?;
            list.push(start..end);
        }
        ranges.push(list);
    }
    Ok(RawPart {
        index,
        count,
        ranges,
    })
}
