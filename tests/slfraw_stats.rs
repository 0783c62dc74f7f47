//! The raw bake's per-cell statistics (format version 2, adaptive bakes): round trips beside
//! the rows, resume after truncation and bit flips inside the statistics, and readers fed
//! truncated or corrupted statistics, which must name the file, the shape and the chunk.
//!
//! Every random choice comes from a seeded SplitMix64, so a failure reproduces exactly.

mod common;

use common::raw::{self, rows_data};
use common::{Rng, TempDir};
use slfvk::slf::raw::{partial_path, CellStats, RawAdaptive, RawHeader, RawReader, RawWriter};
use std::path::Path;

/// An adaptive bake of three shapes; the last one has three chunks (64×32 directions,
/// 170 rows per chunk).
fn header() -> RawHeader {
    RawHeader {
        adaptive: Some(RawAdaptive {
            target: 0.02,
            floor: 0.05,
            min_batches: 8,
            max_batches: 128,
            min_batch_paths: 16,
        }),
        ..raw::header(0x51a7)
    }
}

fn hash(shape: usize, row: usize, cell: usize) -> u64 {
    Rng((shape as u64) << 48 ^ (row as u64) << 24 ^ cell as u64).next_u64()
}

/// Statistics that differ per cell; the errors are multiples of 1/1024 below 1, exact in f16.
fn stats_data(header: &RawHeader, shape: usize, first: usize, count: usize) -> CellStats {
    let columns = header.shapes[shape].columns();
    let mut stats = CellStats::default();
    for row in first..first + count {
        for cell in 0..columns {
            let h = hash(shape + 7, row, cell);
            stats.push((h % 129) as u16, ((h >> 32) % 1024) as f32 / 1024.0);
        }
    }
    stats
}

fn write_remaining(writer: &mut RawWriter, header: &RawHeader, rng: &mut Rng) {
    raw::write_remaining(writer, header, rng, |writer, s, done, count| {
        let (rows, stats) = (
            rows_data(header, s, done, count),
            stats_data(header, s, done, count),
        );
        writer
            .write_rows_with_stats(s, done, &rows, &stats)
            .expect("write rows");
    });
}

fn bake(path: &Path, header: &RawHeader, seed: u64) {
    let mut writer = RawWriter::open(path, header, false).expect("open writer");
    write_remaining(&mut writer, header, &mut Rng(seed));
    writer.finish().expect("finish");
}

/// Per chunk of the file: where its statistics start and how long they are, found from the
/// chunk headers (tag, shape, first row, row count, payload length) as documented.
fn stats_regions(bytes: &[u8], header: &RawHeader) -> Vec<(usize, usize)> {
    let word = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
    let mut regions = Vec::new();
    let mut at = 20 + word(12);
    while at < bytes.len() {
        assert_eq!(&bytes[at..at + 4], b"CHNK", "a chunk header at {at}");
        let (shape, rows) = (word(at + 4), word(at + 12));
        let payload = u64::from_le_bytes(bytes[at + 16..at + 24].try_into().unwrap()) as usize;
        let start = at + 32 + payload;
        let len = rows * header.shapes[shape].columns() * 4;
        regions.push((start, len));
        at = start + len + 4;
    }
    assert_eq!(at, bytes.len());
    regions
}

#[test]
fn statistics_round_trip_beside_the_rows() {
    let dir = TempDir::new("stats-roundtrip");
    let path = dir.file("adaptive.slfraw");
    let header = header();
    bake(&path, &header, 1);
    let bytes = std::fs::read(&path).expect("read");
    assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 2);
    assert_eq!(stats_regions(&bytes, &header).len(), 1 + 1 + 3);
    let reader = RawReader::open(&path).expect("open");
    assert_eq!(reader.header(), &header);
    for (s, info) in header.shapes.iter().enumerate() {
        assert_eq!(
            reader.read_shape(s).expect("rows"),
            rows_data(&header, s, 0, info.rows())
        );
        let stats = reader.cell_stats(s).expect("stats").expect("some stats");
        assert_eq!(stats, stats_data(&header, s, 0, info.rows()), "shape {s}");
    }
    let mut rng = Rng(2);
    for _ in 0..30 {
        let s = rng.below(3);
        let rows = header.shapes[s].rows();
        let first = rng.below(rows);
        let count = rng.below(rows - first + 1);
        let got = reader.read_stats(s, first, count).expect("read stats");
        assert_eq!(
            got,
            stats_data(&header, s, first, count),
            "{s} {first}+{count}"
        );
    }
    assert!(reader.read_stats(0, 850, 2).is_err(), "past the end");
}

#[test]
fn statistics_are_given_exactly_when_the_bake_has_them() {
    let dir = TempDir::new("stats-misuse");
    let header = header();
    let mut writer = RawWriter::open(&dir.file("v2.slfraw"), &header, false).expect("open");
    let rows = rows_data(&header, 1, 0, 2);
    let error = writer.write_rows(1, 0, &rows).expect_err("no stats");
    assert!(
        format!("{error:#}").contains("needs each row's cell statistics"),
        "{error:#}"
    );
    let short = stats_data(&header, 1, 0, 1);
    let error = writer
        .write_rows_with_stats(1, 0, &rows, &short)
        .expect_err("too few");
    assert!(
        format!("{error:#}").contains("32 cell statistics for 2 rows of 32"),
        "{error:#}"
    );
    assert_eq!(writer.rows_done(1), 0);

    let plain = RawHeader {
        adaptive: None,
        ..header.clone()
    };
    let path = dir.file("v1.slfraw");
    let mut writer = RawWriter::open(&path, &plain, false).expect("open v1");
    let stats = stats_data(&header, 1, 0, 2);
    assert!(writer.write_rows_with_stats(1, 0, &rows, &stats).is_err());
    for (s, info) in plain.shapes.iter().enumerate() {
        let rows = rows_data(&plain, s, 0, info.rows());
        writer.write_rows(s, 0, &rows).expect("write");
    }
    writer.finish().expect("finish");
    let bytes = std::fs::read(&path).expect("read");
    assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 1);
    let reader = RawReader::open(&path).expect("open");
    assert_eq!(reader.cell_stats(2).expect("v1"), None);
    let error = reader.read_stats(2, 0, 1).expect_err("v1 has none");
    assert!(
        format!("{error:#}").contains("no cell statistics"),
        "{error:#}"
    );

    let absurd = RawHeader {
        adaptive: header.adaptive.map(|a| RawAdaptive {
            max_batches: 1 << 16,
            ..a
        }),
        ..header
    };
    let error = RawWriter::open(&dir.file("absurd.slfraw"), &absurd, false).err();
    assert!(format!("{:#}", error.expect("refused")).contains("65536"));
}

#[test]
fn resume_after_truncation_or_a_flip_in_the_statistics_is_byte_identical() {
    let dir = TempDir::new("stats-resume");
    let path = dir.file("adaptive.slfraw");
    let header = header();
    bake(&path, &header, 5);
    let reference = std::fs::read(&path).expect("read reference");
    std::fs::remove_file(&path).expect("remove");
    let regions = stats_regions(&reference, &header);
    let mut rng = Rng(6);
    let mut cuts: Vec<usize> = regions
        .iter()
        .flat_map(|&(at, len)| [at, at + len / 2, at + len, at + len + 3, at + len + 4])
        .collect();
    cuts.extend((0..6).map(|_| rng.below(reference.len())));
    for cut in cuts {
        std::fs::write(partial_path(&path), &reference[..cut]).expect("write partial");
        let mut writer = RawWriter::open(&path, &header, false).expect("resume");
        write_remaining(&mut writer, &header, &mut rng);
        writer.finish().expect("finish");
        assert!(
            std::fs::read(&path).expect("read") == reference,
            "cut at {cut}"
        );
        std::fs::remove_file(&path).expect("remove");
    }
    // A flipped bit in a complete chunk's statistics (or their CRC): that chunk is redone.
    for &(at, len) in &regions {
        let mut bytes = reference.clone();
        let flip = at + rng.below(len + 4);
        bytes[flip] ^= 1 << rng.below(8);
        std::fs::write(partial_path(&path), &bytes).expect("write partial");
        let mut writer = RawWriter::open(&path, &header, false).expect("resume");
        write_remaining(&mut writer, &header, &mut rng);
        writer.finish().expect("finish");
        assert!(
            std::fs::read(&path).expect("read") == reference,
            "flip at {flip}"
        );
        std::fs::remove_file(&path).expect("remove");
    }
}

#[test]
fn truncated_or_corrupt_statistics_are_refused_naming_file_shape_and_chunk() {
    let dir = TempDir::new("stats-damage");
    let path = dir.file("damaged.slfraw");
    let header = header();
    bake(&path, &header, 9);
    let reference = std::fs::read(&path).expect("read");
    let regions = stats_regions(&reference, &header);

    // Cut inside the statistics of the mirror's middle chunk.
    let (at, len) = regions[3];
    std::fs::write(&path, &reference[..at + len / 2]).expect("write");
    let error = format!("{:#}", RawReader::open(&path).err().expect("truncated"));
    for needle in [
        "damaged.slfraw",
        "truncated",
        "shape 2 'mirror' is cut short in the statistics of chunk 1 (rows 170..340)",
    ] {
        assert!(error.contains(needle), "{needle}: {error}");
    }

    // One flipped bit in the same statistics: the rows still read, the statistics do not.
    let mut bytes = reference.clone();
    bytes[at + 5] ^= 0x10;
    std::fs::write(&path, &bytes).expect("write");
    let reader = RawReader::open(&path).expect("the chunk headers are intact");
    assert!(reader.read_shape(2).is_ok());
    assert!(reader.read_stats(2, 0, 170).is_ok(), "chunk 0 is intact");
    let error = format!("{:#}", reader.cell_stats(2).expect_err("corrupt"));
    for needle in [
        "damaged.slfraw",
        "shape 2 'mirror'",
        "statistics of chunk 1 (rows 170..340)",
        "corrupt",
        "CRC-32",
    ] {
        assert!(error.contains(needle), "{needle}: {error}");
    }

    // A version-2 file that claims version 1 (header CRC recomputed): its stop rule is 20
    // bytes a version-1 header does not have.
    let mut bytes = reference.clone();
    bytes[8..12].copy_from_slice(&1u32.to_le_bytes());
    let end = 16 + u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let crc = crc32fast::hash(&bytes[..end]);
    bytes[end..end + 4].copy_from_slice(&crc.to_le_bytes());
    std::fs::write(&path, &bytes).expect("write");
    let error = format!(
        "{:#}",
        RawReader::open(&path).err().expect("v1 with a stop rule")
    );
    assert!(
        error.contains("20 unexpected bytes after the last shape"),
        "{error}"
    );
}
