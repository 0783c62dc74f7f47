//! The per-cell statistics of an adaptive bake (format version 2): what each cell's sampling
//! did, stored beside its rows in every chunk (see "Statistics" in the [module docs](super)).
//!
//! A cell takes 4 bytes: its batches as a u16 (the cap is at most
//! [`MAX_STORED_BATCHES`](super::header::MAX_STORED_BATCHES)) and its estimated relative
//! standard error as an IEEE half float (f16, three significant digits: plenty for an error
//! estimate that is itself only good to a few percent; below 6·10⁻⁵, f16's subnormal range,
//! the step is 6·10⁻⁸, far under any target; above 65504 it saturates to infinity), both
//! little-endian. A third of the
//! 12 bytes of the cell's radiance, where f32 errors would have taken half.
#![forbid(unsafe_code)]

use std::ops::Range;

use half::f16;

/// Bytes of one cell's statistics.
pub(super) const STAT_BYTES: u64 = 4;
/// Bytes of the CRC-32 that closes a chunk's statistics block.
pub(super) const STATS_CRC_BYTES: u64 = 4;

/// What the adaptive sampling did per cell, in the order of the values: row by row, each
/// row's Z·W directions (column `c = v·Z + u`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CellStats {
    /// Batches each cell took. 0: the cell was not sampled (no direction of it above an opaque
    /// surface, or a texel outside every chart); its radiance is 0 by definition.
    pub batches: Vec<u16>,
    /// Each cell's estimated standard error of its luminance, relative to max(luminance, the
    /// bake's floor), as stored (rounded to f16; 0 for a cell not sampled).
    pub relative_error: Vec<f32>,
}

impl CellStats {
    /// Cells held.
    pub fn len(&self) -> usize {
        self.batches.len()
    }

    /// Whether no cell is held.
    pub fn is_empty(&self) -> bool {
        self.batches.is_empty()
    }

    /// Adds one cell at the end.
    pub fn push(&mut self, batches: u16, relative_error: f32) {
        self.batches.push(batches);
        self.relative_error.push(relative_error);
    }

    /// Appends `other`'s cells.
    pub fn extend(&mut self, other: &CellStats) {
        self.batches.extend_from_slice(&other.batches);
        self.relative_error.extend_from_slice(&other.relative_error);
    }

    /// Cells `range` as stored bytes.
    pub(super) fn encode(&self, range: Range<usize>) -> Vec<u8> {
        let mut out = Vec::with_capacity(range.len() * STAT_BYTES as usize);
        for cell in range {
            out.extend_from_slice(&self.batches[cell].to_le_bytes());
            let error = f16::from_f32(self.relative_error[cell]);
            out.extend_from_slice(&error.to_bits().to_le_bytes());
        }
        out
    }

    /// Appends the cells stored in `bytes` (whole cells, as [`CellStats::encode`] wrote them).
    pub(super) fn decode_into(&mut self, bytes: &[u8]) {
        for cell in bytes.chunks_exact(STAT_BYTES as usize) {
            self.batches.push(u16::from_le_bytes([cell[0], cell[1]]));
            let error = f16::from_bits(u16::from_le_bytes([cell[2], cell[3]]));
            self.relative_error.push(error.to_f32());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_round_trip_with_the_error_at_half_precision() {
        let mut stats = CellStats::default();
        for (batches, error) in [(0, 0.0), (8, 0.0123), (128, 3.5), (65535, 2e-4)] {
            stats.push(batches, error);
        }
        let bytes = stats.encode(1..4);
        assert_eq!(bytes.len(), 12);
        let mut back = CellStats::default();
        back.decode_into(&bytes);
        assert_eq!(back.batches, [8, 128, 65535]);
        for (got, want) in back.relative_error.iter().zip(&stats.relative_error[1..]) {
            assert!((got - want).abs() <= want * 1e-3, "{got} vs {want}");
        }
    }
}
