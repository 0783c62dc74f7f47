//! The compressed surface light field file (`.slf`): per shape the CPCA maps of
//! [`Compressed`](crate::slf::Compressed) (DESIGN §2), the shape's settings and the figures
//! of its compression, in f32 or f16 (DESIGN §6).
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
//!   version 2 only, after the last shape: per shape map u32 (the direction map: 0 lat-long,
//!     1 hemisphere, 2 reflected; version 1 is lat-long throughout, and a file whose shapes
//!     are all lat-long is written as version 1, byte for byte as before)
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
//! shape, the map and the largest value), then writes atomically through
//! [`crate::files::write_atomically`]: the table with zero block CRCs, then the blocks,
//! encoded in pieces while they are hashed, then the table again with the CRCs. Beyond the
//! maps it was given it holds one piece (1 MiB) in memory.
//!
//! # Reading
//!
//! [`SlfReader::open`] checks magic, version, table length, table CRC, every count and
//! dimension against hard limits, the dimensions' consistency, every block's offset and length
//! and the file length they imply, before allocating anything from a number in the file.
//! [`SlfReader::read_shape`] checks each block's CRC, that every cluster id is below η and
//! that every value is finite. Every failure is an error naming the file (and the shape and
//! map where one is involved), never a panic.
//!
//! # Files
//!
//! The framing, checksums and positioned reads are the shared container
//! (`slf/container.rs`); here: `info` (the public types), `maps` (the four blocks and their
//! sizes), `checks` (the limits and consistency every shape passes), `table` (the shape
//! table and the blocks' placement), `writer` and `reader`.
#![forbid(unsafe_code)]

mod checks;
mod info;
mod maps;
mod reader;
mod table;
mod writer;

pub use info::{
    CompressedShapeInfo, Precision, ShapeFigures, SlfHeader, SlfShape, FORMAT_VERSION, MAGIC,
    MAPS_VERSION,
};
pub use reader::SlfReader;
pub use writer::{quantize_f16, write_slf};
