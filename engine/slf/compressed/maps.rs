//! The four map blocks of a shape (mean, cluster ids, surface, view): their sizes from the
//! shape's settings and where their values come from (see the [module docs](super)).
#![forbid(unsafe_code)]

use anyhow::{Context, Result};

use super::info::{CompressedShapeInfo, Precision};
use crate::slf::Compressed;

/// Largest map block in bytes (256 TiB), so that offset sums stay far from overflowing.
pub(super) const MAX_BLOCK_BYTES: u64 = 1 << 48;

/// The four map blocks of a shape, in file order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Map {
    Mean,
    ClusterIds,
    Surface,
    View,
}

pub(super) const MAPS: [Map; 4] = [Map::Mean, Map::ClusterIds, Map::Surface, Map::View];

impl Map {
    pub(super) fn name(self) -> &'static str {
        match self {
            Map::Mean => "mean map",
            Map::ClusterIds => "cluster map",
            Map::Surface => "surface map",
            Map::View => "view map",
        }
    }

    /// Values in this map of `info`; `None` when that overflows a u64.
    pub(super) fn values(self, info: &CompressedShapeInfo) -> Option<u64> {
        let (m, n) = (info.rows(), info.columns());
        let c = info.settings.compression;
        let (k, clusters) = (u64::from(c.k), u64::from(c.clusters));
        match self {
            Map::Mean => m.checked_mul(3),
            // A mean-only shape (k = 0) stores no ids: every point is in cluster 0.
            Map::ClusterIds => Some(if k == 0 { 0 } else { m }),
            Map::Surface => m.checked_mul(k)?.checked_mul(3),
            Map::View => clusters.checked_mul(n)?.checked_mul(k)?.checked_mul(3),
        }
    }

    pub(super) fn value_bytes(self, precision: Precision) -> u64 {
        match self {
            Map::ClusterIds => 4,
            _ => precision.bytes_per_value() as u64,
        }
    }

    /// Bytes of this map's block, checked against [`MAX_BLOCK_BYTES`].
    pub(super) fn block_bytes(
        self,
        info: &CompressedShapeInfo,
        precision: Precision,
    ) -> Result<u64> {
        let (g, c) = (info.settings.grid, info.settings.compression);
        let bytes = self
            .values(info)
            .and_then(|values| values.checked_mul(self.value_bytes(precision)))
            .filter(|&bytes| bytes <= MAX_BLOCK_BYTES);
        bytes.with_context(|| {
            format!(
                "the {} of {} × {} points, {} × {} directions, {} terms, {} clusters would \
                 exceed {MAX_BLOCK_BYTES} bytes",
                self.name(),
                g.x,
                g.y,
                g.z,
                g.w,
                c.k,
                c.clusters
            )
        })
    }

    /// The cluster ids `data` stores: none for a mean-only shape (k = 0).
    pub(super) fn stored_ids(data: &Compressed) -> &[u32] {
        if data.terms == 0 {
            &[]
        } else {
            &data.cluster_of
        }
    }

    /// The float map of `data` (`None` for the cluster ids).
    pub(super) fn floats(self, data: &Compressed) -> Option<&[f32]> {
        match self {
            Map::Mean => Some(&data.mean),
            Map::ClusterIds => None,
            Map::Surface => Some(&data.surface),
            Map::View => Some(&data.view),
        }
    }
}

/// Where one map block lies and its checksum.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct BlockEntry {
    pub offset: u64,
    pub len: u64,
    pub crc: u32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slf::settings::{Compression, Grid, Sampling, ShapeSettings};

    #[test]
    fn block_sizes_follow_the_map_layouts() {
        let shape = CompressedShapeInfo {
            name: "shape".to_string(),
            settings: ShapeSettings {
                grid: Grid {
                    x: 5,
                    y: 4,
                    z: 3,
                    w: 2,
                    map: crate::math::DirectionMap::LatLong,
                },
                sampling: Sampling { s: 1, spp: 1 },
                compression: Compression { k: 7, clusters: 6 },
            },
        };
        let sizes =
            |precision| MAPS.map(|map| map.block_bytes(&shape, precision).expect("block size"));
        // m = 20, n = 6, k = 7, η = 6.
        assert_eq!(sizes(Precision::F32), [240, 80, 1680, 3024]);
        assert_eq!(sizes(Precision::F16), [120, 80, 840, 1512]);
    }
}
