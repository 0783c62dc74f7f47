//! Lloyd iterations: assignment and centre update on the GPU; objective, convergence,
//! empty-cluster re-seeding and the row lists by cluster on the CPU from the read-back ids and
//! distances (m values each per iteration).

use super::kernels::{AssignPush, UpdatePush};
use super::timing::Marks;
use super::{groups_1d, Job};
use crate::gpu::{Binding, Buffer, Recorder};
use crate::shader_constants::CPCA_TILE;
use anyhow::Result;

/// The outcome of k-means.
pub struct Clustering {
    pub cluster_of: Vec<u32>,
    pub objective_history: Vec<f64>,
}

/// Rows grouped by cluster: `order` lists global rows by (cluster, row); `starts[i]..starts[i+1]`
/// are cluster i's.
pub struct RowLists {
    pub order: Vec<usize>,
    pub starts: Vec<usize>,
}

impl RowLists {
    /// Counting sort of the rows by cluster, stable in row order.
    pub fn new(cluster_of: &[u32], clusters: usize) -> Self {
        let mut starts = vec![0usize; clusters + 1];
        for &c in cluster_of {
            starts[c as usize + 1] += 1;
        }
        for i in 0..clusters {
            starts[i + 1] += starts[i];
        }
        let mut next = starts.clone();
        let mut order = vec![0usize; cluster_of.len()];
        for (row, &c) in cluster_of.iter().enumerate() {
            order[next[c as usize]] = row;
            next[c as usize] += 1;
        }
        Self { order, starts }
    }

    pub fn rows_of(&self, cluster: usize) -> &[usize] {
        &self.order[self.starts[cluster]..self.starts[cluster + 1]]
    }

    /// Piece-local row indices in list order (what the shaders index the pieces with).
    pub fn local_rows(&self, rows_per_piece: usize) -> Vec<u32> {
        self.order
            .iter()
            .map(|&r| (r % rows_per_piece) as u32)
            .collect()
    }
}

/// Runs Lloyd from `centres` (clusters × 3n).
pub fn lloyd(ctx: &Job, centres: &[Vec<f32>]) -> Result<Clustering> {
    let clusters = centres.len();
    let dims = ctx.matrix.columns * 3;
    let pieces = ctx.pieces.len();
    let m = ctx.matrix.rows;
    let buffers = KmeansBuffers {
        centres: ctx.storage(clusters * dims, "cpca centres")?,
        sums: ctx.storage(clusters * dims, "cpca centre sums")?,
        compensation: ctx.storage(clusters * dims, "cpca centre sum compensation")?,
        counts: ctx.storage(clusters, "cpca cluster sizes")?,
        segments: ctx.storage(clusters * pieces * 2, "cpca cluster segments")?,
        rows: ctx.storage(m, "cpca rows by cluster")?,
    };
    ctx.device
        .write_buffer(&buffers.centres, bytemuck::cast_slice(&centres.concat()))?;

    let mut history: Vec<f64> = Vec::new();
    let mut previous: Option<Vec<u32>> = None;
    let iterations = ctx.params.max_iterations.max(1);
    let mut iteration = 0;
    loop {
        ctx.check_cancel("k-means")?;
        let (mut ids, mut dist) = assign(ctx, &buffers.centres, clusters)?;
        let objective: f64 = dist.iter().map(|&d| f64::from(d)).sum();
        let changed = previous.as_ref() != Some(&ids);
        let stalled = history
            .last()
            .is_some_and(|&last| last - objective <= ctx.params.tolerance * last);
        history.push(objective);
        reseed_empty(&mut ids, &mut dist, clusters);
        if !changed || stalled || iteration + 1 == iterations {
            return Ok(Clustering {
                cluster_of: ids,
                objective_history: history,
            });
        }

        update_centres(ctx, &buffers, &ids, clusters)?;
        previous = Some(ids);
        iteration += 1;
    }
}

/// The buffers of the Lloyd iterations.
struct KmeansBuffers {
    centres: Buffer,
    sums: Buffer,
    compensation: Buffer,
    counts: Buffer,
    segments: Buffer,
    rows: Buffer,
}

/// Sets every centre to the mean of its rows under `ids` (an empty cluster keeps its centre).
fn update_centres(ctx: &Job, buffers: &KmeansBuffers, ids: &[u32], clusters: usize) -> Result<()> {
    let dims = ctx.matrix.columns * 3;
    let pieces = ctx.pieces.len();
    let lists = RowLists::new(ids, clusters);
    let sizes: Vec<u32> = (0..clusters)
        .map(|c| lists.rows_of(c).len() as u32)
        .collect();
    let mut segment_table = vec![0u32; clusters * pieces * 2];
    for c in 0..clusters {
        for (at, &row) in (lists.starts[c]..).zip(lists.rows_of(c)) {
            let slot = (c * pieces + ctx.piece_of(row)) * 2;
            if segment_table[slot + 1] == 0 {
                segment_table[slot] = at as u32;
            }
            segment_table[slot + 1] += 1;
        }
    }
    let local = lists.local_rows(ctx.rows_per_piece);
    let marks = Marks::new(&ctx.device, "cpca update")?;
    let mut rec = Recorder::new(&ctx.device, "cpca k-means update")?;
    marks.begin(&mut rec)?;
    rec.upload_buffer(&buffers.rows, bytemuck::cast_slice(&local))?;
    rec.upload_buffer(&buffers.segments, bytemuck::cast_slice(&segment_table))?;
    rec.upload_buffer(&buffers.counts, bytemuck::cast_slice(&sizes))?;
    marks.stage(&mut rec, "upload")?;
    for (p, piece) in ctx.pieces.iter().enumerate() {
        let push = UpdatePush {
            dims: dims as u32,
            pieces: pieces as u32,
            piece: p as u32,
            flags: u32::from(p == 0) | (u32::from(p + 1 == pieces) << 1),
        };
        rec.dispatch(
            &ctx.kernels.update_centres,
            &[
                Binding::storage_read(&piece.data),
                Binding::storage_read(&buffers.rows),
                Binding::storage_read(&buffers.segments),
                Binding::storage_read(&buffers.counts),
                Binding::storage_read_write(&buffers.sums),
                Binding::storage_read_write(&buffers.compensation),
                Binding::storage_read_write(&buffers.centres),
            ],
            bytemuck::bytes_of(&push),
            [groups_1d(dims), clusters as u32, 1],
        )?;
    }
    marks.stage(&mut rec, "k-means centre update")?;
    marks.submit(&ctx.device, rec, "k-means update", &ctx.times)?;
    Ok(())
}

/// Assigns every row to its nearest centre; returns the ids and squared distances.
fn assign(ctx: &Job, centres: &Buffer, clusters: usize) -> Result<(Vec<u32>, Vec<f32>)> {
    let dims = ctx.matrix.columns * 3;
    let marks = Marks::new(&ctx.device, "cpca assign")?;
    let mut rec = Recorder::new(&ctx.device, "cpca k-means assignment")?;
    marks.begin(&mut rec)?;
    let mut readbacks = Vec::new();
    for piece in &ctx.pieces {
        let push = AssignPush {
            rows: piece.rows as u32,
            dims: dims as u32,
            clusters: clusters as u32,
        };
        rec.dispatch(
            &ctx.kernels.assign,
            &[
                Binding::storage_read(&piece.data),
                Binding::storage_read(centres),
                Binding::storage_write(&piece.ids),
                Binding::storage_write(&piece.dist),
            ],
            bytemuck::bytes_of(&push),
            [piece.rows.div_ceil(CPCA_TILE as usize) as u32, 1, 1],
        )?;
        readbacks.push((
            rec.readback_buffer(&piece.ids)?,
            rec.readback_buffer(&piece.dist)?,
        ));
    }
    marks.stage(&mut rec, "k-means assignment")?;
    marks.submit(&ctx.device, rec, "k-means assignment", &ctx.times)?;
    let mut ids = Vec::with_capacity(ctx.matrix.rows);
    let mut dist = Vec::with_capacity(ctx.matrix.rows);
    for (piece, (id_bytes, dist_bytes)) in ctx.pieces.iter().zip(readbacks) {
        ids.extend_from_slice(&bytemuck::cast_slice::<u8, u32>(&id_bytes.bytes()?)[..piece.rows]);
        dist.extend_from_slice(
            &bytemuck::cast_slice::<u8, f32>(&dist_bytes.bytes()?)[..piece.rows],
        );
    }
    Ok((ids, dist))
}

/// Each empty cluster, in index order, takes the row farthest from its own centre (ties to the
/// lowest row), which moves there (its distance becomes 0). Stops when no row is away from
/// its centre.
pub fn reseed_empty(ids: &mut [u32], dist: &mut [f32], clusters: usize) {
    let mut sizes = vec![0usize; clusters];
    for &c in ids.iter() {
        sizes[c as usize] += 1;
    }
    for cluster in 0..clusters {
        if sizes[cluster] > 0 {
            continue;
        }
        let mut far = 0;
        for (r, &d) in dist.iter().enumerate() {
            if d > dist[far] {
                far = r;
            }
        }
        if dist[far] <= 0.0 {
            return;
        }
        sizes[ids[far] as usize] -= 1;
        sizes[cluster] += 1;
        ids[far] = cluster as u32;
        dist[far] = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_lists_group_by_cluster_in_row_order() {
        let lists = RowLists::new(&[2, 0, 2, 1, 0], 4);
        assert_eq!(lists.rows_of(0), &[1, 4]);
        assert_eq!(lists.rows_of(1), &[3]);
        assert_eq!(lists.rows_of(2), &[0, 2]);
        assert!(lists.rows_of(3).is_empty());
        assert_eq!(lists.local_rows(2), vec![1, 0, 1, 0, 0]);
    }

    #[test]
    fn empty_clusters_take_the_farthest_rows_lowest_index_first() {
        let mut ids = vec![0, 0, 0, 0];
        let mut dist = vec![1.0, 3.0, 3.0, 2.0];
        reseed_empty(&mut ids, &mut dist, 3);
        assert_eq!(ids, vec![0, 1, 2, 0]);
        assert_eq!(dist, vec![1.0, 0.0, 0.0, 2.0]);
        // Nothing away from its centre: the cluster stays empty.
        let mut ids = vec![0, 0];
        let mut dist = vec![0.0, 0.0];
        reseed_empty(&mut ids, &mut dist, 2);
        assert_eq!(ids, vec![0, 0]);
    }
}
