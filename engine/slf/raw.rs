//! The raw bake file (`.slfraw`): per shape the m×n radiance matrix F, RGB, f32 (DESIGN §1, §6).
//!
//! # What it holds
//!
//! For every shape (a mesh primitive instance) the matrix F with m = X·Y rows (points, row
//! `r = y·X + x`) and n = Z·W columns (directions, column `c = v·Z + u`). A row is stored as n
//! RGB triples, `[R, G, B] × n`, each an `f32` little-endian, so a row is `12·n` bytes.
//!
//! # Byte layout (format version 1, every integer little-endian)
//!
//! ```text
//! offset 0   magic            8 bytes  b"SLFRAW\0\0"
//!        8   version          u32      1
//!       12   header_len       u32      length H of the header body (≤ 16 MiB)
//!       16   header body      H bytes  (below)
//!   16 + H   header_crc       u32      CRC-32 (IEEE) of bytes 0 .. 16 + H
//!   20 + H   chunks           every shape's chunks, shape 0 first, each shape's in row order
//!
//! header body:
//!   scene_hash u64, settings_hash u64, seed u64,
//!   quality: string, shape_count u32,
//!   per shape: name: string, x u32, y u32, z u32, w u32, s u32, k u32, clusters u32, spp u32,
//!              chunk_rows u32
//!   string = byte length u32 + UTF-8 bytes (name ≤ 1024 bytes, quality ≤ 64 bytes)
//!
//! chunk (32-byte chunk header, then the payload):
//!   tag b"CHNK", shape u32, first_row u32, row_count u32, payload_len u64,
//!   payload_crc u32 (CRC-32 of the payload), chunk_header_crc u32 (CRC-32 of the 28 bytes before),
//!   payload: rows first_row .. first_row + row_count, row_count · 12·n bytes
//! ```
//!
//! # Why fixed chunk slots
//!
//! Each shape is cut into chunks of `chunk_rows` rows (the last one shorter), where
//! `chunk_rows = clamp(⌊4 MiB / row_bytes⌋, 1, m)` is fixed by the header. Every chunk therefore
//! has a fixed size and a fixed offset computed from the header alone. That gives the three
//! properties the bake needs without a trailer index or a compaction pass at the end:
//! - **Deterministic bytes.** The final file does not depend on when the bake was interrupted or
//!   on the order in which shapes were interleaved: a resumed bake that writes the same rows
//!   produces byte-identical output (a 5.6 GB bake could not afford a canonical rewrite).
//! - **Resume.** [`RawWriter::open`] re-verifies each shape's chunks in order (chunk header and
//!   payload CRC) and continues after the last leading valid one; a torn or corrupt chunk and
//!   everything after it in that shape is simply rewritten in place.
//! - **Random access.** The reader finds any row range by arithmetic and reads only the chunks
//!   that cover it, so it never holds more than what was asked for.
//!
//! # Writing contract
//!
//! Rows of one shape arrive strictly in order: [`RawWriter::write_rows`] must continue exactly
//! at [`RawWriter::rows_done`] (the baker collects a parallel tile batch in order before handing
//! it over). Shapes may be interleaved freely. Rows are written to the OS immediately; when a
//! chunk's last row arrives its chunk header (with the payload CRC) is written and the file is
//! `fsync`ed, so a SIGKILL or power loss loses at most the chunk in flight per shape. The bake
//! goes to `path.partial`; [`RawWriter::finish`] fsyncs and renames it to `path` atomically, so
//! the final name never holds a half-written file.
//!
//! # Reading contract
//!
//! [`RawReader::open`] checks the magic, the version, the header CRC, every count against hard
//! limits, the exact file length implied by the header and every chunk header, before anything
//! is allocated from a number in the file. Payload CRCs are checked by every read. Every failure
//! is an error naming the file (and the shape and chunk where one is involved), never a panic.
//!
//! # Shards
//!
//! A bake cut over several machines (`slfvk bake --shard I/N`) writes one *shard file* per
//! machine: the same layout with magic `b"SLFPART\0"` and, at the end of the header body,
//!
//! ```text
//!   shard_index u32, shard_count u32,
//!   per shape: range_count u32, then range_count × (first_row u32, end_row u32)
//! ```
//!
//! the ascending, disjoint row ranges of each shape the shard holds ([`RawPart`]). Its chunks
//! tile those rows concatenated (the shard's *stored* rows, which `rows_done`, `write_rows` and
//! `read_rows` count), so a shard resumes, checksums and finishes exactly like a whole bake.
//! [`RawReader::open`] refuses a shard (it is not a bake anything else can use) and
//! [`RawReader::open_shard`] refuses a whole bake; `slf::merge` joins shards into the whole file.
//! A different magic rather than a version or a flag, so whole bakes keep their exact bytes.
//!
//! Not handled: two writers on the same partial file at once (no file lock).

use std::borrow::Cow;
use std::ffi::OsString;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, PoisonError};

use super::codec::{
    le_u32, put_string, put_u32, Cursor, MAX_COLUMNS, MAX_GRID, MAX_NAME_BYTES, MAX_PARAM,
    MAX_SHAPES, PREAMBLE_BYTES,
};
use anyhow::{bail, ensure, Context, Result};

/// The first 8 bytes of every raw bake.
pub const MAGIC: [u8; 8] = *b"SLFRAW\0\0";
/// The first 8 bytes of a shard of a bake (see the module docs).
pub const PART_MAGIC: [u8; 8] = *b"SLFPART\0";
/// The format version this build writes and the newest it reads.
pub const FORMAT_VERSION: u32 = 1;
/// Most shards one bake may be cut into.
pub const MAX_SHARDS: u32 = 1 << 16;
/// Target payload size of one chunk: big enough that the per-chunk fsync costs little, small
/// enough that a kill loses little work.
pub const CHUNK_TARGET_BYTES: u64 = 4 << 20;

const CHUNK_TAG: [u8; 4] = *b"CHNK";
const CHUNK_HEADER_BYTES: u64 = 32;
const HEADER_CRC_BYTES: u64 = 4;
const MAX_HEADER_BYTES: u64 = 16 << 20;
const MAX_QUALITY_BYTES: usize = 64;
/// Largest matrix of one shape in bytes (256 TiB), so that every offset sum fits in a u64.
const MAX_SHAPE_BYTES: u64 = 1 << 48;
/// Bytes of one f32 RGB triple.
const TRIPLE_BYTES: u64 = 12;

/// One shape's entry in the header: its grid and the compression plan carried along.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RawShapeInfo {
    /// The shape's name (mesh/primitive), for messages.
    pub name: String,
    /// Spatial samples along texture u.
    pub x: u32,
    /// Spatial samples along texture v.
    pub y: u32,
    /// Direction samples along ξ1 (azimuth).
    pub z: u32,
    /// Direction samples along ξ2 (polar angle).
    pub w: u32,
    /// Super-sampling: s×s sub-directions per main direction.
    pub s: u32,
    /// PCA terms planned for the compression.
    pub k: u32,
    /// Clusters (η) planned for the compression.
    pub clusters: u32,
    /// Path-tracing samples per sub-direction.
    pub spp: u32,
}

impl RawShapeInfo {
    /// m = X·Y, the number of points (matrix rows).
    pub fn rows(&self) -> usize {
        self.x as usize * self.y as usize
    }

    /// n = Z·W, the number of directions (matrix columns).
    pub fn columns(&self) -> usize {
        self.z as usize * self.w as usize
    }

    /// Floats in one stored row: 3·n (RGB per direction).
    pub fn row_floats(&self) -> usize {
        3 * self.columns()
    }
}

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

/// The file name the bake grows under until [`RawWriter::finish`]: `path` + `.partial`.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = OsString::from(path.as_os_str());
    name.push(".partial");
    PathBuf::from(name)
}

/// Where one shape's chunks lie: everything follows from the header.
#[derive(Clone, Copy, Debug)]
struct ShapeLayout {
    rows: u64,
    row_bytes: u64,
    chunk_rows: u64,
    chunks: u64,
    /// Offset of chunk 0's chunk header.
    start: u64,
}

impl ShapeLayout {
    /// The layout of `rows` stored rows of `info` (all its rows, or a shard's).
    fn new(info: &RawShapeInfo, rows: u64, chunk_rows: u32, start: u64) -> Result<ShapeLayout> {
        let row_bytes = info.columns() as u64 * TRIPLE_BYTES;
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
            chunk_rows,
            chunks: rows.div_ceil(chunk_rows),
            start,
        };
        Ok(layout)
    }

    /// The canonical chunk height for `rows` stored rows of a shape: about
    /// [`CHUNK_TARGET_BYTES`], at least one row.
    fn canonical_chunk_rows(info: &RawShapeInfo, rows: u64) -> u32 {
        let row_bytes = info.columns() as u64 * TRIPLE_BYTES;
        let rows = (CHUNK_TARGET_BYTES / row_bytes).clamp(1, rows.max(1));
        // `rows` ≤ m ≤ u32::MAX, checked by `validate_shape`.
        u32::try_from(rows).unwrap_or(u32::MAX)
    }

    fn chunk_first_row(&self, chunk: u64) -> u64 {
        chunk * self.chunk_rows
    }

    fn chunk_row_count(&self, chunk: u64) -> u64 {
        self.chunk_rows.min(self.rows - self.chunk_first_row(chunk))
    }

    fn chunk_payload_len(&self, chunk: u64) -> u64 {
        self.chunk_row_count(chunk) * self.row_bytes
    }

    /// Offset of the chunk header; every chunk but the last has the full size.
    fn chunk_offset(&self, chunk: u64) -> u64 {
        self.start + chunk * (CHUNK_HEADER_BYTES + self.chunk_rows * self.row_bytes)
    }

    fn payload_offset(&self, chunk: u64) -> u64 {
        self.chunk_offset(chunk) + CHUNK_HEADER_BYTES
    }
}

/// The header as it is stored, with the layout it implies.
struct StoredHeader {
    header: RawHeader,
    /// Set for a shard file.
    part: Option<RawPart>,
    layouts: Vec<ShapeLayout>,
    /// The file length the header implies.
    total_len: u64,
}

impl StoredHeader {
    /// Validates `header` (and `part`) and fixes the chunk heights: the layout a new bake or
    /// shard gets.
    fn canonical(header: &RawHeader, part: Option<RawPart>) -> Result<StoredHeader> {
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
        let mut offset = PREAMBLE_BYTES + body_len + HEADER_CRC_BYTES;
        let mut layouts = Vec::with_capacity(header.shapes.len());
        for (shape, (info, &chunk)) in header.shapes.iter().zip(chunk_rows).enumerate() {
            let rows = stored_rows(info, part.as_ref(), shape);
            let layout = ShapeLayout::new(info, rows, chunk, offset)?;
            // Each shape is below 2^49 bytes, but 2^16 of them could overflow a u64.
            let shape_bytes = layout.rows * layout.row_bytes + layout.chunks * CHUNK_HEADER_BYTES;
            offset = offset
                .checked_add(shape_bytes)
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
    fn encode(&self) -> Vec<u8> {
        let body = encode_body(&self.header, self.part.as_ref(), &self.chunk_rows());
        let mut bytes = Vec::with_capacity(body.len() + 20);
        bytes.extend_from_slice(if self.part.is_some() {
            &PART_MAGIC
        } else {
            &MAGIC
        });
        bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        // Bounded by MAX_HEADER_BYTES in `validate_header`.
        bytes.extend_from_slice(&(body.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&body);
        let crc = crc32fast::hash(&bytes);
        bytes.extend_from_slice(&crc.to_le_bytes());
        bytes
    }

    /// Reads and checks the preamble and header of `file` (`len` bytes long).
    fn read(file: &mut File, len: u64) -> Result<StoredHeader> {
        ensure!(
            len >= PREAMBLE_BYTES,
            "truncated: {len} bytes, shorter than the {PREAMBLE_BYTES}-byte preamble"
        );
        let mut preamble = [0u8; PREAMBLE_BYTES as usize];
        read_at(file, 0, &mut preamble)?;
        let is_part = preamble[..8] == PART_MAGIC;
        ensure!(
            is_part || preamble[..8] == MAGIC,
            "not a slfvk raw bake (magic {:02x?}, expected \"SLFRAW\\0\\0\" or \"SLFPART\\0\")",
            &preamble[..8]
        );
        let version = le_u32(&preamble[8..12]);
        ensure!(
            version <= FORMAT_VERSION,
            "written by a newer slfvk (format version {version}; this build reads up to {FORMAT_VERSION})"
        );
        ensure!(version >= 1, "invalid format version 0");
        let body_len = u64::from(le_u32(&preamble[12..16]));
        ensure!(
            body_len <= MAX_HEADER_BYTES,
            "corrupt header: header length {body_len} exceeds the {MAX_HEADER_BYTES}-byte limit"
        );
        let header_end = PREAMBLE_BYTES + body_len + HEADER_CRC_BYTES;
        ensure!(
            header_end <= len,
            "truncated: the header needs {header_end} bytes, the file has {len}"
        );
        let mut bytes = vec![0u8; header_end as usize];
        read_at(file, 0, &mut bytes)?;
        let (covered, stored_crc) = bytes.split_at(header_end as usize - 4);
        let computed = crc32fast::hash(covered);
        let stored = le_u32(stored_crc);
        ensure!(
            computed == stored,
            "corrupt header: CRC-32 {stored:08x} stored, {computed:08x} computed"
        );
        let (header, part, chunk_rows) =
            decode_body(&covered[PREAMBLE_BYTES as usize..], is_part).context("corrupt header")?;
        validate_header(&header).context("corrupt header")?;
        if let Some(part) = &part {
            validate_part(part, &header).context("corrupt header")?;
        }
        StoredHeader::with_layout(header, part, &chunk_rows, body_len).context("corrupt header")
    }
}

fn validate_header(header: &RawHeader) -> Result<()> {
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
    for (field, value) in [("x", info.x), ("y", info.y), ("z", info.z), ("w", info.w)] {
        ensure!(
            (1..=MAX_GRID).contains(&value),
            "{field} = {value} is outside 1..={MAX_GRID}"
        );
    }
    for (field, value) in [
        ("s", info.s),
        ("k", info.k),
        ("clusters", info.clusters),
        ("spp", info.spp),
    ] {
        ensure!(
            (1..=MAX_PARAM).contains(&value),
            "{field} = {value} is outside 1..={MAX_PARAM}"
        );
    }
    let rows = info.rows() as u64;
    ensure!(
        rows <= u64::from(u32::MAX),
        "X·Y = {rows} rows exceed {}",
        u32::MAX
    );
    let columns = info.columns() as u64;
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

/// Rows of shape `shape` a file stores: all of them, or a shard's.
fn stored_rows(info: &RawShapeInfo, part: Option<&RawPart>, shape: usize) -> u64 {
    part.map_or(info.rows() as u64, |part| part.rows(shape))
}

/// A shard's ranges: one list per shape, each range non-empty, inside the shape, ascending
/// and disjoint.
fn validate_part(part: &RawPart, header: &RawHeader) -> Result<()> {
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

fn encode_body(header: &RawHeader, part: Option<&RawPart>, chunk_rows: &[u32]) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(&header.scene_hash.to_le_bytes());
    out.extend_from_slice(&header.settings_hash.to_le_bytes());
    out.extend_from_slice(&header.seed.to_le_bytes());
    put_string(&mut out, &header.quality);
    put_u32(&mut out, header.shapes.len() as u32);
    for (info, &rows) in header.shapes.iter().zip(chunk_rows) {
        put_string(&mut out, &info.name);
        let fields = [
            info.x,
            info.y,
            info.z,
            info.w,
            info.s,
            info.k,
            info.clusters,
            info.spp,
            rows,
        ];
        for value in fields {
            put_u32(&mut out, value);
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

type DecodedBody = (RawHeader, Option<RawPart>, Vec<u32>);

fn decode_body(body: &[u8], is_part: bool) -> Result<DecodedBody> {
    let mut cursor = Cursor::new(body, "header body");
    let scene_hash = cursor.u64("scene_hash")?;
    let settings_hash = cursor.u64("settings_hash")?;
    let seed = cursor.u64("seed")?;
    let quality = cursor.string(MAX_QUALITY_BYTES, "quality")?;
    let count = cursor.u32("shape count")? as usize;
    // Each shape takes at least 40 bytes, so the body length bounds the count.
    ensure!(
        count <= MAX_SHAPES && count <= cursor.remaining() / 40,
        "shape count {count} does not fit the {}-byte header",
        body.len()
    );
    let mut shapes = Vec::with_capacity(count);
    let mut chunk_rows = Vec::with_capacity(count);
    for index in 0..count {
        let name = cursor.string(MAX_NAME_BYTES, &format!("shape {index} name"))?;
        let mut fields = [0u32; 9];
        for field in &mut fields {
            *field = cursor.u32(&format!("shape {index} '{name}'"))?;
        }
        let [x, y, z, w, s, k, clusters, spp, rows] = fields;
        shapes.push(RawShapeInfo {
            name,
            x,
            y,
            z,
            w,
            s,
            k,
            clusters,
            spp,
        });
        chunk_rows.push(rows);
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
    };
    Ok((header, part, chunk_rows))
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

fn read_at(file: &mut File, offset: u64, buf: &mut [u8]) -> std::io::Result<()> {
    file.seek(SeekFrom::Start(offset))?;
    file.read_exact(buf)
}

fn write_at(file: &mut File, offset: u64, bytes: &[u8]) -> std::io::Result<()> {
    file.seek(SeekFrom::Start(offset))?;
    file.write_all(bytes)
}

/// The 32-byte chunk header that precedes a payload.
fn encode_chunk_header(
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
fn check_chunk_header(
    bytes: &[u8; 32],
    shape: usize,
    layout: &ShapeLayout,
    chunk: u64,
) -> Result<u32> {
    let payload_crc = le_u32(&bytes[24..28]);
    let expected = encode_chunk_header(shape, layout, chunk, payload_crc);
    ensure!(
        *bytes == expected,
        "chunk {chunk} (rows {}..{}) has a corrupt or missing chunk header",
        layout.chunk_first_row(chunk),
        layout.chunk_first_row(chunk) + layout.chunk_row_count(chunk)
    );
    Ok(payload_crc)
}

/// Floats as little-endian bytes, borrowed where the machine is little-endian.
fn f32_le_bytes(values: &[f32]) -> Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        Cow::Borrowed(bytemuck::cast_slice(values))
    } else {
        Cow::Owned(values.iter().flat_map(|v| v.to_le_bytes()).collect())
    }
}

/// Turns floats read as little-endian bytes into native floats (a no-op on little-endian).
fn f32_from_le_in_place(values: &mut [f32]) {
    if cfg!(target_endian = "big") {
        for value in values {
            *value = f32::from_bits(u32::from_le(value.to_bits()));
        }
    }
}

/// Per-shape progress of a writer.
struct ShapeProgress {
    /// Rows handed over so far (the next row `write_rows` expects).
    next_row: u64,
    /// CRC of the current chunk's payload written so far.
    chunk_crc: crc32fast::Hasher,
}

/// Writes a raw bake as it is produced, resumably. See the module docs for the contract.
pub struct RawWriter {
    path: PathBuf,
    partial: PathBuf,
    file: File,
    stored: StoredHeader,
    progress: Vec<ShapeProgress>,
    /// Set after a failed write: the file state is unknown until it is reopened and re-verified.
    failed: bool,
}

impl RawWriter {
    /// Starts `path` (writing to `path` + ".partial"), or resumes that partial file when its
    /// header equals `header` (a partial file of another scene/settings is an error naming both
    /// hashes; `fresh: true` discards it). A partial file torn inside its header (killed right at
    /// the start) is restarted silently, since it holds no rows. A file already at `path` is
    /// replaced only by [`RawWriter::finish`].
    pub fn open(path: &Path, header: &RawHeader, fresh: bool) -> Result<RawWriter> {
        Self::open_stored(path, header, None, fresh)
    }

    /// Like [`RawWriter::open`], for a shard holding `part`'s rows of each shape; rows are
    /// counted in the shard's stored order (its ranges concatenated).
    pub fn open_part(
        path: &Path,
        header: &RawHeader,
        part: RawPart,
        fresh: bool,
    ) -> Result<RawWriter> {
        Self::open_stored(path, header, Some(part), fresh)
    }

    fn open_stored(
        path: &Path,
        header: &RawHeader,
        part: Option<RawPart>,
        fresh: bool,
    ) -> Result<RawWriter> {
        let partial = partial_path(path);
        let stored = StoredHeader::canonical(header, part)
            .with_context(|| format!("invalid raw bake header for {}", path.display()))?;
        let header_bytes = stored.encode();
        let existing = if fresh {
            None
        } else {
            open_existing(&partial)?
        };
        let (file, resumed) = match existing {
            Some(mut file) => {
                let resume = check_resumable(&mut file, &partial, &header_bytes, &stored)?;
                (file, resume)
            }
            None => (create_partial(&partial)?, false),
        };
        let mut writer = RawWriter {
            path: path.to_path_buf(),
            partial,
            file,
            progress: (0..stored.layouts.len())
                .map(|_| ShapeProgress {
                    next_row: 0,
                    chunk_crc: crc32fast::Hasher::new(),
                })
                .collect(),
            stored,
            failed: false,
        };
        if resumed {
            writer.verify_existing_chunks()?;
        } else {
            writer.start_fresh(&header_bytes)?;
        }
        Ok(writer)
    }

    /// Rows already safely on disk for shape `shape` (a resumed bake skips them): the count of
    /// leading complete rows. Right after [`RawWriter::open`] this counts only rows of complete,
    /// verified chunks; afterwards it is the row [`RawWriter::write_rows`] expects next (rows of
    /// a chunk still being filled are with the OS but not yet fsynced). Out of range: 0.
    pub fn rows_done(&self, shape: usize) -> usize {
        self.progress
            .get(shape)
            .map_or(0, |progress| progress.next_row as usize)
    }

    /// Appends rows `first..first + rows.len()/row_floats` of `shape`; must continue exactly at
    /// rows_done(shape). Each chunk completed by these rows is fsynced before returning.
    pub fn write_rows(&mut self, shape: usize, first: usize, rows: &[f32]) -> Result<()> {
        ensure!(
            !self.failed,
            "an earlier write to {} failed; reopen the bake to resume it",
            self.partial.display()
        );
        let info = self
            .stored
            .header
            .shapes
            .get(shape)
            .with_context(|| {
                format!(
                    "shape {shape} does not exist in {} ({} shapes)",
                    self.partial.display(),
                    self.stored.header.shapes.len()
                )
            })?
            .clone();
        let layout = self.stored.layouts[shape];
        let row_floats = info.row_floats();
        let context = || {
            format!(
                "shape {shape} '{}' in {}",
                info.name,
                self.partial.display()
            )
        };
        ensure!(
            rows.len() % row_floats == 0,
            "{}: {} floats are not whole rows of {row_floats}",
            context(),
            rows.len()
        );
        let count = (rows.len() / row_floats) as u64;
        let expected = self.progress[shape].next_row;
        ensure!(
            first as u64 == expected,
            "{}: rows must continue at row {expected}, got row {first}",
            context()
        );
        ensure!(
            expected + count <= layout.rows,
            "{}: rows {first}..{} exceed the shape's {} rows",
            context(),
            expected + count,
            layout.rows
        );
        if let Err(error) = self.write_pieces(shape, &layout, rows) {
            self.failed = true;
            return Err(self.explain_full(error)).with_context(|| {
                format!(
                    "writing rows {first}..{} of shape {shape} '{}' to {}",
                    expected + count,
                    info.name,
                    self.partial.display()
                )
            });
        }
        Ok(())
    }

    /// After every row of every shape is written: fsync and rename `.partial` → `path`
    /// atomically. Errors if incomplete.
    pub fn finish(self) -> Result<()> {
        ensure!(
            !self.failed,
            "an earlier write to {} failed; reopen the bake to resume it",
            self.partial.display()
        );
        for (index, (progress, layout)) in
            self.progress.iter().zip(&self.stored.layouts).enumerate()
        {
            ensure!(
                progress.next_row == layout.rows,
                "cannot finish {}: shape {index} '{}' has {} of {} rows",
                self.path.display(),
                self.stored.header.shapes[index].name,
                progress.next_row,
                layout.rows
            );
        }
        if let Err(error) = self.file.sync_all() {
            let error = anyhow::Error::from(error);
            return Err(self.explain_full(error))
                .with_context(|| format!("flushing {}", self.partial.display()));
        }
        drop(self.file);
        std::fs::rename(&self.partial, &self.path).with_context(|| {
            format!(
                "renaming {} to {}",
                self.partial.display(),
                self.path.display()
            )
        })?;
        sync_parent_dir(&self.path)
    }

    fn start_fresh(&mut self, header_bytes: &[u8]) -> Result<()> {
        let file = &mut self.file;
        // Write first, then cut whatever a torn earlier start left behind.
        let result = write_at(file, 0, header_bytes)
            .and_then(|()| file.set_len(header_bytes.len() as u64))
            .and_then(|()| file.sync_all());
        result
            .map_err(|error| self.explain_full(error.into()))
            .with_context(|| format!("writing the header of {}", self.partial.display()))
    }

    /// A disk-full error becomes the message naming the partial file, what is on disk and
    /// what the whole bake needs; any other error is returned as it is.
    fn explain_full(&self, error: anyhow::Error) -> anyhow::Error {
        let on_disk = self.file.metadata().map_or(0, |m| m.len());
        let needed = Some(self.stored.total_len);
        crate::files::disk_full(&error, &self.partial, on_disk, needed).unwrap_or(error)
    }

    /// Sets each shape's progress to its leading run of valid chunks (header and payload CRC).
    fn verify_existing_chunks(&mut self) -> Result<()> {
        let len = self
            .file
            .metadata()
            .with_context(|| format!("reading the size of {}", self.partial.display()))?
            .len();
        let mut payload = Vec::new();
        for shape in 0..self.stored.layouts.len() {
            let layout = self.stored.layouts[shape];
            let mut valid = 0;
            while valid < layout.chunks
                && chunk_is_valid(&mut self.file, len, shape, &layout, valid, &mut payload)
                    .with_context(|| format!("verifying {}", self.partial.display()))?
            {
                valid += 1;
            }
            self.progress[shape].next_row = (valid * layout.chunk_rows).min(layout.rows);
        }
        if len > self.stored.total_len {
            self.file
                .set_len(self.stored.total_len)
                .with_context(|| format!("truncating {}", self.partial.display()))?;
        }
        Ok(())
    }

    /// Writes `rows` (continuing at the shape's next row), closing every chunk they complete.
    fn write_pieces(&mut self, shape: usize, layout: &ShapeLayout, rows: &[f32]) -> Result<()> {
        let row_floats = (layout.row_bytes / 4) as usize;
        let mut rest = rows;
        while !rest.is_empty() {
            let row = self.progress[shape].next_row;
            let chunk = row / layout.chunk_rows;
            let within = row - layout.chunk_first_row(chunk);
            let take =
                (layout.chunk_row_count(chunk) - within).min((rest.len() / row_floats) as u64);
            let (piece, tail) = rest.split_at(take as usize * row_floats);
            let bytes = f32_le_bytes(piece);
            write_at(
                &mut self.file,
                layout.payload_offset(chunk) + within * layout.row_bytes,
                &bytes,
            )?;
            let progress = &mut self.progress[shape];
            progress.chunk_crc.update(&bytes);
            progress.next_row += take;
            if within + take == layout.chunk_row_count(chunk) {
                let crc =
                    std::mem::replace(&mut progress.chunk_crc, crc32fast::Hasher::new()).finalize();
                let chunk_header = encode_chunk_header(shape, layout, chunk, crc);
                write_at(&mut self.file, layout.chunk_offset(chunk), &chunk_header)?;
                self.file.sync_data()?;
            }
            rest = tail;
        }
        Ok(())
    }
}

/// Opens an existing partial file for resuming, or `None` when there is none.
fn open_existing(partial: &Path) -> Result<Option<File>> {
    match OpenOptions::new().read(true).write(true).open(partial) {
        Ok(file) => Ok(Some(file)),
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(error) => {
            Err(error).with_context(|| format!("opening partial bake {}", partial.display()))
        }
    }
}

fn create_partial(partial: &Path) -> Result<File> {
    OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(true)
        .open(partial)
        .with_context(|| format!("creating {}", partial.display()))
}

/// Decides whether an existing partial file can be resumed (`true`), must be restarted because
/// it was torn inside its header (`false`), or belongs to another bake (an error).
fn check_resumable(
    file: &mut File,
    partial: &Path,
    header_bytes: &[u8],
    ours: &StoredHeader,
) -> Result<bool> {
    let len = file
        .metadata()
        .with_context(|| format!("reading the size of {}", partial.display()))?
        .len();
    let compare = header_bytes
        .len()
        .min(usize::try_from(len).unwrap_or(usize::MAX));
    let mut start = vec![0u8; compare];
    read_at(file, 0, &mut start)
        .with_context(|| format!("reading the header of {}", partial.display()))?;
    if start == header_bytes[..compare] {
        return Ok(compare == header_bytes.len());
    }
    let theirs = StoredHeader::read(file, len).with_context(|| {
        format!(
            "{} is not a resumable partial bake; pass fresh to discard it",
            partial.display()
        )
    })?;
    let (t, o) = (&theirs.header, &ours.header);
    if (t.scene_hash, t.settings_hash) != (o.scene_hash, o.settings_hash) {
        bail!(
            "{} is a partial bake of another scene or settings (its scene hash {:016x}, settings \
             hash {:016x}; this bake's scene hash {:016x}, settings hash {:016x}); pass fresh to \
             discard it",
            partial.display(),
            t.scene_hash,
            t.settings_hash,
            o.scene_hash,
            o.settings_hash
        );
    }
    bail!(
        "{} is a partial bake of the same scene and settings (scene hash {:016x}, settings hash \
         {:016x}) but a different seed, quality, shape plan, shard or chunk layout; pass fresh \
         to discard it",
        partial.display(),
        o.scene_hash,
        o.settings_hash
    )
}

/// Whether chunk `chunk` of `shape` is completely and correctly on disk.
fn chunk_is_valid(
    file: &mut File,
    len: u64,
    shape: usize,
    layout: &ShapeLayout,
    chunk: u64,
    payload: &mut Vec<u8>,
) -> Result<bool> {
    let payload_len = layout.chunk_payload_len(chunk);
    if layout.payload_offset(chunk) + payload_len > len {
        return Ok(false);
    }
    let mut chunk_header = [0u8; 32];
    read_at(file, layout.chunk_offset(chunk), &mut chunk_header)?;
    let Ok(stored_crc) = check_chunk_header(&chunk_header, shape, layout, chunk) else {
        return Ok(false);
    };
    payload.resize(payload_len as usize, 0);
    read_at(file, layout.payload_offset(chunk), payload)?;
    Ok(crc32fast::hash(payload) == stored_crc)
}

/// Makes a rename durable: on Unix the directory entry is fsynced too.
fn sync_parent_dir(path: &Path) -> Result<()> {
    if cfg!(unix) {
        let parent = match path.parent() {
            Some(parent) if !parent.as_os_str().is_empty() => parent,
            _ => Path::new("."),
        };
        File::open(parent)
            .and_then(|dir| dir.sync_all())
            .with_context(|| format!("flushing directory {}", parent.display()))?;
    }
    Ok(())
}

/// Reads a finished raw bake, one shape (or a row range) at a time.
pub struct RawReader {
    path: PathBuf,
    /// Reads seek first, so a poisoned lock leaves nothing inconsistent behind.
    file: Mutex<File>,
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
        let mut file = File::open(path).with_context(context)?;
        let len = file.metadata().with_context(context)?.len();
        let stored = StoredHeader::read(&mut file, len).with_context(context)?;
        ensure!(
            len >= stored.total_len,
            "{}: truncated: the header implies {} bytes, the file has {len}",
            context(),
            stored.total_len
        );
        ensure!(
            len == stored.total_len,
            "{}: {} unexpected bytes after the last chunk",
            context(),
            len - stored.total_len
        );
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
            file: Mutex::new(file),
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

    /// Shape `shape`'s whole matrix (a shard's: its stored rows): m·n·3 floats, row-major,
    /// checksums verified.
    pub fn read_shape(&self, shape: usize) -> Result<Vec<f32>> {
        let rows = self.shape_layout(shape)?.rows as usize;
        self.read_rows(shape, 0, rows)
    }

    /// Rows `first..first + count` of shape `shape` (count·3n floats). Every chunk that covers
    /// the range is read whole to check its CRC.
    pub fn read_rows(&self, shape: usize, first: usize, count: usize) -> Result<Vec<f32>> {
        let layout = self.shape_layout(shape)?;
        let name = &self.stored.header.shapes[shape].name;
        let context = || format!("{}: shape {shape} '{name}'", self.path.display());
        let end = first as u64 + count as u64;
        ensure!(
            end <= layout.rows,
            "{}: rows {first}..{end} exceed the shape's {} rows",
            context(),
            layout.rows
        );
        let row_floats = (layout.row_bytes / 4) as usize;
        let mut out = vec![0f32; count * row_floats];
        if count == 0 {
            return Ok(out);
        }
        let mut file = self.file.lock().unwrap_or_else(PoisonError::into_inner);
        let mut scratch = Vec::new();
        for chunk in first as u64 / layout.chunk_rows..=(end - 1) / layout.chunk_rows {
            let chunk_start = layout.chunk_first_row(chunk);
            let chunk_end = chunk_start + layout.chunk_row_count(chunk);
            let (from, to) = (chunk_start.max(first as u64), chunk_end.min(end));
            let out_range = (from - first as u64) as usize * row_floats
                ..(to - first as u64) as usize * row_floats;
            let target = if (from, to) == (chunk_start, chunk_end) {
                &mut out[out_range.clone()]
            } else {
                scratch.resize((chunk_end - chunk_start) as usize * row_floats, 0f32);
                &mut scratch[..]
            };
            self.read_chunk(&mut file, shape, chunk, target)
                .with_context(context)?;
            if (from, to) != (chunk_start, chunk_end) {
                let skip = (from - chunk_start) as usize * row_floats;
                out[out_range.clone()].copy_from_slice(&scratch[skip..skip + out_range.len()]);
            }
        }
        f32_from_le_in_place(&mut out);
        Ok(out)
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
        let computed = crc32fast::hash(bytes);
        let stored = self.payload_crcs[shape][chunk as usize];
        ensure!(
            computed == stored,
            "chunk {chunk} (rows {}..{}) is corrupt: CRC-32 {stored:08x} stored, {computed:08x} \
             computed",
            layout.chunk_first_row(chunk),
            layout.chunk_first_row(chunk) + layout.chunk_row_count(chunk)
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape(x: u32, y: u32, z: u32, w: u32) -> RawShapeInfo {
        RawShapeInfo {
            name: "shape".to_string(),
            x,
            y,
            z,
            w,
            s: 1,
            k: 1,
            clusters: 1,
            spp: 1,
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
        let layout = ShapeLayout::new(&info, 400, 170, 100).expect("layout");
        assert_eq!(layout.chunks, 3);
        assert_eq!(layout.chunk_row_count(2), 60);
        let slot = CHUNK_HEADER_BYTES + 170 * layout.row_bytes;
        assert_eq!(layout.chunk_offset(1), 100 + slot);
        assert_eq!(
            layout.payload_offset(2) + layout.chunk_payload_len(2),
            100 + 3 * CHUNK_HEADER_BYTES + 400 * layout.row_bytes
        );
    }
}
