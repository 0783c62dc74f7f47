//! Steps 2–3: k-means++ initial centres and Lloyd iterations on the rows of the residual G as
//! vectors of d = 3n values (RGB jointly).
//!
//! **Initial centres**: [`kmeans_plus_plus_batched`] with exact f64 distances, in parallel over
//! chunks of rows. Each pass (one new centre b) must lower every row's D²(r) to its distance
//! from b where that is smaller; a row is skipped, without reading it, when one of three lower
//! bounds proves ‖x_r − b‖² ≥ D²(r)·(1 + 1e-9) (the margin covers the f64 rounding of the
//! exact distance, so the result is the unpruned one, bit for bit):
//! - the triangle inequality: ‖b − o‖² ≥ 4·D²(r)·(1 + 1e-9), o the row's nearest centre;
//! - a **sketch**: an orthonormal projection P onto p = 64 dominant directions of the rows
//!   (a randomized range finder on 2048 evenly spaced rows, two power steps, Gram–Schmidt
//!   twice in f64, rounded to f32 P̃), and every row's image y_r = fl(P̃ x_r) from one f32
//!   product. Since ‖P̃‖₂ ≤ 1 + 1e-6 and each of the p components of y_r is within
//!   (γ_d + ε)·‖x_r‖·(1 + 1e-6) of the exact P̃ x_r (d = 3n, any summation order),
//!   ‖x_r − b‖ ≥ (‖y_r − y_b‖ − s_r − s_b)/(1 + 1e-6) with s_r = 1.01·√p·(γ_d + ε)·(1 + 1e-6)·‖x_r‖.
//!   Reading p values instead of 3n, a pass costs what the rows that the bounds cannot rule
//!   out cost; the sketch (one m × 3n × p product) is paid once.
//! - a **finer sketch**, the same with p = 128 (when 3n > 64), tried only on the rows the
//!   first two bounds leave: on `bench cpca`'s matrix it cut the exact distances from 48.6
//!   to 16.2 per row over the 256 passes (6.4 of which lower D²: no bound can save those)
//!   and the seeding's CPU time by 30%, for one more m × 3n × 128 product.
//!
//! **Assignment** (exact rule: nearest centre by the f64 squared distance Σ (x − c)², ties to
//! the lowest index): a screening distance D̃(r, q) = ‖x_r‖² + ‖c_q‖² − 2·x_r·c_q with the
//! dot products by one f32 matrix product (faer) on blocks of rows, then the exact f64
//! distance for every centre that the error bound cannot rule out. For a dot product of
//! d terms in any order |x·c − fl(x·c)| ≤ γ_d‖x‖‖c‖ (γ_d = dε/(1 − dε), ε = 2⁻²⁴), plus ε‖x‖‖c‖
//! for rounding c to f32 and the product to f32, and ‖x‖‖c‖ ≤ (‖x‖² + ‖c‖²)/2, so
//! |D̃ − D| ≤ δ = 1.01·(γ_d + 2ε)·(‖x‖² + ‖c‖²). Centre q is a candidate when
//! D̃(q) − δ(q) ≤ min_p (D̃(p) + δ(p)). The true nearest centre is always a candidate, so the
//! assignment is the exact rule's whatever the matrix product's rounding or thread count.
//!
//! **Skipping unchanged rows** (Hamerly's bounds): each row keeps an upper bound u of its
//! distance to its centre and a lower bound l of its distance to every other centre (from
//! the exact distance and the screening's D̃ − δ after it is screened; after each update
//! u += the distance its centre moved, l −= the largest distance another centre moved). When
//! u < l·(1 − 1e-9) its centre is strictly nearest, by a margin far beyond the f64 rounding of
//! the exact distances, so the exact rule keeps it: the row skips the screening product and
//! only its exact distance to its centre is computed (for J). A re-seeded row is screened
//! again. The result is the one without skipping, bit for bit; late steps, where few rows
//! move, cost a pass over the rows instead of a product with every centre.
//!
//! **Update**: centres are kept in f64, each the mean of its rows summed in row order (in
//! parallel over clusters). An empty cluster is re-seeded with the row farthest from its own
//! centre (ties to the lowest row, rows with distance 0 never), which moves there; that row's
//! distance becomes 0. The objective J = Σ_r D(r) is recorded after each assignment (and
//! re-seeding); it never increases: assignment minimises J for fixed centres, the mean
//! minimises it for a fixed assignment.

use super::super::{kmeans_plus_plus_batched, CpcaParams};
use super::mean::Residual;
use super::subspace::orthonormalise;
use super::sums::{distance2_f32, distance2_f64, norm2_f32};
use crate::math::{hash_words, unit_f32};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Rows per block of the screening matrix product (block × η f32 distances in memory).
const BLOCK_ROWS: usize = 4096;

/// The clustering of one shape.
pub(super) struct Clustering {
    pub cluster_of: Vec<u32>,
    /// Clusters found (≤ requested; fewer when there are fewer distinct rows).
    pub clusters: usize,
    /// Seconds of the k-means++ initialisation.
    pub init_seconds: f64,
    /// CPU seconds of the k-means++ initialisation (`None` without `/proc`).
    pub init_cpu_seconds: Option<f64>,
    /// Exact distances the k-means++ passes evaluated (rows the bounds did not rule out).
    pub init_exact_distances: usize,
    /// Of those, the ones that lowered a row's D².
    pub init_lowered: usize,
    /// Lloyd assignment steps run (≥ 1).
    pub iterations: usize,
    /// J after each assignment step.
    pub objective_history: Vec<f64>,
    /// Floating-point operations of the screening products (2·m·η·d per iteration).
    pub distance_flops: f64,
    /// Exact f64 distances evaluated in the assignments (≥ m per iteration).
    pub exact_distances: usize,
}

/// Dimension of the projection that bounds the k-means++ distances from below.
const SKETCH_DIMENSION: usize = 64;
/// Dimension of the second, finer projection, tried on the rows the first cannot rule out.
const FINE_SKETCH_DIMENSION: usize = 128;
/// Rows of the sample the projection basis is fitted to.
const SKETCH_SAMPLE: usize = 2048;
/// Power steps of the randomized range finder on the sample.
const SKETCH_POWER_STEPS: usize = 2;

/// An orthonormal projection P (p × d) fitted to the dominant directions of the rows, and
/// every row's image P x in f32, with the bounds that make ‖P̃x − P̃b‖ a rigorous lower
/// bound of ‖x − b‖ (module docs).
struct Sketch {
    /// p values per row: the f32 product of the row with the f32 basis.
    images: Vec<f32>,
    /// Per row, a bound on ‖P̃x − fl(P̃x)‖ (the product's rounding).
    slack: Vec<f64>,
    dimension: usize,
}

impl Sketch {
    /// The projection of `rows` rows of `values` (each `width` long) whose norms are `norms2`.
    fn new(values: &[f32], width: usize, norms2: &[f64], dimension: usize) -> Sketch {
        let rows = norms2.len();
        let p = dimension.min(width).min(rows);
        let basis = range_basis(values, width, rows, p);
        let p = basis.ncols();
        let data = MatRef::from_row_major_slice(values, rows, width);
        let mut images = Mat::<f32>::zeros(p, rows);
        // images = Pᵀ Xᵀ: column r is row r's image, contiguous.
        matmul(
            images.as_mut(),
            Accum::Replace,
            basis.transpose(),
            data.transpose(),
            1.0,
            Par::rayon(0),
        );
        let eps = f64::from(f32::EPSILON) / 2.0;
        let de = width as f64 * eps;
        // |fl(p·x) − p·x| ≤ γ_d Σ|p_i||x_i| + ε|p·x| ≤ (γ_d + ε)‖p‖‖x‖ per component, ‖p‖ ≤ 1 + 1e-6.
        let per_norm = 1.01 * (p as f64).sqrt() * (de / (1.0 - de) + eps) * (1.0 + 1e-6);
        let slack = norms2.iter().map(|n| per_norm * n.sqrt()).collect();
        let images = (0..rows)
            .flat_map(|r| (0..p).map(move |i| (r, i)))
            .map(|(r, i)| images[(i, r)])
            .collect();
        Sketch {
            images,
            slack,
            dimension: p,
        }
    }

    fn image(&self, r: usize) -> &[f32] {
        &self.images[r * self.dimension..(r + 1) * self.dimension]
    }

    /// A lower bound of ‖x_a − x_b‖².
    fn lower_bound2(&self, a: usize, b: usize) -> f64 {
        let d = distance2_f32(self.image(a), self.image(b)).sqrt() * (1.0 - 1e-12);
        // ‖P̃‖₂ ≤ 1 + 1e-6: the f32 rounding of an orthonormal f64 basis of p ≤ 128 columns
        // moves it by ‖P̃ − P‖_F ≤ 2⁻²⁴·√p ≤ 6.8e-7.
        let lower = (d - self.slack[a] - self.slack[b]).max(0.0) / (1.0 + 1e-6);
        lower * lower
    }
}

/// An orthonormal basis (d × p, f32 columns, orthonormal in f64 before rounding) of the
/// dominant row space of an evenly spaced sample of the rows: a randomized range finder
/// (Z = Sᵀ W for a seeded W, then `SKETCH_POWER_STEPS` steps Z ← Sᵀ S Z), orthonormalised by
/// Gram–Schmidt twice in f64. Its quality only decides how many rows the bound prunes.
fn range_basis(values: &[f32], width: usize, rows: usize, p: usize) -> Mat<f32> {
    let sample_rows = SKETCH_SAMPLE.min(rows);
    let sample = Mat::<f32>::from_fn(sample_rows, width, |a, i| {
        values[(a * rows / sample_rows) * width + i]
    });
    let w = Mat::<f32>::from_fn(sample_rows, p, |a, t| {
        unit_f32(hash_words(&[0x5EED_5CE7, a as u64, t as u64])) - 0.5
    });
    let product = |lhs: MatRef<'_, f32>, rhs: MatRef<'_, f32>| {
        let mut out = Mat::<f32>::zeros(lhs.nrows(), rhs.ncols());
        matmul(out.as_mut(), Accum::Replace, lhs, rhs, 1.0, Par::rayon(0));
        out
    };
    let mut z = product(sample.transpose(), w.as_ref());
    for _ in 0..SKETCH_POWER_STEPS {
        let columns = orthonormal_columns(&z);
        z = Mat::<f32>::from_fn(width, columns.len(), |i, t| columns[t][i] as f32);
        let sz = product(sample.as_ref(), z.as_ref());
        z = product(sample.transpose(), sz.as_ref());
    }
    let columns = orthonormal_columns(&z);
    Mat::<f32>::from_fn(width, columns.len(), |i, t| columns[t][i] as f32)
}

/// The columns of `z` in f64, orthonormalised by Gram–Schmidt twice (vanishing ones dropped).
fn orthonormal_columns(z: &Mat<f32>) -> Vec<Vec<f64>> {
    orthonormalise(
        (0..z.ncols())
            .map(|t| z.col_as_slice(t).iter().map(|&v| f64::from(v)).collect())
            .collect(),
    )
}

/// The k-means++ centres (row indices) of the residual, as [`kmeans_plus_plus_batched`]
/// specifies, with exact f64 distances; public so that other backends start from the same
/// centres. Rows the bounds of the module docs rule out are skipped, which does not change
/// the result.
pub fn initial_centres(values: &[f32], width: usize, clusters: usize, seed: u64) -> Vec<usize> {
    initial_centres_counted(values, width, clusters, seed).0
}

/// [`initial_centres`], the number of exact distances its passes evaluated (the rows that
/// neither bound ruled out, summed over the passes: what the seeding costs beyond the
/// sketch) and how many of them lowered D² (the evaluations no bound could have saved).
fn initial_centres_counted(
    values: &[f32],
    width: usize,
    clusters: usize,
    seed: u64,
) -> (Vec<usize>, usize, usize) {
    let rows = values.len() / width;
    if rows == 0 || clusters == 0 {
        return (Vec::new(), 0, 0);
    }
    let evaluated = AtomicUsize::new(0);
    let lowered = AtomicUsize::new(0);
    let row = |r: usize| &values[r * width..(r + 1) * width];
    let norms2: Vec<f64> = (0..rows)
        .into_par_iter()
        .map(|r| norm2_f32(row(r)))
        .collect();
    let sketch = Sketch::new(values, width, &norms2, SKETCH_DIMENSION);
    let fine = (width > SKETCH_DIMENSION && rows > SKETCH_DIMENSION)
        .then(|| Sketch::new(values, width, &norms2, FINE_SKETCH_DIMENSION));
    let mut chosen: Vec<usize> = Vec::new();
    let mut owner = vec![0u32; rows];
    let centres = kmeans_plus_plus_batched(rows, clusters.min(rows), seed, |b, nearest| {
        let to_centres: Vec<f64> = chosen
            .par_iter()
            .map(|&q| distance2_f32(row(q), row(b)))
            .collect();
        let index = chosen.len() as u32;
        nearest
            .par_chunks_mut(PASS_CHUNK)
            .zip(owner.par_chunks_mut(PASS_CHUNK))
            .enumerate()
            .for_each(|(chunk, (nearest, owner))| {
                let (mut exact, mut lower) = (0, 0);
                for (i, (d, o)) in nearest.iter_mut().zip(owner).enumerate() {
                    let r = chunk * PASS_CHUNK + i;
                    if d.is_finite() {
                        let margin = *d * (1.0 + 1e-9);
                        if to_centres[*o as usize] >= 4.0 * margin
                            || sketch.lower_bound2(r, b) >= margin
                            || fine
                                .as_ref()
                                .is_some_and(|f| f.lower_bound2(r, b) >= margin)
                        {
                            continue;
                        }
                    }
                    exact += 1;
                    let e = distance2_f32(row(r), row(b));
                    if e < *d {
                        *d = e;
                        *o = index;
                        lower += 1;
                    }
                }
                evaluated.fetch_add(exact, Ordering::Relaxed);
                lowered.fetch_add(lower, Ordering::Relaxed);
            });
        chosen.push(b);
    });
    (centres, evaluated.into_inner(), lowered.into_inner())
}

/// Rows per parallel task of a k-means++ pass.
const PASS_CHUNK: usize = 256;

/// One screened row's assignment.
struct Screened {
    cluster: u32,
    distance2: f64,
    /// A lower bound of the distance² to every other centre.
    others2: f64,
    evaluated: usize,
}

/// Per-row bounds (Hamerly's) in distance, not distance²: `upper[r]` ≥ the distance of row r
/// to its centre, `lower[r]` ≤ its distance to every other centre (module docs).
struct Bounds {
    upper: Vec<f64>,
    lower: Vec<f64>,
}

impl Bounds {
    /// After the centres moved from `before` to `after`: by the triangle inequality the
    /// distance to a centre changes by at most the distance δ_q it moved, so upper += δ of
    /// the row's centre and lower −= the largest δ of the others (δ rounded up by 1e-9).
    fn moved(&mut self, before: &[f64], after: &[f64], width: usize, cluster_of: &[u32]) {
        let delta: Vec<f64> = before
            .par_chunks(width)
            .zip(after.par_chunks(width))
            .map(|(b, a)| {
                let d2: f64 = b.iter().zip(a).map(|(x, y)| (x - y) * (x - y)).sum();
                d2.sqrt() * (1.0 + 1e-9)
            })
            .collect();
        // The largest δ and the largest of the others.
        let (mut first, mut second) = ((0usize, 0f64), 0f64);
        for (q, &d) in delta.iter().enumerate() {
            if d > first.1 {
                second = first.1;
                first = (q, d);
            } else if d > second {
                second = d;
            }
        }
        self.upper
            .par_iter_mut()
            .zip(self.lower.par_iter_mut())
            .zip(cluster_of.par_iter())
            .for_each(|((upper, lower), &q)| {
                *upper += delta[q as usize];
                let others = if q as usize == first.0 {
                    second
                } else {
                    first.1
                };
                *lower = (*lower - others).max(0.0);
            });
    }
}

/// Runs k-means on the rows of `residual` (each `width` = 3n values); stops before the next
/// iteration once `cancel` is set (the caller then drops the result).
pub(super) fn cluster(
    residual: &Residual,
    width: usize,
    params: &CpcaParams,
    cancel: &AtomicBool,
) -> Clustering {
    let clock = std::time::Instant::now();
    let cpu_clock = super::process_cpu_seconds();
    let (seeds, init_exact_distances, init_lowered) =
        initial_centres_counted(&residual.values, width, params.clusters, params.seed);
    let init_seconds = clock.elapsed().as_secs_f64();
    let init_cpu_seconds = super::process_cpu_seconds()
        .zip(cpu_clock)
        .map(|(now, then)| now - then);
    let mut lloyd = Lloyd::new(residual, width, &seeds);
    for _ in 0..params.max_iterations.max(1) {
        if cancel.load(Ordering::Relaxed) {
            break;
        }
        lloyd.iterations += 1;
        let changed = lloyd.assign() + lloyd.reseed_empty();
        let objective: f64 = lloyd.nearest.iter().sum();
        let previous = lloyd.history.last().copied();
        lloyd.history.push(objective);
        let stalled = previous.is_some_and(|p: f64| p - objective <= params.tolerance * p);
        if changed == 0 || objective == 0.0 || stalled {
            break;
        }
        lloyd.update();
    }
    Clustering {
        cluster_of: lloyd.cluster_of,
        clusters: lloyd.eta,
        init_seconds,
        init_cpu_seconds,
        init_exact_distances,
        init_lowered,
        iterations: lloyd.iterations,
        objective_history: lloyd.history,
        distance_flops: lloyd.distance_flops,
        exact_distances: lloyd.exact_distances,
    }
}

/// The state of the Lloyd iterations (module docs): centres, assignment, bounds and counts.
struct Lloyd<'r> {
    residual: &'r Residual,
    width: usize,
    /// Clusters η.
    eta: usize,
    /// η × width, f64.
    centres: Vec<f64>,
    /// Per row its cluster (`u32::MAX` before the first assignment).
    cluster_of: Vec<u32>,
    /// Per row its exact f64 distance² to its centre.
    nearest: Vec<f64>,
    bounds: Bounds,
    history: Vec<f64>,
    iterations: usize,
    distance_flops: f64,
    exact_distances: usize,
}

/// One assignment's screening: the centres rounded to f32 for the product, their squared
/// norms, and the relative error bound of D̃ (module docs).
struct Screening {
    centres32: Mat<f32>,
    norms2: Vec<f64>,
    bound: f64,
}

impl<'r> Lloyd<'r> {
    /// Centres at the rows `seeds`, no row assigned yet.
    fn new(residual: &'r Residual, width: usize, seeds: &[usize]) -> Self {
        let values = &residual.values;
        let rows = residual.norms2.len();
        let centres = seeds
            .iter()
            .flat_map(|&r| {
                values[r * width..(r + 1) * width]
                    .iter()
                    .map(|&v| f64::from(v))
            })
            .collect();
        Self {
            residual,
            width,
            eta: seeds.len(),
            centres,
            cluster_of: vec![u32::MAX; rows],
            nearest: vec![0f64; rows],
            bounds: Bounds {
                upper: vec![f64::INFINITY; rows],
                lower: vec![0.0; rows],
            },
            history: Vec::new(),
            iterations: 0,
            distance_flops: 0.0,
            exact_distances: 0,
        }
    }

    fn rows(&self) -> usize {
        self.cluster_of.len()
    }

    fn row(&self, r: usize) -> &[f32] {
        &self.residual.values[r * self.width..(r + 1) * self.width]
    }

    fn centre(&self, q: u32) -> &[f64] {
        &self.centres[q as usize * self.width..(q as usize + 1) * self.width]
    }

    /// Assigns every row to its nearest centre by the exact rule; returns how many changed.
    /// Rows the bounds prove unchanged keep their centre; the exact distance to it is still
    /// computed (it is part of J). The others are screened in blocks.
    fn assign(&mut self) -> usize {
        let skip = self.keep_unchanged();
        let screened: Vec<usize> = (0..self.rows()).filter(|&r| !skip[r]).collect();
        self.exact_distances += self.rows() - screened.len();
        let screening = self.screening();
        let mut changed = 0usize;
        let mut dots = Mat::<f32>::zeros(self.eta, BLOCK_ROWS.min(self.rows()));
        let mut gathered: Vec<f32> = Vec::new();
        for chunk in screened.chunks(BLOCK_ROWS) {
            let results = self.screen_block(chunk, &screening, &mut dots, &mut gathered);
            for (&r, result) in chunk.iter().zip(results) {
                if self.cluster_of[r] != result.cluster {
                    changed += 1;
                }
                self.cluster_of[r] = result.cluster;
                self.nearest[r] = result.distance2;
                self.bounds.upper[r] = result.distance2.sqrt() * (1.0 + 1e-9);
                self.bounds.lower[r] = result.others2.max(0.0).sqrt() * (1.0 - 1e-9);
                self.exact_distances += result.evaluated;
            }
        }
        changed
    }

    /// The rows whose bounds prove their centre strictly nearest (true), with their exact
    /// distance to it and its upper bound refreshed.
    fn keep_unchanged(&mut self) -> Vec<bool> {
        let skip: Vec<bool> = (0..self.rows())
            .map(|r| {
                self.cluster_of[r] != u32::MAX
                    && self.bounds.upper[r] < self.bounds.lower[r] * (1.0 - 1e-9)
            })
            .collect();
        let this = &*self;
        let distances: Vec<(usize, f64)> = (0..this.rows())
            .into_par_iter()
            .filter(|&r| skip[r])
            .map(|r| {
                (
                    r,
                    distance2_f64(this.row(r), this.centre(this.cluster_of[r])),
                )
            })
            .collect();
        for (r, d) in distances {
            self.nearest[r] = d;
            self.bounds.upper[r] = d.sqrt() * (1.0 + 1e-9);
        }
        skip
    }

    /// The screening of the current centres.
    fn screening(&self) -> Screening {
        let (eta, width) = (self.eta, self.width);
        let eps = f64::from(f32::EPSILON) / 2.0;
        let de = width as f64 * eps;
        Screening {
            centres32: Mat::<f32>::from_fn(eta, width, |q, i| self.centres[q * width + i] as f32),
            norms2: self
                .centres
                .par_chunks(width)
                .map(|c| c.iter().map(|v| v * v).sum())
                .collect(),
            bound: 1.01 * (de / (1.0 - de) + 2.0 * eps),
        }
    }

    /// The assignments of the rows `chunk` (at most [`BLOCK_ROWS`]): their dot products with
    /// every centre by one f32 product, then the exact rule among the candidates.
    fn screen_block(
        &mut self,
        chunk: &[usize],
        screening: &Screening,
        dots: &mut Mat<f32>,
        gathered: &mut Vec<f32>,
    ) -> Vec<Screened> {
        let (values, width) = (&self.residual.values, self.width);
        let first = chunk[0];
        let block = if chunk[chunk.len() - 1] - first + 1 == chunk.len() {
            &values[first * width..(first + chunk.len()) * width]
        } else {
            gathered.clear();
            chunk
                .iter()
                .for_each(|&r| gathered.extend_from_slice(self.row(r)));
            &gathered[..]
        };
        // Cᵀ (η × d) times Xᵀ (d × rows, the row-major rows as columns): column r of the
        // product holds row r's η dot products contiguously.
        matmul(
            dots.as_mut().subcols_mut(0, chunk.len()),
            Accum::Replace,
            screening.centres32.as_ref(),
            MatRef::from_column_major_slice(block, width, chunk.len()),
            1.0,
            Par::rayon(0),
        );
        self.distance_flops += 2.0 * (chunk.len() * self.eta * width) as f64;
        let this = &*self;
        chunk
            .par_iter()
            .enumerate()
            .map(|(i, &r)| this.screen_row(r, &dots.col_as_slice(i)[..this.eta], screening))
            .collect()
    }

    /// Row `r`'s nearest centre by the exact rule, given its screening dot products `column`
    /// with every centre: the exact distance to every candidate (module docs).
    fn screen_row(&self, r: usize, column: &[f32], screening: &Screening) -> Screened {
        let xx = self.residual.norms2[r];
        let screen = |q: usize| {
            let d = xx + screening.norms2[q] - 2.0 * f64::from(column[q]);
            (d, screening.bound * (xx + screening.norms2[q]))
        };
        let upper = (0..self.eta)
            .map(|q| {
                let (d, e) = screen(q);
                d + e
            })
            .fold(f64::INFINITY, f64::min);
        let x = self.row(r);
        let mut best = (u32::MAX, f64::INFINITY);
        let mut evaluated = 0;
        for q in 0..self.eta {
            let (d, e) = screen(q);
            if d - e <= upper {
                evaluated += 1;
                let exact = distance2_f64(x, self.centre(q as u32));
                if exact < best.1 {
                    best = (q as u32, exact);
                }
            }
        }
        // A lower bound of the distance² to every other centre.
        let others = (0..self.eta)
            .filter(|&q| q != best.0 as usize)
            .map(|q| {
                let (d, e) = screen(q);
                d - e
            })
            .fold(f64::INFINITY, f64::min);
        Screened {
            cluster: best.0,
            distance2: best.1,
            others2: others,
            evaluated,
        }
    }

    /// Re-seeds every empty cluster, in index order, with the row farthest from its own
    /// centre (module docs); returns how many rows moved.
    fn reseed_empty(&mut self) -> usize {
        let mut counts = vec![0usize; self.eta];
        for &q in &self.cluster_of {
            counts[q as usize] += 1;
        }
        let mut moved = 0;
        for q in 0..self.eta {
            if counts[q] > 0 {
                continue;
            }
            let farthest = self.nearest.iter().enumerate().fold(
                None,
                |best: Option<(usize, f64)>, (r, &d)| match best {
                    Some((_, bd)) if bd >= d => best,
                    _ if d > 0.0 => Some((r, d)),
                    _ => best,
                },
            );
            if let Some((r, _)) = farthest {
                counts[self.cluster_of[r] as usize] -= 1;
                counts[q] = 1;
                self.cluster_of[r] = q as u32;
                self.nearest[r] = 0.0;
                // Its bounds refer to the old centres: screen it again.
                self.bounds.upper[r] = f64::INFINITY;
                self.bounds.lower[r] = 0.0;
                moved += 1;
            }
        }
        moved
    }

    /// Centres become the f64 means of their rows, summed in row order; the bounds follow.
    fn update(&mut self) {
        let (values, width) = (&self.residual.values, self.width);
        let previous_centres = self.centres.clone();
        let members = members_of(&self.cluster_of, self.eta);
        self.centres
            .par_chunks_mut(width)
            .zip(members.par_iter())
            .for_each(|(centre, rows_of)| {
                if rows_of.is_empty() {
                    return;
                }
                centre.fill(0.0);
                for &r in rows_of {
                    for (c, &v) in centre.iter_mut().zip(&values[r * width..(r + 1) * width]) {
                        *c += f64::from(v);
                    }
                }
                let scale = 1.0 / rows_of.len() as f64;
                centre.iter_mut().for_each(|c| *c *= scale);
            });
        self.bounds
            .moved(&previous_centres, &self.centres, width, &self.cluster_of);
    }
}

/// The rows of each cluster, in increasing order.
pub(super) fn members_of(cluster_of: &[u32], clusters: usize) -> Vec<Vec<usize>> {
    let mut members = vec![Vec::new(); clusters];
    for (r, &q) in cluster_of.iter().enumerate() {
        members[q as usize].push(r);
    }
    members
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpca::{kmeans_plus_plus, ShapeMatrix};
    use crate::math::{hash_words, unit_f32};

    /// Rows around `groups` random centres, with some exact duplicates.
    fn data(rows: usize, width: usize, groups: usize, spread: f32) -> Vec<f32> {
        (0..rows * width)
            .map(|i| {
                let (r, d) = (i / width, i % width);
                let g = (r % groups) as u64;
                let r = if r % 5 == 0 { r - r % 10 } else { r } as u64;
                10.0 * unit_f32(hash_words(&[1, g, d as u64]))
                    + spread * unit_f32(hash_words(&[2, r, d as u64]))
            })
            .collect()
    }

    #[test]
    fn pruned_initialisation_equals_the_plain_one() {
        // The last two are wider than the first sketch: the finer one runs too.
        for &(rows, width, groups, eta) in &[
            (300, 12, 7, 20),
            (200, 30, 40, 40),
            (50, 3, 2, 60),
            (400, 150, 9, 30),
            (300, 96, 40, 50),
        ] {
            let values = data(rows, width, groups, 3.0);
            let row = |r: usize| &values[r * width..(r + 1) * width];
            let plain = kmeans_plus_plus(rows, eta, 9, |a, b| distance2_f32(row(a), row(b)));
            assert_eq!(initial_centres(&values, width, eta, 9), plain);
        }
    }

    #[test]
    fn screened_assignment_is_the_exact_rule() {
        for &(rows, columns, eta) in &[(500, 8, 16), (300, 40, 9)] {
            let f = data(rows, columns * 3, 6, 8.0);
            let matrix = ShapeMatrix {
                name: "t",
                rows,
                columns,
                data: &f,
            };
            let residual = super::super::mean::residual(&matrix);
            let width = columns * 3;
            let mut params = CpcaParams::new(1, eta);
            params.max_iterations = 1;
            let got = cluster(&residual, width, &params, &AtomicBool::new(false));
            let seeds = initial_centres(&residual.values, width, eta, params.seed);
            let row = |r: usize| &residual.values[r * width..(r + 1) * width];
            let mut objective = 0.0;
            for r in 0..rows {
                let (q, d) = seeds
                    .iter()
                    .map(|&s| distance2_f32(row(r), row(s)))
                    .enumerate()
                    .fold(
                        (0, f64::INFINITY),
                        |b, (q, d)| if d < b.1 { (q, d) } else { b },
                    );
                assert_eq!(got.cluster_of[r] as usize, q, "row {r}");
                objective += d;
            }
            assert_eq!(got.objective_history, vec![objective]);
        }
    }
}
