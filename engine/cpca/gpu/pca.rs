//! Per-cluster, per-channel rank-k factors on the GPU: gather the cluster's channel matrix
//! chunk by chunk, Gram matrix (GᵀG summed over chunks when m_i ≥ n, else GGᵀ of the one
//! chunk), power iteration with projection deflation; the host reads the Gram matrix and the
//! basis back, re-orthonormalises the basis in f64 and applies the CPU's Rayleigh–Ritz step
//! (terms in decreasing energy), uploads it; then the other factor by projection, κ
//! balancing, and the host scatters U and V into the layouts of
//! [`Compressed`](crate::cpca::Compressed). Two submissions per channel.

use super::kernels::{BalancePush, GatherPush, GramPush, PowerPush, ProjectPush};
use super::kmeans::RowLists;
use super::timing::Marks;
use super::{groups_1d, Job, F32_POWER_TOLERANCE, MAX_GROUPS};
use crate::cpca::cpu::subspace::{matrix_of, orthonormalise, product, Convergence, Ritz};
use crate::gpu::{Binding, Buffer, Recorder};
use crate::shader_constants::CPCA_TILE;
use anyhow::{Context as _, Result};
use faer::{Mat, Par};

/// Surface (m × k × 3) and view (clusters × n × k × 3) maps of every cluster.
pub fn all_clusters(
    ctx: &Job,
    cluster_of: &[u32],
    clusters: usize,
) -> Result<(Vec<f32>, Vec<f32>)> {
    let (m, n, k) = (ctx.matrix.rows, ctx.matrix.columns, ctx.params.terms);
    let lists = RowLists::new(cluster_of, clusters);
    let list = ctx.storage(m, "cpca rows by cluster (final)")?;
    ctx.device.write_buffer(
        &list,
        bytemuck::cast_slice(&lists.local_rows(ctx.rows_per_piece)),
    )?;
    let mut maps = Maps {
        surface: vec![0.0; m * k * 3],
        view: vec![0.0; clusters * n * k * 3],
    };
    for cluster in 0..clusters {
        ctx.check_cancel("PCA")?;
        if !lists.rows_of(cluster).is_empty() {
            let job = ClusterJob {
                cluster,
                lists: &lists,
                list: &list,
            };
            job.run(ctx, &mut maps)
                .with_context(|| format!("cluster {cluster}"))?;
        }
    }
    Ok((maps.surface, maps.view))
}

struct Maps {
    surface: Vec<f32>,
    view: Vec<f32>,
}

/// One cluster's factors.
struct ClusterJob<'l> {
    cluster: usize,
    lists: &'l RowLists,
    /// Piece-local rows in `lists` order, on the GPU.
    list: &'l Buffer,
}

/// How a cluster's channel matrix is cut and which Gram matrix it gets.
struct Layout {
    /// m_i: the cluster's rows.
    rows: usize,
    /// The seed's choice, the smaller Gram matrix: G Gᵀ when m_i < n, else Gᵀ G.
    by_rows: bool,
    /// s = min(m_i, n): the Gram matrix is s × s.
    dim: usize,
    /// Rows per gathered chunk: all m_i for G Gᵀ, else at most the job's chunk rows.
    chunk_rows: usize,
    /// Spans of cluster-list positions, one per chunk.
    chunks: Vec<(usize, usize)>,
}

impl Layout {
    fn new(rows: usize, ctx: &Job) -> Self {
        let n = ctx.matrix.columns;
        let by_rows = rows < n;
        let chunk_rows = if by_rows {
            rows
        } else {
            rows.min(ctx.chunk_rows)
        };
        Self {
            rows,
            by_rows,
            dim: if by_rows { rows } else { n },
            chunk_rows,
            chunks: (0..rows)
                .step_by(chunk_rows)
                .map(|s| (s, (s + chunk_rows).min(rows)))
                .collect(),
        }
    }

    /// The `mode` of `gram.comp` and `project.comp`.
    fn mode(&self) -> u32 {
        u32::from(self.by_rows)
    }
}

/// A cluster's buffers, shared by its three channels.
struct ClusterBuffers {
    /// A chunk of the cluster's channel matrix: chunk rows × n.
    chunk: Buffer,
    gram: Buffer,
    /// Eigenvectors, p × k: V (GᵀG) or U (GGᵀ).
    vectors: Buffer,
    scratch: Buffer,
    /// The projected factor: U (m_i × k, GᵀG) or V (n × k, GGᵀ).
    projected: Buffer,
}

impl ClusterBuffers {
    fn new(ctx: &Job, layout: &Layout, name: &str) -> Result<Self> {
        let (n, k) = (ctx.matrix.columns, ctx.params.terms);
        let dim = layout.dim;
        let projected_rows = if layout.by_rows { n } else { layout.rows };
        Ok(Self {
            chunk: ctx.storage(layout.chunk_rows * n, &format!("{name} chunk"))?,
            gram: ctx.storage(dim * dim, &format!("{name} gram"))?,
            vectors: ctx.storage(dim * k, &format!("{name} eigenvectors"))?,
            scratch: ctx.storage(dim, &format!("{name} power scratch"))?,
            projected: ctx.storage(projected_rows * k, &format!("{name} projected"))?,
        })
    }

    /// (U, V) among the eigenvectors and the projected factor.
    fn factors(&self, layout: &Layout) -> (&Buffer, &Buffer) {
        if layout.by_rows {
            (&self.vectors, &self.projected)
        } else {
            (&self.projected, &self.vectors)
        }
    }
}

impl ClusterJob<'_> {
    fn rows(&self) -> &[usize] {
        self.lists.rows_of(self.cluster)
    }

    /// Each channel: its rank-k basis, the factors from it, scattered into the maps.
    fn run(&self, ctx: &Job, maps: &mut Maps) -> Result<()> {
        let layout = Layout::new(self.rows().len(), ctx);
        let name = format!("cpca cluster {}", self.cluster);
        let buffers = ClusterBuffers::new(ctx, &layout, &name)?;
        for channel in 0..3 {
            let step = ChannelStep {
                job: self,
                ctx,
                layout: &layout,
                buffers: &buffers,
                channel,
                name: format!("{name} channel {channel}"),
            };
            let basis = step.basis()?;
            let factors = step.factors(&basis)?;
            self.scatter(
                &factors,
                channel,
                ctx.matrix.columns,
                ctx.params.terms,
                maps,
            );
        }
        Ok(())
    }

    /// Records the gathers of cluster-list positions `span` of `channel` into `chunk`, one
    /// dispatch per run of rows from the same piece.
    fn gather<'a>(
        &'a self,
        ctx: &'a Job,
        rec: &mut Recorder<'a>,
        chunk: &'a Buffer,
        span: (usize, usize),
        channel: usize,
    ) -> Result<()> {
        let rows = self.rows();
        let base = self.lists.starts[self.cluster];
        let mut start = span.0;
        while start < span.1 {
            let piece = ctx.piece_of(rows[start]);
            let mut end = start + 1;
            while end < span.1 && end - start < MAX_GROUPS && ctx.piece_of(rows[end]) == piece {
                end += 1;
            }
            let push = GatherPush {
                columns: ctx.matrix.columns as u32,
                list_offset: (base + start) as u32,
                count: (end - start) as u32,
                dst_row: (start - span.0) as u32,
                channel: channel as u32,
            };
            rec.dispatch(
                &ctx.kernels.gather,
                &[
                    Binding::storage_read(&ctx.pieces[piece].data),
                    Binding::storage_read(self.list),
                    Binding::storage_write(chunk),
                ],
                bytemuck::bytes_of(&push),
                [groups_1d(ctx.matrix.columns), (end - start) as u32, 1],
            )?;
            start = end;
        }
        Ok(())
    }

    /// Writes one channel's factors (terms already in decreasing energy) into the maps.
    fn scatter(&self, f: &Factors, channel: usize, n: usize, k: usize, maps: &mut Maps) {
        for (r, &row) in self.rows().iter().enumerate() {
            for t in 0..k {
                maps.surface[(row * k + t) * 3 + channel] = f.u[r * k + t];
            }
        }
        for j in 0..n {
            for t in 0..k {
                maps.view[((self.cluster * n + j) * k + t) * 3 + channel] = f.v[j * k + t];
            }
        }
    }
}

/// What one channel of one cluster needs: the recipes of its two kinds of submission.
struct ChannelStep<'s> {
    job: &'s ClusterJob<'s>,
    ctx: &'s Job<'s>,
    layout: &'s Layout,
    buffers: &'s ClusterBuffers,
    channel: usize,
    /// The debug name of its recorders.
    name: String,
}

impl ChannelStep<'_> {
    /// The channel's rank-k basis (dim × k, zero columns after the terms found): rounds of
    /// GPU power iteration, each followed by the host's Rayleigh–Ritz step and restarted warm
    /// from its basis, until the captured energy converges by the CPU's rule (module docs of
    /// `cpca::cpu::subspace`): single-vector iteration alone stops on each term's Rayleigh
    /// quotient, which on a flat spectrum stalls far from the best subspace. The first round
    /// shares its submission with the gather and the Gram matrix, which it reads back.
    fn basis(&self) -> Result<Vec<f32>> {
        let (ctx, buffers) = (self.ctx, self.buffers);
        let marks = Marks::new(&ctx.device, "cpca pca")?;
        let mut rec = Recorder::new(&ctx.device, &self.name)?;
        marks.begin(&mut rec)?;
        self.record_gram(&mut rec)?;
        marks.stage(&mut rec, "gather + gram")?;
        self.record_power(&mut rec, false)?;
        marks.stage(&mut rec, "power iteration")?;
        let gram_back = rec.readback_buffer(&buffers.gram)?;
        let basis_back = rec.readback_buffer(&buffers.vectors)?;
        marks.submit(&ctx.device, rec, "pca", &ctx.times)?;
        let gram = HostGram::new(
            &bytemuck::pod_collect_to_vec(&gram_back.bytes()?),
            self.layout.dim,
        );
        let k = ctx.params.terms;
        let mut rotated = gram.rotated(&bytemuck::pod_collect_to_vec(&basis_back.bytes()?), k)?;
        let mut convergence = Convergence::f32_gram(
            ctx.params.power_tolerance,
            gram.trace,
            self.layout.dim,
            MAX_POWER_ROUNDS,
        );
        while !convergence.stop(rotated.energy) {
            let round = convergence.steps();
            let mut rec = Recorder::new(&ctx.device, &format!("{} round {round}", self.name))?;
            marks.begin(&mut rec)?;
            rec.upload_buffer(&buffers.vectors, bytemuck::cast_slice(&rotated.basis))?;
            self.record_power(&mut rec, true)?;
            marks.stage(&mut rec, "power iteration")?;
            let basis_back = rec.readback_buffer(&buffers.vectors)?;
            marks.submit(&ctx.device, rec, "pca", &ctx.times)?;
            rotated = gram.rotated(&bytemuck::pod_collect_to_vec(&basis_back.bytes()?), k)?;
        }
        Ok(rotated.basis)
    }

    /// U and V from the channel's `basis`: the other factor by projection, κ balancing, read
    /// back.
    fn factors(&self, basis: &[f32]) -> Result<Factors> {
        let (ctx, buffers) = (self.ctx, self.buffers);
        let marks = Marks::new(&ctx.device, "cpca pca")?;
        let mut rec = Recorder::new(&ctx.device, &format!("{} U/V", self.name))?;
        marks.begin(&mut rec)?;
        rec.upload_buffer(&buffers.vectors, bytemuck::cast_slice(basis))?;
        marks.stage(&mut rec, "upload Rayleigh-Ritz basis")?;
        self.record_projection(&mut rec)?;
        marks.stage(&mut rec, "project U/V")?;
        self.record_balance(&mut rec)?;
        marks.stage(&mut rec, "kappa balance")?;
        let (u, v) = buffers.factors(self.layout);
        let u_back = rec.readback_buffer(u)?;
        let v_back = rec.readback_buffer(v)?;
        marks.submit(&ctx.device, rec, "pca", &ctx.times)?;
        Ok(Factors {
            u: bytemuck::pod_collect_to_vec(&u_back.bytes()?),
            v: bytemuck::pod_collect_to_vec(&v_back.bytes()?),
        })
    }

    /// Gathers the channel's chunks and sums their Gram products into the Gram matrix.
    fn record_gram<'a>(&'a self, rec: &mut Recorder<'a>) -> Result<()> {
        let (ctx, buffers) = (self.ctx, self.buffers);
        let tiles = self.layout.dim.div_ceil(CPCA_TILE as usize) as u32;
        for (i, &(s, e)) in self.layout.chunks.iter().enumerate() {
            self.job
                .gather(ctx, rec, &buffers.chunk, (s, e), self.channel)?;
            let push = GramPush {
                rows: (e - s) as u32,
                cols: ctx.matrix.columns as u32,
                mode: self.layout.mode(),
                accumulate: u32::from(i > 0),
            };
            rec.dispatch(
                &ctx.kernels.gram,
                &[
                    Binding::storage_read(&buffers.chunk),
                    Binding::storage_read_write(&buffers.gram),
                ],
                bytemuck::bytes_of(&push),
                [tiles, tiles, 1],
            )?;
        }
        Ok(())
    }

    /// One round of power iteration with projection deflation on the Gram matrix, from
    /// hashed vectors or (`warm`) from the basis in `vectors`.
    fn record_power<'a>(&'a self, rec: &mut Recorder<'a>, warm: bool) -> Result<()> {
        let (ctx, buffers) = (self.ctx, self.buffers);
        let (n, k) = (ctx.matrix.columns, ctx.params.terms);
        let push = PowerPush {
            dim: self.layout.dim as u32,
            terms: k as u32,
            active_terms: k.min(self.layout.rows).min(n) as u32,
            max_iterations: ctx.params.max_power_iterations as u32,
            tolerance: ctx.params.power_tolerance.max(F32_POWER_TOLERANCE) as f32,
            warm: u32::from(warm),
        };
        rec.dispatch(
            &ctx.kernels.power,
            &[
                Binding::storage_read(&buffers.gram),
                Binding::storage_read_write(&buffers.vectors),
                Binding::storage_read_write(&buffers.scratch),
            ],
            bytemuck::bytes_of(&push),
            [1, 1, 1],
        )
    }

    /// The other factor, U = G E or V = Gᵀ E, chunk by chunk (a single chunk is still in
    /// place from the Gram step).
    fn record_projection<'a>(&'a self, rec: &mut Recorder<'a>) -> Result<()> {
        let (ctx, buffers) = (self.ctx, self.buffers);
        let (n, k) = (ctx.matrix.columns, ctx.params.terms);
        let chunks = &self.layout.chunks;
        for &(s, e) in chunks {
            if chunks.len() > 1 {
                self.job
                    .gather(ctx, rec, &buffers.chunk, (s, e), self.channel)?;
            }
            let push = ProjectPush {
                rows: (e - s) as u32,
                cols: n as u32,
                terms: k as u32,
                mode: self.layout.mode(),
                out_row: s as u32,
            };
            let threads = if self.layout.by_rows { n } else { e - s };
            rec.dispatch(
                &ctx.kernels.project,
                &[
                    Binding::storage_read(&buffers.chunk),
                    Binding::storage_read(&buffers.vectors),
                    Binding::storage_write(&buffers.projected),
                ],
                bytemuck::bytes_of(&push),
                [groups_1d(threads), 1, 1],
            )?;
        }
        Ok(())
    }

    /// κ balancing of every term: max|u| = max|v|.
    fn record_balance<'a>(&'a self, rec: &mut Recorder<'a>) -> Result<()> {
        let ctx = self.ctx;
        let k = ctx.params.terms;
        let (u, v) = self.buffers.factors(self.layout);
        let push = BalancePush {
            u_rows: self.layout.rows as u32,
            v_rows: ctx.matrix.columns as u32,
            terms: k as u32,
        };
        rec.dispatch(
            &ctx.kernels.balance,
            &[
                Binding::storage_read_write(u),
                Binding::storage_read_write(v),
            ],
            bytemuck::bytes_of(&push),
            [k as u32, 1, 1],
        )
    }
}

/// One channel's read-back factors: U (m_i × k), V (n × k).
struct Factors {
    u: Vec<f32>,
    v: Vec<f32>,
}

/// Rounds of GPU power iteration + host Rayleigh–Ritz per cluster and channel at most.
const MAX_POWER_ROUNDS: usize = 64;

/// The read-back f32 Gram matrix of one channel, in f64 on the host.
struct HostGram {
    a: Mat<f64>,
    /// trace(A): the channel's error with no terms.
    trace: f64,
}

/// A basis after the host's Rayleigh–Ritz step and the energy it captures.
struct Rotated {
    /// dim × k (row-major, zero columns after the terms found), as `vectors` holds it.
    basis: Vec<f32>,
    /// E = Σ θ_t: trace − E is the channel's Eq. 2.4 error.
    energy: f64,
}

impl HostGram {
    fn new(gram: &[f32], dim: usize) -> Self {
        let a = Mat::<f64>::from_fn(dim, dim, |i, j| f64::from(gram[i * dim + j]));
        let trace = (0..dim).map(|i| a[(i, i)]).sum();
        Self { a, trace }
    }

    /// The power iteration's basis (`vectors`, dim × k, zero columns after the terms found)
    /// after the CPU's Rayleigh–Ritz step, in f64: the columns found are re-orthonormalised
    /// by Gram–Schmidt, twice (columns that vanish are dropped), then rotated by the
    /// eigenvectors of BᵀAB, eigenvalues descending. Same layout; missing terms stay zero.
    fn rotated(&self, vectors: &[f32], k: usize) -> Result<Rotated> {
        let dim = self.a.nrows();
        let columns = (0..k)
            .map(|t| (0..dim).map(|i| f64::from(vectors[i * k + t])).collect())
            .collect();
        let x = matrix_of(&orthonormalise(columns), dim);
        let ax = product(self.a.as_ref(), x.as_ref(), Par::Seq);
        let ritz = Ritz::new(x.as_ref(), ax.as_ref(), Par::Seq)?;
        let b = product(x.as_ref(), ritz.rotation.as_ref(), Par::Seq);
        let mut basis = vec![0f32; dim * k];
        for t in 0..b.ncols() {
            for i in 0..dim {
                basis[i * k + t] = b[(i, t)] as f32;
            }
        }
        Ok(Rotated {
            basis,
            energy: ritz.values.iter().sum(),
        })
    }
}
