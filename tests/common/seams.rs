//! The seam measure where two lightmap charts meet along the 3D edge x = 0, shared by the
//! offline-renderer and the lightmap-UV tests.

use glam::Vec3;

/// Root mean square.
pub fn rms(values: &[f32]) -> f32 {
    (values.iter().map(|v| v * v).sum::<f32>() / values.len().max(1) as f32).sqrt()
}

/// The seam measure along the 3D edge x = 0 between two charts, for `radiance_at(x, z)`,
/// at 16 points along the edge. A seam shows as a jump between the two sides (values at ±δ)
/// or as a line (the value at the edge departing from what the side's interior predicts: the
/// straight line through its samples one and two texels in). Per point, the seam is the
/// largest of the jump and the two departures; the local gradient is the one-texel variation
/// of the interior (the larger side). Returns (rms seam, rms variation).
pub fn chart_seam(radiance_at: &dyn Fn(f32, f32) -> Vec3, texel: f32) -> (f32, f32) {
    let delta = 1e-4;
    let (mut seams, mut variations) = (Vec::new(), Vec::new());
    for i in 0..16 {
        let z = -0.8 + 1.6 * i as f32 / 15.0;
        let side = |sign: f32| {
            let at = |texels: f32| radiance_at(sign * (delta + texels * texel), z);
            (at(0.0), at(1.0), at(2.0))
        };
        let (l0, l1, l2) = side(-1.0);
        let (r0, r1, r2) = side(1.0);
        let jump = (l0 - r0).length();
        let left_line = (l0 - (2.0 * l1 - l2)).length();
        let right_line = (r0 - (2.0 * r1 - r2)).length();
        seams.push(jump.max(left_line).max(right_line));
        variations.push((l1 - l2).length().max((r1 - r2).length()));
    }
    (rms(&seams), rms(&variations))
}
