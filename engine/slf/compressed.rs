//! The compressed surface light field file (`.slf`): per shape the CPCA maps of
//! [`Compressed`] (DESIGN §2), the shape's grid and plan, and the figures of its compression,
//! in f32 or f16 (DESIGN §6).
//!
//! # Byte layout (format version 1, every integer and float little-endian)
//!
//! ```text
//! offset 0   magic        8 bytes  b"SLFCPCA\0"
//!        8   version      u32      1
//!       12   table_len    u32      length T of the shape table (≤ 16 MiB)
//!       16   shape table  T bytes  (below)
//!   16 + T   table_crc    u32      CRC-32 (IEEE) of bytes 0 .. 16 + T
//!   20 + T   map blocks   per shape in table order: mean, cluster ids, surface, view,
//!                         back to back, no padding; the file ends after the last block
//!
//! shape table:
//!   scene_hash u64, settings_hash u64, precision u32 (0 = f32, 1 = f16), shape_count u32
//!   per shape:
//!     name: string (≤ 1024 bytes, unique within the file)
//!     x, y, z, w, s, spp, terms, clusters: u32 each (clusters = η actually used)
//!     memory_bytes u64, raw_bytes u64,
//!     compression_ratio f64, eq24_error f64, relative_rmse f64, psnr_db f64,
//!     f16 flag u32 (0 = absent, 1 = present), f16_relative_rmse f64 (0 when absent)
//!     backend: string (≤ 64 bytes)
//!     stage_count u32 (≤ 64), per stage: name: string (≤ 64 bytes), seconds f64
//!     4 block entries (mean, cluster ids, surface, view): offset u64, length u64, crc u32
//!   string = byte length u32 + UTF-8 bytes
//!
//! map blocks (m = x·y points, n = z·w directions, k = terms, η = clusters,
//!             b = 4 bytes per value in f32, 2 in f16; row-major, RGB innermost):
//!   mean         m × 3           (point, RGB)                         m·3·b bytes
//!   cluster ids  m × u32 < η     (always u32, whatever the precision)  m·4 bytes
//!                (none when k = 0)
//!   surface      m × k × 3       (point, term, RGB)                   m·k·3·b bytes
//!   view         η × n × k × 3   (cluster, direction, term, RGB)      η·n·k·3·b bytes
//!   each block's CRC-32 is its entry's crc
//! ```
//!
//! A shape with k = 0 terms is **mean only** (a diffuse shape: its residual after the mean is
//! exactly zero, so the mean map reconstructs it exactly): η must be 1, and its cluster-id,
//! surface and view blocks are empty; a reader gives every point cluster 0.
//!
//! Every byte of a valid file is covered by a CRC (or is one), so any flipped bit is detected.
//! Block offsets and lengths follow from the table alone; they are stored anyway so the table
//! says where everything is, and a version-1 reader demands that they equal the canonical
//! back-to-back placement, which rules out gaps, overlaps and blocks past the end. Blocks are
//! not aligned (an f16 block may have an odd length): readers decode into fresh buffers anyway.
//!
//! # Writing
//!
//! [`write_slf`] first validates everything (dimensions consistent, cluster ids below η, every
//! value finite, and in f16 every value within ±65504 after rounding, else an error naming the
//! shape, the map and the largest value), then writes atomically through [`write_atomically`]:
//! the table with zero block CRCs, then the blocks, encoded in pieces while they are hashed,
//! then the table again with the CRCs. Beyond the maps it was given it holds one piece (1 MiB)
//! in memory.
//!
//! # Reading
//!
//! [`SlfReader::open`] checks magic, version, table length, table CRC, every count and
//! dimension against hard limits, the dimensions' consistency, every block's offset and length
//! and the file length they imply, before allocating anything from a number in the file.
//! [`SlfReader::read_shape`] checks each block's CRC, that every cluster id is below η and
//! that every value is finite. Every failure is an error naming the file (and the shape and
//! map where one is involved), never a panic.
#![forbid(unsafe_code)]

use std::fmt;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::{Mutex, PoisonError};

use anyhow::{bail, ensure, Context, Result};
use half::f16;
use half::slice::HalfFloatSliceExt;

use super::codec::{
    le_u32, put_string, put_u32, put_u64, Cursor, MAX_COLUMNS, MAX_GRID, MAX_NAME_BYTES, MAX_PARAM,
    MAX_SHAPES, PREAMBLE_BYTES,
};
use super::raw::RawShapeInfo;
use super::Compressed;
use crate::files::write_atomically;

/// The first 8 bytes of every compressed SLF file.
pub const MAGIC: [u8; 8] = *b"SLFCPCA\0";
/// The format version this build writes and the newest it reads.
pub const FORMAT_VERSION: u32 = 1;

const TABLE_CRC_BYTES: u64 = 4;
const MAX_TABLE_BYTES: u64 = 16 << 20;
const MAX_BACKEND_BYTES: usize = 64;
const MAX_STAGES: usize = 64;
const MAX_STAGE_NAME_BYTES: usize = 64;
/// Largest map block in bytes (256 TiB), so that offset sums stay far from overflowing.
const MAX_BLOCK_BYTES: u64 = 1 << 48;
/// The smallest table entry of one shape (empty strings, no stages): bounds the shape count
/// by the table length before anything is allocated.
const MIN_ENTRY_BYTES: usize = 4 + 8 * 4 + 2 * 8 + 4 * 8 + 4 + 8 + 4 + 4 + 4 * BLOCK_ENTRY_BYTES;
const BLOCK_ENTRY_BYTES: usize = 8 + 8 + 4;
/// The smallest stage entry: empty name, seconds.
const MIN_STAGE_BYTES: usize = 4 + 8;
/// Values encoded per piece while writing (1 MiB of f32).
const PIECE_VALUES: usize = 1 << 18;
/// The largest finite f16.
const F16_MAX: f32 = 65504.0;

/// How the maps' values are stored (cluster ids are always u32).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// IEEE binary32: exact.
    F32,
    /// IEEE binary16, rounded to nearest even: half the size, finite only within ±65504.
    F16,
}

impl Precision {
    /// Bytes of one stored map value: 4 or 2.
    pub fn bytes_per_value(self) -> usize {
        match self {
            Precision::F32 => 4,
            Precision::F16 => 2,
        }
    }

    fn code(self) -> u32 {
        match self {
            Precision::F32 => 0,
            Precision::F16 => 1,
        }
    }

    fn from_code(code: u32) -> Result<Precision> {
        match code {
            0 => Ok(Precision::F32),
            1 => Ok(Precision::F16),
            _ => bail!("unknown precision code {code} (0 = f32, 1 = f16)"),
        }
    }
}

impl fmt::Display for Precision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Precision::F32 => "f32",
            Precision::F16 => "f16",
        })
    }
}

impl FromStr for Precision {
    type Err = anyhow::Error;

    /// `f32` or `f16`.
    fn from_str(text: &str) -> Result<Precision> {
        match text {
            "f32" => Ok(Precision::F32),
            "f16" => Ok(Precision::F16),
            _ => bail!("unknown precision {text:?} (expected f32 or f16)"),
        }
    }
}

/// One shape's grid and compression parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct CompressedShapeInfo {
    /// The shape's name (mesh/primitive), unique within a file.
    pub name: String,
    /// Spatial samples along texture u.
    pub x: u32,
    /// Spatial samples along texture v.
    pub y: u32,
    /// Direction samples along ξ1 (azimuth).
    pub z: u32,
    /// Direction samples along ξ2 (polar angle).
    pub w: u32,
    /// Super-sampling of the bake: s×s sub-directions per main direction.
    pub s: u32,
    /// Path-tracing samples per sub-direction of the bake.
    pub spp: u32,
    /// PCA terms k per cluster and channel.
    pub terms: u32,
    /// Clusters η actually used (≤ the planned η).
    pub clusters: u32,
}

impl CompressedShapeInfo {
    /// The grid of the raw shape `raw` with the terms and clusters `data` actually has.
    pub fn of(raw: &RawShapeInfo, data: &Compressed) -> Self {
        Self {
            name: raw.name.clone(),
            x: raw.x,
            y: raw.y,
            z: raw.z,
            w: raw.w,
            s: raw.s,
            spp: raw.spp,
            terms: data.terms as u32,
            clusters: data.clusters as u32,
        }
    }

    /// m = X·Y, the number of points.
    pub fn rows(&self) -> u64 {
        u64::from(self.x) * u64::from(self.y)
    }

    /// n = Z·W, the number of directions.
    pub fn columns(&self) -> u64 {
        u64::from(self.z) * u64::from(self.w)
    }
}

/// What the compression of one shape measured, stored beside its maps.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeFigures {
    /// Seed Eq. 2.5 memory in bytes at the stored precision.
    pub memory_bytes: u64,
    /// Bytes of the raw f32 matrix (m·n·3·4).
    pub raw_bytes: u64,
    /// raw_bytes / memory_bytes.
    pub compression_ratio: f64,
    /// The error of seed Eq. 2.4.
    pub eq24_error: f64,
    /// RMSE of the reconstruction relative to the RMS of the input.
    pub relative_rmse: f64,
    /// PSNR of the reconstruction in dB.
    pub psnr_db: f64,
    /// The extra relative RMSE of f16 storage against f32, where it was measured.
    pub f16_relative_rmse: Option<f64>,
    /// Which backend compressed the shape (`cpu`, `gpu: <device>`), ≤ 64 bytes.
    pub backend: String,
    /// Wall-clock seconds per stage (≤ 64 stages, names ≤ 64 bytes).
    pub stage_seconds: Vec<(String, f64)>,
}

/// One shape of a compressed file: its grid, figures and maps.
#[derive(Clone, Debug, PartialEq)]
pub struct SlfShape {
    pub info: CompressedShapeInfo,
    pub figures: ShapeFigures,
    pub data: Compressed,
}

/// What a compressed file says about itself before its shapes.
#[derive(Clone, Debug, PartialEq)]
pub struct SlfHeader {
    /// Hash of the scene content the bake was made from.
    pub scene_hash: u64,
    /// Hash of the bake settings.
    pub settings_hash: u64,
    /// How the maps are stored.
    pub precision: Precision,
    /// The number of shapes.
    pub shape_count: u32,
}

/// The four map blocks of a shape, in file order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Map {
    Mean,
    ClusterIds,
    Surface,
    View,
}

const MAPS: [Map; 4] = [Map::Mean, Map::ClusterIds, Map::Surface, Map::View];

impl Map {
    fn name(self) -> &'static str {
        match self {
            Map::Mean => "mean map",
            Map::ClusterIds => "cluster map",
            Map::Surface => "surface map",
            Map::View => "view map",
        }
    }

    /// Values in this map of `info`; `None` when that overflows a u64.
    fn values(self, info: &CompressedShapeInfo) -> Option<u64> {
        let (m, n) = (info.rows(), info.columns());
        let (k, clusters) = (u64::from(info.terms), u64::from(info.clusters));
        match self {
            Map::Mean => m.checked_mul(3),
            // A mean-only shape (k = 0) stores no ids: every point is in cluster 0.
            Map::ClusterIds => Some(if k == 0 { 0 } else { m }),
            Map::Surface => m.checked_mul(k)?.checked_mul(3),
            Map::View => clusters.checked_mul(n)?.checked_mul(k)?.checked_mul(3),
        }
    }

    fn value_bytes(self, precision: Precision) -> u64 {
        match self {
            Map::ClusterIds => 4,
            _ => precision.bytes_per_value() as u64,
        }
    }

    /// Bytes of this map's block, checked against [`MAX_BLOCK_BYTES`].
    fn block_bytes(self, info: &CompressedShapeInfo, precision: Precision) -> Result<u64> {
        let bytes = self
            .values(info)
            .and_then(|values| values.checked_mul(self.value_bytes(precision)))
            .filter(|&bytes| bytes <= MAX_BLOCK_BYTES);
        bytes.with_context(|| {
            format!(
                "the {} of {} × {} points, {} × {} directions, {} terms, {} clusters would \
                 exceed {MAX_BLOCK_BYTES} bytes",
                self.name(),
                info.x,
                info.y,
                info.z,
                info.w,
                info.terms,
                info.clusters
            )
        })
    }

    /// The cluster ids `data` stores: none for a mean-only shape (k = 0).
    fn stored_ids(data: &Compressed) -> &[u32] {
        if data.terms == 0 {
            &[]
        } else {
            &data.cluster_of
        }
    }

    /// The float map of `data` (`None` for the cluster ids).
    fn floats(self, data: &Compressed) -> Option<&[f32]> {
        match self {
            Map::Mean => Some(&data.mean),
            Map::ClusterIds => None,
            Map::Surface => Some(&data.surface),
            Map::View => Some(&data.view),
        }
    }
}

/// Where one map block lies and its checksum.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct BlockEntry {
    offset: u64,
    len: u64,
    crc: u32,
}

/// One shape's entry in the shape table.
#[derive(Clone, Debug)]
struct TableEntry {
    info: CompressedShapeInfo,
    figures: ShapeFigures,
    blocks: [BlockEntry; 4],
}

/// The shape table: the header and every shape's entry.
struct Table {
    header: SlfHeader,
    entries: Vec<TableEntry>,
}

impl Table {
    /// Preamble, table and table CRC: the first bytes of the file.
    fn encode(&self) -> Vec<u8> {
        let body = self.encode_body();
        let mut bytes = Vec::with_capacity(body.len() + 20);
        bytes.extend_from_slice(&MAGIC);
        bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        // Bounded by MAX_TABLE_BYTES in `validate_table_len`.
        bytes.extend_from_slice(&(body.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&body);
        let crc = crc32fast::hash(&bytes);
        bytes.extend_from_slice(&crc.to_le_bytes());
        bytes
    }

    fn encode_body(&self) -> Vec<u8> {
        let header = &self.header;
        let mut out = Vec::new();
        put_u64(&mut out, header.scene_hash);
        put_u64(&mut out, header.settings_hash);
        put_u32(&mut out, header.precision.code());
        put_u32(&mut out, header.shape_count);
        for entry in &self.entries {
            encode_entry(&mut out, entry);
        }
        out
    }

    /// The offset of the first map block: right after the table CRC.
    fn blocks_start(body_len: u64) -> u64 {
        PREAMBLE_BYTES + body_len + TABLE_CRC_BYTES
    }

    /// Sets every block's offset and length to the canonical back-to-back placement starting
    /// at `start`; returns the file length it implies. CRCs are left as they are.
    fn place_blocks(&mut self, start: u64) -> Result<u64> {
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
    fn validate(&self) -> Result<()> {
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
    let dimensions = [
        info.x,
        info.y,
        info.z,
        info.w,
        info.s,
        info.spp,
        info.terms,
        info.clusters,
    ];
    for value in dimensions {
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

fn validate_info(info: &CompressedShapeInfo) -> Result<()> {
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
    for (field, value) in [("s", info.s), ("spp", info.spp)] {
        ensure!(
            (1..=MAX_PARAM).contains(&value),
            "{field} = {value} is outside 1..={MAX_PARAM}"
        );
    }
    ensure!(
        info.terms <= MAX_PARAM,
        "terms = {} is outside 0..={MAX_PARAM}",
        info.terms
    );
    ensure!(
        info.terms > 0 || info.clusters == 1,
        "a mean-only shape (terms = 0) has one cluster, not {}",
        info.clusters
    );
    let rows = info.rows();
    ensure!(
        rows <= u64::from(u32::MAX),
        "X·Y = {rows} points exceed {}",
        u32::MAX
    );
    let columns = info.columns();
    ensure!(
        columns <= MAX_COLUMNS,
        "Z·W = {columns} directions exceed {MAX_COLUMNS}"
    );
    let most_clusters = rows.min(u64::from(MAX_PARAM));
    ensure!(
        (1..=most_clusters).contains(&u64::from(info.clusters)),
        "clusters = {} is outside 1..={most_clusters} (at most one per point)",
        info.clusters
    );
    Ok(())
}

fn validate_figures(figures: &ShapeFigures) -> Result<()> {
    ensure!(
        figures.backend.len() <= MAX_BACKEND_BYTES,
        "backend name is {} bytes long (limit {MAX_BACKEND_BYTES})",
        figures.backend.len()
    );
    ensure!(
        figures.stage_seconds.len() <= MAX_STAGES,
        "{} stage timings (limit {MAX_STAGES})",
        figures.stage_seconds.len()
    );
    for (stage, _) in &figures.stage_seconds {
        ensure!(
            stage.len() <= MAX_STAGE_NAME_BYTES,
            "stage name {stage:?} is {} bytes long (limit {MAX_STAGE_NAME_BYTES})",
            stage.len()
        );
    }
    Ok(())
}

fn validate_table_len(body_len: usize) -> Result<()> {
    ensure!(
        body_len as u64 <= MAX_TABLE_BYTES,
        "the shape table would be {body_len} bytes (limit {MAX_TABLE_BYTES})"
    );
    Ok(())
}

/// Checks that `data` has the dimensions `info` states, and that its values can be stored at
/// `precision`.
fn validate_shape_data(shape: &SlfShape, precision: Precision) -> Result<()> {
    let (info, data) = (&shape.info, &shape.data);
    let stated = [
        info.rows(),
        info.columns(),
        u64::from(info.terms),
        u64::from(info.clusters),
    ];
    let actual = [data.rows, data.columns, data.terms, data.clusters].map(|v| v as u64);
    ensure!(
        stated == actual,
        "the maps are for {} points, {} directions, {} terms, {} clusters; the shape info \
         states {} × {} points, {} × {} directions, {} terms, {} clusters",
        data.rows,
        data.columns,
        data.terms,
        data.clusters,
        info.x,
        info.y,
        info.z,
        info.w,
        info.terms,
        info.clusters
    );
    for map in MAPS {
        let len = match map.floats(data) {
            Some(values) => values.len(),
            None => Map::stored_ids(data).len(),
        };
        // `values` cannot overflow: `block_bytes` was checked by `place_blocks`.
        let expected = map.values(info).unwrap_or(u64::MAX);
        ensure!(
            len as u64 == expected,
            "the {} holds {len} values, its dimensions call for {expected}",
            map.name()
        );
    }
    ensure!(
        data.cluster_of.len() as u64 == info.rows(),
        "the cluster ids are {} for {} points",
        data.cluster_of.len(),
        info.rows()
    );
    check_cluster_ids(&data.cluster_of, info.clusters)?;
    for map in MAPS {
        if let Some(values) = map.floats(data) {
            check_storable(values, map, precision)?;
        }
    }
    Ok(())
}

fn check_cluster_ids(cluster_of: &[u32], clusters: u32) -> Result<()> {
    if let Some(point) = cluster_of.iter().position(|&id| id >= clusters) {
        bail!(
            "point {point} is in cluster {}, but there are only {clusters} clusters",
            cluster_of[point]
        );
    }
    Ok(())
}

/// Every value finite, and in f16 one that rounds to a finite half (|v| < 65520; the largest
/// half is 65504); the largest value is named otherwise.
fn check_storable(values: &[f32], map: Map, precision: Precision) -> Result<()> {
    check_finite(values, map)?;
    if precision == Precision::F16 {
        let largest = values.iter().fold(0f32, |acc, v| acc.max(v.abs()));
        ensure!(
            f16::from_f32(largest).is_finite(),
            "the {} holds a value of magnitude {largest:e}, beyond the largest f16 \
             ({F16_MAX}); store it with --precision f32",
            map.name()
        );
    }
    Ok(())
}

fn check_finite(values: &[f32], map: Map) -> Result<()> {
    if let Some(index) = values.iter().position(|v| !v.is_finite()) {
        bail!(
            "the {} holds {} at index {index}",
            map.name(),
            values[index]
        );
    }
    Ok(())
}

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
                if cfg!(target_endian = "little") {
                    emit(bytemuck::cast_slice(piece))?;
                } else {
                    bytes.clear();
                    bytes.extend(piece.iter().flat_map(|v| v.to_le_bytes()));
                    emit(&bytes)?;
                }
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

/// Reads a compressed SLF file: the table at once, each shape's maps on demand.
pub struct SlfReader {
    path: PathBuf,
    /// Reads seek first, so a poisoned lock leaves nothing inconsistent behind.
    file: Mutex<File>,
    header: SlfHeader,
    shapes: Vec<(CompressedShapeInfo, ShapeFigures)>,
    blocks: Vec<[BlockEntry; 4]>,
}

impl SlfReader {
    /// Opens `path`, validating the preamble, the shape table, every block's placement and the
    /// file length. Nothing is allocated from a number in the file before it is bounded.
    pub fn open(path: &Path) -> Result<SlfReader> {
        let context = || format!("reading compressed SLF {}", path.display());
        let mut file = File::open(path).with_context(context)?;
        let len = file.metadata().with_context(context)?.len();
        let table = read_table(&mut file, len).with_context(context)?;
        let (header, entries) = (table.header, table.entries);
        Ok(SlfReader {
            path: path.to_path_buf(),
            file: Mutex::new(file),
            header,
            blocks: entries.iter().map(|entry| entry.blocks).collect(),
            shapes: entries
                .into_iter()
                .map(|entry| (entry.info, entry.figures))
                .collect(),
        })
    }

    /// Hashes, precision and shape count.
    pub fn header(&self) -> &SlfHeader {
        &self.header
    }

    /// Every shape's info and figures, in file order, without the maps.
    pub fn shapes(&self) -> &[(CompressedShapeInfo, ShapeFigures)] {
        &self.shapes
    }

    /// The index of the shape named `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.shapes.iter().position(|(info, _)| info.name == name)
    }

    /// The file this reader reads.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Shape `index` with its maps decoded to f32 (from f16 when stored so), every block's CRC,
    /// every cluster id and every value checked.
    pub fn read_shape(&self, index: usize) -> Result<SlfShape> {
        let (info, figures) = self.shapes.get(index).with_context(|| {
            format!(
                "{}: shape {index} does not exist ({} shapes)",
                self.path.display(),
                self.shapes.len()
            )
        })?;
        let blocks = &self.blocks[index];
        let context = || format!("{}: shape {index} '{}'", self.path.display(), info.name);
        let mut file = self.file.lock().unwrap_or_else(PoisonError::into_inner);
        let floats = |file: &mut File, map: Map| -> Result<Vec<f32>> {
            let block = &blocks[map as usize];
            let values = read_floats(file, block, self.header.precision)
                .with_context(|| format!("reading the {}", map.name()))?;
            check_finite(&values, map)?;
            Ok(values)
        };
        // In file order: mean, cluster ids, surface, view.
        let mean = floats(&mut file, Map::Mean).with_context(context)?;
        let cluster_of = read_ids(&mut file, &blocks[Map::ClusterIds as usize])
            .and_then(|ids| check_cluster_ids(&ids, info.clusters).map(|()| ids))
            .map(|ids| {
                if info.terms == 0 {
                    vec![0; info.rows() as usize]
                } else {
                    ids
                }
            })
            .with_context(|| format!("{}: the {}", context(), Map::ClusterIds.name()))?;
        let surface = floats(&mut file, Map::Surface).with_context(context)?;
        let view = floats(&mut file, Map::View).with_context(context)?;
        // Dimensions are bounded by `validate_info`, so these fit a usize on 64-bit targets.
        let data = Compressed {
            rows: info.rows() as usize,
            columns: info.columns() as usize,
            terms: info.terms as usize,
            clusters: info.clusters as usize,
            mean,
            cluster_of,
            surface,
            view,
        };
        Ok(SlfShape {
            info: info.clone(),
            figures: figures.clone(),
            data,
        })
    }
}

/// Reads and checks the preamble and the shape table of `file` (`len` bytes long), and that
/// the blocks it places fill the rest of the file exactly.
fn read_table(file: &mut File, len: u64) -> Result<Table> {
    ensure!(
        len >= PREAMBLE_BYTES,
        "truncated: {len} bytes, shorter than the {PREAMBLE_BYTES}-byte preamble"
    );
    let mut preamble = [0u8; PREAMBLE_BYTES as usize];
    read_at(file, 0, &mut preamble)?;
    ensure!(
        preamble[..8] == MAGIC,
        "not a slfvk compressed SLF file (magic {:02x?}, expected \"SLFCPCA\\0\")",
        &preamble[..8]
    );
    let version = le_u32(&preamble[8..12]);
    ensure!(
        version <= FORMAT_VERSION,
        "written by a newer slfvk (format version {version}; this build reads up to \
         {FORMAT_VERSION})"
    );
    ensure!(version >= 1, "invalid format version 0");
    let body_len = u64::from(le_u32(&preamble[12..16]));
    ensure!(
        body_len <= MAX_TABLE_BYTES,
        "corrupt table: table length {body_len} exceeds the {MAX_TABLE_BYTES}-byte limit"
    );
    let blocks_start = Table::blocks_start(body_len);
    ensure!(
        blocks_start <= len,
        "truncated: the shape table needs {blocks_start} bytes, the file has {len}"
    );
    let mut bytes = vec![0u8; blocks_start as usize];
    read_at(file, 0, &mut bytes)?;
    let (covered, stored_crc) = bytes.split_at(blocks_start as usize - 4);
    let computed = crc32fast::hash(covered);
    let stored = le_u32(stored_crc);
    ensure!(
        computed == stored,
        "corrupt shape table: CRC-32 {stored:08x} stored, {computed:08x} computed"
    );
    let table = decode_body(&covered[PREAMBLE_BYTES as usize..]).context("corrupt shape table")?;
    table.validate().context("corrupt shape table")?;
    check_placement(table, blocks_start, len)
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
    ensure!(
        len >= end,
        "truncated: the shape table implies {end} bytes, the file has {len}"
    );
    ensure!(
        len == end,
        "{} unexpected bytes after the last map block",
        len - end
    );
    Ok(table)
}

fn decode_body(body: &[u8]) -> Result<Table> {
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
    let name = cursor.string(MAX_NAME_BYTES, "name")?;
    let mut dimensions = [0u32; 8];
    for value in &mut dimensions {
        *value = cursor.u32("dimensions")?;
    }
    let [x, y, z, w, s, spp, terms, clusters] = dimensions;
    let info = CompressedShapeInfo {
        name,
        x,
        y,
        z,
        w,
        s,
        spp,
        terms,
        clusters,
    };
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
    let mut blocks = [BlockEntry::default(); 4];
    for block in &mut blocks {
        *block = BlockEntry {
            offset: cursor.u64("block offset")?,
            len: cursor.u64("block length")?,
            crc: cursor.u32("block crc")?,
        };
    }
    let figures = ShapeFigures {
        memory_bytes,
        raw_bytes,
        compression_ratio,
        eq24_error,
        relative_rmse,
        psnr_db,
        f16_relative_rmse,
        backend,
        stage_seconds,
    };
    Ok(TableEntry {
        info,
        figures,
        blocks,
    })
}

/// Reads a float block (validated against the file length by `check_placement`) and checks
/// its CRC.
fn read_floats(file: &mut File, block: &BlockEntry, precision: Precision) -> Result<Vec<f32>> {
    let count = value_count(block, precision.bytes_per_value())?;
    match precision {
        Precision::F32 => {
            let mut values = vec![0f32; count];
            read_block(file, block, bytemuck::cast_slice_mut(&mut values))?;
            if cfg!(target_endian = "big") {
                for value in &mut values {
                    *value = f32::from_bits(u32::from_le(value.to_bits()));
                }
            }
            Ok(values)
        }
        Precision::F16 => {
            let mut halves = vec![f16::ZERO; count];
            read_block(file, block, bytemuck::cast_slice_mut(&mut halves))?;
            if cfg!(target_endian = "big") {
                for half in &mut halves {
                    *half = f16::from_bits(u16::from_le(half.to_bits()));
                }
            }
            let mut values = vec![0f32; count];
            halves.convert_to_f32_slice(&mut values);
            Ok(values)
        }
    }
}

fn read_ids(file: &mut File, block: &BlockEntry) -> Result<Vec<u32>> {
    let mut ids = vec![0u32; value_count(block, 4)?];
    read_block(file, block, bytemuck::cast_slice_mut(&mut ids))?;
    for id in &mut ids {
        *id = u32::from_le(*id);
    }
    Ok(ids)
}

fn value_count(block: &BlockEntry, value_bytes: usize) -> Result<usize> {
    usize::try_from(block.len / value_bytes as u64)
        .with_context(|| format!("a block of {} bytes does not fit in memory", block.len))
}

fn read_block(file: &mut File, block: &BlockEntry, target: &mut [u8]) -> Result<()> {
    read_at(file, block.offset, target)?;
    let computed = crc32fast::hash(target);
    ensure!(
        computed == block.crc,
        "corrupt block at {}+{} bytes: CRC-32 {:08x} stored, {computed:08x} computed",
        block.offset,
        block.len,
        block.crc
    );
    Ok(())
}

fn read_at(file: &mut File, offset: u64, buf: &mut [u8]) -> Result<()> {
    file.seek(SeekFrom::Start(offset))?;
    file.read_exact(buf)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(x: u32, y: u32, z: u32, w: u32, terms: u32, clusters: u32) -> CompressedShapeInfo {
        CompressedShapeInfo {
            name: "shape".to_string(),
            x,
            y,
            z,
            w,
            s: 1,
            spp: 1,
            terms,
            clusters,
        }
    }

    #[test]
    fn block_sizes_follow_the_map_layouts() {
        let shape = info(5, 4, 3, 2, 7, 6);
        let sizes =
            |precision| MAPS.map(|map| map.block_bytes(&shape, precision).expect("block size"));
        // m = 20, n = 6, k = 7, η = 6.
        assert_eq!(sizes(Precision::F32), [240, 80, 1680, 3024]);
        assert_eq!(sizes(Precision::F16), [120, 80, 840, 1512]);
    }

    #[test]
    fn absurd_dimensions_are_refused_without_overflow() {
        let huge = info(MAX_GRID, MAX_GRID, 4096, 4096, MAX_PARAM, MAX_PARAM);
        assert!(validate_info(&huge).is_err());
        assert!(Map::View.block_bytes(&huge, Precision::F32).is_err());
        assert!(validate_info(&info(4, 4, 1, 1, 1, 17)).is_err(), "η > m");
    }

    #[test]
    fn the_f16_limit_is_the_largest_finite_half() {
        assert!(check_storable(&[F16_MAX, -F16_MAX], Map::View, Precision::F16).is_ok());
        let error =
            check_storable(&[1.0, -70000.0], Map::View, Precision::F16).expect_err("beyond f16");
        let message = format!("{error:#}");
        assert!(
            message.contains("7e4") && message.contains("--precision f32"),
            "{message}"
        );
        assert!(check_storable(&[-70000.0], Map::View, Precision::F32).is_ok());
        assert!(check_storable(&[f32::NAN], Map::View, Precision::F32).is_err());
    }

    #[test]
    fn min_entry_bytes_is_an_empty_entry() {
        let mut out = Vec::new();
        let entry = TableEntry {
            info: CompressedShapeInfo {
                name: String::new(),
                ..info(1, 1, 1, 1, 1, 1)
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

    #[test]
    fn precision_parses_and_prints() {
        for precision in [Precision::F32, Precision::F16] {
            assert_eq!(
                precision.to_string().parse::<Precision>().ok(),
                Some(precision)
            );
        }
        assert!("f64".parse::<Precision>().is_err());
    }
}
