//! Cutting a bake over machines (`slfvk bake --shard I/N`): which rows of which shapes shard
//! I of N bakes.
//!
//! Why it looks the way it does:
//! - Every shard computes the same assignment from the scene and the plan alone, so shards
//!   need no coordinator: a Slurm array or a Kubernetes Indexed Job just passes each its index.
//! - Work is cut into tiles of rows (points) across shapes, weighted by what a row costs: the
//!   paths it traces where its texel is covered (Z·W·s²·spp, half of that for an opaque shape
//!   whose directions below the surface are skipped; spp for a 1×1 grid), one unit where it is
//!   empty (a row of zeros still has to be written). A glossy sphere's row costs hundreds of
//!   times a diffuse wall's, so whole shapes would balance badly.
//! - Tiles hold about 1/32 of a shard's share (at least [`TILE_ROWS`] rows, cut on multiples of
//!   it) and are dealt longest-first to the least-loaded shard (LPT). Each shard's estimated
//!   load is then within one tile of the mean (≈3 %), and every shard gets pieces of every
//!   expensive shape, so what the estimate misses (longer paths in one corner of a room)
//!   averages out instead of landing on one machine.
//! - An adaptive plan ([`BakePlan::adaptive`]) weighs each cell by what its minimum batches
//!   cost (`min_batches` × the estimates a batch needs for its minimum paths × an estimate's
//!   paths): the part of an adaptive cell's cost known before baking. A draft glossy cell
//!   (4 spp) then weighs as much as a wall's (16 spp), since both take at least 8 batches of
//!   32 paths; weighed by their fixed cost it would weigh a quarter. The assignment is still a function
//!   of the scene and the plan alone, so shards stay byte-identical to the whole bake.
//! - The estimate leaves out path length (bounces differ by material) and the batches a cell
//!   takes beyond the minimum (measured on the draft built-in scene at 2%: walls ~15–30 batches
//!   on average, glossy spheres ~30–70); the interleaving above is what keeps that from
//!   mattering much.
//! - The result is a [`RawPart`]: the shard file records its ranges, so `slfvk merge` needs no
//!   scene and checks coverage from the files alone.

use super::adaptive::{estimates_per_batch, Adaptive};
use super::plan::{BakePlan, ShapePlan};
use crate::scene::Scene;
use crate::slf::raw::{RawPart, MAX_SHARDS};
use anyhow::{ensure, Context, Result};
use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::ops::Range;
use std::str::FromStr;

/// Tiles are cut on multiples of this many rows (the bake computes rows in tiles this tall).
pub const TILE_ROWS: usize = 16;
/// Tiles per shard the assignment aims for.
const TILES_PER_SHARD: u64 = 32;

/// Shard `index` of `count` (`--shard I/N`, I counted from 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl FromStr for Shard {
    type Err = anyhow::Error;

    fn from_str(text: &str) -> Result<Shard> {
        let usage = || format!("--shard {text:?}: expected I/N, e.g. 0/4 (I counts from 0)");
        let (index, count) = text.split_once('/').with_context(usage)?;
        let index: u32 = index.trim().parse().with_context(usage)?;
        let count: u32 = count.trim().parse().with_context(usage)?;
        ensure!(
            (1..=MAX_SHARDS).contains(&count),
            "--shard {text}: the shard count {count} is outside 1..={MAX_SHARDS}"
        );
        ensure!(
            index < count,
            "--shard {text}: the index counts from 0, so it must be below the count {count}"
        );
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// What one row of `plan` costs when its texel is covered, in paths; sampled adaptively
/// under `adaptive`, what its cells' minimum batches cost. An opaque shape's directions below
/// the surface (about half of them on a full-sphere map, none on the hemisphere) cost nothing.
fn covered_row_cost(plan: &ShapePlan, adaptive: Option<&Adaptive>) -> u64 {
    let sampling = plan.settings.sampling;
    let spp = u64::from(sampling.spp);
    let cells = plan.settings.grid.columns();
    let (sampled_cells, paths) = if cells == 1 {
        (1, spp)
    } else {
        let paths = u64::from(sampling.s) * u64::from(sampling.s) * spp;
        if plan.transmissive || !plan.settings.grid.map.full_sphere() {
            (cells, paths)
        } else if adaptive.is_none() {
            return (cells * paths).div_ceil(2);
        } else {
            // Whole cells are above or below, but for those on the horizon.
            (cells.div_ceil(2), paths)
        }
    };
    let per_cell = match adaptive {
        Some(rule) => {
            let estimates = estimates_per_batch(rule, paths);
            paths * u64::from(estimates) * u64::from(rule.min_batches)
        }
        None => paths,
    };
    sampled_cells * per_cell
}

/// Per shape of the plan, the estimated cost of every row.
fn row_costs(scene: &Scene, plan: &BakePlan) -> Result<Vec<Vec<u64>>> {
    plan.shapes
        .iter()
        .map(|shape_plan| {
            let map = shape_plan.position_map(scene)?;
            let covered = 1 + covered_row_cost(shape_plan, plan.adaptive.as_ref());
            Ok(map
                .samples
                .iter()
                .map(|sample| if sample.is_some() { covered } else { 1 })
                .collect())
        })
        .collect()
}

/// One tile: rows `rows` of plan shape `shape`, estimated `cost`.
#[derive(Clone, Debug)]
struct Tile {
    shape: usize,
    rows: Range<u32>,
    cost: u64,
}

/// Cuts every shape into tiles of about `target` cost, on multiples of [`TILE_ROWS`] rows.
fn tiles(costs: &[Vec<u64>], target: u64) -> Vec<Tile> {
    let mut tiles = Vec::new();
    for (shape, rows) in costs.iter().enumerate() {
        let mut start = 0;
        let mut cost = 0;
        for (block, block_costs) in rows.chunks(TILE_ROWS).enumerate() {
            cost += block_costs.iter().sum::<u64>();
            let end = block * TILE_ROWS + block_costs.len();
            if cost >= target || end == rows.len() {
                // Row counts are below 2^32 (checked by the raw header).
                tiles.push(Tile {
                    shape,
                    rows: start as u32..end as u32,
                    cost,
                });
                start = end;
                cost = 0;
            }
        }
    }
    tiles
}

/// Deals `tiles` longest-first to the least-loaded of `count` shards (ties: the lower index,
/// then the earlier tile); returns each tile's shard and each shard's load.
fn deal(tiles: &[Tile], count: u32) -> (Vec<u32>, Vec<u64>) {
    let mut order: Vec<usize> = (0..tiles.len()).collect();
    order.sort_by_key(|&t| Reverse(tiles[t].cost));
    let mut heap: BinaryHeap<Reverse<(u64, u32)>> = (0..count).map(|i| Reverse((0, i))).collect();
    let mut owner = vec![0; tiles.len()];
    let mut loads = vec![0; count as usize];
    for t in order {
        let Some(Reverse((load, shard))) = heap.pop() else {
            break;
        };
        owner[t] = shard;
        let load = load + tiles[t].cost;
        loads[shard as usize] = load;
        heap.push(Reverse((load, shard)));
    }
    (owner, loads)
}

/// The rows shard `shard` bakes: per plan shape, ascending disjoint ranges.
pub fn assign(scene: &Scene, plan: &BakePlan, shard: Shard) -> Result<RawPart> {
    let costs = row_costs(scene, plan)?;
    Ok(assign_costs(&costs, shard).0)
}

/// [`assign`] from per-row costs; also returns every shard's estimated load.
fn assign_costs(costs: &[Vec<u64>], shard: Shard) -> (RawPart, Vec<u64>) {
    let total: u64 = costs.iter().flatten().sum();
    let target = (total / (TILES_PER_SHARD * u64::from(shard.count))).max(1);
    let tiles = tiles(costs, target);
    let (owner, loads) = deal(&tiles, shard.count);
    let mut ranges: Vec<Vec<Range<u32>>> = vec![Vec::new(); costs.len()];
    // Tiles are in (shape, row) order, so each shape's ranges come out ascending.
    for (tile, &o) in tiles.iter().zip(&owner) {
        if o != shard.index {
            continue;
        }
        let list = &mut ranges[tile.shape];
        match list.last_mut() {
            Some(last) if last.end == tile.rows.start => last.end = tile.rows.end,
            _ => list.push(tile.rows.clone()),
        }
    }
    let part = RawPart {
        index: shard.index,
        count: shard.count,
        ranges,
    };
    (part, loads)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A glossy sphere (expensive rows, some empty texels) beside three cheap walls.
    fn costs() -> Vec<Vec<u64>> {
        let sphere = (0..4096)
            .map(|i| if i % 7 == 0 { 1 } else { 1 + 2048 })
            .collect();
        let wall = vec![1 + 64; 65536];
        vec![wall.clone(), sphere, wall.clone(), wall]
    }

    #[test]
    fn shards_cover_every_row_exactly_once() {
        let costs = costs();
        for count in [1, 2, 3, 7, 64] {
            let mut seen: Vec<Vec<u8>> = costs.iter().map(|rows| vec![0; rows.len()]).collect();
            for index in 0..count {
                let (part, _) = assign_costs(&costs, Shard { index, count });
                for (shape, ranges) in part.ranges.iter().enumerate() {
                    let mut end = 0;
                    for range in ranges {
                        assert!(range.start >= end && range.start < range.end);
                        end = range.end;
                        for row in range.clone() {
                            seen[shape][row as usize] += 1;
                        }
                    }
                }
            }
            assert!(seen.iter().flatten().all(|&n| n == 1), "count {count}");
        }
    }

    #[test]
    fn loads_are_balanced_and_the_expensive_shape_is_spread() {
        let costs = costs();
        let total: u64 = costs.iter().flatten().sum();
        for count in [2, 3, 5, 16] {
            let (_, loads) = assign_costs(&costs, Shard { index: 0, count });
            let mean = total as f64 / f64::from(count);
            let worst = loads.iter().map(|&l| (l as f64 / mean - 1.0).abs());
            let worst = worst.fold(0.0, f64::max);
            assert!(
                worst < 0.05,
                "count {count}: loads {loads:?}, worst {worst}"
            );
            for index in 0..count {
                let (part, _) = assign_costs(&costs, Shard { index, count });
                assert!(part.rows(1) > 0, "shard {index}/{count} has no sphere rows");
            }
        }
    }

    #[test]
    fn adaptive_rows_weigh_their_minimum_batches() {
        use crate::slf::settings::{Compression, Grid, Sampling, ShapeSettings};
        let shape = |z, w, s, spp| ShapePlan {
            shape: 0,
            name: "shape".into(),
            settings: ShapeSettings {
                grid: Grid {
                    x: 8,
                    y: 8,
                    z,
                    w,
                    map: crate::math::DirectionMap::LatLong,
                },
                sampling: Sampling { s, spp },
                compression: Compression { k: 1, clusters: 1 },
            },
            view_dependent: z * w > 1,
            transmissive: false,
            reasons: Vec::new(),
        };
        let (wall, glossy) = (shape(1, 1, 1, 16), shape(16, 8, 1, 4));
        assert_eq!(covered_row_cost(&wall, None), 16);
        assert_eq!(covered_row_cost(&glossy, None), 64 * 4);
        let rule = Adaptive {
            target: 0.02,
            floor: 0.0,
            min_batches: 8,
            max_batches: 128,
            min_batch_paths: 32,
        };
        // A wall cell: 8 batches of 2 estimates of 16 paths; a glossy cell above the surface
        // (half of them): 8 batches of 8 estimates of 4 paths.
        assert_eq!(covered_row_cost(&wall, Some(&rule)), 8 * 2 * 16);
        assert_eq!(covered_row_cost(&glossy, Some(&rule)), 64 * 8 * 8 * 4);
    }

    #[test]
    fn shard_specs_parse_and_refuse_with_the_value() {
        assert_eq!(
            "2/3".parse::<Shard>().unwrap(),
            Shard { index: 2, count: 3 }
        );
        for (text, needle) in [
            ("3/3", "below the count 3"),
            ("0/0", "outside 1..="),
            ("1", "expected I/N"),
            ("a/2", "expected I/N"),
            ("-1/2", "expected I/N"),
        ] {
            let error = format!("{:#}", text.parse::<Shard>().unwrap_err());
            assert!(error.contains(needle), "{text}: {error}");
        }
    }
}
