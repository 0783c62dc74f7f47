//! Caustic paths and what the bake does about them (issue 15 item 2).
//!
//! # The problem
//! A diffuse point lit through a glossy surface (a wall → a metal sphere of roughness 0.15 →
//! the small area light: D→G→L) gets that light only from the rare BSDF samples that bounce
//! off the sphere into the light; next-event estimation at the sphere is nearly useless (its
//! lobe is narrow). Such a sample is worth hundreds of times the cell's mean, so a cell of 64
//! paths shows a coloured speckle wherever one lands. `tests/caustics.rs` attributes each wall
//! cell's mean and variance to [`PathEvent`]s through a [`PathObserver`] (BENCHMARKS.md,
//! "Caustics").
//!
//! # The remedies ([`CausticRemedy`]), both biased, never used by the reference renderer
//! - The clamp ([`CausticRemedy::clamp`] = c): each sample's *indirect* part (light that
//!   reached the point through ≥ 1 other scattering vertex, [`PathEvent::vertices`] ≥ 2) is
//!   scaled down so its luminance is at most B = c × a robust estimate of the cell from its own
//!   samples: the mean luminance of their totals without the ⌈n/32⌉ largest
//!   ([`clamped_sum`], [`trimmed_mean_luminance`]). Direct light (emission, one-vertex NEE and
//!   BSDF hits) is never touched. B is a function of the cell's samples only, so the result is
//!   deterministic; in an adaptive bake each batch clamps its own samples. Bias: the cell
//!   loses exactly Σᵢ (Yᵢ − B)₊ / n of luminance over its samples' indirect luminances Yᵢ
//!   (what [`clamped_sum`] reports); cells whose samples all lie within c × the trimmed mean
//!   lose nothing (the furnace at albedo 0.8 loses 0.000% at c = 16, `tests/caustics.rs`);
//!   cells lit mostly by rare caustic paths lose most (cornell-metal's ceiling around the
//!   light, where the spheres focus it: BENCHMARKS.md).
//! - Regularisation ([`CausticRemedy::regularize`] = r): path regularisation (Kaplanyan &
//!   Dachsbacher 2013, with a fixed width): a glossy vertex reached after a diffuse one shades
//!   with roughness at least r, so NEE at the sphere finds the light and D→G→L paths carry
//!   smaller, commoner values. It blurs caustics and the walls' reflections in glossy shapes.
//!
//! # The default: both
//! Measured on the walls of `tests/data/scenes/cornell-metal.gltf` at `preview` against a
//! 2 048-path reference (BENCHMARKS.md "Caustics"): plain path tracing 30.8% relative RMSE and
//! 522 speckles; regularisation at 0.6 alone 10.2% but 110 speckles; the clamp alone removes
//! the ceiling's real caustic (−65% to −83% there); regularisation at
//! [`DEFAULT_REGULARIZE_ROUGHNESS`] then the clamp at [`DEFAULT_CLAMP_FACTOR`]: 10.2%, 3
//! speckles, the walls 2.9% darker, at the same cost per path. The planner picks it where
//! caustic paths exist (`bake::plan`'s effects).

use glam::Vec3;

/// Roughness from which a vertex counts as diffuse for caustics (the planner's
/// `DIFFUSE_ROUGHNESS`, 0.6, where a GGX lobe is broad enough for NEE to find a light).
pub const GLOSSY_ROUGHNESS: f32 = 0.6;

/// The default clamp: 16 × the cell's trimmed mean (chosen by measurement with
/// regularisation, BENCHMARKS.md "Caustics": lower factors remove more of the ceiling's real
/// caustic, higher ones leave speckles).
pub const DEFAULT_CLAMP_FACTOR: f32 = 16.0;

/// The default regularisation width: glossy vertices after a diffuse one shade at roughness
/// ≥ 0.6 ([`GLOSSY_ROUGHNESS`]).
pub const DEFAULT_REGULARIZE_ROUGHNESS: f32 = GLOSSY_ROUGHNESS;

/// What the bake does about caustic paths (module docs): either remedy, both, or neither.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CausticRemedy {
    /// Clamp each sample's indirect part at this factor × the cell's trimmed mean.
    pub clamp: Option<f32>,
    /// Glossy vertices after a diffuse one shade at roughness ≥ this.
    pub regularize: Option<f32>,
}

impl CausticRemedy {
    /// Plain path tracing.
    pub const OFF: CausticRemedy = CausticRemedy {
        clamp: None,
        regularize: None,
    };

    /// Whether neither remedy is on.
    pub fn is_off(&self) -> bool {
        self.clamp.is_none() && self.regularize.is_none()
    }

    /// The words this remedy adds to a bake's settings hash: none when off, so a bake without
    /// a remedy keeps its key.
    pub fn hash_words(&self) -> Vec<u64> {
        let word = |tag: u64, v: Option<f32>| v.map(|v| [tag, u64::from(v.to_bits())]);
        word(0xca05_0001, self.clamp)
            .into_iter()
            .chain(word(0xca05_0002, self.regularize))
            .flatten()
            .collect()
    }
}

impl std::fmt::Display for CausticRemedy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut parts = Vec::new();
        if let Some(r) = self.regularize {
            parts.push(format!(
                "regularise glossy vertices after a diffuse one to roughness ≥ {r}"
            ));
        }
        if let Some(c) = self.clamp {
            parts.push(format!(
                "clamp indirect light at {c} × the cell's trimmed mean"
            ));
        }
        if parts.is_empty() {
            write!(f, "off")
        } else {
            write!(f, "{}", parts.join(", then "))
        }
    }
}

/// How a term of a path's estimate reached it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Via {
    /// The estimate's own point emits.
    Emission,
    /// A BSDF-sampled ray hit an emitter (MIS-weighted).
    BsdfHit,
    /// Next-event estimation (a light sample, MIS-weighted).
    LightSample,
    /// A BSDF-sampled ray left the scene and saw the environment.
    Escape,
}

/// One term of a path's estimate: how the light got there and through which vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PathEvent {
    /// Scattering vertices between the light and the estimate, the estimate's point included
    /// (0: the point's own emission; 1: direct light).
    pub vertices: u32,
    /// Bit i set: scattering vertex i (0 = the estimate's point) is glossy
    /// ([`is_glossy_vertex`]); vertices past 64 are not recorded.
    pub glossy: u64,
    pub via: Via,
}

impl PathEvent {
    /// Whether the term is indirect light (reached the point through another vertex).
    pub fn is_indirect(&self) -> bool {
        self.vertices >= 2
    }

    /// The signature read from the point to the light: `D`/`G` per scattering vertex, then
    /// `L` (`E` for the point's emission), with how the light was reached, e.g.
    /// `D→G→L bsdf`, `D→D→L nee`.
    pub fn signature(&self) -> String {
        if self.vertices == 0 {
            return "E (own emission)".into();
        }
        let mut s = String::new();
        for i in 0..self.vertices {
            let glossy = i < 64 && self.glossy & (1 << i) != 0;
            s.push(if glossy { 'G' } else { 'D' });
            s.push('→');
        }
        let end = match self.via {
            Via::Emission => "E",
            Via::BsdfHit => "L bsdf",
            Via::LightSample => "L nee",
            Via::Escape => "env bsdf",
        };
        s + end
    }
}

/// Whether a vertex with these BSDF parameters is glossy for caustics: a specular layer
/// (metallic, specular or transmission factor non-zero) of roughness below
/// [`GLOSSY_ROUGHNESS`].
pub fn is_glossy_vertex(p: &super::brdf::BsdfParams) -> bool {
    (p.metallic > 0.0 || p.specular > 0.0 || p.transmission > 0.0) && p.roughness < GLOSSY_ROUGHNESS
}

/// Sees every term the integrator adds to an estimate. The bake's hot path uses `()`, which
/// sees nothing (and compiles to nothing).
pub trait PathObserver {
    fn term(&mut self, event: PathEvent, value: Vec3);
}

impl PathObserver for () {
    #[inline(always)]
    fn term(&mut self, _: PathEvent, _: Vec3) {}
}

/// Sums the indirect terms of one estimate ([`PathEvent::is_indirect`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct IndirectPart(pub Vec3);

impl PathObserver for IndirectPart {
    fn term(&mut self, event: PathEvent, value: Vec3) {
        if event.is_indirect() {
            self.0 += value;
        }
    }
}

/// One path sample of a cell: its whole estimate and the indirect part of it.
#[derive(Clone, Copy, Debug, Default)]
pub struct CellSample {
    pub total: Vec3,
    pub indirect: Vec3,
}

/// Rec. 709 luminance.
pub fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// The clamp's robust estimate of a cell: the mean luminance of `samples`' totals without
/// their ⌈n/32⌉ largest (so one rare caustic sample among 16 to 32 does not raise its own
/// bound); 0 for fewer than 2 samples.
pub fn trimmed_mean_luminance(samples: &[CellSample]) -> f32 {
    let n = samples.len();
    if n < 2 {
        return 0.0;
    }
    let drop = n.div_ceil(32);
    let mut y: Vec<f32> = samples.iter().map(|s| luminance(s.total)).collect();
    y.sort_by(f32::total_cmp);
    let kept = &y[..n - drop];
    kept.iter().map(|&v| f64::from(v)).sum::<f64>() as f32 / kept.len() as f32
}

/// The sum of `samples` with each indirect part clamped at `factor` × the cell's trimmed mean
/// (module docs), and the luminance the clamp removed. A sample under the bound contributes
/// its total unchanged, so a cell that nothing clamps sums exactly as without the clamp.
pub fn clamped_sum(samples: &[CellSample], factor: f32) -> (Vec3, f32) {
    let bound = factor * trimmed_mean_luminance(samples);
    let mut sum = Vec3::ZERO;
    let mut removed = 0.0;
    for s in samples {
        let y = luminance(s.indirect);
        if samples.len() >= 2 && y > bound {
            let kept = s.indirect * (bound / y);
            sum += s.total - s.indirect + kept;
            removed += y - bound;
        } else {
            sum += s.total;
        }
    }
    (sum, removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(total: f32, indirect: f32) -> CellSample {
        CellSample {
            total: Vec3::splat(total),
            indirect: Vec3::splat(indirect),
        }
    }

    #[test]
    fn a_rare_large_indirect_sample_is_clamped_to_the_bound_and_direct_light_is_kept() {
        let mut samples = vec![sample(1.0, 0.5); 31];
        samples.push(sample(101.0, 100.0));
        // Trimmed mean drops the one largest: 1.0; bound 4.0 on the indirect part.
        let (sum, removed) = clamped_sum(&samples, 4.0);
        assert!((sum.x - (31.0 + 1.0 + 4.0)).abs() < 1e-4, "{sum}");
        assert!((removed - 96.0).abs() < 1e-3, "{removed}");
    }

    #[test]
    fn samples_within_the_bound_sum_exactly_as_unclamped() {
        let samples: Vec<CellSample> = (0..64)
            .map(|i| sample(1.0 + (i % 7) as f32 * 0.1, 0.3 + (i % 5) as f32 * 0.05))
            .collect();
        let plain = samples.iter().fold(Vec3::ZERO, |a, s| a + s.total);
        assert_eq!(clamped_sum(&samples, 4.0), (plain, 0.0));
    }

    #[test]
    fn signatures_read_from_the_point_to_the_light() {
        let e = PathEvent {
            vertices: 2,
            glossy: 0b10,
            via: Via::BsdfHit,
        };
        assert_eq!(e.signature(), "D→G→L bsdf");
        assert!(e.is_indirect());
        let direct = PathEvent {
            vertices: 1,
            glossy: 0,
            via: Via::LightSample,
        };
        assert_eq!(direct.signature(), "D→L nee");
        assert!(!direct.is_indirect());
    }
}
