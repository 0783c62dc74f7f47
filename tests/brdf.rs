//! Statistical and property tests of the glTF BSDF (`slfvk::trace::brdf`): pdf normalisation,
//! chi-square goodness of fit of `sample` against `pdf` (as pbrt-v4 and Mitsuba 3 test their
//! BSDFs), sample/eval/pdf consistency, reciprocity, white-furnace energy bounds and robustness
//! at extreme parameters. Every random number is a hash of (test, case, index, dimension).

use std::f32::consts::PI;

use glam::Vec3;
use slfvk::math::{hash_words, unit_f32};
use slfvk::trace::brdf::{Bsdf, BsdfParams};

/// `u ∈ [0, 1)³` for sample `i` of case `case` of test `test`.
fn uniform3(test: u64, case: u64, i: u64) -> [f32; 3] {
    std::array::from_fn(|d| unit_f32(hash_words(&[test, case, i, d as u64])))
}

/// The unit direction at polar angle `theta` and azimuth `phi` (local frame).
fn direction(theta: f32, phi: f32) -> Vec3 {
    Vec3::new(
        theta.sin() * phi.cos(),
        theta.sin() * phi.sin(),
        theta.cos(),
    )
}

fn params(base: f32, metallic: f32, roughness: f32, transmission: f32) -> BsdfParams {
    BsdfParams {
        base_color: Vec3::new(base, base * 0.8, base * 0.5),
        metallic,
        roughness,
        transmission,
        ..BsdfParams::default()
    }
}

/// Named cases with moderate roughness (α ≥ 0.06) that a grid can integrate.
fn smooth_enough_cases() -> Vec<(&'static str, BsdfParams, Vec3)> {
    vec![
        (
            "rough metal",
            params(0.9, 1.0, 0.8, 0.0),
            direction(0.5, 0.3),
        ),
        (
            "glossy metal",
            params(0.9, 1.0, 0.25, 0.0),
            direction(0.9, 1.0),
        ),
        (
            "dielectric",
            params(0.8, 0.0, 0.5, 0.0),
            direction(0.35, 2.0),
        ),
        (
            "half metal",
            params(0.6, 0.5, 0.4, 0.0),
            direction(0.7, 4.0),
        ),
        (
            "transmissive",
            params(0.9, 0.0, 0.4, 1.0),
            direction(0.8, 0.0),
        ),
        (
            "half transmissive",
            params(0.9, 0.0, 0.6, 0.5),
            direction(0.2, 5.0),
        ),
        (
            "grazing dielectric",
            params(0.8, 0.0, 0.5, 0.0),
            direction(1.48, 0.7),
        ),
        (
            "grazing metal",
            params(0.9, 1.0, 0.6, 0.0),
            direction(1.5, 0.0),
        ),
        (
            "back side transmissive",
            params(0.7, 0.0, 0.5, 0.7),
            -direction(0.6, 1.0),
        ),
        (
            "ior 1 white specular, normal incidence",
            BsdfParams {
                ior: 1.0,
                metallic: 0.0,
                roughness: 0.6,
                ..BsdfParams::default()
            },
            Vec3::Z,
        ),
    ]
}

/// `∫ g dω` over the sphere by the midpoint rule on an `n × 2n` grid in (θ, φ).
fn integrate_sphere(n: usize, g: impl Fn(Vec3) -> f64) -> f64 {
    let (dtheta, dphi) = (PI / n as f32, PI / n as f32);
    let mut sum = 0.0;
    for i in 0..n {
        let theta = (i as f32 + 0.5) * dtheta;
        let area = (theta.sin() * dtheta * dphi) as f64;
        for j in 0..2 * n {
            sum += g(direction(theta, (j as f32 + 0.5) * dphi)) * area;
        }
    }
    sum
}

#[test]
fn pdf_integrates_to_the_probability_that_sample_succeeds() {
    // Tolerance: grid error (≤ 1e-3 at 600 × 1200 for α ≥ 0.06) + 4σ of the success fraction
    // over 200 000 samples (σ ≤ 1.2e-3).
    for (case, (name, p, wo)) in smooth_enough_cases().into_iter().enumerate() {
        let bsdf = Bsdf::new(&p);
        let integral = integrate_sphere(600, |wi| bsdf.pdf(wo, wi) as f64);
        let n = 200_000;
        let successes = (0..n)
            .filter(|&i| bsdf.sample(wo, uniform3(1, case as u64, i)).is_some())
            .count();
        let success = successes as f64 / n as f64;
        let sigma = (success * (1.0 - success) / n as f64).sqrt();
        let tolerance = 1e-3 + 4.0 * sigma;
        assert!(
            (integral - success).abs() < tolerance,
            "{name}: ∫pdf = {integral}, success fraction = {success} (tolerance {tolerance})"
        );
    }
    // A Lambertian BSDF never fails: ∫pdf = 1.
    let lambert = Bsdf::new(&BsdfParams {
        metallic: 0.0,
        specular: 0.0,
        ..BsdfParams::default()
    });
    let integral = integrate_sphere(600, |wi| lambert.pdf(direction(0.4, 0.0), wi) as f64);
    assert!((integral - 1.0).abs() < 1e-4, "Lambert: ∫pdf = {integral}");
}

/// Bins in (cos θ ∈ [−1, 1], φ ∈ [0, 2π)) for the chi-square test.
const COS_BINS: usize = 20;
const PHI_BINS: usize = 40;
/// Midpoint sub-grid per bin (uniform in θ and φ) for the expected counts.
const SUB: usize = 12;

fn bin_of(wi: Vec3) -> usize {
    let c = (((wi.z + 1.0) * 0.5 * COS_BINS as f32) as usize).min(COS_BINS - 1);
    let phi = wi.y.atan2(wi.x).rem_euclid(2.0 * PI);
    let f = ((phi / (2.0 * PI) * PHI_BINS as f32) as usize).min(PHI_BINS - 1);
    c * PHI_BINS + f
}

/// `∫_bin pdf dω` for every bin.
fn expected_fractions(bsdf: &Bsdf, wo: Vec3) -> Vec<f64> {
    let mut out = vec![0.0; COS_BINS * PHI_BINS];
    for c in 0..COS_BINS {
        let cos_lo = -1.0 + 2.0 * c as f32 / COS_BINS as f32;
        let cos_hi = -1.0 + 2.0 * (c + 1) as f32 / COS_BINS as f32;
        let (theta_hi, theta_lo) = (
            cos_lo.clamp(-1.0, 1.0).acos(),
            cos_hi.clamp(-1.0, 1.0).acos(),
        );
        let dtheta = (theta_hi - theta_lo) / SUB as f32;
        for f in 0..PHI_BINS {
            let dphi = 2.0 * PI / (PHI_BINS * SUB) as f32;
            let phi0 = 2.0 * PI * f as f32 / PHI_BINS as f32;
            let mut sum = 0.0;
            for a in 0..SUB {
                let theta = theta_lo + (a as f32 + 0.5) * dtheta;
                for b in 0..SUB {
                    let wi = direction(theta, phi0 + (b as f32 + 0.5) * dphi);
                    sum += (bsdf.pdf(wo, wi) * theta.sin() * dtheta * dphi) as f64;
                }
            }
            out[c * PHI_BINS + f] = sum;
        }
    }
    out
}

/// The upper tail `P(X ≥ x)` of χ²(k), by the Wilson–Hilferty normal approximation (accurate
/// to ~1e-3 for k ≥ 30, as here) and the Abramowitz–Stegun 7.1.26 erfc.
fn chi_square_p_value(x: f64, k: f64) -> f64 {
    let z = ((x / k).cbrt() - (1.0 - 2.0 / (9.0 * k))) / (2.0 / (9.0 * k)).sqrt();
    0.5 * erfc(z / std::f64::consts::SQRT_2)
}

fn erfc(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let e = poly * (-x * x).exp();
    if x >= 0.0 {
        e
    } else {
        2.0 - e
    }
}

/// The chi-square statistic and degrees of freedom of observed vs expected counts, pooling
/// bins with an expected count below 5 (and the "sample failed" cell) as Mitsuba does.
fn chi_square(observed: &[u64], expected: &[f64]) -> (f64, f64) {
    let (mut statistic, mut cells) = (0.0, 0usize);
    let (mut pooled_observed, mut pooled_expected) = (0.0, 0.0);
    for (&o, &e) in observed.iter().zip(expected) {
        if e < 5.0 {
            pooled_observed += o as f64;
            pooled_expected += e;
        } else {
            statistic += (o as f64 - e).powi(2) / e;
            cells += 1;
        }
    }
    if pooled_expected >= 5.0 {
        statistic += (pooled_observed - pooled_expected).powi(2) / pooled_expected;
        cells += 1;
    } else {
        assert!(
            pooled_observed <= 10.0,
            "{pooled_observed} samples where pdf ≈ 0"
        );
    }
    (statistic, (cells - 1) as f64)
}

#[test]
fn chi_square_sample_matches_pdf() {
    // 400 000 samples per case; reject when p < 1e-3 (10 cases: family-wise ≈ 1 %).
    let n = 400_000u64;
    for (case, (name, p, wo)) in smooth_enough_cases().into_iter().enumerate() {
        let bsdf = Bsdf::new(&p);
        let mut observed = vec![0u64; COS_BINS * PHI_BINS + 1];
        for i in 0..n {
            match bsdf.sample(wo, uniform3(2, case as u64, i)) {
                Some(s) => observed[bin_of(s.wi)] += 1,
                None => observed[COS_BINS * PHI_BINS] += 1,
            }
        }
        let mut expected: Vec<f64> = expected_fractions(&bsdf, wo)
            .iter()
            .map(|f| f * n as f64)
            .collect();
        let covered: f64 = expected.iter().sum();
        expected.push((n as f64 - covered).max(0.0));
        let (statistic, dof) = chi_square(&observed, &expected);
        let p_value = chi_square_p_value(statistic, dof);
        assert!(
            p_value > 1e-3,
            "{name}: χ² = {statistic:.1} with {dof} dof, p = {p_value:.2e}"
        );
    }
}

/// Parameter sets from mirror-smooth to rough, for the checks that need no grid.
fn all_roughness_cases() -> Vec<BsdfParams> {
    let mut cases = Vec::new();
    for roughness in [0.0, 0.02, 0.1, 0.3, 0.6, 1.0] {
        for (metallic, transmission) in [(1.0, 0.0), (0.0, 0.0), (0.0, 1.0), (0.3, 0.5)] {
            cases.push(params(0.9, metallic, roughness, transmission));
        }
    }
    cases
}

#[test]
fn sample_weight_is_eval_over_pdf() {
    for (case, p) in all_roughness_cases().into_iter().enumerate() {
        let bsdf = Bsdf::new(&p);
        for i in 0..2000u64 {
            let [a, b, _] = uniform3(3, case as u64, i);
            let wo = direction((a * 0.999).acos(), 2.0 * PI * b);
            let Some(s) = bsdf.sample(wo, uniform3(4, case as u64, i)) else {
                continue;
            };
            let pdf = bsdf.pdf(wo, s.wi);
            assert!(
                (pdf - s.pdf).abs() <= 1e-5 * pdf,
                "{p:?}: pdf {pdf} vs {}",
                s.pdf
            );
            let expected = bsdf.eval(wo, s.wi) / pdf;
            let error = (s.weight - expected).abs().max_element();
            assert!(
                error <= 1e-5 * expected.max_element().max(1.0),
                "{p:?}: {s:?} vs {expected:?}"
            );
            assert!((s.wi.length() - 1.0).abs() < 1e-5);
        }
    }
}

#[test]
fn reflection_and_transmission_are_reciprocal() {
    for (case, p) in all_roughness_cases().into_iter().enumerate() {
        let bsdf = Bsdf::new(&p);
        for i in 0..2000u64 {
            let [a, b, c] = uniform3(5, case as u64, i);
            let [d, _, _] = uniform3(6, case as u64, i);
            let wo = direction((a * 0.999 + 0.0005).acos(), 2.0 * PI * b);
            let mut wi = direction((c * 0.999 + 0.0005).acos(), 2.0 * PI * d);
            if i % 2 == 1 {
                wi.z = -wi.z; // transmission
            }
            let f_oi = bsdf.eval(wo, wi) / wi.z.abs();
            let f_io = bsdf.eval(wi, wo) / wo.z.abs();
            let error = (f_oi - f_io).abs().max_element();
            assert!(
                error <= 1e-4 * f_oi.max_element().max(1e-3),
                "{p:?} {wo} {wi}: {f_oi} vs {f_io}"
            );
        }
    }
}

/// `∫ f |cos θi| dωi` at `wo` by importance sampling (mean and standard error per channel).
fn directional_albedo(bsdf: &Bsdf, wo: Vec3, case: u64, n: u64) -> (Vec3, Vec3) {
    let (mut sum, mut sum2) = (Vec3::ZERO, Vec3::ZERO);
    for i in 0..n {
        if let Some(s) = bsdf.sample(wo, uniform3(7, case, i)) {
            sum += s.weight;
            sum2 += s.weight * s.weight;
        }
    }
    let mean = sum / n as f32;
    let variance = (sum2 / n as f32 - mean * mean).max(Vec3::ZERO);
    (mean, (variance / n as f32).powf(0.5))
}

#[test]
fn white_furnace_never_gains_energy() {
    // Albedo ≤ 1 + 0.01 + 4σ for base colour 1, every wo and roughness; an opaque white
    // dielectric keeps |albedo − 1| ≤ 0.02 (albedo scaling), a smooth white metal ≥ 0.97.
    let mut case = 0;
    for roughness in [0.0, 0.05, 0.2, 0.4, 0.7, 1.0] {
        for (metallic, transmission) in [(1.0, 0.0), (0.0, 0.0), (0.0, 1.0), (0.5, 0.5)] {
            let p = BsdfParams {
                base_color: Vec3::ONE,
                metallic,
                roughness,
                transmission,
                ..BsdfParams::default()
            };
            let bsdf = Bsdf::new(&p);
            for mu in [1.0f32, 0.7, 0.4, 0.15, 0.03] {
                case += 1;
                let wo = Vec3::new((1.0 - mu * mu).sqrt(), 0.0, mu);
                let (albedo, sigma) = directional_albedo(&bsdf, wo, case, 40_000);
                let bound = 1.01 + 4.0 * sigma.max_element();
                assert!(
                    albedo.max_element() <= bound,
                    "{p:?} μ {mu}: albedo {albedo} > {bound}"
                );
                if metallic == 0.0 && transmission == 0.0 {
                    let error = (albedo - Vec3::ONE).abs().max_element();
                    assert!(
                        error <= 0.02 + 4.0 * sigma.max_element(),
                        "{p:?} μ {mu}: {albedo}"
                    );
                }
                if metallic == 1.0 && roughness <= 0.05 && mu >= 0.15 {
                    assert!(albedo.min_element() >= 0.97, "{p:?} μ {mu}: {albedo}");
                }
            }
        }
    }
}

#[test]
fn lambert_albedo_is_exactly_the_base_colour() {
    let base = Vec3::new(0.75, 0.3, 0.05);
    let bsdf = Bsdf::new(&BsdfParams {
        base_color: base,
        metallic: 0.0,
        specular: 0.0,
        ..BsdfParams::default()
    });
    assert!(bsdf.is_diffuse_only());
    assert!((bsdf.albedo_estimate() - base).abs().max_element() < 1e-6);
    let wo = direction(1.2, 0.4);
    for i in 0..1000 {
        let s = bsdf
            .sample(wo, uniform3(8, 0, i))
            .expect("the cosine lobe never fails");
        assert!((s.weight - base).abs().max_element() < 1e-6, "{s:?}");
    }
    let albedo = integrate_sphere(400, |wi| bsdf.eval(wo, wi).x as f64);
    assert!((albedo - base.x as f64).abs() < 1e-4, "{albedo}");
}

#[test]
fn albedo_estimate_matches_the_mean_directional_albedo() {
    // Opaque cases: the estimate is the cosine-weighted mean over wo of the directional albedo
    // (8 μ strata, sampled); tolerance 0.02.
    for (case, p) in [
        params(0.9, 1.0, 0.3, 0.0),
        params(0.8, 0.0, 0.5, 0.0),
        params(0.5, 0.4, 0.9, 0.0),
    ]
    .into_iter()
    .enumerate()
    {
        let bsdf = Bsdf::new(&p);
        let strata = 16;
        let mut mean = Vec3::ZERO;
        for k in 0..strata {
            // μ² uniform ⇔ μ distributed as 2μ dμ.
            let mu = ((k as f32 + 0.5) / strata as f32).sqrt();
            let wo = Vec3::new((1.0 - mu * mu).sqrt(), 0.0, mu);
            mean +=
                directional_albedo(&bsdf, wo, 100 + case as u64 * 32 + k, 20_000).0 / strata as f32;
        }
        let error = (mean - bsdf.albedo_estimate()).abs().max_element();
        assert!(
            error < 0.02,
            "{p:?}: sampled {mean}, estimate {}",
            bsdf.albedo_estimate()
        );
    }
}

#[test]
fn no_nan_or_inf_at_extremes() {
    let directions: Vec<Vec3> = [1.0f32, 0.5, 1e-4, 1e-7, 0.0, -1e-7, -1e-4, -0.5, -1.0]
        .iter()
        .flat_map(|&z| {
            let s = (1.0 - z * z).max(0.0).sqrt();
            [Vec3::new(s, 0.0, z), Vec3::new(-s * 0.6, s * 0.8, z)]
        })
        .collect();
    let us = [0.0f32, 0.5, 1.0 - f32::EPSILON / 2.0];
    let mut checked = 0u64;
    for base in [0.0f32, 1.0] {
        for metallic in [0.0f32, 0.5, 1.0] {
            for roughness in [0.0f32, 1e-4, 0.5, 1.0, f32::NAN] {
                for ior in [1.0f32, 1.5, 3.0, f32::INFINITY] {
                    for specular in [0.0f32, 1.0] {
                        for specular_color in [0.0f32, 1.0, 1e3] {
                            for transmission in [0.0f32, 1.0] {
                                let p = BsdfParams {
                                    base_color: Vec3::splat(base),
                                    metallic,
                                    roughness,
                                    ior,
                                    specular,
                                    specular_color: Vec3::splat(specular_color),
                                    transmission,
                                };
                                checked += check_finite(&Bsdf::new(&p), &directions, &us);
                            }
                        }
                    }
                }
            }
        }
    }
    assert!(checked > 1000, "only {checked} samples came back");
}

/// Asserts eval, pdf and sample are finite and non-negative; returns the number of samples.
fn check_finite(bsdf: &Bsdf, directions: &[Vec3], us: &[f32]) -> u64 {
    let mut samples = 0;
    let estimate = bsdf.albedo_estimate();
    assert!(
        estimate.is_finite() && estimate.min_element() >= 0.0,
        "{bsdf:?}"
    );
    for &wo in directions {
        for &wi in directions {
            let f = bsdf.eval(wo, wi);
            let pdf = bsdf.pdf(wo, wi);
            assert!(
                f.is_finite() && f.min_element() >= 0.0,
                "{bsdf:?} {wo} {wi}: {f}"
            );
            assert!(pdf.is_finite() && pdf >= 0.0, "{bsdf:?} {wo} {wi}: {pdf}");
        }
        for &u0 in us {
            for &u1 in us {
                for &u2 in us {
                    if let Some(s) = bsdf.sample(wo, [u0, u1, u2]) {
                        assert!(
                            s.wi.is_finite() && (s.wi.length() - 1.0).abs() < 1e-4,
                            "{s:?}"
                        );
                        assert!(
                            s.weight.is_finite() && s.weight.min_element() >= 0.0,
                            "{s:?}"
                        );
                        assert!(s.pdf.is_finite() && s.pdf > 0.0, "{s:?}");
                        samples += 1;
                    }
                }
            }
        }
    }
    samples
}
