//! The checks every shape of a compressed file passes, when it is written and when it is
//! read: its settings and figures within the format's limits, its maps the size its settings
//! call for, its values storable (see the [module docs](super)).
#![forbid(unsafe_code)]

use anyhow::{bail, ensure, Result};
use half::f16;

use super::info::{CompressedShapeInfo, Precision, ShapeFigures, SlfShape};
use super::maps::{Map, MAPS};
use crate::slf::codec::{check_grid_axes, MAX_COLUMNS, MAX_NAME_BYTES, MAX_PARAM};
use crate::slf::settings::ShapeSettings;

pub(super) const MAX_BACKEND_BYTES: usize = 64;
pub(super) const MAX_STAGES: usize = 64;
pub(super) const MAX_STAGE_NAME_BYTES: usize = 64;
/// The largest finite f16.
const F16_MAX: f32 = 65504.0;

pub(super) fn validate_info(info: &CompressedShapeInfo) -> Result<()> {
    ensure!(
        info.name.len() <= MAX_NAME_BYTES,
        "name is {} bytes long (limit {MAX_NAME_BYTES})",
        info.name.len()
    );
    let ShapeSettings {
        grid,
        sampling,
        compression,
    } = info.settings;
    check_grid_axes(&grid)?;
    for (field, value) in [("s", sampling.s), ("spp", sampling.spp)] {
        ensure!(
            (1..=MAX_PARAM).contains(&value),
            "{field} = {value} is outside 1..={MAX_PARAM}"
        );
    }
    ensure!(
        compression.k <= MAX_PARAM,
        "terms = {} is outside 0..={MAX_PARAM}",
        compression.k
    );
    ensure!(
        compression.k > 0 || compression.clusters == 1,
        "a mean-only shape (terms = 0) has one cluster, not {}",
        compression.clusters
    );
    let rows = info.rows();
    ensure!(
        rows <= u64::from(u32::MAX),
        "X·Y = {rows} points exceed {}",
        u32::MAX
    );
    let columns = info.columns();
    ensure!(
        columns <= MAX_COLUMNS,
        "Z·W = {columns} directions exceed {MAX_COLUMNS}"
    );
    let most_clusters = rows.min(u64::from(MAX_PARAM));
    ensure!(
        (1..=most_clusters).contains(&u64::from(compression.clusters)),
        "clusters = {} is outside 1..={most_clusters} (at most one per point)",
        compression.clusters
    );
    Ok(())
}

pub(super) fn validate_figures(figures: &ShapeFigures) -> Result<()> {
    ensure!(
        figures.backend.len() <= MAX_BACKEND_BYTES,
        "backend name is {} bytes long (limit {MAX_BACKEND_BYTES})",
        figures.backend.len()
    );
    ensure!(
        figures.stage_seconds.len() <= MAX_STAGES,
        "{} stage timings (limit {MAX_STAGES})",
        figures.stage_seconds.len()
    );
    for (stage, _) in &figures.stage_seconds {
        ensure!(
            stage.len() <= MAX_STAGE_NAME_BYTES,
            "stage name {stage:?} is {} bytes long (limit {MAX_STAGE_NAME_BYTES})",
            stage.len()
        );
    }
    Ok(())
}

/// Checks that `data` has the dimensions `info` states, and that its values can be stored at
/// `precision`.
pub(super) fn validate_shape_data(shape: &SlfShape, precision: Precision) -> Result<()> {
    let (info, data) = (&shape.info, &shape.data);
    let (g, c) = (info.settings.grid, info.settings.compression);
    let stated = [
        info.rows(),
        info.columns(),
        u64::from(c.k),
        u64::from(c.clusters),
    ];
    let actual = [data.rows, data.columns, data.terms, data.clusters].map(|v| v as u64);
    ensure!(
        stated == actual,
        "the maps are for {} points, {} directions, {} terms, {} clusters; the shape info \
         states {} × {} points, {} × {} directions, {} terms, {} clusters",
        data.rows,
        data.columns,
        data.terms,
        data.clusters,
        g.x,
        g.y,
        g.z,
        g.w,
        c.k,
        c.clusters
    );
    for map in MAPS {
        let len = match map.floats(data) {
            Some(values) => values.len(),
            None => Map::stored_ids(data).len(),
        };
        // `values` cannot overflow: `block_bytes` was checked by `place_blocks`.
        let expected = map.values(info).unwrap_or(u64::MAX);
        ensure!(
            len as u64 == expected,
            "the {} holds {len} values, its dimensions call for {expected}",
            map.name()
        );
    }
    ensure!(
        data.cluster_of.len() as u64 == info.rows(),
        "the cluster ids are {} for {} points",
        data.cluster_of.len(),
        info.rows()
    );
    check_cluster_ids(&data.cluster_of, c.clusters)?;
    for map in MAPS {
        if let Some(values) = map.floats(data) {
            check_storable(values, map, precision)?;
        }
    }
    Ok(())
}

pub(super) fn check_cluster_ids(cluster_of: &[u32], clusters: u32) -> Result<()> {
    if let Some(point) = cluster_of.iter().position(|&id| id >= clusters) {
        bail!(
            "point {point} is in cluster {}, but there are only {clusters} clusters",
            cluster_of[point]
        );
    }
    Ok(())
}

/// Every value finite, and in f16 one that rounds to a finite half (|v| < 65520; the largest
/// half is 65504); the largest value is named otherwise.
pub(super) fn check_storable(values: &[f32], map: Map, precision: Precision) -> Result<()> {
    check_finite(values, map)?;
    if precision == Precision::F16 {
        let largest = values.iter().fold(0f32, |acc, v| acc.max(v.abs()));
        ensure!(
            f16::from_f32(largest).is_finite(),
            "the {} holds a value of magnitude {largest:e}, beyond the largest f16 \
             ({F16_MAX}); store it with --precision f32",
            map.name()
        );
    }
    Ok(())
}

pub(super) fn check_finite(values: &[f32], map: Map) -> Result<()> {
    if let Some(index) = values.iter().position(|v| !v.is_finite()) {
        bail!(
            "the {} holds {} at index {index}",
            map.name(),
            values[index]
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slf::codec::MAX_GRID;
    use crate::slf::settings::{Compression, Grid, Sampling};

    fn info(x: u32, y: u32, z: u32, w: u32, k: u32, clusters: u32) -> CompressedShapeInfo {
        CompressedShapeInfo {
            name: "shape".to_string(),
            settings: ShapeSettings {
                grid: Grid {
                    x,
                    y,
                    z,
                    w,
                    map: crate::math::DirectionMap::LatLong,
                },
                sampling: Sampling { s: 1, spp: 1 },
                compression: Compression { k, clusters },
            },
        }
    }

    #[test]
    fn absurd_dimensions_are_refused_without_overflow() {
        let huge = info(MAX_GRID, MAX_GRID, 4096, 4096, MAX_PARAM, MAX_PARAM);
        assert!(validate_info(&huge).is_err());
        assert!(Map::View.block_bytes(&huge, Precision::F32).is_err());
        assert!(validate_info(&info(4, 4, 1, 1, 1, 17)).is_err(), "η > m");
    }

    #[test]
    fn the_f16_limit_is_the_largest_finite_half() {
        assert!(check_storable(&[F16_MAX, -F16_MAX], Map::View, Precision::F16).is_ok());
        let error =
            check_storable(&[1.0, -70000.0], Map::View, Precision::F16).expect_err("beyond f16");
        let message = format!("{error:#}");
        assert!(
            message.contains("7e4") && message.contains("--precision f32"),
            "{message}"
        );
        assert!(check_storable(&[-70000.0], Map::View, Precision::F32).is_ok());
        assert!(check_storable(&[f32::NAN], Map::View, Precision::F32).is_err());
    }
}
