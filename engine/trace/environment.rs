//! Sampling the environment for next-event estimation.
//!
//! A uniform environment is sampled uniformly over the sphere (pdf 1/4π). A map is sampled by
//! a 2D piecewise-constant distribution over its texels (pbrt-v4's `PiecewiseConstant2D`):
//! texel (x, y) is chosen with probability ∝ luminance × sin θ at its row's centre, so the
//! texels near the poles, which cover less solid angle, are chosen less; a point uniform in
//! the texel then maps to a direction, and the solid-angle pdf is the (u, v) density divided
//! by the Jacobian 2π² sin θ. Texels of zero luminance are never chosen, and their pdf is 0,
//! which BSDF sampling (MIS) covers.

use crate::math::latlong_direction;
use crate::scene::{Environment, EnvironmentMap};
use glam::Vec3;
use std::f32::consts::PI;

/// A direction towards the environment and its solid-angle pdf.
#[derive(Clone, Copy, Debug)]
pub struct EnvSample {
    /// Unit direction from the shading point towards the environment.
    pub wi: Vec3,
    /// `Le(wi)`.
    pub radiance: Vec3,
    /// Solid-angle pdf of `wi`, > 0.
    pub pdf: f32,
}

/// The sampler of one scene's environment.
pub struct EnvSampler {
    environment: Environment,
    /// Per-texel distribution of a map (`None` for a uniform environment).
    map: Option<MapDistribution>,
}

/// Cumulative distributions of a map: rows (marginal), then texels within each row.
struct MapDistribution {
    width: usize,
    height: usize,
    /// `height` entries, the last exactly 1 (unless every texel is black).
    marginal: Vec<f32>,
    /// `width × height`: per row, the cumulative share of each texel, the last 1.
    conditional: Vec<f32>,
    /// Probability of each texel.
    probability: Vec<f32>,
}

fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// Cumulative sums of `w` normalised to end in exactly 1, and the total (0: all zero).
/// Summed in f64 in index order, so the result does not depend on anything but `w`.
fn cumulative(w: &[f64]) -> (Vec<f32>, f64) {
    let total: f64 = w.iter().sum();
    let mut acc = 0.0;
    let mut cdf: Vec<f32> = w
        .iter()
        .map(|x| {
            acc += x;
            if total > 0.0 {
                (acc / total) as f32
            } else {
                0.0
            }
        })
        .collect();
    if let (Some(last), true) = (cdf.last_mut(), total > 0.0) {
        *last = 1.0;
    }
    (cdf, total)
}

/// The index `u` falls in and where in that interval (0..1).
fn invert(cdf: &[f32], u: f32) -> (usize, f32) {
    let i = cdf.partition_point(|&c| c <= u).min(cdf.len() - 1);
    let lo = if i == 0 { 0.0 } else { cdf[i - 1] };
    let width = cdf[i] - lo;
    let t = if width > 0.0 {
        ((u - lo) / width).clamp(0.0, 1.0 - f32::EPSILON)
    } else {
        0.5
    };
    (i, t)
}

impl MapDistribution {
    fn new(map: &EnvironmentMap) -> Self {
        let (width, height) = (map.width as usize, map.height as usize);
        let weight = |x: usize, y: usize| {
            let sin_theta = (PI * (y as f32 + 0.5) / height as f32).sin();
            f64::from(luminance(map.texels[y * width + x]).max(0.0) * sin_theta)
        };
        let mut conditional = Vec::with_capacity(width * height);
        let mut row_totals = Vec::with_capacity(height);
        for y in 0..height {
            let row: Vec<f64> = (0..width).map(|x| weight(x, y)).collect();
            let (cdf, total) = cumulative(&row);
            conditional.extend(cdf);
            row_totals.push(total);
        }
        let (marginal, total) = cumulative(&row_totals);
        let probability = (0..width * height)
            .map(|i| {
                if total > 0.0 {
                    (weight(i % width, i / width) / total) as f32
                } else {
                    0.0
                }
            })
            .collect();
        Self {
            width,
            height,
            marginal,
            conditional,
            probability,
        }
    }

    /// The solid-angle pdf of a direction in texel `i` at polar angle θ = π·v.
    fn pdf(&self, i: usize, v: f32) -> f32 {
        let sin_theta = (PI * v).sin();
        if sin_theta <= 0.0 {
            return 0.0;
        }
        self.probability[i] * (self.width * self.height) as f32 / (2.0 * PI * PI * sin_theta)
    }
}

impl EnvSampler {
    pub fn new(environment: &Environment) -> Self {
        let map = match environment {
            Environment::Uniform(_) => None,
            Environment::Map(m) => Some(MapDistribution::new(m)),
        };
        Self {
            environment: environment.clone(),
            map,
        }
    }

    /// `Le(dir)` for an escaping ray of unit direction `dir`.
    pub fn radiance(&self, dir: Vec3) -> Vec3 {
        self.environment.radiance(dir)
    }

    /// A mean radiance (luminance over the sphere), for the light picker's power estimate.
    pub fn mean_luminance(&self) -> f32 {
        match &self.environment {
            Environment::Uniform(l) => luminance(*l),
            Environment::Map(m) => {
                let h = m.height as usize;
                let w = m.width as usize;
                let sum: f64 = (0..w * h)
                    .map(|i| {
                        let sin_theta = (PI * ((i / w) as f32 + 0.5) / h as f32).sin();
                        f64::from(luminance(m.texels[i]) * sin_theta)
                    })
                    .sum();
                // ∫ sin θ dθ dφ over the sphere is 4π; each texel spans (π/h)(2π/w).
                (sum * f64::from(2.0 * PI * PI) / (w * h) as f64 / f64::from(4.0 * PI)) as f32
            }
        }
    }

    /// A direction drawn from `u` (uniform in [0, 1)²) with its radiance and pdf; `None` where
    /// the environment is black there.
    pub fn sample(&self, u: [f32; 2]) -> Option<EnvSample> {
        let (wi, pdf) = match &self.map {
            None => {
                let z = 1.0 - 2.0 * u[0];
                let r = (1.0 - z * z).max(0.0).sqrt();
                let phi = 2.0 * PI * u[1];
                (Vec3::new(r * phi.cos(), z, r * phi.sin()), 0.25 / PI)
            }
            Some(d) => {
                let (y, ty) = invert(&d.marginal, u[0]);
                let row = &d.conditional[y * d.width..(y + 1) * d.width];
                let (x, tx) = invert(row, u[1]);
                let (uu, vv) = (
                    (x as f32 + tx) / d.width as f32,
                    (y as f32 + ty) / d.height as f32,
                );
                let pdf = d.pdf(y * d.width + x, vv);
                (latlong_direction(2.0 * uu, vv), pdf)
            }
        };
        let radiance = self.radiance(wi);
        (pdf > 0.0 && pdf.is_finite() && radiance != Vec3::ZERO).then_some(EnvSample {
            wi,
            radiance,
            pdf,
        })
    }

    /// The solid-angle pdf with which [`Self::sample`] produces `dir`.
    pub fn pdf(&self, dir: Vec3) -> f32 {
        match (&self.map, &self.environment) {
            (Some(d), Environment::Map(m)) => {
                let (x, y) = m.texel_of(dir);
                let v = dir.y.clamp(-1.0, 1.0).acos() / PI;
                d.pdf(y * d.width + x, v)
            }
            _ => 0.25 / PI,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{hash_words, unit_f32, Frame};

    fn u(i: u64, dim: u64) -> f32 {
        unit_f32(hash_words(&[i, dim]))
    }

    /// A direction drawn uniformly over the sphere (pdf 1/4π).
    fn uniform_sphere(u: [f32; 2], frame: &Frame) -> Vec3 {
        let z = 1.0 - 2.0 * u[0];
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = 2.0 * PI * u[1];
        frame.to_world(Vec3::new(r * phi.cos(), r * phi.sin(), z))
    }

    fn map(width: u32, height: u32) -> Environment {
        // A bright spot on a dim, coloured background: the case importance sampling is for.
        let texels = (0..width * height)
            .map(|i| {
                let (x, y) = (i % width, i / width);
                if x == width / 3 && y == height / 4 {
                    Vec3::new(400.0, 300.0, 200.0)
                } else {
                    Vec3::new(0.2, 0.3, 0.5) * (1.0 + (x as f32 * 0.7).sin() * 0.5)
                }
            })
            .collect();
        Environment::Map(EnvironmentMap::new("test".into(), width, height, texels, 1.0).unwrap())
    }

    #[test]
    fn the_pdf_integrates_to_one_and_matches_the_sampled_density() {
        let env = map(16, 8);
        let sampler = EnvSampler::new(&env);
        // ∫ pdf dω by a uniform-sphere Monte Carlo estimate.
        let n = 200_000;
        let frame = Frame::from_normal(Vec3::Y);
        let mut sum = 0.0f64;
        for i in 0..n {
            let wi = uniform_sphere([u(i, 0), u(i, 1)], &frame);
            sum += f64::from(sampler.pdf(wi)) * 4.0 * f64::from(PI);
        }
        let integral = sum / n as f64;
        assert!((integral - 1.0).abs() < 0.02, "∫ pdf dω = {integral}");
        for i in 0..1000 {
            let s = sampler.sample([u(i, 2), u(i, 3)]).unwrap();
            let again = sampler.pdf(s.wi);
            assert!(
                (s.pdf - again).abs() <= 1e-3 * s.pdf,
                "{} vs {again}",
                s.pdf
            );
        }
    }

    /// E = ∫ Le(ω) max(0, n·ω) dω two ways: importance-sampled and uniform over the sphere.
    /// Same answer within noise; the importance-sampled one has the lower variance.
    #[test]
    fn importance_sampling_agrees_with_uniform_sampling_and_has_lower_variance() {
        let env = map(32, 16);
        let sampler = EnvSampler::new(&env);
        let n = Vec3::new(0.3, 0.8, -0.5).normalize();
        let frame = Frame::from_normal(n);
        let count = 100_000u64;
        let stats = |f: &dyn Fn(u64) -> f64| {
            let (mut s, mut s2) = (0.0, 0.0);
            for i in 0..count {
                let x = f(i);
                s += x;
                s2 += x * x;
            }
            let mean = s / count as f64;
            (mean, (s2 / count as f64 - mean * mean).max(0.0))
        };
        let (importance, var_i) = stats(&|i| {
            sampler.sample([u(i, 4), u(i, 5)]).map_or(0.0, |s| {
                f64::from(luminance(s.radiance) * n.dot(s.wi).max(0.0) / s.pdf)
            })
        });
        let (uniform, var_u) = stats(&|i| {
            let wi = uniform_sphere([u(i, 6), u(i, 7)], &frame);
            f64::from(luminance(env.radiance(wi)) * n.dot(wi).max(0.0)) * 4.0 * f64::from(PI)
        });
        let sigma = ((var_i + var_u) / count as f64).sqrt();
        assert!(
            (importance - uniform).abs() < 4.0 * sigma,
            "importance {importance} vs uniform {uniform} (σ {sigma})"
        );
        assert!(
            var_i < 0.5 * var_u,
            "variance: importance {var_i}, uniform {var_u}"
        );
        eprintln!("E = {importance:.4} (importance, variance {var_i:.3}) vs {uniform:.4} (uniform, variance {var_u:.3})");
    }
}
