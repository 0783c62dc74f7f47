//! The low-discrepancy sampler: padded, Owen-scrambled 2D Sobol points (Burley 2020,
//! "Practical Hash-based Owen Scrambling"; pbrt-v4's `PaddedSobolSampler`).
//!
//! Each pair of dimensions is the first two Sobol dimensions — a (0,2)-sequence, so every
//! power-of-two prefix of samples is stratified in 2D — with its sample index shuffled and its
//! values nested-uniform scrambled by hashes of the sequence seed and the dimension. The seed
//! is a pure function of (bake seed, shape, point, direction) chosen by the caller, so every
//! number is a pure function of (seed, point, direction, sample index, dimension) and the bake
//! does not depend on the thread count (STYLE rule 8).

use crate::math::hash_words;

/// Generator of the second Sobol dimension (primitive polynomial x + 1): v_k = v_{k−1} ^
/// (v_{k−1} >> 1), v_0 = 2^31.
const SOBOL_DIM1: [u32; 32] = {
    let mut v = [0u32; 32];
    v[0] = 1 << 31;
    let mut k = 1;
    while k < 32 {
        v[k] = v[k - 1] ^ (v[k - 1] >> 1);
        k += 1;
    }
    v
};

/// The first two Sobol dimensions of `index` as 32-bit fixed point.
fn sobol_2d(index: u32) -> (u32, u32) {
    let x = index.reverse_bits();
    let mut y = 0;
    let mut i = index;
    let mut k = 0;
    while i != 0 {
        if i & 1 != 0 {
            y ^= SOBOL_DIM1[k];
        }
        i >>= 1;
        k += 1;
    }
    (x, y)
}

/// Laine–Karras style hash permutation used by Burley's nested uniform scramble (applied to
/// bit-reversed values, so it only ever flips a bit based on lower-order bits).
fn laine_karras_permutation(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// Nested uniform (Owen) scramble of a 32-bit fixed-point value.
fn owen_scramble(x: u32, seed: u32) -> u32 {
    laine_karras_permutation(x.reverse_bits(), seed).reverse_bits()
}

fn to_unit(x: u32) -> f32 {
    // 24 significant bits: the largest value stays below 1.
    (x >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// The samples of one sequence (one point, one direction): call [`Sampler::start`] per sample
/// index, then draw dimensions in a fixed order.
#[derive(Clone, Debug)]
pub struct Sampler {
    seed: u64,
    index: u32,
    dimension: u32,
}

impl Sampler {
    /// A sequence for `seed` (hash the bake seed with the point and direction ids).
    pub fn new(seed: u64) -> Self {
        Self {
            seed,
            index: 0,
            dimension: 0,
        }
    }

    /// Starts sample `index` of the sequence at dimension 0.
    pub fn start(&mut self, index: u32) {
        self.index = index;
        self.dimension = 0;
    }

    /// The next two dimensions of the current sample, in [0, 1)².
    pub fn next_2d(&mut self) -> [f32; 2] {
        let h = hash_words(&[self.seed, u64::from(self.dimension)]);
        self.dimension += 2;
        let shuffled = owen_scramble(self.index, h as u32);
        let (x, y) = sobol_2d(shuffled);
        [
            to_unit(owen_scramble(x, (h >> 32) as u32)),
            to_unit(owen_scramble(y, (h >> 16) as u32 ^ 0x5bd1_e995)),
        ]
    }

    /// The next dimension of the current sample, in [0, 1).
    pub fn next_1d(&mut self) -> f32 {
        self.next_2d()[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unscrambled_sobol_prefixes_are_stratified() {
        // (0,2)-sequence: the first 2^m points put exactly one point in every elementary
        // interval of area 2^-m, e.g. a 4×4 grid for m = 4.
        for m in [2u32, 4, 6] {
            let n = 1u32 << m;
            let side = 1u32 << (m / 2);
            let mut cells = vec![0; (side * side) as usize];
            for i in 0..n {
                let (x, y) = sobol_2d(i);
                let cx = ((u64::from(x) * u64::from(side)) >> 32) as u32;
                let cy = ((u64::from(y) * u64::from(side)) >> 32) as u32;
                cells[(cy * side + cx) as usize] += 1;
            }
            assert!(cells.iter().all(|&c| c == 1), "m = {m}: {cells:?}");
        }
    }

    #[test]
    fn scrambled_samples_stay_stratified_and_in_range() {
        let mut sampler = Sampler::new(12345);
        let n = 64;
        let mut cells = vec![0; n];
        for i in 0..n as u32 {
            sampler.start(i);
            let [x, y] = sampler.next_2d();
            assert!((0.0..1.0).contains(&x) && (0.0..1.0).contains(&y));
            cells[(y * 8.0) as usize * 8 + (x * 8.0) as usize] += 1;
        }
        assert!(cells.iter().all(|&c| c == 1), "{cells:?}");
    }

    #[test]
    fn sequences_are_pure_functions_of_seed_index_and_dimension() {
        let draw = |seed, index| {
            let mut s = Sampler::new(seed);
            s.start(index);
            [s.next_2d(), s.next_2d()]
        };
        assert_eq!(draw(7, 3), draw(7, 3));
        assert_ne!(draw(7, 3), draw(8, 3));
        assert_ne!(
            draw(7, 3)[0],
            draw(7, 3)[1],
            "dimension pairs are decorrelated"
        );
    }

    #[test]
    fn estimates_converge_faster_than_random() {
        // ∫∫ x·y = 1/4 over the unit square with 256 samples: error well below 1/√256 · σ.
        let mut s = Sampler::new(99);
        let n = 256;
        let mean: f64 = (0..n)
            .map(|i| {
                s.start(i);
                let [x, y] = s.next_2d();
                f64::from(x * y)
            })
            .sum::<f64>()
            / f64::from(n);
        assert!((mean - 0.25).abs() < 2e-3, "{mean}");
    }
}
