//! f64 reductions in a fixed order that the compiler can vectorise: 8 interleaved partial sums
//! (element i goes to lane i mod 8), the lanes added in a fixed tree, the tail last. The order
//! depends only on the length, so results are identical on every thread count; a plain
//! sequential sum would be one dependent add chain (≈ 4× slower).

const LANES: usize = 8;

fn reduce(lanes: [f64; LANES], tail: f64) -> f64 {
    ((lanes[0] + lanes[4]) + (lanes[1] + lanes[5]))
        + ((lanes[2] + lanes[6]) + (lanes[3] + lanes[7]))
        + tail
}

/// Σ f(x_i, y_i) over two equally long slices.
#[inline]
fn sum_pairs<A: Copy, B: Copy>(x: &[A], y: &[B], f: impl Fn(A, B) -> f64) -> f64 {
    let n = x.len().min(y.len());
    let (x, y) = (&x[..n], &y[..n]);
    let mut lanes = [0f64; LANES];
    let body = n / LANES * LANES;
    for (xc, yc) in x[..body]
        .chunks_exact(LANES)
        .zip(y[..body].chunks_exact(LANES))
    {
        for l in 0..LANES {
            lanes[l] += f(xc[l], yc[l]);
        }
    }
    let tail = x[body..]
        .iter()
        .zip(&y[body..])
        .map(|(&a, &b)| f(a, b))
        .sum();
    reduce(lanes, tail)
}

/// Σ (x − y)² for f32 slices, in f64.
pub(super) fn distance2_f32(x: &[f32], y: &[f32]) -> f64 {
    sum_pairs(x, y, |a, b| {
        let t = f64::from(a) - f64::from(b);
        t * t
    })
}

/// Σ (x − y)² for an f32 and an f64 slice, in f64.
pub(super) fn distance2_f64(x: &[f32], y: &[f64]) -> f64 {
    sum_pairs(x, y, |a, b| {
        let t = f64::from(a) - b;
        t * t
    })
}

/// Σ x² for an f32 slice, in f64.
pub(super) fn norm2_f32(x: &[f32]) -> f64 {
    sum_pairs(x, x, |a, _| f64::from(a) * f64::from(a))
}

/// Σ x·y in f64.
pub(super) fn dot(x: &[f64], y: &[f64]) -> f64 {
    sum_pairs(x, y, |a, b| a * b)
}

#[cfg(test)]
mod tests {
    #[test]
    fn sums_match_sequential() {
        for n in [0, 1, 7, 8, 9, 100, 1027] {
            let x: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
            let y: Vec<f64> = (0..n).map(|i| (i as f64 * 0.11).cos()).collect();
            let seq: f64 = x
                .iter()
                .zip(&y)
                .map(|(&a, &b)| (f64::from(a) - b).powi(2))
                .sum();
            assert!((super::distance2_f64(&x, &y) - seq).abs() <= 1e-12 * seq.max(1.0));
        }
    }
}
