//! Synthetic raw bakes for the `.slfraw` tests: a three-shape header, seeded row values, and
//! writing every remaining row in random tiles (the order a bake and a resume write in).

use super::Rng;
use slfvk::math::DirectionMap;
use slfvk::slf::raw::{RawHeader, RawShapeInfo, RawWriter};
use slfvk::slf::settings::{Compression, Grid, Sampling, ShapeSettings};

pub fn shape(name: &str, x: u32, y: u32, z: u32, w: u32) -> RawShapeInfo {
    RawShapeInfo {
        name: name.to_string(),
        settings: ShapeSettings {
            grid: Grid {
                x,
                y,
                z,
                w,
                map: DirectionMap::LatLong,
            },
            sampling: Sampling { s: 3, spp: 16 },
            compression: Compression { k: 4, clusters: 8 },
        },
    }
}

/// Three shapes: a Lambertian 1×1 direction grid, a small glossy one, and one large enough for
/// three chunks (64×32 directions, 24 KiB rows, 170 rows per 4 MiB chunk).
pub fn header(scene_hash: u64) -> RawHeader {
    RawHeader {
        scene_hash,
        settings_hash: 0x5e77_1265,
        seed: 7,
        quality: "draft".to_string(),
        shapes: vec![
            shape("floor", 37, 23, 1, 1),
            shape("teapot/0", 9, 7, 8, 4),
            shape("mirror", 20, 20, 64, 32),
        ],
        adaptive: None,
    }
}

/// The stored float number `float` of row `row` of shape `shape` (a seeded hash in [0, 16)).
pub fn value(shape: usize, row: usize, float: usize) -> f32 {
    let mut rng = Rng((shape as u64) << 48 ^ (row as u64) << 24 ^ float as u64);
    (rng.next_u64() >> 40) as f32 / (1u64 << 20) as f32
}

pub fn rows_data(header: &RawHeader, shape: usize, first: usize, count: usize) -> Vec<f32> {
    let row_floats = header.shapes[shape].row_floats();
    (first..first + count)
        .flat_map(|row| (0..row_floats).map(move |float| value(shape, row, float)))
        .collect()
}

/// Writes every remaining row of every shape in random tiles of at most 97 rows, shapes
/// interleaved at random; `write(writer, shape, first, count)` writes one tile.
pub fn write_remaining(
    writer: &mut RawWriter,
    header: &RawHeader,
    rng: &mut Rng,
    mut write: impl FnMut(&mut RawWriter, usize, usize, usize),
) {
    loop {
        let open: Vec<usize> = (0..header.shapes.len())
            .filter(|&s| writer.rows_done(s) < header.shapes[s].rows())
            .collect();
        if open.is_empty() {
            return;
        }
        let shape = open[rng.below(open.len())];
        let done = writer.rows_done(shape);
        let left = header.shapes[shape].rows() - done;
        let count = 1 + rng.below(left.min(97));
        write(writer, shape, done, count);
    }
}
