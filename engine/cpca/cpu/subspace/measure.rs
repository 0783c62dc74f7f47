//! The measurement behind the choice of eigensolver in the Rayleigh–Ritz step (module docs
//! of [`super`]): the hand-written cyclic Jacobi against faer's self-adjoint eigensolver on
//! the p × p matrices H = Xᵀ A X that the step sees, p from 2 to 32. It prints a table and
//! asserts nothing about time; run it in release, where faer and this crate are both
//! optimised:
//!
//! `cargo test --release --lib cpca::cpu::subspace::measure -- --ignored --nocapture`
//!
//! Per class and p, over 8 seeded matrices: the residual ‖HQ − QΘ‖_F/‖H‖_F, the
//! orthogonality ‖QᵀQ − I‖_F (both summed in double-double, so the f64 rounding of the check
//! does not hide the solver's), the eigenvalue error against a double-double Jacobi of the
//! same f64 matrix, absolute (/‖H‖₂) and relative (/|λ|), all maxima, and the time per call.

use super::{matrix_of, orthonormalise, product, symmetric_eigen, Ritz};
use crate::math::hash_words;
use faer::{Mat, MatRef, Par};
use std::hint::black_box;
use std::time::Instant;

/// A double-double number: hi + lo with |lo| ≤ ulp(hi)/2 (about 32 significant digits).
#[derive(Clone, Copy, Debug, PartialEq, PartialOrd)]
struct Dd(f64, f64);

impl Dd {
    fn from(x: f64) -> Dd {
        Dd(x, 0.0)
    }
    fn renormalised(s: f64, e: f64) -> Dd {
        let hi = s + e;
        Dd(hi, e - (hi - s))
    }
    fn add(self, b: Dd) -> Dd {
        let s = self.0 + b.0;
        let bb = s - self.0;
        let e = (self.0 - (s - bb)) + (b.0 - bb);
        Dd::renormalised(s, e + self.1 + b.1)
    }
    fn neg(self) -> Dd {
        Dd(-self.0, -self.1)
    }
    fn sub(self, b: Dd) -> Dd {
        self.add(b.neg())
    }
    fn mul(self, b: Dd) -> Dd {
        let p = self.0 * b.0;
        let e = self.0.mul_add(b.0, -p);
        Dd::renormalised(p, e + (self.0 * b.1 + self.1 * b.0))
    }
    fn div(self, b: Dd) -> Dd {
        let q1 = self.0 / b.0;
        let r = self.sub(b.mul(Dd::from(q1)));
        let q2 = r.0 / b.0;
        let r = r.sub(b.mul(Dd::from(q2)));
        Dd::renormalised(q1, q2).add(Dd::from(r.0 / b.0))
    }
    fn sqrt(self) -> Dd {
        if self.0 <= 0.0 {
            return Dd::from(0.0);
        }
        let x = Dd::from(self.0.sqrt());
        x.add(self.sub(x.mul(x)).div(x.mul(Dd::from(2.0))))
    }
    fn abs(self) -> Dd {
        if self.0 < 0.0 {
            self.neg()
        } else {
            self
        }
    }
}

/// The eigenvalues of the symmetric `h`, descending, by cyclic Jacobi in double-double: the
/// reference, exact for the f64 matrix to about 1e-30·‖H‖.
fn reference_eigenvalues(h: MatRef<'_, f64>) -> Vec<f64> {
    let k = h.nrows();
    let mut a: Vec<Dd> = (0..k * k).map(|i| Dd::from(h[(i / k, i % k)])).collect();
    let norm2 = a.iter().fold(Dd::from(0.0), |s, &x| s.add(x.mul(x)));
    for _ in 0..100 {
        let mut off2 = Dd::from(0.0);
        for i in 0..k {
            for j in (0..k).filter(|&j| j != i) {
                off2 = off2.add(a[i * k + j].mul(a[i * k + j]));
            }
        }
        if off2.0 <= 1e-62 * norm2.0 {
            break;
        }
        for p in 0..k {
            for q in p + 1..k {
                let apq = a[p * k + q];
                if apq.0 == 0.0 {
                    continue;
                }
                let theta = a[q * k + q].sub(a[p * k + p]).div(apq.mul(Dd::from(2.0)));
                let root = theta.mul(theta).add(Dd::from(1.0)).sqrt();
                let mut t = Dd::from(1.0).div(theta.abs().add(root));
                if theta.0 < 0.0 {
                    t = t.neg();
                }
                let c = Dd::from(1.0).div(t.mul(t).add(Dd::from(1.0)).sqrt());
                let s = t.mul(c);
                for i in 0..k {
                    let (aip, aiq) = (a[i * k + p], a[i * k + q]);
                    a[i * k + p] = c.mul(aip).sub(s.mul(aiq));
                    a[i * k + q] = s.mul(aip).add(c.mul(aiq));
                }
                for i in 0..k {
                    let (api, aqi) = (a[p * k + i], a[q * k + i]);
                    a[p * k + i] = c.mul(api).sub(s.mul(aqi));
                    a[q * k + i] = s.mul(api).add(c.mul(aqi));
                }
            }
        }
    }
    let mut values: Vec<f64> = (0..k).map(|i| a[i * k + i].0).collect();
    values.sort_by(|a, b| b.total_cmp(a));
    values
}

/// An eigensolver under test: eigenvalues descending and their eigenvectors as columns.
type Solver = fn(MatRef<'_, f64>) -> (Vec<f64>, Mat<f64>);

/// The hand-written cyclic Jacobi, sorted as the Rayleigh–Ritz step sorted it.
fn jacobi(h: MatRef<'_, f64>) -> (Vec<f64>, Mat<f64>) {
    let p = h.nrows();
    let (values, q) = jacobi_eigen((0..p * p).map(|i| h[(i / p, i % p)]).collect(), p);
    let mut order: Vec<usize> = (0..p).collect();
    order.sort_by(|&a, &b| values[b].total_cmp(&values[a]).then(a.cmp(&b)));
    (
        order.iter().map(|&e| values[e]).collect(),
        Mat::from_fn(p, p, |r, c| q[r * p + order[c]]),
    )
}

/// faer's self-adjoint eigensolver, as the Rayleigh–Ritz step calls it.
fn faer_evd(h: MatRef<'_, f64>) -> (Vec<f64>, Mat<f64>) {
    symmetric_eigen(h).expect("faer's self-adjoint eigendecomposition")
}

/// The hand-written solver the step used before faer's (module docs of [`super`]):
/// eigenvalues and eigenvectors (columns of the row-major k × k result) of the symmetric
/// row-major `a` by cyclic Jacobi rotations, until the off-diagonal part is below
/// ε·‖A‖_F (at most 64 sweeps).
fn jacobi_eigen(mut a: Vec<f64>, k: usize) -> (Vec<f64>, Vec<f64>) {
    let mut v = vec![0f64; k * k];
    for i in 0..k {
        v[i * k + i] = 1.0;
    }
    let norm: f64 = a.iter().map(|x| x * x).sum::<f64>().sqrt();
    for _ in 0..64 {
        let off: f64 = (0..k)
            .flat_map(|i| (0..k).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * k + j] * a[i * k + j])
            .sum::<f64>()
            .sqrt();
        if off <= f64::EPSILON * norm {
            break;
        }
        for p in 0..k {
            for q in p + 1..k {
                let apq = a[p * k + q];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[q * k + q] - a[p * k + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for i in 0..k {
                    let (aip, aiq) = (a[i * k + p], a[i * k + q]);
                    a[i * k + p] = c * aip - s * aiq;
                    a[i * k + q] = s * aip + c * aiq;
                    let (vip, viq) = (v[i * k + p], v[i * k + q]);
                    v[i * k + p] = c * vip - s * viq;
                    v[i * k + q] = s * vip + c * viq;
                }
                for i in 0..k {
                    let (api, aqi) = (a[p * k + i], a[q * k + i]);
                    a[p * k + i] = c * api - s * aqi;
                    a[q * k + i] = s * api + c * aqi;
                }
            }
        }
    }
    ((0..k).map(|i| a[i * k + i]).collect(), v)
}

/// Uniform in [−1, 1) from (seed, index), 53 bits.
fn uniform(seed: u64, i: u64) -> f64 {
    (hash_words(&[0xE16E_5EED, seed, i]) >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// A random orthogonal p × p matrix (Gram–Schmidt of seeded vectors).
fn orthogonal(p: usize, seed: u64) -> Mat<f64> {
    let columns = (0..p)
        .map(|t| (0..p).map(|i| uniform(seed, (t * p + i) as u64)).collect())
        .collect();
    matrix_of(&orthonormalise(columns), p)
}

/// Q diag(λ) Qᵀ for a random orthogonal Q, made exactly symmetric.
fn rotated(lambda: &[f64], seed: u64) -> Mat<f64> {
    let p = lambda.len();
    let q = orthogonal(p, seed);
    let ql = Mat::from_fn(p, p, |i, t| q[(i, t)] * lambda[t]);
    symmetric(product(ql.as_ref(), q.transpose(), Par::Seq))
}

/// The lower triangle of `h` mirrored onto the upper.
fn symmetric(mut h: Mat<f64>) -> Mat<f64> {
    for j in 0..h.ncols() {
        for i in 0..j {
            h[(i, j)] = h[(j, i)];
        }
    }
    h
}

/// p values from 10⁶ down to 10⁻⁶, log-spaced.
fn wide_range(p: usize) -> Vec<f64> {
    (0..p)
        .map(|i| 10f64.powf(6.0 - 12.0 * i as f64 / (p - 1).max(1) as f64))
        .collect()
}

/// H = Xᵀ A X after `steps` steps of the CPU's block iteration on the Gram matrix A (4p × 4p)
/// of a spectrum that decays like a radiance matrix's (0.7ᵗ, every third value repeated to
/// 1e-9): the matrices the Rayleigh–Ritz step sees, early (1 step) and late (20).
fn iterated(p: usize, seed: u64, steps: usize) -> Mat<f64> {
    let s = 4 * p;
    let lambda: Vec<f64> = (0..s)
        .map(|t| 0.7f64.powi((t - t % 3) as i32) * if t % 3 == 1 { 1.0 + 1e-9 } else { 1.0 })
        .collect();
    let v = orthogonal(s, seed);
    let vl = Mat::from_fn(s, s, |i, t| v[(i, t)] * lambda[t]);
    let a = symmetric(product(vl.as_ref(), v.transpose(), Par::Seq));
    let start = (0..p)
        .map(|t| {
            (0..s)
                .map(|i| uniform(seed ^ 0xA5, (t * s + i) as u64))
                .collect()
        })
        .collect();
    let mut x = matrix_of(&orthonormalise(start), s);
    for _ in 1..steps {
        let ax = product(a.as_ref(), x.as_ref(), Par::Seq);
        let ritz = Ritz::new(x.as_ref(), ax.as_ref(), Par::Seq).expect("Rayleigh–Ritz");
        let next = product(ax.as_ref(), ritz.rotation.as_ref(), Par::Seq);
        x = matrix_of(&orthonormalise(super::columns_of(next.as_ref())), s);
    }
    let ax = product(a.as_ref(), x.as_ref(), Par::Seq);
    let h = product(x.transpose(), ax.as_ref(), Par::Seq);
    symmetric(Mat::from_fn(p, p, |r, c| 0.5 * (h[(r, c)] + h[(c, r)])))
}

/// The test matrices of one class: (name, p, seed) → H.
struct Class {
    name: &'static str,
    make: fn(usize, u64) -> Mat<f64>,
}

fn classes() -> Vec<Class> {
    vec![
        Class {
            name: "spread (0,1], rotated",
            make: |p, seed| {
                let lambda: Vec<f64> = (0..p)
                    .map(|i| 0.5 * (1.0 + uniform(seed ^ 7, i as u64)) + 1e-3)
                    .collect();
                rotated(&lambda, seed)
            },
        },
        Class {
            name: "near-repeated (1e-9, 1e-13), rotated",
            make: |p, seed| {
                let lambda: Vec<f64> = (0..p)
                    .map(|i| 0.8f64.powi((i / 3) as i32) * [1.0, 1.0 + 1e-9, 1.0 - 1e-13][i % 3])
                    .collect();
                rotated(&lambda, seed)
            },
        },
        Class {
            name: "range 1e+6..1e-6, rotated",
            make: |p, seed| rotated(&wide_range(p), seed),
        },
        Class {
            name: "range 1e+6..1e-6, graded near-diagonal",
            make: |p, seed| {
                let lambda = wide_range(p);
                symmetric(Mat::from_fn(p, p, |i, j| {
                    let e = 1e-3 * uniform(seed, (i.max(j) * p + i.min(j)) as u64);
                    (lambda[i] * lambda[j]).sqrt() * (if i == j { 1.0 } else { e })
                }))
            },
        },
        Class {
            name: "block iteration, step 1",
            make: |p, seed| iterated(p, seed, 1),
        },
        Class {
            name: "block iteration, step 20",
            make: |p, seed| iterated(p, seed, 20),
        },
    ]
}

/// The worst figures of one solver over one class and size, and its mean time per call.
#[derive(Default)]
struct Figures {
    residual: f64,
    orthogonality: f64,
    absolute: f64,
    relative: f64,
    micros: f64,
}

/// Σ x_i y_i in double-double.
fn dd_dot(x: impl Iterator<Item = (f64, f64)>) -> Dd {
    x.fold(Dd::from(0.0), |s, (a, b)| {
        s.add(Dd::from(a).mul(Dd::from(b)))
    })
}

fn measure(solver: Solver, h: MatRef<'_, f64>, reference: &[f64], figures: &mut Figures) {
    let p = h.nrows();
    let (values, q) = solver(h);
    let (mut residual2, mut orthogonality2, mut norm2) = (0.0, 0.0, 0.0);
    for c in 0..p {
        for r in 0..p {
            let hq = dd_dot((0..p).map(|j| (h[(r, j)], q[(j, c)])));
            let d = hq.sub(Dd::from(q[(r, c)]).mul(Dd::from(values[c]))).0;
            residual2 += d * d;
            norm2 += h[(r, c)] * h[(r, c)];
            let qq = dd_dot((0..p).map(|j| (q[(j, r)], q[(j, c)])));
            let o = qq.sub(Dd::from(f64::from(u8::from(r == c)))).0;
            orthogonality2 += o * o;
        }
    }
    let scale = reference.iter().fold(0f64, |m, v| m.max(v.abs()));
    for (v, r) in values.iter().zip(reference) {
        figures.absolute = figures.absolute.max((v - r).abs() / scale);
        figures.relative = figures.relative.max((v - r).abs() / r.abs());
    }
    figures.residual = figures.residual.max((residual2 / norm2).sqrt());
    figures.orthogonality = figures.orthogonality.max(orthogonality2.sqrt());
    let repeats = (20_000 / (p * p)).max(20);
    let started = Instant::now();
    for _ in 0..repeats {
        black_box(solver(black_box(h)));
    }
    figures.micros += started.elapsed().as_secs_f64() * 1e6 / repeats as f64;
}

#[test]
#[ignore = "a measurement: prints a table, run in release (module docs)"]
fn eigensolvers_on_rayleigh_ritz_matrices() {
    const SEEDS: u64 = 8;
    let solvers: [(&str, Solver); 2] = [("jacobi", jacobi), ("faer", faer_evd)];
    println!(
        "| matrices | p | solver | ‖HQ−QΘ‖/‖H‖ | ‖QᵀQ−I‖ | max|Δλ|/‖H‖ | max|Δλ|/|λ| | µs/call |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for class in classes() {
        for p in [2, 4, 8, 16, 32] {
            let mut figures: Vec<Figures> = solvers.iter().map(|_| Figures::default()).collect();
            for seed in 0..SEEDS {
                let h = (class.make)(p, seed);
                let reference = reference_eigenvalues(h.as_ref());
                for ((_, solver), f) in solvers.iter().zip(&mut figures) {
                    measure(*solver, h.as_ref(), &reference, f);
                }
            }
            for ((name, _), f) in solvers.iter().zip(&figures) {
                println!(
                    "| {} | {p} | {name} | {:.1e} | {:.1e} | {:.1e} | {:.1e} | {:.2} |",
                    class.name,
                    f.residual,
                    f.orthogonality,
                    f.absolute,
                    f.relative,
                    f.micros / SEEDS as f64
                );
            }
        }
    }
}
