//! Per-cluster, per-channel rank-k factors on the GPU: gather the cluster's channel matrix
//! chunk by chunk, Gram matrix (GᵀG summed over chunks when m_i ≥ n, else GGᵀ of the one
//! chunk), then the CPU's **block power (subspace) iteration** (`cpca::cpu::pca`): a block of
//! k_i + max(k_i, 4) vectors from the CPU's deterministic start block, each step's product
//! Y = A X on the GPU (`block_product.comp`), the small steps on the host in f64 with the
//! CPU's own code (`cpca::cpu::subspace`: the Rayleigh–Ritz step on XᵀY, Gram–Schmidt twice of
//! Y Q in the Ritz order) until the CPU's convergence rule holds (with the noise floor of an
//! f32 Gram matrix); a step cap that is reached is a warning naming the shape, cluster and
//! channel ([`super::GpuReport::warnings`]), never silent. The basis X Q of the top k_i
//! positive Ritz values is uploaded; then the other factor by projection, κ balancing, and
//! the host scatters U and V into the layouts of [`Compressed`](crate::cpca::Compressed).
//! One submission for the Gram matrix, one per step, one for the factors.

use super::kernels::{BalancePush, BlockPush, GatherPush, GramPush, ProjectPush};
use super::kmeans::RowLists;
use super::timing::Marks;
use super::{groups_1d, Job, MAX_GROUPS};
use crate::cpca::cpu::pca::{block_columns, start_block};
use crate::cpca::cpu::subspace::{columns_of, orthonormalise, product, Convergence, Ritz};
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
    /// k_i = min(k, s): the terms the cluster can have.
    terms: usize,
    /// Columns of the power iteration's block: the CPU's k_i + max(k_i, 4), at most s.
    block: usize,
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
        let dim = if by_rows { rows } else { n };
        let terms = ctx.params.terms.min(dim);
        Self {
            rows,
            by_rows,
            dim,
            terms,
            block: block_columns(terms, dim),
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
    /// The basis, dim × k: V (GᵀG) or U (GGᵀ).
    vectors: Buffer,
    /// The block X of the power iteration, dim × (k_i + p).
    block: Buffer,
    /// Y = A X, dim × (k_i + p).
    product: Buffer,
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
            block: ctx.storage(dim * layout.block, &format!("{name} power block"))?,
            product: ctx.storage(dim * layout.block, &format!("{name} power product"))?,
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
    /// The channel's rank-k basis (dim × k, row-major, zero columns after the terms found)
    /// by the CPU's block power iteration (module docs): the Gram matrix in one submission
    /// (read back for its trace), then one submission per step, Y = A X.
    fn basis(&self) -> Result<Vec<f32>> {
        let (ctx, layout) = (self.ctx, self.layout);
        let marks = Marks::new(&ctx.device, "cpca pca")?;
        let mut rec = Recorder::new(&ctx.device, &self.name)?;
        marks.begin(&mut rec)?;
        self.record_gram(&mut rec)?;
        marks.stage(&mut rec, "gather + gram")?;
        let gram_back = rec.readback_buffer(&self.buffers.gram)?;
        marks.submit(&ctx.device, rec, "pca", &ctx.times)?;
        let gram: Vec<f32> = bytemuck::pod_collect_to_vec(&gram_back.bytes()?);
        let (s, k) = (layout.dim, ctx.params.terms);
        let trace: f64 = (0..s).map(|i| f64::from(gram[i * s + i])).sum();
        let mut out = vec![0f32; s * k];
        if layout.terms == 0 || trace <= 0.0 {
            return Ok(out);
        }
        let cap = ctx.params.max_power_iterations.max(1);
        // The cap is ours, so that reaching it can be told from converging.
        let mut convergence =
            Convergence::f32_gram(ctx.params.power_tolerance, trace, s, usize::MAX);
        let mut basis = start_block(s, layout.block);
        loop {
            let (x, ax) = self.product_step(&marks, &basis)?;
            let ritz = Ritz::new(x.as_ref(), ax.as_ref(), Par::Seq)?;
            let kept = layout.terms.min(ritz.values.len());
            let converged = convergence.stop(ritz.values[..kept].iter().sum());
            if converged || convergence.steps() >= cap {
                if !converged {
                    self.warn_cap(cap);
                }
                let found = ritz.values[..kept].iter().take_while(|&&v| v > 0.0).count();
                let b = product(x.as_ref(), ritz.rotation.subcols(0, found), Par::Seq);
                for t in 0..found {
                    for i in 0..s {
                        out[i * k + t] = b[(i, t)] as f32;
                    }
                }
                ctx.power_steps
                    .set(ctx.power_steps.get() + convergence.steps());
                return Ok(out);
            }
            // The next block: A·X in the Ritz order (A·X·Q), as the CPU does.
            basis = orthonormalise(columns_of(
                product(ax.as_ref(), ritz.rotation.as_ref(), Par::Seq).as_ref(),
            ));
            if basis.is_empty() {
                ctx.power_steps
                    .set(ctx.power_steps.get() + convergence.steps());
                return Ok(out);
            }
        }
    }

    /// One step's product on the GPU: uploads the block (`basis`, rounded to f32), returns X
    /// as uploaded and Y = A X, both in f64 (dim × columns).
    fn product_step(&self, marks: &Marks, basis: &[Vec<f64>]) -> Result<(Mat<f64>, Mat<f64>)> {
        let (ctx, buffers) = (self.ctx, self.buffers);
        let (s, p) = (self.layout.dim, basis.len());
        // The buffers hold the full block; a block that lost columns (A's range exhausted)
        // uses their start, dim × p.
        let mut x32 = vec![0f32; s * self.layout.block];
        for (t, column) in basis.iter().enumerate() {
            for (i, &v) in column.iter().enumerate() {
                x32[i * p + t] = v as f32;
            }
        }
        let mut rec = Recorder::new(&ctx.device, &format!("{} power step", self.name))?;
        marks.begin(&mut rec)?;
        rec.upload_buffer(&buffers.block, bytemuck::cast_slice(&x32))?;
        let push = BlockPush {
            dim: s as u32,
            columns: p as u32,
        };
        rec.dispatch(
            &ctx.kernels.block_product,
            &[
                Binding::storage_read(&buffers.gram),
                Binding::storage_read(&buffers.block),
                Binding::storage_write(&buffers.product),
            ],
            bytemuck::bytes_of(&push),
            [groups_1d(s), p as u32, 1],
        )?;
        marks.stage(&mut rec, "power iteration (A X)")?;
        let y_back = rec.readback_buffer(&buffers.product)?;
        marks.submit(&ctx.device, rec, "pca", &ctx.times)?;
        let y_bytes = y_back.bytes()?;
        let y_bytes = y_bytes
            .get(..s * p * 4)
            .context("the power product's read-back is shorter than its block")?;
        let y32: Vec<f32> = bytemuck::pod_collect_to_vec(y_bytes);
        let x = Mat::<f64>::from_fn(s, p, |i, t| f64::from(x32[i * p + t]));
        let y = Mat::<f64>::from_fn(s, p, |i, t| f64::from(y32[i * p + t]));
        Ok((x, y))
    }

    /// Records that this channel's iteration stopped at its step cap before converging.
    fn warn_cap(&self, cap: usize) {
        let ctx = self.ctx;
        ctx.warnings.borrow_mut().push(format!(
            "shape {:?}, cluster {}, channel {}: the block power iteration reached its cap of {cap} \
             steps before converging ({} × {} Gram matrix, {} vectors for {} terms); its error \
             may exceed the CPU backend's",
            ctx.matrix.name,
            self.job.cluster,
            self.channel,
            self.layout.dim,
            self.layout.dim,
            self.layout.block,
            self.layout.terms
        ));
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
