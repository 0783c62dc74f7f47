//! The raw bake file (`.slfraw`): per shape the m×n radiance matrix F, RGB, f32 (DESIGN §1, §6).
//!
//! # What it holds
//!
//! For every shape (a mesh primitive instance) the matrix F with m = X·Y rows (points, row
//! `r = y·X + x`) and n = Z·W columns (directions, column `c = v·Z + u`). A row is stored as n
//! RGB triples, `[R, G, B] × n`, each an `f32` little-endian, so a row is `12·n` bytes.
//!
//! # Byte layout (format version 1, every integer little-endian; version 2 below)
//!
//! ```text
//! offset 0   magic            8 bytes  b"SLFRAW\0\0"
//!        8   version          u32      1 (2: with statistics)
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
//! # Statistics (format version 2)
//!
//! An adaptive bake (`slfvk bake --target-error`) records what each cell's sampling did, so
//! `info`, the planner, the denoiser and the reports can use it without re-running anything.
//! Such a file has version 2; every other bake stays version 1 with exactly the bytes it had,
//! since a version-1 reader checks the exact file length the header implies and could not skip
//! an optional trailer. Version 2 differs in two places:
//!
//! ```text
//! header body, after the last shape (before a shard's section):
//!   target f32, floor f32, min_batches u32, max_batches u32, min_batch_paths u32
//!
//! chunk: chunk header and payload as in version 1, then
//!   stats: row_count · n cells, each batches u16 + relative error f16
//!   stats_crc u32 (CRC-32 of the stats)
//! ```
//!
//! The statistics of a chunk's rows lie inside the chunk's slot and are written with its rows
//! and closed (their CRC, then the chunk header) under the same fsync: a resumed bake trusts a
//! chunk only when payload and statistics both check, so resume stays exact and an interrupted
//! file is detected as before. The radiance payload is where a version-1 reader expects it
//! within the chunk, so reading rows costs no more. [`RawReader::cell_stats`] reads them back,
//! in the order of the values. Cost: 4 bytes per cell against the 12 of its radiance.
//!
//! # Direction maps (format version 3)
//!
//! A bake with a shape on a direction map other than the seed's lat-long
//! (`math::DirectionMap`) has version 3; lat-long bakes keep version 1 or 2 and their bytes.
//! Its header body differs from version 2's after the last shape:
//!
//! ```text
//!   adaptive u32 (0 or 1); if 1, the stop rule as in version 2 (and chunks carry statistics)
//!   per shape: map u32 (0 lat-long, 1 hemisphere, 2 reflected)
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
//! goes to `path.partial`; [`RawWriter::finish`] commits it to `path` ([`crate::files::commit`]:
//! fsync, rename, fsync the directory), so the final name never holds a half-written file.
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
//!
//! # Files
//!
//! The framing, checksums and positioned reads are the shared container (`slf/container.rs`);
//! here: `header` (the header's types, encoding and limits), `layout` (where chunks lie),
//! `writer` and `reader`.
#![forbid(unsafe_code)]

mod header;
mod layout;
mod reader;
mod stats;
mod writer;

pub use header::{
    RawAdaptive, RawHeader, RawPart, RawShapeInfo, FORMAT_VERSION, MAGIC, MAPS_VERSION, MAX_SHARDS,
    MAX_STORED_BATCHES, PART_MAGIC, PLAIN_VERSION, STATS_VERSION,
};
pub use layout::CHUNK_TARGET_BYTES;
pub use reader::RawReader;
pub use stats::CellStats;
pub use writer::{partial_path, RawWriter};
