//! Little-endian encoding shared by the `.slfraw` and `.slf` formats: writers append fields
//! to a byte vector; a bounds-checked cursor reads them back, naming the block and the field
//! on a short read, so a truncated or crafted header is an error, never a panic.

use anyhow::{ensure, Context, Result};

use super::settings::Grid;

/// Limits both formats enforce before allocating by a number read from a file.
pub(super) const MAX_SHAPES: usize = 1 << 16;
pub(super) const MAX_NAME_BYTES: usize = 1024;
/// Largest X, Y, Z or W.
pub(super) const MAX_GRID: u32 = 1 << 16;
/// Largest n = Z·W (a raw row of 192 MiB).
pub(super) const MAX_COLUMNS: u64 = 1 << 24;
/// Largest s, spp, k or clusters: far beyond any plan, small enough to catch garbage.
pub(super) const MAX_PARAM: u32 = 1 << 20;

/// Each of X, Y, Z, W in 1..=[`MAX_GRID`], the check both formats make first.
pub(super) fn check_grid_axes(grid: &Grid) -> Result<()> {
    for (field, value) in [("x", grid.x), ("y", grid.y), ("z", grid.z), ("w", grid.w)] {
        ensure!(
            (1..=MAX_GRID).contains(&value),
            "{field} = {value} is outside 1..={MAX_GRID}"
        );
    }
    Ok(())
}

pub(super) fn put_u32(out: &mut Vec<u8>, value: u32) {
    out.extend_from_slice(&value.to_le_bytes());
}

pub(super) fn put_u64(out: &mut Vec<u8>, value: u64) {
    out.extend_from_slice(&value.to_le_bytes());
}

/// A u32 length, then the UTF-8 bytes. Callers bound lengths before writing.
pub(super) fn put_string(out: &mut Vec<u8>, value: &str) {
    put_u32(out, value.len() as u32);
    out.extend_from_slice(value.as_bytes());
}

/// The little-endian u32 at the start of `bytes` (at least 4 long: callers slice first).
pub(super) fn le_u32(bytes: &[u8]) -> u32 {
    let mut array = [0u8; 4];
    array.copy_from_slice(&bytes[..4]);
    u32::from_le_bytes(array)
}

/// Reads fields from a block of bytes; every read is bounds-checked.
pub(super) struct Cursor<'a> {
    bytes: &'a [u8],
    /// Names the block in errors ("header body", "the table").
    block: &'static str,
}

impl<'a> Cursor<'a> {
    pub(super) fn new(bytes: &'a [u8], block: &'static str) -> Self {
        Self { bytes, block }
    }

    /// Bytes not read yet (to bound counts before allocating by them).
    pub(super) fn remaining(&self) -> usize {
        self.bytes.len()
    }

    pub(super) fn take(&mut self, count: usize, what: &str) -> Result<&'a [u8]> {
        ensure!(
            count <= self.bytes.len(),
            "{} ends inside {what} ({count} bytes needed, {} left)",
            self.block,
            self.bytes.len()
        );
        let (taken, rest) = self.bytes.split_at(count);
        self.bytes = rest;
        Ok(taken)
    }

    pub(super) fn u32(&mut self, what: &str) -> Result<u32> {
        self.take(4, what).map(le_u32)
    }

    pub(super) fn u64(&mut self, what: &str) -> Result<u64> {
        let mut array = [0u8; 8];
        array.copy_from_slice(self.take(8, what)?);
        Ok(u64::from_le_bytes(array))
    }

    pub(super) fn f64(&mut self, what: &str) -> Result<f64> {
        self.u64(what).map(f64::from_bits)
    }

    /// A string of at most `limit` bytes.
    pub(super) fn string(&mut self, limit: usize, what: &str) -> Result<String> {
        let len = self.u32(what)? as usize;
        ensure!(len <= limit, "{what} is {len} bytes long (limit {limit})");
        let bytes = self.take(len, what)?;
        String::from_utf8(bytes.to_vec()).with_context(|| format!("{what} is not UTF-8"))
    }
}
