//! The `.slfraw` reader: the input is written to a file (the reader works on files, as a bake
//! streams to one), opened as a whole bake or else as a shard (`bake --shard`), and every
//! shape read, with its cell statistics (an adaptive bake, format version 2). Errors are fine; panics, hangs and
//! allocations sized by an unchecked header are not.
#![no_main]

use libfuzzer_sys::fuzz_target;
use slfvk::slf::raw::RawReader;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("slfvk-fuzz-{}.slfraw", std::process::id()));
    std::fs::write(&path, data).expect("writing the fuzz input");
    if let Ok(reader) = RawReader::open(&path).or_else(|_| RawReader::open_shard(&path)) {
        for shape in 0..reader.header().shapes.len() {
            let _ = reader.read_shape(shape);
            let _ = reader.cell_stats(shape);
        }
    }
});
