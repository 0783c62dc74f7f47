//! Deterministic hashing: every random number in slfvk is a pure function of its inputs
//! (seed, point, direction, sample, dimension), never of entropy or thread ids (STYLE rule 8).

/// A strong 64-bit mix (SplitMix64's finaliser).
pub fn hash_u64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Hashes a sequence of words into one, order-sensitively.
pub fn hash_words(words: &[u64]) -> u64 {
    words
        .iter()
        .fold(0x243F_6A88_85A3_08D3, |h, &w| hash_u64(h ^ hash_u64(w)))
}

/// A uniform float in [0, 1) from the top 24 bits of a hash.
pub fn unit_f32(h: u64) -> f32 {
    (h >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_floats_stay_in_the_half_open_interval() {
        assert_eq!(unit_f32(0), 0.0);
        assert!(unit_f32(u64::MAX) < 1.0);
    }

    #[test]
    fn hashes_depend_on_order_and_spread_bits() {
        assert_ne!(hash_words(&[1, 2]), hash_words(&[2, 1]));
        let mean = (0..10_000u64)
            .map(|i| unit_f32(hash_u64(i)) as f64)
            .sum::<f64>()
            / 1e4;
        assert!((mean - 0.5).abs() < 0.01, "{mean}");
    }
}
