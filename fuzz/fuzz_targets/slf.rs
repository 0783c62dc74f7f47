//! The compressed `.slf` reader: the input is written to a file, opened, and every shape
//! read. Errors are fine; panics, hangs and allocations sized by an unchecked table are not.
#![no_main]

use libfuzzer_sys::fuzz_target;
use slfvk::slf::compressed::SlfReader;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("slfvk-fuzz-{}.slf", std::process::id()));
    std::fs::write(&path, data).expect("writing the fuzz input");
    if let Ok(reader) = SlfReader::open(&path) {
        for shape in 0..reader.shapes().len() {
            let _ = reader.read_shape(shape);
        }
    }
});
