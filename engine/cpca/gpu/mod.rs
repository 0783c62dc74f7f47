//! CPCA in Vulkan compute: the algorithm of [`crate::cpca`] (module docs there), from the same
//! k-means++ initialisation, with every heavy step a compute pipeline (`shaders_glsl/cpca/`):
//!
//! | stage | shader | what |
//! |---|---|---|
//! | mean | `row_mean.comp` | μ per row and channel, one workgroup per row, tree reduction |
//! | residual | `residual.comp` | G = F − μ in place |
//! | k-means assignment | `assign.comp` | rows × centres distances in shared-memory tiles, argmin, ties to the lowest index |
//! | centre update | `update_centres.comp` | per-cluster sums over a row list sorted by cluster, Kahan in f32, no atomics |
//! | cluster matrix | `gather.comp` | one channel of a cluster's rows into a dense chunk |
//! | Gram | `gram.comp` | GᵀG (m_i ≥ n, summed over chunks) or GGᵀ (m_i < n), tiled |
//! | block power iteration | `block_product.comp` | Y = A X for the block of k_i + max(k_i, 4) vectors, one invocation per element, sums in index order |
//! | Rayleigh–Ritz, orthonormalisation, convergence | host, f64 | the CPU's code (`cpca::cpu::subspace`) on X and the read-back Y: XᵀY diagonalised, Y Q orthonormalised, the CPU's stopping rule |
//! | U and V | `project.comp` | the other factor: U = G E or V = Gᵀ E |
//! | κ balancing | `balance.comp` | max\|u\| = max\|v\| per term |
//!
//! A shape whose rows are all constant is stored as its mean alone ([`super::mean_only`], on
//! the host, before any upload). The CPU keeps what is small and sequential: the k-means++
//! initialisation (the CPU backend's own, [`crate::cpca::cpu::initial_centres`], on a host
//! copy of the residual, so both backends start from the same centres), the objective (f64 sum of the read-back per-row distances), the
//! convergence test, empty-cluster re-seeding and the row lists by cluster (counting sort).
//!
//! **Pieces.** A binding covers a whole buffer, and a buffer may not exceed the device's
//! `maxStorageBufferRange` (128 MiB on lavapipe), so the rows are split into pieces of at most
//! [`GpuLimits::max_rows_per_piece`] rows (and never more than fit that range or 65535
//! workgroups); each piece has its own buffers and every per-row kernel runs once per piece.
//! Sums over a cluster (centres, GᵀG) are carried from piece to piece in row order, so the
//! result does not depend on how the rows are cut (the `pieces` test checks equality). A
//! cluster's channel matrix is gathered chunk by chunk (chunks a multiple of `CPCA_TILE`
//! rows); with m_i < n it is one chunk of m_i × n < n² values. Limits that remain: the centres
//! (η × 3n), one n × n Gram matrix and one cluster's m_i × k surface factors must each fit
//! one buffer, and all pieces must fit device memory at once.
//!
//! **Differences from the f64 CPU specification.** Everything on the GPU is f32: the mean is
//! a tree sum in f32, distances are f32 direct sums, so rows whose two nearest centres are
//! within f32 rounding of each other may be assigned differently from the CPU; centre sums
//! use Kahan summation (close to f64); Gram matrices and the products A X use blocked f32
//! sums. The PCA is the CPU's method step for step (`pca.rs`): the same start block, the same
//! k_i + max(k_i, 4) vectors, the same Rayleigh–Ritz step and Gram–Schmidt in f64 on the host,
//! the same stopping rule with the noise floor of an f32 Gram matrix (√s·ε₃₂·trace A) and the
//! same step cap (`max_power_iterations`), which, when reached, is a warning naming the shape,
//! cluster and channel ([`GpuReport::warnings`]). So UVᵀ is an orthogonal projection of G up
//! to f32 rounding, the terms come out in decreasing energy, and the Eq. 2.4 errors agree with
//! the CPU's to the f32 rounding of the Gram matrix (the `cpca_parity` and `cpca_backends`
//! tests). At least one assignment is made even with `max_iterations` = 0.
//!
//! **Determinism.** The same input gives the same output, bit for bit, on the same device and
//! driver: every sum runs in a fixed order (tree reductions of fixed shape, per-element loops
//! in index order, centre sums in row order over a row list sorted on the host), no shader
//! uses atomics, every start vector and seed comes from the host, and the host's steps are
//! sequential (faer with `Par::Seq`).
#![forbid(unsafe_code)]

mod kernels;
mod kmeans;
mod pca;
mod timing;

use super::{Compressed, CpcaParams, ShapeMatrix};
use crate::gpu::{Binding, Buffer, BufferDesc, Device, Recorder};
use crate::shader_constants::{CPCA_LOCAL_SIZE_1D, CPCA_TILE};
use anyhow::{bail, Context, Result};
use kernels::{Kernels, RowPush};
use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;
use timing::{Marks, StageTimes};

/// Most workgroups along one dispatch dimension that every Vulkan device supports.
const MAX_GROUPS: usize = 65535;

/// Limits on how the GPU backend cuts its work, beyond the device's own.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GpuLimits {
    /// Rows per piece at most (pieces also never exceed `maxStorageBufferRange`). Default:
    /// no limit beyond the device's. Small values force many pieces (tests, memory caps).
    pub max_rows_per_piece: usize,
}

impl Default for GpuLimits {
    fn default() -> Self {
        Self {
            max_rows_per_piece: usize::MAX,
        }
    }
}

/// What one GPU compression measured.
#[derive(Clone, Debug, Default)]
pub struct GpuReport {
    /// Wall-clock seconds per stage (recording, submission and wait), in first-run order.
    pub stage_seconds: Vec<(&'static str, f64)>,
    /// GPU milliseconds per stage from timestamp queries (empty without timestamps).
    pub gpu_ms: Vec<(&'static str, f64)>,
    /// Lloyd iterations run (assignments made).
    pub iterations: usize,
    /// k-means objective Σ min-distance² after each assignment.
    pub objective_history: Vec<f64>,
    /// Block power iterations (one product A·X each) over all clusters and channels.
    pub power_iterations: usize,
    /// What the caller should tell the user: a cluster's iteration that reached its step cap
    /// (naming the shape, cluster and channel).
    pub warnings: Vec<String>,
}

/// Compresses `matrix` with `params` on `device` ([`GpuLimits::default`]).
pub fn compress(
    device: &Arc<Device>,
    matrix: &ShapeMatrix,
    params: &CpcaParams,
) -> Result<(Compressed, GpuReport)> {
    compress_until(device, matrix, params, &AtomicBool::new(false))
}

/// [`compress`], giving up with an error once `cancel` is set (Ctrl-C): read before every
/// Lloyd iteration and every cluster's PCA, so the GPU work in flight is one submission.
pub fn compress_until(
    device: &Arc<Device>,
    matrix: &ShapeMatrix,
    params: &CpcaParams,
    cancel: &AtomicBool,
) -> Result<(Compressed, GpuReport)> {
    compress_job(device, matrix, params, &GpuLimits::default(), cancel)
}

/// One piece of rows and its buffers.
pub(crate) struct Piece {
    pub rows: usize,
    /// F, then G in place: rows × n × 3.
    pub data: Buffer,
    pub mean: Buffer,
    pub ids: Buffer,
    pub dist: Buffer,
}

/// What every stage needs.
pub(crate) struct Job<'m> {
    pub device: Arc<Device>,
    pub kernels: Kernels,
    pub matrix: &'m ShapeMatrix<'m>,
    pub params: CpcaParams,
    pub pieces: Vec<Piece>,
    pub rows_per_piece: usize,
    /// Rows per gathered cluster chunk (a multiple of `CPCA_TILE`).
    pub chunk_rows: usize,
    pub times: RefCell<StageTimes>,
    /// Block power iterations run so far.
    pub power_steps: Cell<usize>,
    /// Warnings for [`GpuReport::warnings`].
    pub warnings: RefCell<Vec<String>>,
    /// Set by Ctrl-C: the stages stop at their next iteration or cluster.
    pub cancel: &'m AtomicBool,
}

impl Job<'_> {
    /// Bytes one storage buffer may hold.
    pub fn max_buffer_bytes(&self) -> u64 {
        u64::from(self.device.adapter().max_storage_buffer_range)
    }

    /// A device-local storage buffer of `values` 4-byte values, checked against the range.
    pub fn storage(&self, values: usize, name: &str) -> Result<Buffer> {
        let bytes = (values.max(1) * 4) as u64;
        if bytes > self.max_buffer_bytes() {
            bail!(
                "shape {:?}: {name} needs {bytes} bytes, more than one storage buffer may hold ({})",
                self.matrix.name,
                self.max_buffer_bytes()
            );
        }
        Buffer::new(&self.device, BufferDesc::storage(bytes), name)
    }

    pub fn piece_of(&self, row: usize) -> usize {
        row / self.rows_per_piece
    }

    /// An error once [`Self::cancel`] is set, naming the shape and the `stage` it stopped in.
    pub fn check_cancel(&self, stage: &str) -> Result<()> {
        if self.cancel.load(Ordering::SeqCst) {
            bail!(
                "shape {:?}: compression interrupted during {stage}",
                self.matrix.name
            );
        }
        Ok(())
    }
}

/// [`compress`] with explicit [`GpuLimits`].
pub fn compress_with_limits(
    device: &Arc<Device>,
    matrix: &ShapeMatrix,
    params: &CpcaParams,
    limits: &GpuLimits,
) -> Result<(Compressed, GpuReport)> {
    compress_job(device, matrix, params, limits, &AtomicBool::new(false))
}

/// The one implementation behind [`compress`], [`compress_until`] and
/// [`compress_with_limits`]: checks, the mean-only shortcut, then the stages of the module
/// docs on the device.
fn compress_job(
    device: &Arc<Device>,
    matrix: &ShapeMatrix,
    params: &CpcaParams,
    limits: &GpuLimits,
    cancel: &AtomicBool,
) -> Result<(Compressed, GpuReport)> {
    check(matrix, params)?;
    let started = Instant::now();
    if let Some(compressed) = super::mean_only(matrix) {
        let report = GpuReport {
            stage_seconds: vec![("mean only (CPU)", started.elapsed().as_secs_f64())],
            ..GpuReport::default()
        };
        return Ok((compressed, report));
    }
    let rows_per_piece = rows_per_piece(device, matrix, limits)?;
    let tile = CPCA_TILE as usize;
    let mut ctx = Job {
        device: device.clone(),
        kernels: Kernels::new(device)?,
        matrix,
        params: *params,
        pieces: Vec::new(),
        rows_per_piece,
        chunk_rows: (rows_per_piece / tile).max(1) * tile,
        times: RefCell::new(StageTimes::default()),
        power_steps: Cell::new(0),
        warnings: RefCell::new(Vec::new()),
        cancel,
    };
    let mean = mean_and_residual(&mut ctx).context("CPCA mean and residual")?;
    let started = Instant::now();
    let centres = crate::cpca::cpu::initial_centres(matrix, params.clusters, params.seed);
    ctx.times
        .borrow_mut()
        .wall_seconds
        .push(("k-means++ init (CPU)", started.elapsed().as_secs_f64()));
    let clustering = kmeans::lloyd(&ctx, &centres).context("CPCA k-means")?;
    let (surface, view) = pca::all_clusters(&ctx, &clustering.cluster_of, centres.len())
        .context("CPCA per-cluster PCA")?;
    let compressed = Compressed {
        rows: matrix.rows,
        columns: matrix.columns,
        terms: params.terms,
        clusters: centres.len(),
        mean,
        cluster_of: clustering.cluster_of,
        surface,
        view,
    };
    let times = ctx.times.into_inner();
    let report = GpuReport {
        stage_seconds: times.wall_seconds,
        gpu_ms: times.gpu_ms,
        iterations: clustering.objective_history.len(),
        objective_history: clustering.objective_history,
        power_iterations: ctx.power_steps.get(),
        warnings: ctx.warnings.into_inner(),
    };
    Ok((compressed, report))
}

/// Validates `matrix` (NaN/Inf name the shape and row) and the term and cluster counts.
fn check(matrix: &ShapeMatrix, params: &CpcaParams) -> Result<()> {
    matrix.validate()?;
    if params.terms == 0 {
        bail!(
            "shape {:?}: CPCA needs at least 1 term (terms = 0)",
            matrix.name
        );
    }
    if params.clusters == 0 {
        bail!(
            "shape {:?}: CPCA needs at least 1 cluster (clusters = 0)",
            matrix.name
        );
    }
    Ok(())
}

/// Rows per piece (module docs): as many as fit `maxStorageBufferRange`, at most `limits`
/// and [`MAX_GROUPS`]; an error when not even one row fits.
fn rows_per_piece(device: &Device, matrix: &ShapeMatrix, limits: &GpuLimits) -> Result<usize> {
    let row_bytes = (matrix.columns * 3 * 4) as u64;
    let range = u64::from(device.adapter().max_storage_buffer_range);
    let fit = (range / row_bytes) as usize;
    if fit == 0 {
        bail!(
            "shape {:?}: one row of {} directions × RGB ({row_bytes} bytes) exceeds maxStorageBufferRange ({range})",
            matrix.name,
            matrix.columns
        );
    }
    Ok(fit.min(limits.max_rows_per_piece.max(1)).min(MAX_GROUPS))
}

/// Uploads each piece, computes its mean and residual, reads the means back (m × 3).
fn mean_and_residual(ctx: &mut Job) -> Result<Vec<f32>> {
    let (m, n) = (ctx.matrix.rows, ctx.matrix.columns);
    let mut mean = Vec::with_capacity(m * 3);
    for first_row in (0..m).step_by(ctx.rows_per_piece) {
        let rows = ctx.rows_per_piece.min(m - first_row);
        let name = format!("cpca {} rows {first_row}+{rows}", ctx.matrix.name);
        let piece = Piece {
            rows,
            data: ctx.storage(rows * n * 3, &format!("{name} residual"))?,
            mean: ctx.storage(rows * 3, &format!("{name} mean"))?,
            ids: ctx.storage(rows, &format!("{name} cluster ids"))?,
            dist: ctx.storage(rows, &format!("{name} distances"))?,
        };
        let values = &ctx.matrix.data[first_row * n * 3..(first_row + rows) * n * 3];
        let push = RowPush {
            rows: rows as u32,
            columns: n as u32,
        };
        let marks = Marks::new(&ctx.device, "cpca mean")?;
        let mut rec = Recorder::new(&ctx.device, "cpca mean and residual")?;
        marks.begin(&mut rec)?;
        rec.upload_buffer(&piece.data, bytemuck::cast_slice(values))?;
        marks.stage(&mut rec, "upload")?;
        let k = &ctx.kernels;
        let groups = [rows as u32, 1, 1];
        rec.dispatch(
            &k.row_mean,
            &[
                Binding::storage_read(&piece.data),
                Binding::storage_write(&piece.mean),
            ],
            bytemuck::bytes_of(&push),
            groups,
        )?;
        marks.stage(&mut rec, "row means")?;
        rec.dispatch(
            &k.residual,
            &[
                Binding::storage_read_write(&piece.data),
                Binding::storage_read(&piece.mean),
            ],
            bytemuck::bytes_of(&push),
            groups,
        )?;
        marks.stage(&mut rec, "residual")?;
        let means = rec.readback_buffer(&piece.mean)?;
        marks.submit(&ctx.device, rec, "mean + residual", &ctx.times)?;
        mean.extend_from_slice(bytemuck::cast_slice::<u8, f32>(&means.bytes()?));
        ctx.pieces.push(piece);
    }
    Ok(mean)
}

/// Workgroups to cover `count` invocations of `CPCA_LOCAL_SIZE_1D`.
pub(crate) fn groups_1d(count: usize) -> u32 {
    count.div_ceil(CPCA_LOCAL_SIZE_1D as usize) as u32
}
