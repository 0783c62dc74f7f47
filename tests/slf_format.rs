//! The compressed SLF file: f32 and f16 round trips, lookup by name, refusal of maps it cannot
//! store, atomic replacement, and readers fed truncated, bit-flipped, foreign, newer and
//! crafted files (which must fail with an error, never a panic).
//!
//! Every random choice comes from a seeded SplitMix64, so a failure reproduces exactly.

mod common;

use common::{Rng, TempDir};
use slfvk::cpca::Compressed;
use slfvk::math::DirectionMap;
use slfvk::slf::compressed::{
    quantize_f16, write_slf, CompressedShapeInfo, Precision, ShapeFigures, SlfReader, SlfShape,
};
use slfvk::slf::settings::{Compression, Grid, Sampling, ShapeSettings};
use std::path::Path;

/// A shape with random maps of consistent dimensions.
fn shape(name: &str, grid: [u32; 4], terms: u32, clusters: u32, seed: u64) -> SlfShape {
    let [x, y, z, w] = grid;
    let mut rng = Rng(seed);
    let (m, n) = ((x * y) as usize, (z * w) as usize);
    let (k, eta) = (terms as usize, clusters as usize);
    // Every cluster is used at least once, like a real compression.
    let cluster_of = (0..m)
        .map(|r| if r < eta { r } else { rng.below(eta) } as u32)
        .collect();
    let data = Compressed {
        rows: m,
        columns: n,
        terms: k,
        clusters: eta,
        mean: rng.floats(m * 3, 0.0, 20.0),
        cluster_of,
        surface: rng.floats(m * k * 3, -3.0, 3.0),
        view: rng.floats(eta * n * k * 3, -3.0, 3.0),
    };
    let memory_bytes = data.memory_bytes(4) as u64;
    let raw_bytes = (m * n * 12) as u64;
    SlfShape {
        info: CompressedShapeInfo {
            name: name.to_string(),
            settings: ShapeSettings {
                grid: Grid {
                    x,
                    y,
                    z,
                    w,
                    map: DirectionMap::LatLong,
                },
                sampling: Sampling {
                    s: if n == 1 { 1 } else { 3 },
                    spp: 64,
                },
                compression: Compression { k: terms, clusters },
            },
        },
        figures: ShapeFigures {
            memory_bytes,
            raw_bytes,
            compression_ratio: raw_bytes as f64 / memory_bytes as f64,
            eq24_error: 0.0123,
            relative_rmse: 0.0456,
            psnr_db: 41.5,
            f16_relative_rmse: seed.is_multiple_of(2).then_some(1.5e-4),
            backend: "cpu".to_string(),
            stage_seconds: vec![("mean".to_string(), 0.001), ("kmeans".to_string(), 0.25)],
        },
        data,
    }
}

/// A Lambertian shape (one direction, k = 1, η = 1), a glossy one and a small odd-sized one.
fn shapes() -> Vec<SlfShape> {
    vec![
        shape("floor/floor#0", [9, 7, 1, 1], 1, 1, 1),
        shape("teapot/teapot#0", [8, 6, 8, 4], 4, 5, 2),
        shape("ring", [3, 5, 3, 2], 2, 3, 3),
    ]
}

const SCENE_HASH: u64 = 0x5ce4_e000_0000_0001;
const SETTINGS_HASH: u64 = 0x5e77_1265;

fn write(path: &Path, precision: Precision, shapes: &[SlfShape]) {
    write_slf(path, SCENE_HASH, SETTINGS_HASH, precision, shapes).expect("write_slf");
}

/// Opens `path` and reads every shape: the first error, if any.
fn open_and_read_all(path: &Path) -> anyhow::Result<Vec<SlfShape>> {
    let reader = SlfReader::open(path)?;
    (0..reader.shapes().len())
        .map(|index| reader.read_shape(index))
        .collect()
}

fn bits(values: &[f32]) -> Vec<u32> {
    values.iter().map(|v| v.to_bits()).collect()
}

fn assert_maps_bit_equal(read: &Compressed, expected: &Compressed) {
    assert_eq!(
        (read.rows, read.columns, read.terms, read.clusters),
        (
            expected.rows,
            expected.columns,
            expected.terms,
            expected.clusters
        )
    );
    assert_eq!(bits(&read.mean), bits(&expected.mean), "mean");
    assert_eq!(read.cluster_of, expected.cluster_of, "cluster ids");
    assert_eq!(bits(&read.surface), bits(&expected.surface), "surface");
    assert_eq!(bits(&read.view), bits(&expected.view), "view");
}

fn le_u32(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes"))
}

/// T, the shape table's length (documented at offset 12).
fn table_len(bytes: &[u8]) -> usize {
    le_u32(bytes, 12) as usize
}

/// Recomputes the table CRC after the table was edited.
fn fix_table_crc(bytes: &mut [u8]) {
    let end = 16 + table_len(bytes);
    let crc = crc32fast::hash(&bytes[..end]);
    bytes[end..end + 4].copy_from_slice(&crc.to_le_bytes());
}

fn error_of(path: &Path) -> String {
    match open_and_read_all(path) {
        Ok(_) => panic!("{} was accepted", path.display()),
        Err(error) => format!("{error:#}"),
    }
}

#[test]
fn f32_round_trip_is_bit_exact() {
    let dir = TempDir::new("f32");
    let path = dir.file("scene.slf");
    let shapes = shapes();
    write(&path, Precision::F32, &shapes);
    let reader = SlfReader::open(&path).expect("open");
    let header = reader.header();
    assert_eq!(
        (
            header.scene_hash,
            header.settings_hash,
            header.precision,
            header.shape_count
        ),
        (SCENE_HASH, SETTINGS_HASH, Precision::F32, 3)
    );
    let metadata: Vec<_> = shapes
        .iter()
        .map(|s| (s.info.clone(), s.figures.clone()))
        .collect();
    assert_eq!(reader.shapes(), &metadata[..]);
    for (index, expected) in shapes.iter().enumerate() {
        let read = reader.read_shape(index).expect("read_shape");
        assert_eq!(read, *expected);
        assert_maps_bit_equal(&read.data, &expected.data);
    }
    assert!(reader.read_shape(3).is_err(), "index past the end");
    let expected_len: usize = shapes.iter().map(|s| s.data.memory_bytes(4)).sum();
    let len = std::fs::metadata(&path).expect("metadata").len() as usize;
    assert_eq!(
        len - 20 - table_len(&std::fs::read(&path).expect("read")),
        expected_len
    );
}

#[test]
fn f16_round_trip_equals_quantize_f16() {
    let dir = TempDir::new("f16");
    let path = dir.file("scene.slf");
    let shapes = shapes();
    write(&path, Precision::F16, &shapes);
    let reader = SlfReader::open(&path).expect("open");
    assert_eq!(reader.header().precision, Precision::F16);
    for (index, expected) in shapes.iter().enumerate() {
        let read = reader.read_shape(index).expect("read_shape");
        let quantized = quantize_f16(&expected.data);
        assert_maps_bit_equal(&read.data, &quantized);
        assert_eq!(
            (&read.info, &read.figures),
            (&expected.info, &expected.figures)
        );
        // f16 really rounded: the maps are close to, but not all equal to, the f32 input.
        assert_ne!(bits(&read.data.view), bits(&expected.data.view));
        for (got, want) in read.data.surface.iter().zip(&expected.data.surface) {
            assert!((got - want).abs() <= want.abs() * 2f32.powi(-11) + 1e-7);
        }
    }
    let bytes = std::fs::read(&path).expect("read");
    let expected_len: usize = shapes.iter().map(|s| s.data.memory_bytes(2)).sum();
    assert_eq!(bytes.len() - 20 - table_len(&bytes), expected_len);
}

#[test]
fn find_returns_the_index_of_a_name() {
    let dir = TempDir::new("find");
    let path = dir.file("scene.slf");
    write(&path, Precision::F32, &shapes());
    let reader = SlfReader::open(&path).expect("open");
    assert_eq!(reader.find("floor/floor#0"), Some(0));
    assert_eq!(reader.find("ring"), Some(2));
    assert_eq!(reader.find("teapot/teapot#0"), Some(1));
    assert_eq!(reader.find("teapot"), None);
    let shape = reader
        .read_shape(reader.find("ring").expect("ring"))
        .expect("read");
    assert_eq!(shape.info.name, "ring");
}

#[test]
fn an_empty_file_of_no_shapes_round_trips() {
    let dir = TempDir::new("empty");
    let path = dir.file("none.slf");
    write(&path, Precision::F16, &[]);
    let reader = SlfReader::open(&path).expect("open");
    assert_eq!(reader.header().shape_count, 0);
    assert!(reader.shapes().is_empty());
    assert!(reader.read_shape(0).is_err());
}

#[test]
fn every_truncation_is_an_error() {
    let dir = TempDir::new("truncate");
    let path = dir.file("scene.slf");
    let cut = dir.file("cut.slf");
    for precision in [Precision::F32, Precision::F16] {
        write(&path, precision, &shapes());
        let bytes = std::fs::read(&path).expect("read");
        // Each field of the preamble, the table end, every block boundary (±1), then random
        // lengths.
        let mut boundaries = vec![0, 8, 12, 16, 16 + table_len(&bytes), 20 + table_len(&bytes)];
        for shape in &shapes() {
            let data = &shape.data;
            let value_bytes = precision.bytes_per_value();
            for block in [
                data.mean.len() * value_bytes,
                data.cluster_of.len() * 4,
                data.surface.len() * value_bytes,
                data.view.len() * value_bytes,
            ] {
                boundaries.push(boundaries[boundaries.len() - 1] + block);
            }
        }
        assert_eq!(boundaries.last(), Some(&bytes.len()));
        let mut rng = Rng(0x7c07);
        let lengths = boundaries
            .iter()
            .flat_map(|&b| [b.saturating_sub(1), b, b + 1])
            .chain((0..100).map(|_| rng.below(bytes.len())))
            .filter(|&len| len < bytes.len());
        for len in lengths {
            std::fs::write(&cut, &bytes[..len]).expect("write");
            let message = error_of(&cut);
            assert!(message.contains("cut.slf"), "{message}");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        std::fs::write(&cut, &longer).expect("write");
        assert!(error_of(&cut).contains("unexpected bytes"));
    }
}

#[test]
fn random_mutations_never_panic_and_corruption_is_detected() {
    let dir = TempDir::new("mutate");
    let path = dir.file("scene.slf");
    let bad = dir.file("bad.slf");
    write(&path, Precision::F32, &shapes());
    let original = std::fs::read(&path).expect("read");
    let table_end = 16 + table_len(&original);
    let mut rng = Rng(0x0bad_f11e);
    let mut accepted_edits = 0;
    for round in 0..300 {
        let mut bytes = original.clone();
        let kind = round % 3;
        match kind {
            // Truncation anywhere.
            0 => bytes.truncate(rng.below(original.len())),
            // One to four bit flips anywhere: every byte is under a CRC.
            1 => {
                for _ in 0..1 + rng.below(4) {
                    let at = rng.below(bytes.len());
                    bytes[at] ^= 1 << rng.below(8);
                }
            }
            // A huge or random number written into the table, the table CRC recomputed.
            _ => {
                let value = match rng.below(4) {
                    0 => u64::MAX,
                    1 => u64::from(u32::MAX),
                    2 => 1 << (16 + rng.below(40)),
                    _ => rng.next_u64(),
                };
                let width = if rng.below(2) == 0 { 4 } else { 8 };
                let at = 8 + rng.below(table_end - 8 - width);
                bytes[at..at + width].copy_from_slice(&value.to_le_bytes()[..width]);
                fix_table_crc(&mut bytes);
            }
        }
        std::fs::write(&bad, &bytes).expect("write");
        let result = std::panic::catch_unwind(|| open_and_read_all(&bad).map(|_| ()));
        match result {
            Err(_) => panic!("round {round} (mutation kind {kind}) panicked"),
            Ok(Ok(())) if kind == 2 => accepted_edits += 1,
            Ok(Ok(())) if bytes == original => {}
            Ok(Ok(())) => panic!("round {round} (mutation kind {kind}) was accepted"),
            Ok(Err(_)) => {}
        }
    }
    // Edits of figures (f64 values, byte counts) or hashes stay valid; most edits must not.
    assert!(
        accepted_edits < 50,
        "{accepted_edits} of 100 table edits accepted"
    );
}

#[test]
fn huge_numbers_in_the_table_are_refused_by_name() {
    let dir = TempDir::new("huge");
    let path = dir.file("scene.slf");
    let bad = dir.file("bad.slf");
    write(&path, Precision::F32, &shapes());
    let original = std::fs::read(&path).expect("read");
    // Table fields (module docs): scene_hash at 16, settings_hash 24, precision 32, shape
    // count 36; the first shape's name length at 40, its name ("floor/floor#0", 13 bytes),
    // then x, y, z, w, s, spp, terms, clusters.
    let name_end = 44 + 13;
    let cases = [
        (12, u32::MAX, "table length"),
        (32, 7, "precision"),
        (36, u32::MAX, "shape count"),
        (40, u32::MAX, "name"),
        (name_end, u32::MAX, "x ="),
        (name_end + 8, 0, "z = 0"),
        (name_end + 24, u32::MAX, "terms"),
        (name_end + 28, 1 << 19, "clusters"),
    ];
    for (at, value, expected) in cases {
        let mut bytes = original.clone();
        bytes[at..at + 4].copy_from_slice(&value.to_le_bytes());
        if at != 12 {
            fix_table_crc(&mut bytes);
        }
        std::fs::write(&bad, &bytes).expect("write");
        let message = error_of(&bad);
        assert!(
            message.contains(expected),
            "offset {at}: {expected:?} missing in: {message}"
        );
    }
}

#[test]
fn wrong_magic_and_newer_versions_are_refused() {
    let dir = TempDir::new("magic");
    let path = dir.file("scene.slf");
    let bad = dir.file("bad.slf");
    write(&path, Precision::F32, &shapes());
    let original = std::fs::read(&path).expect("read");

    let mut raw_magic = original.clone();
    raw_magic[..8].copy_from_slice(b"SLFRAW\0\0");
    std::fs::write(&bad, &raw_magic).expect("write");
    assert!(error_of(&bad).contains("not a slfvk compressed SLF"));

    let mut newer = original.clone();
    newer[8..12].copy_from_slice(&3u32.to_le_bytes());
    fix_table_crc(&mut newer);
    std::fs::write(&bad, &newer).expect("write");
    let message = error_of(&bad);
    assert!(
        message.contains("newer") && message.contains("version 3"),
        "{message}"
    );

    std::fs::write(&bad, b"hello").expect("write");
    assert!(error_of(&bad).contains("truncated"));
    assert!(SlfReader::open(&dir.file("missing.slf")).is_err());
}

#[test]
fn a_crafted_cluster_id_beyond_the_clusters_is_refused() {
    let dir = TempDir::new("cluster");
    let path = dir.file("scene.slf");
    let bad = dir.file("bad.slf");
    let shapes = shapes();
    write(&path, Precision::F32, &shapes);
    let mut bytes = std::fs::read(&path).expect("read");
    // Shape 1's cluster ids follow shape 0's four blocks and shape 1's mean block.
    let start = 20 + table_len(&bytes);
    let shape0 = shapes[0].data.memory_bytes(4);
    let ids_at = start + shape0 + shapes[1].data.mean.len() * 4;
    let ids_len = shapes[1].data.cluster_of.len() * 4;
    let old_crc = crc32fast::hash(&bytes[ids_at..ids_at + ids_len]);
    let clusters = shapes[1].info.settings.compression.clusters;
    bytes[ids_at + 8..ids_at + 12].copy_from_slice(&clusters.to_le_bytes());
    let new_crc = crc32fast::hash(&bytes[ids_at..ids_at + ids_len]);
    // The block's CRC sits in the table; patch the one occurrence of the old value.
    let table = 16..16 + table_len(&bytes);
    let old = old_crc.to_le_bytes();
    let hits: Vec<usize> = table
        .clone()
        .filter(|&at| bytes[at..at + 4] == old)
        .collect();
    assert_eq!(
        hits.len(),
        1,
        "the cluster block CRC appears once in the table"
    );
    bytes[hits[0]..hits[0] + 4].copy_from_slice(&new_crc.to_le_bytes());
    fix_table_crc(&mut bytes);
    std::fs::write(&bad, &bytes).expect("write");
    let reader = SlfReader::open(&bad).expect("the table is valid");
    assert!(reader.read_shape(0).is_ok());
    let message = format!("{:#}", reader.read_shape(1).expect_err("id ≥ clusters"));
    assert!(
        message.contains("teapot/teapot#0") && message.contains("point 2 is in cluster 5"),
        "{message}"
    );
}

#[test]
fn f16_overflow_is_refused_naming_the_shape_and_value() {
    let dir = TempDir::new("overflow");
    let path = dir.file("scene.slf");
    let mut shapes = shapes();
    shapes[2].data.view[5] = -1.0e5;
    let error = write_slf(&path, 1, 2, Precision::F16, &shapes).expect_err("beyond f16");
    let message = format!("{error:#}");
    assert!(
        message.contains("'ring'")
            && message.contains("view map")
            && message.contains("1e5")
            && message.contains("--precision f32"),
        "{message}"
    );
    assert!(!path.exists());
    // The largest finite half is fine, and f32 stores anything finite.
    shapes[2].data.view[5] = -65504.0;
    write(&path, Precision::F16, &shapes);
    shapes[2].data.view[5] = -1.0e5;
    write(&path, Precision::F32, &shapes);
}

#[test]
fn the_writer_refuses_maps_it_cannot_describe() {
    let dir = TempDir::new("refuse");
    let path = dir.file("scene.slf");
    let refused = |shapes: &[SlfShape], expected: &str| {
        let error = write_slf(&path, 1, 2, Precision::F32, shapes).expect_err(expected);
        let message = format!("{error:#}");
        assert!(
            message.contains(expected),
            "{expected:?} missing in: {message}"
        );
    };
    let mut bad_id = shapes();
    bad_id[1].data.cluster_of[3] = 5;
    refused(&bad_id, "point 3 is in cluster 5");
    let mut nan = shapes();
    nan[0].data.mean[4] = f32::NAN;
    refused(&nan, "mean map holds NaN at index 4");
    let mut short = shapes();
    short[1].data.view.pop();
    refused(&short, "view map holds");
    let mut wrong_grid = shapes();
    wrong_grid[1].info.settings.grid.z = 9;
    refused(&wrong_grid, "teapot/teapot#0");
    let mut twins = shapes();
    twins[2].info.name = "floor/floor#0".to_string();
    refused(&twins, "two shapes are named");
    let mut long_name = shapes();
    long_name[0].info.name = "n".repeat(2000);
    refused(&long_name, "limit 1024");
    assert!(!path.exists());
}

#[test]
fn a_failed_write_keeps_the_existing_file() {
    let dir = TempDir::new("atomic");
    let path = dir.file("scene.slf");
    write(&path, Precision::F32, &shapes());
    let before = std::fs::read(&path).expect("read");
    let mut overflow = shapes();
    overflow[1].data.surface[0] = 1.0e6;
    assert!(write_slf(&path, 9, 9, Precision::F16, &overflow).is_err());
    assert_eq!(std::fs::read(&path).expect("read"), before);
    assert_eq!(dir.entries(), ["scene.slf"], "no temporary left behind");
    // A failure after the blocks are written (the rename onto a non-empty directory) leaves
    // the directory as it was and no temporary file.
    let blocked = dir.file("blocked.slf");
    std::fs::create_dir(&blocked).expect("mkdir");
    std::fs::write(blocked.join("keep"), b"keep").expect("write");
    assert!(write_slf(&blocked, 1, 2, Precision::F32, &shapes()).is_err());
    assert_eq!(dir.entries(), ["blocked.slf", "scene.slf"]);
    assert_eq!(std::fs::read(blocked.join("keep")).expect("read"), b"keep");
    // Replacing works and the result is the new content.
    write(&path, Precision::F16, &shapes());
    assert_eq!(
        SlfReader::open(&path).expect("open").header().precision,
        Precision::F16
    );
}

#[test]
fn a_mean_only_shape_stores_the_mean_alone() {
    let dir = TempDir::new("mean-only");
    let path = dir.file("scene.slf");
    // A diffuse wall (terms 0: every point in cluster 0, no U, V or cluster ids) beside a glossy shape.
    let mixed = vec![
        shape("wall", [9, 7, 1, 1], 0, 1, 4),
        shape("teapot/teapot#0", [8, 6, 8, 4], 4, 5, 2),
    ];
    assert_eq!(mixed[0].data.memory_bytes(4), 9 * 7 * 3 * 4);
    for precision in [Precision::F32, Precision::F16] {
        write(&path, precision, &mixed);
        let read = open_and_read_all(&path).expect("read");
        let expected = match precision {
            Precision::F32 => mixed[0].data.clone(),
            Precision::F16 => quantize_f16(&mixed[0].data),
        };
        assert_maps_bit_equal(&read[0].data, &expected);
        assert_eq!(read[0].data.cluster_of, vec![0; 63]);
        assert_eq!(read[0].data.reconstruct(5, 0, 8), {
            let m = &expected.mean[15..18];
            [m[0], m[1], m[2]]
        });
        let bytes = std::fs::read(&path).expect("read");
        let maps: usize = mixed
            .iter()
            .map(|s| s.data.memory_bytes(precision.bytes_per_value()))
            .sum();
        assert_eq!(bytes.len() - 20 - table_len(&bytes), maps, "{precision}");
    }
    // Terms 0 with more than one cluster is not a mean-only shape.
    let mut bad = shape("wall", [9, 7, 1, 1], 0, 1, 4);
    bad.info.settings.compression.clusters = 2;
    bad.data.clusters = 2;
    let message = format!(
        "{:#}",
        write_slf(&path, SCENE_HASH, SETTINGS_HASH, Precision::F32, &[bad]).unwrap_err()
    );
    assert!(message.contains("mean-only"), "{message}");
    // A file whose table says terms 0 for a shape with maps is refused.
    write(&path, Precision::F32, &shapes()[..1]);
    let mut bytes = std::fs::read(&path).expect("read");
    let terms_at = 44 + 13 + 24;
    bytes[terms_at..terms_at + 4].copy_from_slice(&0u32.to_le_bytes());
    fix_table_crc(&mut bytes);
    let bad = dir.file("bad.slf");
    std::fs::write(&bad, &bytes).expect("write");
    let message = error_of(&bad);
    assert!(!message.is_empty());
}

#[test]
fn direction_maps_round_trip_in_version_2_and_lat_long_files_keep_version_1() {
    let dir = TempDir::new("maps");
    let plain = dir.file("plain.slf");
    write(&plain, Precision::F32, &shapes());
    assert_eq!(le_u32(&std::fs::read(&plain).expect("read"), 8), 1);
    let mut mapped = shapes();
    mapped[1].info.settings.grid.map = DirectionMap::Reflected;
    mapped[2].info.settings.grid.map = DirectionMap::Hemisphere;
    let path = dir.file("maps.slf");
    write(&path, Precision::F16, &mapped);
    let mut bytes = std::fs::read(&path).expect("read");
    assert_eq!(le_u32(&bytes, 8), 2);
    let read = open_and_read_all(&path).expect("open");
    let maps: Vec<DirectionMap> = read.iter().map(|s| s.info.settings.grid.map).collect();
    assert_eq!(
        maps,
        [
            DirectionMap::LatLong,
            DirectionMap::Reflected,
            DirectionMap::Hemisphere
        ]
    );
    // An unknown map id (the last u32 of the table) is refused with the shape's name.
    let end = 16 + table_len(&bytes);
    bytes[end - 4..end].copy_from_slice(&9u32.to_le_bytes());
    fix_table_crc(&mut bytes);
    std::fs::write(&path, &bytes).expect("write");
    let message = error_of(&path);
    assert!(
        message.contains("unknown direction map 9") && message.contains("ring"),
        "{message}"
    );
}
