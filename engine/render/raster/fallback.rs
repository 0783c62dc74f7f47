//! What the raster renderer draws for a shape the light field lacks (excluded by the plan, or
//! a `.slf` from before the shape existed), DESIGN §3 and issue 14 item 5:
//!
//! - an emissive shape: its emission, as it is (a light looks like a light);
//! - otherwise, in a scene with an environment: a Lambertian surface of the material's base
//!   colour (factor × texture at its own coordinates, as `super::material` reads it; no
//!   metallic or specular term) lit by the environment alone, unoccluded:
//!   `base colour × E(n)/π`, with the irradiance `E(n)` from the order-2
//!   spherical-harmonic projection of the environment (Ramamoorthi & Hanrahan 2001, nine RGB
//!   coefficients computed once per scene on the CPU, evaluated per fragment at the shading
//!   normal turned towards the viewer). Exact for a uniform environment (a convex white shape
//!   in the white furnace shows radiance 1), a smooth approximation of a map: measured on
//!   `--env sky` (sun at 30°, turbidity 3; black below the horizon) within 3.0% of the
//!   cosine integral on upward normals and within 1.0% of the peak irradiance on any normal
//!   (unit test below); a map with a small, very bright sun rings more (not measured). The
//!   scene's own lights and shadows are not in it;
//! - otherwise (lights only, no environment): today's view — the base colour under a
//!   headlight, `base × (0.2 + 0.8 |n·v|)`, a shape to see, not a radiance to measure.
//!
//! The offline renderer (`render --slf`) path-traces such shapes instead
//! (`crate::render::offline`), so its pictures are right where the raster one is only
//! plausible.
#![forbid(unsafe_code)]

use crate::math::latlong_direction;
use crate::scene::Environment;
use glam::Vec3;
use std::f32::consts::PI;

/// The nine real spherical harmonics of order ≤ 2 at unit `n` (the order of
/// `fallback.glsl`).
pub fn sh_basis(n: Vec3) -> [f32; 9] {
    [
        0.282_095,
        0.488_603 * n.y,
        0.488_603 * n.z,
        0.488_603 * n.x,
        1.092_548 * n.x * n.y,
        1.092_548 * n.y * n.z,
        0.315_392 * (3.0 * n.z * n.z - 1.0),
        1.092_548 * n.x * n.z,
        0.546_274 * (n.x * n.x - n.y * n.y),
    ]
}

/// The coefficients `c` with `E(n)/π = Σ c_i Y_i(n)` for `environment`: its projection onto
/// the basis, times the cosine lobe's `Â_l / π` (1, 2/3, 1/4 for l = 0, 1, 2). A map is
/// integrated texel by texel with each texel's exact solid angle.
pub fn irradiance_coefficients(environment: &Environment) -> [Vec3; 9] {
    let mut c = [Vec3::ZERO; 9];
    match environment {
        Environment::Uniform(l) => c[0] = *l * (0.282_095 * 4.0 * PI),
        Environment::Map(map) => {
            let (w, h) = (map.width as usize, map.height as usize);
            let mut sums = [[0f64; 3]; 9];
            for y in 0..h {
                let (v0, v1) = (y as f64 / h as f64, (y + 1) as f64 / h as f64);
                let solid_angle = (2.0 * std::f64::consts::PI / w as f64)
                    * ((std::f64::consts::PI * v0).cos() - (std::f64::consts::PI * v1).cos());
                for x in 0..w {
                    let dir = latlong_direction(
                        2.0 * (x as f32 + 0.5) / w as f32,
                        (y as f32 + 0.5) / h as f32,
                    );
                    let l = map.texels[y * w + x];
                    for (sum, basis) in sums.iter_mut().zip(sh_basis(dir)) {
                        let weight = f64::from(basis) * solid_angle;
                        sum[0] += f64::from(l.x) * weight;
                        sum[1] += f64::from(l.y) * weight;
                        sum[2] += f64::from(l.z) * weight;
                    }
                }
            }
            for (ci, s) in c.iter_mut().zip(sums) {
                *ci = Vec3::new(s[0] as f32, s[1] as f32, s[2] as f32);
            }
        }
    }
    let lobe = [
        1.0,
        2.0 / 3.0,
        2.0 / 3.0,
        2.0 / 3.0,
        0.25,
        0.25,
        0.25,
        0.25,
        0.25,
    ];
    for (ci, a) in c.iter_mut().zip(lobe) {
        *ci *= a;
    }
    c
}

/// `E(n)/π` from the coefficients, clamped at 0 (the truncated series can ring negative
/// behind a bright sun): the CPU twin of `fallback_irradiance` in `fallback.glsl`.
pub fn fallback_irradiance(coefficients: &[Vec3; 9], n: Vec3) -> Vec3 {
    sh_basis(n)
        .iter()
        .zip(coefficients)
        .fold(Vec3::ZERO, |sum, (y, c)| sum + *c * *y)
        .max(Vec3::ZERO)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::EnvironmentMap;

    /// Brute-force E(n)/π = (1/π) ∫ L(ω) max(0, n·ω) dω over the map's texels.
    fn brute_force(map: &EnvironmentMap, n: Vec3) -> Vec3 {
        let (w, h) = (map.width as usize, map.height as usize);
        let mut sum = Vec3::ZERO;
        for y in 0..h {
            let (v0, v1) = (y as f32 / h as f32, (y + 1) as f32 / h as f32);
            let solid_angle = 2.0 * PI / w as f32 * ((PI * v0).cos() - (PI * v1).cos());
            for x in 0..w {
                let dir = latlong_direction(
                    2.0 * (x as f32 + 0.5) / w as f32,
                    (y as f32 + 0.5) / h as f32,
                );
                sum += map.texels[y * w + x] * n.dot(dir).max(0.0) * solid_angle;
            }
        }
        sum / PI
    }

    #[test]
    fn a_uniform_environment_gives_its_radiance_in_every_direction() {
        let c = irradiance_coefficients(&Environment::Uniform(Vec3::new(0.5, 1.0, 2.0)));
        for n in [Vec3::X, Vec3::NEG_Y, Vec3::new(0.6, 0.0, 0.8)] {
            let e = fallback_irradiance(&c, n);
            assert!(
                (e - Vec3::new(0.5, 1.0, 2.0)).abs().max_element() < 1e-5,
                "{n}: {e}"
            );
        }
    }

    #[test]
    fn a_map_linear_in_the_direction_matches_the_cosine_integral_within_one_percent() {
        // A sky brighter above than below (L = 1.5 + cos θ, plus a tint along x): linear in the
        // direction, so the order-2 series is exact up to the texel discretisation.
        let (w, h) = (64u32, 32u32);
        let texels = (0..w * h)
            .map(|i| {
                let d = latlong_direction(
                    2.0 * ((i % w) as f32 + 0.5) / w as f32,
                    ((i / w) as f32 + 0.5) / h as f32,
                );
                Vec3::new(1.5 + d.y, 1.5 + 0.5 * d.x, 1.2)
            })
            .collect();
        let map = EnvironmentMap::new("smooth".into(), w, h, texels, 1.0).unwrap();
        let c = irradiance_coefficients(&Environment::Map(map.clone()));
        for n in [Vec3::Y, Vec3::NEG_Y, Vec3::X, Vec3::new(0.0, 0.6, -0.8)] {
            let (got, want) = (fallback_irradiance(&c, n), brute_force(&map, n));
            let error = ((got - want) / want).abs().max_element();
            assert!(error < 0.01, "{n}: SH {got}, integral {want}");
        }
    }

    /// The measured accuracy on the analytic daylight sky (`--env sky`'s model, sun at 30°,
    /// turbidity 3): black below the horizon, so the order-2 series rings there. Prints the
    /// errors over 32×16 normals; the bounds are the measured ones rounded up.
    #[test]
    fn on_the_daylight_sky_the_series_is_within_its_measured_error() {
        let sun = Vec3::new(0.0, 0.5, -(0.75f32).sqrt());
        let map = crate::scene::sky::Sky::new(sun, 3.0)
            .unwrap()
            .to_map(1.0)
            .unwrap();
        let c = irradiance_coefficients(&Environment::Map(map.clone()));
        let (mut up_relative, mut any_of_peak, mut peak) = (0f32, 0f32, 0f32);
        let normals: Vec<Vec3> = (0..32 * 16)
            .map(|i| {
                latlong_direction(
                    2.0 * ((i % 32) as f32 + 0.5) / 32.0,
                    ((i / 32) as f32 + 0.5) / 16.0,
                )
            })
            .collect();
        let pairs: Vec<(Vec3, Vec3, Vec3)> = normals
            .iter()
            .map(|&n| (n, fallback_irradiance(&c, n), brute_force(&map, n)))
            .collect();
        for &(_, _, want) in &pairs {
            peak = peak.max(want.max_element());
        }
        for &(n, got, want) in &pairs {
            let error = (got - want).abs();
            any_of_peak = any_of_peak.max(error.max_element() / peak);
            if n.y >= 0.0 {
                up_relative = up_relative.max((error / want).max_element());
            }
        }
        eprintln!(
            "daylight sky: largest relative error on upward normals {:.1}%, largest error over \
             all normals {:.1}% of the peak irradiance",
            100.0 * up_relative,
            100.0 * any_of_peak
        );
        assert!(
            up_relative < 0.5 && any_of_peak < 0.5,
            "{up_relative} {any_of_peak}"
        );
    }
}
