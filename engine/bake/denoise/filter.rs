//! The à-trous filter of one direction cell over one shape's texels (module docs: "The
//! filter", "Noise", "Energy"): demodulate, estimate the noise, filter level by level with the
//! variance carried along, keep each chart's energy, remodulate, refill the gutter.
#![forbid(unsafe_code)]

use std::collections::BTreeMap;

use glam::Vec3;

use rayon::prelude::*;

use super::guide::{ShapeGuide, NONE, TAPS};
use super::DenoiseParams;
use crate::bake::position_map::TexelKind;

/// Rec. 709 luminance, the scalar the edge-stopping weight compares.
fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.2126, 0.7152, 0.0722))
}

/// One cell's texels as the filter sees them.
struct Cell {
    /// Demodulated radiance: the baked value over (albedo × coverage).
    value: Vec<Vec3>,
    /// Variance of the demodulated luminance.
    variance: Vec<f32>,
    /// Covered texels with some coverage: the only ones filtered and read.
    active: Vec<bool>,
}

/// Cell `column` of `data` (m·n·3 floats, row-major) filtered: its m RGB values. `relative_error`
/// is the bake's relative standard error per cell (m·n), when it has one.
pub(super) fn filter_column(
    guide: &ShapeGuide,
    data: &[f32],
    column: usize,
    relative_error: Option<&[f32]>,
    params: &DenoiseParams,
) -> Vec<Vec3> {
    let n = guide.columns();
    let raw: Vec<Vec3> = (0..guide.texels())
        .map(|t| Vec3::from_slice(&data[(t * n + column) * 3..][..3]))
        .collect();
    let coverage = guide.coverage(column);
    let modulation: Vec<Vec3> = (0..guide.texels())
        .map(|t| demodulator(guide, params, t) * coverage[t])
        .collect();
    let active: Vec<bool> = (0..guide.texels())
        .map(|t| guide.kinds[t] == TexelKind::Covered && coverage[t] > 0.0)
        .collect();
    let value: Vec<Vec3> = raw
        .iter()
        .zip(&modulation)
        .zip(&active)
        .map(|((&r, &m), &a)| if a { r / m } else { Vec3::ZERO })
        .collect();
    let errors = relative_error.map(|e| (e, n, column));
    let variance = noise_variance(guide, &value, &active, errors);
    let mut cell = Cell {
        value,
        variance,
        active,
    };
    for level in 0..params.levels {
        cell = filter_level(guide, &cell, level, params);
    }
    preserve_energy(guide, &mut cell, &raw, &modulation);
    remodulate(guide, &cell, &raw, &modulation)
}

/// Scales every chart's filtered values so that the chart's total luminance over its active
/// texels is the bake's (module docs: "Energy"): the filter's asymmetric treatment of
/// fireflies would otherwise drop their energy, where this spreads it over their chart.
fn preserve_energy(guide: &ShapeGuide, cell: &mut Cell, raw: &[Vec3], modulation: &[Vec3]) {
    let mut sums: BTreeMap<u32, (f64, f64)> = BTreeMap::new();
    for t in (0..guide.texels()).filter(|&t| cell.active[t]) {
        let entry = sums.entry(guide.charts[t]).or_default();
        entry.0 += f64::from(luminance(raw[t]));
        entry.1 += f64::from(luminance(cell.value[t] * modulation[t]));
    }
    for t in (0..guide.texels()).filter(|&t| cell.active[t]) {
        let (baked, filtered) = sums[&guide.charts[t]];
        if filtered > 0.0 && baked > 0.0 {
            cell.value[t] *= (baked / filtered) as f32;
        }
    }
}

/// What texel `t`'s radiance is divided by before filtering: its albedo, or 1 when
/// [`DenoiseParams::demodulate`] is off.
fn demodulator(guide: &ShapeGuide, params: &DenoiseParams, t: usize) -> Vec3 {
    if params.demodulate {
        guide.albedo[t]
    } else {
        Vec3::ONE
    }
}

/// The filtered values times the modulation; gutter texels take their refill source's
/// demodulated value times their own modulation; everything else keeps its baked value.
fn remodulate(guide: &ShapeGuide, cell: &Cell, raw: &[Vec3], modulation: &[Vec3]) -> Vec<Vec3> {
    (0..guide.texels())
        .map(|t| {
            if cell.active[t] {
                return cell.value[t] * modulation[t];
            }
            let source = guide.refill[t];
            if guide.kinds[t] == TexelKind::Gutter && source != NONE {
                let source = source as usize;
                if cell.active[source] {
                    return cell.value[source] * modulation[t];
                }
            }
            raw[t]
        })
        .collect()
}

/// Per texel, the variance of its demodulated luminance (module docs: "Noise"): the bake's
/// relative error when given (`errors`: the m·n relative errors, n, the column), else one
/// relative noise level for the whole cell estimated from the data; either scaled by the
/// larger of the texel's luminance and its 3×3 same-chart median.
fn noise_variance(
    guide: &ShapeGuide,
    value: &[Vec3],
    active: &[bool],
    errors: Option<(&[f32], usize, usize)>,
) -> Vec<f32> {
    let luma: Vec<f32> = value.iter().map(|&v| luminance(v)).collect();
    let global = match errors {
        Some(_) => 0.0,
        None => relative_noise(guide, &luma, active),
    };
    (0..guide.texels())
        .map(|t| {
            if !active[t] {
                return 0.0;
            }
            let relative = match errors {
                Some((e, n, column)) => e.get(t * n + column).copied().unwrap_or(0.0).max(0.0),
                None => global,
            };
            let level = luma[t].max(local_median(guide, &luma, active, t));
            (relative * level).powi(2)
        })
        .collect()
}

/// The median luminance of the active same-chart texels in `t`'s 3×3 neighbourhood.
fn local_median(guide: &ShapeGuide, luma: &[f32], active: &[bool], t: usize) -> f32 {
    let mut near: Vec<f32> = neighbours(guide, active, t, 1).map(|q| luma[q]).collect();
    if near.is_empty() {
        return luma[t];
    }
    let middle = near.len() / 2;
    *near.select_nth_unstable_by(middle, f32::total_cmp).1
}

/// The active texels of `t`'s chart within Chebyshev distance `r` of it (itself included).
fn neighbours<'a>(
    guide: &'a ShapeGuide,
    active: &'a [bool],
    t: usize,
    r: i64,
) -> impl Iterator<Item = usize> + 'a {
    let (w, h) = (guide.width as i64, guide.height as i64);
    let (x, y) = ((t as i64) % w, (t as i64) / w);
    let rows = (y - r).max(0)..=(y + r).min(h - 1);
    rows.flat_map(move |ny| ((x - r).max(0)..=(x + r).min(w - 1)).map(move |nx| ny * w + nx))
        .map(|q| q as usize)
        .filter(move |&q| active[q] && guide.same_chart(t, q))
}

/// One relative noise level for a cell from its data: over active texels with at least two
/// active same-chart 4-neighbours of positive mean luminance μ, the residual
/// r = (ℓ − μ)/μ / √(1 + 1/k) (k neighbours: the residual of white noise of relative level σ
/// has that spread), and σ = 1.4826 · median |r| (the MAD, robust to edges and fireflies).
fn relative_noise(guide: &ShapeGuide, luma: &[f32], active: &[bool]) -> f32 {
    let (w, h) = (guide.width, guide.height);
    let mut residuals: Vec<f32> = (0..guide.texels())
        .filter(|&t| active[t])
        .filter_map(|t| {
            let (x, y) = (t % w, t / w);
            let four = [
                (x > 0).then(|| t - 1),
                (x + 1 < w).then(|| t + 1),
                (y > 0).then(|| t - w),
                (y + 1 < h).then(|| t + w),
            ];
            let near: Vec<f32> = four
                .into_iter()
                .flatten()
                .filter(|&q| active[q] && guide.same_chart(t, q))
                .map(|q| luma[q])
                .collect();
            let k = near.len() as f32;
            let mean = near.iter().sum::<f32>() / k.max(1.0);
            (k >= 2.0 && mean > 0.0)
                .then(|| ((luma[t] - mean) / mean).abs() / (1.0 + 1.0 / k).sqrt())
        })
        .filter(|r| r.is_finite())
        .collect();
    if residuals.is_empty() {
        return 0.0;
    }
    let middle = residuals.len() / 2;
    1.4826 * *residuals.select_nth_unstable_by(middle, f32::total_cmp).1
}

/// One à-trous level: every active texel becomes the weighted mean of the active texels of
/// its chart at the level's taps (geometric weight × edge-stopping weight on luminance), and
/// its variance Σw²σ²/(Σw)².
fn filter_level(guide: &ShapeGuide, cell: &Cell, level: u32, params: &DenoiseParams) -> Cell {
    let step = 1usize << level;
    let weights = guide.weights_of_level(level, params);
    let (value, variance): (Vec<Vec3>, Vec<f32>) = (0..guide.texels())
        .into_par_iter()
        .map(|p| filter_texel(guide, cell, &weights[p], p, step, params))
        .unzip();
    Cell {
        value,
        variance,
        active: cell.active.clone(),
    }
}

/// Texel `p`'s value and variance after one level with `weights` (its taps' geometric weights).
fn filter_texel(
    guide: &ShapeGuide,
    cell: &Cell,
    weights: &[f32; TAPS],
    p: usize,
    step: usize,
    params: &DenoiseParams,
) -> (Vec3, f32) {
    let unchanged = (cell.value[p], cell.variance[p]);
    if !cell.active[p] {
        return unchanged;
    }
    let centre = luminance(cell.value[p]);
    let scale = params.sigma_luminance * cell.variance[p].sqrt() + 1e-3 * centre.abs() + 1e-12;
    let (mut sum, mut sum_w, mut sum_var) = (Vec3::ZERO, 0f32, 0f32);
    for (tap, &geometric) in weights.iter().enumerate() {
        let Some(q) = guide.tap_texel(p, tap, step) else {
            continue;
        };
        if geometric == 0.0 || !cell.active[q] {
            continue;
        }
        let w = geometric * (-(luminance(cell.value[q]) - centre).abs() / scale).exp();
        sum += cell.value[q] * w;
        sum_w += w;
        sum_var += w * w * cell.variance[q];
    }
    if sum_w > 0.0 {
        (sum / sum_w, sum_var / (sum_w * sum_w))
    } else {
        unchanged
    }
}
