//! The compressed surface light field of one shape, as compression produces it and the
//! `.slf` file, the lookup and the renderers consume it. Layouts (all f32, row-major, RGB
//! innermost): `mean` m×3; `cluster_of` m; `surface` m×k×3 (point, term, channel); `view`
//! η×n×k×3 (cluster, direction, term, channel). k = 0 is a mean-only shape (η = 1, every
//! point in cluster 0, `surface` and `view` empty): its residual after the mean is zero.

/// A compressed shape (layouts in the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Compressed {
    pub rows: usize,
    pub columns: usize,
    pub terms: usize,
    /// Clusters actually used (≤ the requested η).
    pub clusters: usize,
    pub mean: Vec<f32>,
    pub cluster_of: Vec<u32>,
    pub surface: Vec<f32>,
    pub view: Vec<f32>,
}

impl Compressed {
    /// The reconstruction of point `row`, direction `column` (RGB), with the first `terms`
    /// terms (≤ k).
    pub fn reconstruct(&self, row: usize, column: usize, terms: usize) -> [f32; 3] {
        let k = self.terms;
        let cluster = self.cluster_of[row] as usize;
        std::array::from_fn(|c| {
            let mut v = self.mean[row * 3 + c];
            for t in 0..terms.min(k) {
                v += self.surface[(row * k + t) * 3 + c]
                    * self.view[((cluster * self.columns + column) * k + t) * 3 + c];
            }
            v
        })
    }

    /// Seed Eq. 2.5 memory in bytes for `bytes_per_value` (4 for f32, 2 for f16): U, V, μ
    /// (RGB) and χ (one 4-byte id per point; none for a mean-only shape, whose ids are all 0).
    pub fn memory_bytes(&self, bytes_per_value: usize) -> usize {
        let ids = if self.terms == 0 {
            0
        } else {
            self.cluster_of.len()
        };
        (self.surface.len() + self.view.len() + self.mean.len()) * bytes_per_value + ids * 4
    }
}
