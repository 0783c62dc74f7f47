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
use crate::cpca::cpu::pca::{normalise, project_out, rayleigh_ritz};
use crate::gpu::{Binding, Buffer, Recorder};
use crate::shader_constants::CPCA_TILE;
use anyhow::{Context as _, Result};
use faer::Mat;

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

impl ClusterJob<'_> {
    fn rows(&self) -> &[usize] {
        self.lists.rows_of(self.cluster)
    }

    fn run(&self, ctx: &Job, maps: &mut Maps) -> Result<()> {
        let (n, k) = (ctx.matrix.columns, ctx.params.terms);
        let m_i = self.rows().len();
        // The seed's choice: the smaller Gram matrix.
        let by_rows = m_i < n;
        let dim = if by_rows { m_i } else { n };
        let chunk_rows = if by_rows {
            m_i
        } else {
            m_i.min(ctx.chunk_rows)
        };
        let chunks: Vec<(usize, usize)> = (0..m_i)
            .step_by(chunk_rows)
            .map(|s| (s, (s + chunk_rows).min(m_i)))
            .collect();
        let name = format!("cpca cluster {}", self.cluster);
        let buffers = ClusterBuffers {
            chunk: ctx.storage(chunk_rows * n, &format!("{name} chunk"))?,
            gram: ctx.storage(dim * dim, &format!("{name} gram"))?,
            vectors: ctx.storage(dim * k, &format!("{name} eigenvectors"))?,
            scratch: ctx.storage(dim, &format!("{name} power scratch"))?,
            projected: ctx.storage(
                if by_rows { n } else { m_i } * k,
                &format!("{name} projected"),
            )?,
        };
        let (u, v) = if by_rows {
            (&buffers.vectors, &buffers.projected)
        } else {
            (&buffers.projected, &buffers.vectors)
        };
        let mode = u32::from(by_rows);
        for channel in 0..3 {
            let marks = Marks::new(&ctx.device, "cpca pca")?;
            let mut rec = Recorder::new(&ctx.device, &format!("{name} channel {channel}"))?;
            marks.begin(&mut rec)?;
            for (i, &(s, e)) in chunks.iter().enumerate() {
                self.gather(ctx, &mut rec, &buffers.chunk, self.list, (s, e), channel)?;
                let push = GramPush {
                    rows: (e - s) as u32,
                    cols: n as u32,
                    mode,
                    accumulate: u32::from(i > 0),
                };
                let tiles = dim.div_ceil(CPCA_TILE as usize) as u32;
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
            marks.stage(&mut rec, "gather + gram")?;
            // Rounds of power iteration, each followed by the host's Rayleigh–Ritz step, until
            // the captured energy converges as on the CPU (module docs of `cpca::cpu::pca`):
            // single-vector iteration alone stops on each term's Rayleigh quotient, which on a
            // flat spectrum stalls far from the best subspace.
            let mut gram: Vec<f32> = Vec::new();
            let mut basis: Vec<f32> = Vec::new();
            let mut previous: Option<f64> = None;
            let mut first = Some(rec);
            for round in 0..MAX_POWER_ROUNDS {
                let mut rec = match first.take() {
                    Some(rec) => rec,
                    None => {
                        let mut rec = Recorder::new(
                            &ctx.device,
                            &format!("{name} channel {channel} round {round}"),
                        )?;
                        marks.begin(&mut rec)?;
                        rec.upload_buffer(&buffers.vectors, bytemuck::cast_slice(&basis))?;
                        rec
                    }
                };
                let push = PowerPush {
                    dim: dim as u32,
                    terms: k as u32,
                    active_terms: k.min(m_i).min(n) as u32,
                    max_iterations: ctx.params.max_power_iterations as u32,
                    tolerance: ctx.params.power_tolerance.max(F32_POWER_TOLERANCE) as f32,
                    warm: u32::from(round > 0),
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
                )?;
                marks.stage(&mut rec, "power iteration")?;
                let gram_back = if round == 0 {
                    Some(rec.readback_buffer(&buffers.gram)?)
                } else {
                    None
                };
                let basis_back = rec.readback_buffer(&buffers.vectors)?;
                marks.submit(&ctx.device, rec, "pca", &ctx.times)?;
                if let Some(back) = gram_back {
                    gram = bytemuck::pod_collect_to_vec(&back.bytes()?);
                }
                basis = rotated_basis(
                    &gram,
                    &bytemuck::pod_collect_to_vec(&basis_back.bytes()?),
                    dim,
                    k,
                );
                let (energy, trace) = captured_energy(&gram, &basis, dim, k);
                let noise = (dim as f64).sqrt() * f64::from(f32::EPSILON) * trace;
                let converged = previous.is_some_and(|e| {
                    energy - e <= ctx.params.power_tolerance * (trace - energy).max(0.0) + noise
                });
                if converged {
                    break;
                }
                previous = Some(energy);
            }

            let marks = Marks::new(&ctx.device, "cpca pca")?;
            let mut rec = Recorder::new(&ctx.device, &format!("{name} channel {channel} U/V"))?;
            marks.begin(&mut rec)?;
            rec.upload_buffer(&buffers.vectors, bytemuck::cast_slice(&basis))?;
            marks.stage(&mut rec, "upload Rayleigh-Ritz basis")?;
            for &(s, e) in &chunks {
                if chunks.len() > 1 {
                    self.gather(ctx, &mut rec, &buffers.chunk, self.list, (s, e), channel)?;
                }
                let push = ProjectPush {
                    rows: (e - s) as u32,
                    cols: n as u32,
                    terms: k as u32,
                    mode,
                    out_row: s as u32,
                };
                let threads = if by_rows { n } else { e - s };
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
            marks.stage(&mut rec, "project U/V")?;
            let push = BalancePush {
                u_rows: m_i as u32,
                v_rows: n as u32,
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
            )?;
            marks.stage(&mut rec, "kappa balance")?;
            let u_back = rec.readback_buffer(u)?;
            let v_back = rec.readback_buffer(v)?;
            marks.submit(&ctx.device, rec, "pca", &ctx.times)?;
            let factors = Factors {
                u: bytemuck::pod_collect_to_vec(&u_back.bytes()?),
                v: bytemuck::pod_collect_to_vec(&v_back.bytes()?),
            };
            self.scatter(&factors, channel, n, k, maps);
        }
        Ok(())
    }

    /// Records the gathers of cluster-list positions `span` of `channel` into `chunk`, one
    /// dispatch per run of rows from the same piece.
    fn gather<'a>(
        &self,
        ctx: &'a Job,
        rec: &mut Recorder<'a>,
        chunk: &'a Buffer,
        list: &'a Buffer,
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
                    Binding::storage_read(list),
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

/// One channel's read-back factors: U (m_i × k), V (n × k).
struct Factors {
    u: Vec<f32>,
    v: Vec<f32>,
}

/// Rounds of GPU power iteration + host Rayleigh–Ritz per cluster and channel at most.
const MAX_POWER_ROUNDS: usize = 64;

/// The energy Σ_t b_tᵀ A b_t the basis (dim × k, zero columns after the terms found)
/// captures of the Gram matrix A, and A's trace, in f64: trace − energy is the cluster's and
/// channel's Eq. 2.4 error.
fn captured_energy(gram: &[f32], basis: &[f32], dim: usize, k: usize) -> (f64, f64) {
    let trace: f64 = (0..dim).map(|i| f64::from(gram[i * dim + i])).sum();
    let energy = (0..k)
        .map(|t| {
            (0..dim)
                .map(|i| {
                    let row: f64 = (0..dim)
                        .map(|j| f64::from(gram[i * dim + j]) * f64::from(basis[j * k + t]))
                        .sum();
                    f64::from(basis[i * k + t]) * row
                })
                .sum::<f64>()
        })
        .sum();
    (energy, trace)
}

/// The power iteration's basis (`vectors`, dim × k, zero columns after the terms found)
/// after the CPU's Rayleigh–Ritz step on the f32 Gram matrix (dim × dim), in f64: the columns
/// found are re-orthonormalised by modified Gram–Schmidt, twice (a column that vanishes ends
/// them), then rotated by the eigenvectors of BᵀAB, eigenvalues descending. Same layout;
/// missing terms stay zero.
fn rotated_basis(gram: &[f32], vectors: &[f32], dim: usize, k: usize) -> Vec<f32> {
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(k);
    for t in 0..k {
        let mut x: Vec<f64> = (0..dim).map(|i| f64::from(vectors[i * k + t])).collect();
        project_out(&basis, &mut x);
        project_out(&basis, &mut x);
        if !normalise(&mut x) {
            break;
        }
        basis.push(x);
    }
    let a = Mat::<f64>::from_fn(dim, dim, |i, j| f64::from(gram[i * dim + j]));
    let b = rayleigh_ritz(&a, &basis);
    let mut out = vec![0f32; dim * k];
    for t in 0..b.ncols() {
        for i in 0..dim {
            out[i * k + t] = b[(i, t)] as f32;
        }
    }
    out
}
