//! The analytic daylight sky of Preetham, Shirley and Smits, "A Practical Analytic Model for
//! Daylight" (SIGGRAPH 1999): luminance and chromaticity from the Perez formula
//! `F(θ, γ) = (1 + A e^{B / cos θ})(1 + C e^{Dγ} + E cos²γ)` with the paper's coefficients
//! linear in turbidity T (Appendix A.2), normalised to the zenith values of its Eq. (A.1).
//!
//! θ is a direction's angle from the zenith, γ its angle to the sun. Below the horizon the sky
//! is black (there is no ground). Luminance Y is in the paper's kcd/m², used directly as the
//! radiance unit (`--env-scale` rescales it); xyY goes to linear sRGB (Rec. 709 primaries).
//! The solar disc itself is not part of the model and not added.
//!
//! The sky is tabulated into an equirectangular [`EnvironmentMap`] of [`SKY_WIDTH`] ×
//! [`SKY_HEIGHT`] texels (each texel the value at its centre), so it is looked up and
//! importance-sampled like any other map.

use super::environment::EnvironmentMap;
use crate::math::latlong_direction;
use anyhow::{ensure, Result};
use glam::Vec3;
use std::f32::consts::FRAC_PI_2;

/// Width of the tabulated sky (1.4° per texel).
pub const SKY_WIDTH: u32 = 256;
/// Height of the tabulated sky.
pub const SKY_HEIGHT: u32 = 128;

/// Perez coefficients A–E as `[slope, offset]` in turbidity, for Y, x and y (Appendix A.2).
const PEREZ_Y: [[f32; 2]; 5] = [
    [0.1787, -1.4630],
    [-0.3554, 0.4275],
    [-0.0227, 5.3251],
    [0.1206, -2.5771],
    [-0.0670, 0.3703],
];
const PEREZ_X: [[f32; 2]; 5] = [
    [-0.0193, -0.2592],
    [-0.0665, 0.0008],
    [-0.0004, 0.2125],
    [-0.0641, -0.8989],
    [-0.0033, 0.0452],
];
const PEREZ_YC: [[f32; 2]; 5] = [
    [-0.0167, -0.2608],
    [-0.0950, 0.0092],
    [-0.0079, 0.2102],
    [-0.0441, -1.6537],
    [-0.0109, 0.0529],
];
/// Zenith chromaticity: `[T², T, 1] · M · [θs³, θs², θs, 1]` (Eq. A.1).
const ZENITH_X: [[f32; 4]; 3] = [
    [0.00166, -0.00375, 0.00209, 0.0],
    [-0.02903, 0.06377, -0.03202, 0.00394],
    [0.11693, -0.21196, 0.06052, 0.25886],
];
const ZENITH_Y: [[f32; 4]; 3] = [
    [0.00275, -0.00610, 0.00317, 0.0],
    [-0.04214, 0.08970, -0.04153, 0.00516],
    [0.15346, -0.26756, 0.06670, 0.26688],
];

/// The sky of one sun position and turbidity.
#[derive(Clone, Copy, Debug)]
pub struct Sky {
    /// Unit direction towards the sun (above the horizon).
    sun: Vec3,
    /// Zenith Y, x, y.
    zenith: [f32; 3],
    /// Perez coefficients for Y, x, y.
    coefficients: [[f32; 5]; 3],
}

fn perez(c: &[f32; 5], cos_theta: f32, gamma: f32) -> f32 {
    (1.0 + c[0] * (c[1] / cos_theta).exp())
        * (1.0 + c[2] * (c[3] * gamma).exp() + c[4] * gamma.cos().powi(2))
}

fn zenith_chromaticity(m: &[[f32; 4]; 3], t: f32, theta_s: f32) -> f32 {
    let ts = [theta_s.powi(3), theta_s.powi(2), theta_s, 1.0];
    let tt = [t * t, t, 1.0];
    (0..3)
        .map(|i| tt[i] * (0..4).map(|j| m[i][j] * ts[j]).sum::<f32>())
        .sum()
}

impl Sky {
    /// The sky with the sun towards `sun` (normalised; its elevation must be ≥ 0) and
    /// turbidity `turbidity` (the model is fitted for 1.7–10; values outside are refused).
    pub fn new(sun: Vec3, turbidity: f32) -> Result<Self> {
        let sun = sun.normalize_or_zero();
        ensure!(
            sun.is_finite() && sun != Vec3::ZERO && sun.y >= 0.0,
            "sun direction {sun}: must point at or above the horizon (y ≥ 0)"
        );
        ensure!(
            (1.7..=10.0).contains(&turbidity),
            "turbidity {turbidity}: the Preetham model holds for 1.7 to 10"
        );
        let t = turbidity;
        let theta_s = sun.y.clamp(-1.0, 1.0).acos();
        let chi = (4.0 / 9.0 - t / 120.0) * (std::f32::consts::PI - 2.0 * theta_s);
        let zenith_y = (4.0453 * t - 4.9710) * chi.tan() - 0.2155 * t + 2.4192;
        let coefficients = [PEREZ_Y, PEREZ_X, PEREZ_YC].map(|p| p.map(|[a, b]| a * t + b));
        Ok(Self {
            sun,
            zenith: [
                zenith_y,
                zenith_chromaticity(&ZENITH_X, t, theta_s),
                zenith_chromaticity(&ZENITH_Y, t, theta_s),
            ],
            coefficients,
        })
    }

    /// Linear sRGB radiance towards unit direction `dir` (black below the horizon).
    pub fn radiance(&self, dir: Vec3) -> Vec3 {
        if dir.y <= 0.0 {
            return Vec3::ZERO;
        }
        let cos_theta = dir.y.max(1e-3);
        let gamma = dir.dot(self.sun).clamp(-1.0, 1.0).acos();
        let theta_s = self.sun.y.clamp(-1.0, 1.0).acos();
        let [y, x, yc] = [0, 1, 2].map(|i| {
            let c = &self.coefficients[i];
            self.zenith[i] * perez(c, cos_theta, gamma) / perez(c, 1.0, theta_s)
        });
        xyy_to_linear_srgb(x, yc, y)
    }

    /// The sky tabulated as an equirectangular map times `scale` (module docs).
    pub fn to_map(&self, scale: f32) -> Result<EnvironmentMap> {
        let texels = (0..SKY_WIDTH * SKY_HEIGHT)
            .map(|i| {
                let (x, y) = (i % SKY_WIDTH, i / SKY_WIDTH);
                self.radiance(latlong_direction(
                    2.0 * (x as f32 + 0.5) / SKY_WIDTH as f32,
                    (y as f32 + 0.5) / SKY_HEIGHT as f32,
                ))
            })
            .collect();
        let elevation = (FRAC_PI_2 - self.sun.y.acos()).to_degrees();
        EnvironmentMap::new(
            format!("sky (sun elevation {elevation:.1}°)"),
            SKY_WIDTH,
            SKY_HEIGHT,
            texels,
            scale,
        )
    }
}

/// CIE xyY → linear sRGB (D65, Rec. 709 primaries), negative components clamped to 0.
fn xyy_to_linear_srgb(x: f32, y: f32, luminance: f32) -> Vec3 {
    if y <= 0.0 || !luminance.is_finite() {
        return Vec3::ZERO;
    }
    let big_x = x * luminance / y;
    let big_z = (1.0 - x - y) * luminance / y;
    Vec3::new(
        3.2406 * big_x - 1.5372 * luminance - 0.4986 * big_z,
        -0.9689 * big_x + 1.8758 * luminance + 0.0415 * big_z,
        0.0557 * big_x - 0.2040 * luminance + 1.0570 * big_z,
    )
    .max(Vec3::ZERO)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn luminance(c: Vec3) -> f32 {
        0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
    }

    #[test]
    fn the_zenith_has_the_papers_zenith_luminance_and_the_ground_is_black() {
        let sun = Vec3::new(0.0, 0.5f32.sin(), -0.5f32.cos());
        let sky = Sky::new(sun, 3.0).unwrap();
        // Eq. A.1 by hand for T = 3, θs = π/2 − 0.5: χ = (4/9 − 1/40)(π − 2θs) = 0.41944.
        let chi: f32 = (4.0 / 9.0 - 3.0 / 120.0) * 1.0;
        let expected = (4.0453 * 3.0 - 4.9710) * chi.tan() - 0.2155 * 3.0 + 2.4192;
        let zenith = luminance(sky.radiance(Vec3::Y));
        assert!(
            (zenith - expected).abs() < 0.02 * expected,
            "zenith Y {zenith} vs {expected}"
        );
        assert_eq!(
            sky.radiance(Vec3::new(0.3, -0.2, 0.1).normalize()),
            Vec3::ZERO
        );
    }

    #[test]
    fn the_sky_is_brighter_towards_the_sun_and_symmetric_about_its_plane() {
        let sun = Vec3::new(0.6, 0.4, -0.2).normalize();
        let sky = Sky::new(sun, 4.0).unwrap();
        let at = |azimuth_sign: f32| {
            let horizontal = Vec3::new(sun.x, 0.0, sun.z).normalize();
            let side = horizontal.cross(Vec3::Y) * azimuth_sign;
            (horizontal * 0.5 + side * 0.5 + Vec3::Y * 0.4).normalize()
        };
        let (left, right) = (sky.radiance(at(1.0)), sky.radiance(at(-1.0)));
        assert!((left - right).abs().max_element() < 1e-4 * left.max_element());
        let away = Vec3::new(-sun.x, sun.y, -sun.z).normalize();
        let near_sun = (sun + Vec3::Y * 0.05).normalize();
        assert!(luminance(sky.radiance(near_sun)) > 2.0 * luminance(sky.radiance(away)));
        let map = sky.to_map(1.0).unwrap();
        assert_eq!((map.width, map.height), (SKY_WIDTH, SKY_HEIGHT));
        assert!(map
            .texels
            .iter()
            .all(|t| t.is_finite() && t.min_element() >= 0.0));
    }

    #[test]
    fn a_sun_below_the_horizon_and_turbidity_outside_the_fit_are_refused() {
        assert!(Sky::new(Vec3::new(0.0, -0.1, 1.0), 3.0).is_err());
        assert!(Sky::new(Vec3::Y, 1.0).is_err());
        assert!(Sky::new(Vec3::Y, f32::NAN).is_err());
    }
}
