//! The raw bake file: round trips, resume after simulated kills, refusal of foreign partial
//! files, and readers fed truncated, bit-flipped, foreign and absurd files.
//!
//! Every random choice comes from a seeded SplitMix64, so a failure reproduces exactly.

mod common;

use common::raw::{self, header, rows_data, shape};
use common::{Rng, TempDir};
use slfvk::math::DirectionMap;
use slfvk::slf::raw::{partial_path, RawHeader, RawPart, RawReader, RawShapeInfo, RawWriter};
use std::path::Path;

/// A small header for the many-iteration fuzz loops.
fn small_header() -> RawHeader {
    RawHeader {
        shapes: vec![shape("a", 3, 2, 1, 1), shape("b", 2, 2, 2, 3)],
        ..header(1)
    }
}

/// Writes every remaining row of every shape in random tiles, shapes interleaved at random.
fn write_remaining(writer: &mut RawWriter, header: &RawHeader, rng: &mut Rng) {
    raw::write_remaining(writer, header, rng, |writer, shape, first, count| {
        writer
            .write_rows(shape, first, &rows_data(header, shape, first, count))
            .expect("write rows");
    });
}

fn bake(path: &Path, header: &RawHeader, seed: u64) {
    let mut writer = RawWriter::open(path, header, false).expect("open writer");
    write_remaining(&mut writer, header, &mut Rng(seed));
    writer.finish().expect("finish");
}

/// Opens and reads every shape: the full check a consumer of the file makes.
fn read_all(path: &Path) -> anyhow::Result<Vec<Vec<f32>>> {
    let reader = RawReader::open(path)?;
    (0..reader.header().shapes.len())
        .map(|s| reader.read_shape(s))
        .collect()
}

/// Offsets of chunk headers, found by their tag (a false hit in random payload is harmless).
fn chunk_offsets(bytes: &[u8]) -> Vec<usize> {
    bytes
        .windows(4)
        .enumerate()
        .filter(|(_, window)| *window == b"CHNK")
        .map(|(offset, _)| offset)
        .collect()
}

#[test]
fn round_trip_of_several_shapes_written_in_tiles() {
    let dir = TempDir::new("roundtrip");
    let path = dir.file("scene.slfraw");
    let header = header(42);
    bake(&path, &header, 1);
    let reader = RawReader::open(&path).expect("open reader");
    assert_eq!(reader.header(), &header);
    for (s, info) in header.shapes.iter().enumerate() {
        let matrix = reader.read_shape(s).expect("read shape");
        assert_eq!(matrix.len(), info.rows() * info.row_floats());
        assert_eq!(matrix, rows_data(&header, s, 0, info.rows()), "shape {s}");
    }
    let mut rng = Rng(2);
    for _ in 0..40 {
        let s = rng.below(header.shapes.len());
        let rows = header.shapes[s].rows();
        let first = rng.below(rows);
        let count = rng.below(rows - first + 1);
        let slice = reader.read_rows(s, first, count).expect("read rows");
        assert_eq!(
            slice,
            rows_data(&header, s, first, count),
            "shape {s} rows {first}+{count}"
        );
    }
    assert!(reader.read_rows(0, 850, 2).is_err(), "past the end");
    assert!(reader.read_shape(3).is_err(), "no shape 3");
}

#[test]
fn file_layout_is_as_documented() {
    let dir = TempDir::new("layout");
    let path = dir.file("scene.slfraw");
    let header = small_header();
    bake(&path, &header, 3);
    let bytes = std::fs::read(&path).expect("read");
    assert_eq!(&bytes[..8], b"SLFRAW\0\0");
    assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), 1);
    let body_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    assert_eq!(encode_body(&header, &[6, 4]), bytes[16..16 + body_len]);
    let mut at = 20 + body_len;
    for (s, info) in header.shapes.iter().enumerate() {
        let payload: Vec<u8> = rows_data(&header, s, 0, info.rows())
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        assert_eq!(&bytes[at..at + 4], b"CHNK");
        assert_eq!(bytes[at + 4..at + 8], (s as u32).to_le_bytes());
        assert_eq!(
            bytes[at + 16..at + 24],
            (payload.len() as u64).to_le_bytes()
        );
        assert_eq!(
            bytes[at + 24..at + 28],
            crc32fast::hash(&payload).to_le_bytes()
        );
        assert_eq!(bytes[at + 32..at + 32 + payload.len()], payload[..]);
        at += 32 + payload.len();
    }
    assert_eq!(at, bytes.len());
}

#[test]
fn final_path_exists_only_after_finish() {
    let dir = TempDir::new("atomic");
    let path = dir.file("scene.slfraw");
    let header = small_header();
    let mut writer = RawWriter::open(&path, &header, false).expect("open");
    assert!(!path.exists());
    assert!(partial_path(&path).exists());
    write_remaining(&mut writer, &header, &mut Rng(4));
    assert!(!path.exists(), "complete but not finished");
    writer.finish().expect("finish");
    assert!(path.exists());
    assert!(!partial_path(&path).exists());
}

#[test]
fn finish_and_write_rows_refuse_misuse() {
    let dir = TempDir::new("misuse");
    let path = dir.file("scene.slfraw");
    let header = small_header();
    let mut writer = RawWriter::open(&path, &header, false).expect("open");
    writer
        .write_rows(0, 0, &rows_data(&header, 0, 0, 2))
        .expect("write");
    assert!(
        writer
            .write_rows(0, 3, &rows_data(&header, 0, 3, 1))
            .is_err(),
        "gap"
    );
    assert!(
        writer
            .write_rows(0, 1, &rows_data(&header, 0, 1, 1))
            .is_err(),
        "rewind"
    );
    assert!(
        writer.write_rows(0, 2, &[1.0, 2.0]).is_err(),
        "not whole rows"
    );
    assert!(
        writer
            .write_rows(0, 2, &rows_data(&header, 0, 2, 5))
            .is_err(),
        "past the end"
    );
    assert!(writer.write_rows(2, 0, &[]).is_err(), "no shape 2");
    assert_eq!(writer.rows_done(0), 2, "refused writes change nothing");
    let error = writer.finish().expect_err("incomplete");
    assert!(
        format!("{error:#}").contains("shape 0 'a' has 2 of 6 rows"),
        "{error:#}"
    );
    assert!(!path.exists());
}

#[test]
fn rows_done_after_reopening_counts_complete_chunks() {
    let dir = TempDir::new("rowsdone");
    let path = dir.file("scene.slfraw");
    let header = header(42);
    {
        let mut writer = RawWriter::open(&path, &header, false).expect("open");
        writer
            .write_rows(0, 0, &rows_data(&header, 0, 0, 851))
            .expect("floor");
        writer
            .write_rows(1, 0, &rows_data(&header, 1, 0, 30))
            .expect("teapot");
        writer
            .write_rows(2, 0, &rows_data(&header, 2, 0, 200))
            .expect("mirror");
        assert_eq!(writer.rows_done(2), 200);
        // Dropped without finish: the process "dies" here.
    }
    let writer = RawWriter::open(&path, &header, false).expect("reopen");
    assert_eq!(writer.rows_done(0), 851, "a whole shape in one chunk");
    assert_eq!(
        writer.rows_done(1),
        0,
        "the teapot's only chunk is incomplete"
    );
    assert_eq!(
        writer.rows_done(2),
        170,
        "one complete 170-row chunk of the mirror"
    );
}

#[test]
fn resume_after_truncation_anywhere_is_byte_identical() {
    let dir = TempDir::new("resume");
    let path = dir.file("scene.slfraw");
    let header = header(42);
    bake(&path, &header, 5);
    let reference = std::fs::read(&path).expect("read reference");
    std::fs::remove_file(&path).expect("remove");

    let mut rng = Rng(6);
    let mut offsets: Vec<usize> = chunk_offsets(&reference)
        .into_iter()
        .flat_map(|at| [at - 1, at, at + 1, at + 33])
        .collect();
    offsets.extend([0, 1, 8, 17, reference.len() - 1, reference.len()]);
    offsets.extend((0..16).map(|_| rng.below(reference.len())));
    for cut in offsets {
        std::fs::write(partial_path(&path), &reference[..cut]).expect("write partial");
        let mut writer = RawWriter::open(&path, &header, false).expect("resume");
        for (s, info) in header.shapes.iter().enumerate() {
            assert!(writer.rows_done(s) <= info.rows());
        }
        write_remaining(&mut writer, &header, &mut rng);
        writer.finish().expect("finish");
        let resumed = std::fs::read(&path).expect("read resumed");
        assert!(
            resumed == reference,
            "cut at byte {cut}: resumed file differs"
        );
        std::fs::remove_file(&path).expect("remove");
    }
}

#[test]
fn resume_after_kill_mid_chunk_and_bit_flips_is_byte_identical() {
    let dir = TempDir::new("flips");
    let path = dir.file("scene.slfraw");
    let header = header(42);
    bake(&path, &header, 7);
    let reference = std::fs::read(&path).expect("read reference");
    std::fs::remove_file(&path).expect("remove");
    let header_end = chunk_offsets(&reference)[0];

    let mut rng = Rng(8);
    for round in 0..12 {
        // Write part of the bake, "die", flip a bit in the data region, resume.
        {
            let mut writer = RawWriter::open(&path, &header, true).expect("fresh");
            for (s, info) in header.shapes.iter().enumerate() {
                let count = rng.below(info.rows() + 1);
                writer
                    .write_rows(s, 0, &rows_data(&header, s, 0, count))
                    .expect("write");
            }
        }
        let partial = partial_path(&path);
        let mut bytes = std::fs::read(&partial).expect("read partial");
        if bytes.len() > header_end {
            let at = header_end + rng.below(bytes.len() - header_end);
            bytes[at] ^= 1 << rng.below(8);
            std::fs::write(&partial, &bytes).expect("write partial");
        }
        let mut writer = RawWriter::open(&path, &header, false).expect("resume");
        write_remaining(&mut writer, &header, &mut rng);
        writer.finish().expect("finish");
        let resumed = std::fs::read(&path).expect("read resumed");
        assert!(resumed == reference, "round {round}: resumed file differs");
    }
}

#[test]
fn partial_of_another_bake_is_refused_unless_fresh() {
    let dir = TempDir::new("foreign");
    let path = dir.file("scene.slfraw");
    let old = header(0xaaaa);
    let new = header(0xbbbb);
    {
        let mut writer = RawWriter::open(&path, &old, false).expect("open");
        writer
            .write_rows(0, 0, &rows_data(&old, 0, 0, 851))
            .expect("write");
    }
    let error = RawWriter::open(&path, &new, false).err().expect("refused");
    let message = format!("{error:#}");
    assert!(message.contains("000000000000aaaa"), "{message}");
    assert!(message.contains("000000000000bbbb"), "{message}");
    assert!(message.contains("fresh"), "{message}");

    let other_seed = RawHeader {
        seed: 8,
        ..old.clone()
    };
    assert!(
        RawWriter::open(&path, &other_seed, false).is_err(),
        "same hashes, other seed"
    );

    let writer = RawWriter::open(&path, &new, true).expect("fresh discards");
    assert!((0..3).all(|s| writer.rows_done(s) == 0));
    drop(writer);
    let mut writer = RawWriter::open(&path, &new, false).expect("resume the new bake");
    write_remaining(&mut writer, &new, &mut Rng(9));
    writer.finish().expect("finish");
    assert_eq!(RawReader::open(&path).expect("read").header(), &new);

    std::fs::write(partial_path(&path), b"not a bake at all").expect("write junk");
    let error = RawWriter::open(&path, &new, false)
        .err()
        .expect("junk refused");
    assert!(
        format!("{error:#}").contains("not a resumable partial bake"),
        "{error:#}"
    );
}

/// A full disk (the partial file is a link to `/dev/full`) is the disk-full error naming the file
/// and the size the bake needs.
#[cfg(target_os = "linux")]
#[test]
fn write_errors_name_the_file() {
    let dir = TempDir::new("full");
    let path = dir.file("full.slfraw");
    std::os::unix::fs::symlink("/dev/full", partial_path(&path)).expect("symlink");
    let error = RawWriter::open(&path, &small_header(), false)
        .err()
        .expect("a write to /dev/full succeeded");
    assert!(
        format!("{error:#}").contains("full.slfraw.partial"),
        "{error:#}"
    );
    let message = format!("{error:#}");
    assert!(
        message.contains("disk full while writing") && message.contains("bytes written of"),
        "{message}"
    );
    assert!(!path.exists());
}

#[test]
fn writer_refuses_absurd_headers() {
    let dir = TempDir::new("absurd-writer");
    let path = dir.file("scene.slfraw");
    for bad in [
        shape("huge", 1 << 31, 1, 1, 1),
        shape("zero", 0, 4, 1, 1),
        shape("rows", 65536, 65536, 1, 1),
        shape("columns", 1, 1, 65536, 65536),
        {
            let mut info = shape("s", 1, 1, 1, 1);
            info.settings.sampling.s = 0;
            info
        },
        shape(&"n".repeat(2000), 1, 1, 1, 1),
    ] {
        let header = RawHeader {
            shapes: vec![bad.clone()],
            ..small_header()
        };
        let error = RawWriter::open(&path, &header, false)
            .err()
            .expect("refused");
        assert!(format!("{error:#}").contains("scene.slfraw"), "{error:#}");
        assert!(
            !partial_path(&path).exists(),
            "{}: nothing written",
            bad.name.len()
        );
    }
}

#[test]
fn reader_rejects_truncated_files() {
    let dir = TempDir::new("truncated");
    let path = dir.file("scene.slfraw");
    let header = header(42);
    bake(&path, &header, 10);
    let bytes = std::fs::read(&path).expect("read");
    let cut_path = dir.file("cut.slfraw");
    let mut rng = Rng(11);
    let mut cuts: Vec<usize> = chunk_offsets(&bytes)
        .into_iter()
        .flat_map(|at| [at, at + 32])
        .collect();
    cuts.extend([0, 7, 8, 16, 19, bytes.len() - 1]);
    cuts.extend((0..20).map(|_| rng.below(bytes.len())));
    for cut in cuts {
        std::fs::write(&cut_path, &bytes[..cut]).expect("write");
        let error = read_all(&cut_path).expect_err("truncated file accepted");
        assert!(
            format!("{error:#}").contains("cut.slfraw"),
            "cut {cut}: {error:#}"
        );
    }
    let mut longer = bytes.clone();
    longer.push(0);
    std::fs::write(&cut_path, &longer).expect("write");
    assert!(read_all(&cut_path).is_err(), "trailing byte accepted");
}

#[test]
fn reader_rejects_bit_flips_anywhere() {
    let dir = TempDir::new("bitflip");
    let path = dir.file("small.slfraw");
    let header = small_header();
    bake(&path, &header, 12);
    let bytes = std::fs::read(&path).expect("read");
    let flipped = dir.file("flipped.slfraw");
    // Every bit of the small file.
    for at in 0..bytes.len() {
        for bit in 0..8 {
            let mut copy = bytes.clone();
            copy[at] ^= 1 << bit;
            std::fs::write(&flipped, &copy).expect("write");
            assert!(
                read_all(&flipped).is_err(),
                "flip of bit {bit} of byte {at} accepted"
            );
        }
    }
    // Random bits of the large file (three shapes, several chunks).
    let big = dir.file("big.slfraw");
    bake(&big, &self::header(42), 13);
    let bytes = std::fs::read(&big).expect("read");
    let mut rng = Rng(14);
    for _ in 0..30 {
        let mut copy = bytes.clone();
        let at = rng.below(copy.len());
        copy[at] ^= 1 << rng.below(8);
        std::fs::write(&flipped, &copy).expect("write");
        assert!(read_all(&flipped).is_err(), "flip in byte {at} accepted");
    }
}

#[test]
fn reader_names_foreign_and_newer_files() {
    let dir = TempDir::new("foreign-reader");
    let path = dir.file("small.slfraw");
    bake(&path, &small_header(), 15);
    let bytes = std::fs::read(&path).expect("read");

    let mut foreign = bytes.clone();
    foreign[..8].copy_from_slice(b"GLTFJSON");
    std::fs::write(&path, &foreign).expect("write");
    let message = format!(
        "{:#}",
        RawReader::open(&path).err().expect("foreign accepted")
    );
    assert!(
        message.contains("not a slfvk raw bake") && message.contains("small.slfraw"),
        "{message}"
    );

    let mut newer = bytes.clone();
    newer[8..12].copy_from_slice(&4u32.to_le_bytes());
    std::fs::write(&path, &newer).expect("write");
    let message = format!(
        "{:#}",
        RawReader::open(&path).err().expect("newer accepted")
    );
    assert!(
        message.contains("newer") && message.contains("version 4"),
        "{message}"
    );

    let missing = dir.file("missing.slfraw");
    let message = format!(
        "{:#}",
        RawReader::open(&missing).err().expect("missing accepted")
    );
    assert!(message.contains("missing.slfraw"), "{message}");
}

// Helpers that build a header by the documented layout, independently of the engine.

fn put_string(out: &mut Vec<u8>, value: &str) {
    out.extend_from_slice(&(value.len() as u32).to_le_bytes());
    out.extend_from_slice(value.as_bytes());
}

fn encode_body(header: &RawHeader, chunk_rows: &[u32]) -> Vec<u8> {
    let mut out = Vec::new();
    for value in [header.scene_hash, header.settings_hash, header.seed] {
        out.extend_from_slice(&value.to_le_bytes());
    }
    put_string(&mut out, &header.quality);
    out.extend_from_slice(&(header.shapes.len() as u32).to_le_bytes());
    for (info, &rows) in header.shapes.iter().zip(chunk_rows) {
        put_string(&mut out, &info.name);
        let (g, s, c) = (
            info.settings.grid,
            info.settings.sampling,
            info.settings.compression,
        );
        for value in [g.x, g.y, g.z, g.w, s.s, c.k, c.clusters, s.spp, rows] {
            out.extend_from_slice(&value.to_le_bytes());
        }
    }
    out
}

/// A file with `body` as its header body, a valid header CRC, and `tail` after it.
fn file_with_body(body: &[u8], tail: &[u8]) -> Vec<u8> {
    let mut bytes = b"SLFRAW\0\0".to_vec();
    bytes.extend_from_slice(&1u32.to_le_bytes());
    bytes.extend_from_slice(&(body.len() as u32).to_le_bytes());
    bytes.extend_from_slice(body);
    let crc = crc32fast::hash(&bytes);
    bytes.extend_from_slice(&crc.to_le_bytes());
    bytes.extend_from_slice(tail);
    bytes
}

#[test]
fn reader_rejects_absurd_header_numbers_without_allocating() {
    let dir = TempDir::new("absurd-reader");
    let path = dir.file("absurd.slfraw");
    let base = small_header();
    let tail = vec![0u8; 4096];
    let cases: Vec<(RawShapeInfo, u32)> = vec![
        (shape("x31", 1 << 31, 1, 1, 1), 1),
        (shape("max", 65536, 65535, 4096, 4096), 1),
        (
            shape("fits limits, not the file", 65536, 65535, 1, 1),
            1 << 20,
        ),
        (shape("zero chunk rows", 2, 2, 1, 1), 0),
        (shape("chunk rows over m", 2, 2, 1, 1), 5),
        (
            {
                let mut info = shape("spp", 2, 2, 1, 1);
                info.settings.sampling.spp = u32::MAX;
                info
            },
            4,
        ),
    ];
    for (info, chunk_rows) in cases {
        let header = RawHeader {
            shapes: vec![info.clone()],
            ..base.clone()
        };
        let bytes = file_with_body(&encode_body(&header, &[chunk_rows]), &tail);
        std::fs::write(&path, &bytes).expect("write");
        let error = read_all(&path).expect_err(&info.name);
        assert!(format!("{error:#}").contains("absurd.slfraw"), "{error:#}");
    }
    // A shape count of 2^32 − 1 and a string length of 2^32 − 1 in a short body.
    let mut body = encode_body(
        &RawHeader {
            shapes: vec![],
            ..base.clone()
        },
        &[],
    );
    let count_at = body.len() - 4;
    body[count_at..].copy_from_slice(&u32::MAX.to_le_bytes());
    std::fs::write(&path, file_with_body(&body, &tail)).expect("write");
    assert!(read_all(&path).is_err(), "shape count");
    let mut body = encode_body(&base, &[6, 4]);
    body[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
    std::fs::write(&path, file_with_body(&body, &tail)).expect("write");
    assert!(read_all(&path).is_err(), "quality length");
    // A header length of 2^32 − 1.
    let mut bytes = file_with_body(&encode_body(&base, &[6, 4]), &tail);
    bytes[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    std::fs::write(&path, &bytes).expect("write");
    assert!(read_all(&path).is_err(), "header length");
}

#[test]
fn reader_survives_random_header_bodies() {
    let dir = TempDir::new("fuzz");
    let path = dir.file("fuzz.slfraw");
    let valid = encode_body(&small_header(), &[6, 4]);
    let mut rng = Rng(16);
    for round in 0..2000 {
        // Mutate a valid body (keeps the structure mostly plausible) or make one up.
        let mut body = if round % 4 == 0 {
            (0..rng.below(200)).map(|_| rng.next_u64() as u8).collect()
        } else {
            valid.clone()
        };
        for _ in 0..1 + rng.below(4) {
            if !body.is_empty() {
                let at = rng.below(body.len());
                body[at] = rng.next_u64() as u8;
            }
        }
        let tail: Vec<u8> = (0..rng.below(300)).map(|_| rng.next_u64() as u8).collect();
        std::fs::write(&path, file_with_body(&body, &tail)).expect("write");
        // Must return (Ok only for a body that still describes exactly this file), never panic.
        if let Ok(shapes) = read_all(&path) {
            assert!(shapes.iter().all(|s| s.len() < 1 << 20), "round {round}");
        }
    }
}

/// Shard 1 of 2 of `small_header`: part of shape a, all of shape b.
fn small_part() -> RawPart {
    RawPart {
        index: 1,
        count: 2,
        ranges: vec![vec![1..2, 4..6], vec![0..4]],
    }
}

/// Writes the shard's stored rows (values of the rows they stand for) and finishes.
fn write_part(path: &Path, header: &RawHeader, part: &RawPart) {
    let mut writer = RawWriter::open_part(path, header, part.clone(), false).expect("open part");
    for (shape, ranges) in part.ranges.iter().enumerate() {
        for range in ranges {
            let done = writer.rows_done(shape);
            let (first, count) = (range.start as usize, range.len());
            writer
                .write_rows(shape, done, &rows_data(header, shape, first, count))
                .expect("write");
        }
    }
    writer.finish().expect("finish");
}

#[test]
fn shard_files_round_trip_resume_and_refuse_corruption() {
    let dir = TempDir::new("shard");
    let path = dir.file("part1.slfraw");
    let (header, part) = (small_header(), small_part());
    write_part(&path, &header, &part);
    let reference = std::fs::read(&path).expect("read");
    assert_eq!(&reference[..8], b"SLFPART\0");

    let reader = RawReader::open_shard(&path).expect("open shard");
    assert_eq!(reader.part(), Some(&part));
    assert_eq!(reader.stored_rows(0), 3);
    let expected: Vec<f32> = [rows_data(&header, 0, 1, 1), rows_data(&header, 0, 4, 2)].concat();
    assert_eq!(reader.read_shape(0).expect("read"), expected);
    let error = format!("{:#}", RawReader::open(&path).err().expect("refused"));
    assert!(
        error.contains("shard 1/2") && error.contains("slfvk merge"),
        "{error}"
    );

    // Killed anywhere, it resumes to the same bytes.
    std::fs::remove_file(&path).expect("remove");
    for cut in (0..reference.len()).step_by(7) {
        std::fs::write(partial_path(&path), &reference[..cut]).expect("partial");
        let mut writer = RawWriter::open_part(&path, &header, part.clone(), false).expect("resume");
        for (shape, ranges) in part.ranges.iter().enumerate() {
            // Stored row `done` stands for the shape row found by walking the ranges.
            let mut stored = 0;
            for range in ranges {
                for row in range.clone() {
                    if stored >= writer.rows_done(shape) {
                        let data = rows_data(&header, shape, row as usize, 1);
                        writer.write_rows(shape, stored, &data).expect("write");
                    }
                    stored += 1;
                }
            }
        }
        writer.finish().expect("finish");
        assert!(
            std::fs::read(&path).expect("read") == reference,
            "cut {cut}"
        );
        std::fs::remove_file(&path).expect("remove");
    }
    // A resumed shard of another cut is refused.
    write_part(&path, &header, &part);
    std::fs::rename(&path, partial_path(&path)).expect("rename");
    let other = RawPart {
        ranges: vec![vec![0..2], vec![0..4]],
        ..small_part()
    };
    let error = RawWriter::open_part(&path, &header, other, false)
        .err()
        .expect("refused");
    assert!(format!("{error:#}").contains("shard"), "{error:#}");

    // Every bit flip is caught.
    let flipped = dir.file("flipped.slfraw");
    for at in 0..reference.len() {
        let mut copy = reference.clone();
        copy[at] ^= 1 << (at % 8);
        std::fs::write(&flipped, &copy).expect("write");
        let read = RawReader::open_shard(&flipped).and_then(|r| {
            (0..2)
                .map(|s| r.read_shape(s))
                .collect::<anyhow::Result<Vec<_>>>()
        });
        assert!(read.is_err(), "flip in byte {at} accepted");
    }
}

#[test]
fn invalid_shard_ranges_are_refused_naming_the_shape() {
    let dir = TempDir::new("shard-ranges");
    let path = dir.file("bad.slfraw");
    let header = small_header();
    for (ranges, needle) in [
        (vec![vec![0..2, 1..3], vec![]], "out of order"),
        (vec![vec![2..2], vec![]], "empty"),
        (vec![vec![0..7], vec![]], "beyond its 6 rows"),
        (vec![vec![]], "rows of 1 shapes"),
    ] {
        let part = RawPart {
            index: 0,
            count: 1,
            ranges,
        };
        let error = RawWriter::open_part(&path, &header, part, true)
            .err()
            .expect("refused");
        assert!(format!("{error:#}").contains(needle), "{error:#}");
    }
    let part = RawPart {
        index: 2,
        count: 2,
        ranges: vec![vec![], vec![]],
    };
    let error = RawWriter::open_part(&path, &header, part, true)
        .err()
        .expect("refused");
    assert!(
        format!("{error:#}").contains("not below the shard count"),
        "{error:#}"
    );
}

#[test]
fn direction_maps_round_trip_in_version_3_and_lat_long_bakes_keep_version_1() {
    let dir = TempDir::new("maps");
    let plain = dir.file("plain.slfraw");
    let header = header(42);
    bake(&plain, &header, 1);
    assert_eq!(header.version(), 1);
    assert_eq!(le_u32(&std::fs::read(&plain).expect("read"), 8), 1);
    let mut mapped = header.clone();
    mapped.shapes[1].settings.grid.map = DirectionMap::Hemisphere;
    mapped.shapes[2].settings.grid.map = DirectionMap::Reflected;
    let path = dir.file("maps.slfraw");
    bake(&path, &mapped, 1);
    assert_eq!(le_u32(&std::fs::read(&path).expect("read"), 8), 3);
    let reader = RawReader::open(&path).expect("open");
    assert_eq!(reader.header(), &mapped);
    for (s, info) in mapped.shapes.iter().enumerate() {
        let matrix = reader.read_shape(s).expect("read shape");
        assert_eq!(matrix, rows_data(&mapped, s, 0, info.rows()), "shape {s}");
    }
}

fn le_u32(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes"))
}
