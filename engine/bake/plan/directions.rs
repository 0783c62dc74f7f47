//! The direction map of a view-dependent shape and its Z×W, s and spp, from the width of its
//! lobe under the preset's budget of directions (DESIGN §4, issue 17).
//!
//! - **Map.** The paper preset keeps the seed's lat-long map (it reproduces the seed's
//!   settings). A transmissive shape sends light both ways: the seed's full-sphere lat-long map.
//!   An opaque flat shape (every normal within [`FLAT_COS`] of the first): the hemisphere map,
//!   in a tangent frame that is the same at every point, so nothing of it lies below the surface.
//!   An opaque curved shape: the reflected map, on which a highlight or a reflected room stays in
//!   the same cells from texel to texel (`math::direction`). `--map` / `extras.slf.map` win.
//! - **Budget.** The preset allows 2·W_max² directions per texel (what the seed's lat-long map
//!   at its cap of W would take); the octahedral maps spend it as N×N with N ≤ √(2·W_max²).
//! - **Lobe.** A GGX lobe of width α (= roughness²) falls to half its peak about 1.29·α from the
//!   mirror direction, so its full width at half maximum in mirror directions is ≈ 2.57·α. N is
//!   chosen so [`CELLS_PER_LOBE`] cells span it: cells of the octahedral sphere are ≈ √(4π)/N
//!   wide, of the hemisphere ≈ √(2π)/N. Three, not two: the box filter and the bilinear
//!   filtering between cells blur a peak by about a cell, and at two cells per lobe the pink
//!   sphere (roughness 0.35) kept 86% of its highlight's peak at preview (`bench highlight`).
//! - **Trade.** Where the lobe needs more than the budget gives, the reflected and hemisphere
//!   maps take up to a factor [`MAX_TRADE`] of X (and Y) and spend it on N at the same number of
//!   cells X·Y·Z·W (same bake time and memory): on these maps a texel's row varies little
//!   from its neighbours', so fewer texels cost less than coarser cells.
//! - **s and spp.** s sub-directions across a cell so [`SUBS_PER_LOBE`] of them span the
//!   lobe where a cell is wider than half of it (the box filter then sees the highlight instead
//!   of missing it between two sub-directions), else 1 (the lobe is the filter); spp so a cell
//!   keeps the preset's paths, s²·spp.
//! - **Lat-long** keeps the seed's rule: W ≈ π/(2α) rounded up to a multiple of 4, capped by
//!   the preset, Z = 2W, the preset's s and spp.
#![forbid(unsafe_code)]

use super::quality::Preset;
use crate::math::DirectionMap;
use crate::scene::Shape;

/// The cosine within which every normal of a flat shape lies of its first one (≈ 1.8°).
pub const FLAT_COS: f32 = 0.9995;
/// Cells across a lobe's full width at half maximum.
pub const CELLS_PER_LOBE: f32 = 3.0;
/// Sub-directions across it where cells are wider than half of it.
pub const SUBS_PER_LOBE: f32 = 2.0;
/// The most X (and Y) may shrink by to let N grow.
pub const MAX_TRADE: u32 = 2;
/// The fewest cells along an octahedral map's side.
const MIN_N: u32 = 8;

/// The full width at half maximum of a GGX lobe of width `alpha` in mirror directions [rad].
pub fn lobe_width(alpha: f32) -> f32 {
    2.57 * alpha
}

/// What the planner chose for a view-dependent shape's directions, with the reasons.
#[derive(Clone, Debug, PartialEq)]
pub struct DirectionChoice {
    pub map: DirectionMap,
    /// X = Y after the trade.
    pub xy: u32,
    pub z: u32,
    pub w: u32,
    pub s: u32,
    pub spp: u32,
    pub reasons: Vec<String>,
}

/// The map of `shape` (`transmissive` or not) under `preset`, or `forced` (`--map`,
/// `extras.slf.map`), and why.
pub fn choose_map(
    shape: &Shape,
    transmissive: bool,
    forced: Option<DirectionMap>,
    preset: &Preset,
) -> (DirectionMap, String) {
    if let Some(map) = forced {
        return (map, format!("{map} map (set by an override)"));
    }
    if !preset.choose_maps {
        return (
            DirectionMap::LatLong,
            "lat-long map: the preset is the seed's settings, its map too".into(),
        );
    }
    if transmissive {
        return (
            DirectionMap::LatLong,
            "lat-long map: it transmits, so light leaves both sides".into(),
        );
    }
    if is_flat(shape) {
        return (
            DirectionMap::Hemisphere,
            "hemisphere map: opaque and flat (one tangent frame, no cell below the surface)".into(),
        );
    }
    (
        DirectionMap::Reflected,
        "reflected map: opaque and curved (highlights keep their cells from texel to texel)".into(),
    )
}

/// Whether every normal of `shape` lies within [`FLAT_COS`] of its first.
fn is_flat(shape: &Shape) -> bool {
    let Some(first) = shape.normals.first() else {
        return false;
    };
    shape.normals.iter().all(|n| n.dot(*first) >= FLAT_COS)
}

/// Z×W, s and spp (and X = Y after a trade) of a shape on `map` with a lobe of `alpha`, at
/// spatial side `xy`, under `preset`.
pub fn choose_grid(map: DirectionMap, alpha: f32, xy: u32, preset: &Preset) -> DirectionChoice {
    let width = lobe_width(alpha);
    if map == DirectionMap::LatLong {
        let w = latlong_w(alpha, preset.max_w);
        return DirectionChoice {
            map,
            xy,
            z: 2 * w,
            w,
            s: preset.s,
            spp: preset.spp,
            reasons: vec![format!(
                "Z×W {}×{w} for a GGX lobe of α={alpha:.3} (preset cap W={}), s={}",
                2 * w,
                preset.max_w,
                preset.s
            )],
        };
    }
    let span = if map == DirectionMap::Reflected {
        (4.0 * std::f32::consts::PI).sqrt()
    } else {
        (2.0 * std::f32::consts::PI).sqrt()
    };
    let budget = 2 * preset.max_w * preset.max_w;
    let cap = (budget as f32).sqrt().floor() as u32;
    let need = ((CELLS_PER_LOBE * span / width).ceil() as u32).max(MIN_N);
    let mut reasons = vec![format!(
        "a GGX lobe of α={alpha:.3} is {:.1}° wide (FWHM of mirror directions): {} cells across \
         it need N={need} on the {map} map; the preset's {budget} directions per texel give \
         N≤{cap}",
        width.to_degrees(),
        CELLS_PER_LOBE
    )];
    let (xy, n) = if need <= cap {
        (xy, need)
    } else {
        let traded = round_up_4((xy as f32 * cap as f32 / need as f32).ceil() as u32)
            .max(round_up_4(xy.div_ceil(MAX_TRADE)))
            .min(xy);
        let n = ((cap as f32 * xy as f32 / traded as f32).floor() as u32).clamp(cap, need);
        if traded < xy {
            reasons.push(format!(
                "X×Y {xy}² traded for {traded}² so N can be {n} at the same X·Y·Z·W (a row \
                 varies little from its neighbours' on this map; at most {MAX_TRADE}× per side)"
            ));
        }
        (traded, n)
    };
    let cell = span / n as f32;
    let s = ((SUBS_PER_LOBE * cell / width).ceil() as u32).clamp(1, preset.s.max(1));
    let paths = preset.s * preset.s * preset.spp;
    let spp = paths.div_ceil(s * s);
    reasons.push(format!(
        "Z×W {n}×{n} ({:.1}° cells), s={s} ({}) and spp={spp}: {paths} paths per cell as the \
         preset's s={}, spp={}",
        cell.to_degrees(),
        if s == 1 {
            "a cell is at most half the lobe: the lobe filters"
        } else {
            "sub-directions across the lobe"
        },
        preset.s,
        preset.spp
    ));
    DirectionChoice {
        map,
        xy,
        z: n,
        w: n,
        s,
        spp,
        reasons,
    }
}

fn round_up_4(v: u32) -> u32 {
    v.div_ceil(4) * 4
}

/// The seed's W for a GGX lobe of `alpha`: ~π/(2α) cells so a lobe spans ≥ 2, multiple of 4,
/// capped at `max_w`.
fn latlong_w(alpha: f32, max_w: u32) -> u32 {
    let w = (std::f32::consts::PI / (2.0 * alpha)).ceil() as u32;
    (w.div_ceil(4) * 4).clamp(4, max_w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bake::plan::Quality;

    #[test]
    fn sharp_lobes_trade_texels_for_directions_at_the_same_cells() {
        let preview = Quality::Preview.settings();
        let sharp = choose_grid(DirectionMap::Reflected, 0.15f32.powi(2), 48, &preview);
        assert_eq!((sharp.xy, sharp.z, sharp.w), (24, 44, 44), "{sharp:?}");
        // No more cells than the lat-long cap at 48².
        let cells = |c: &DirectionChoice| c.xy * c.xy * c.z * c.w;
        assert!(cells(&sharp) <= 48 * 48 * 32 * 16);
        assert!(sharp.s > 1 && sharp.s * sharp.s * sharp.spp >= 9 * 4);
        let broad = choose_grid(DirectionMap::Reflected, 0.35f32.powi(2), 48, &preview);
        assert_eq!((broad.xy, broad.z, broad.s), (32, 33, 1), "{broad:?}");
        assert!(cells(&broad) <= 48 * 48 * 32 * 16);
        assert_eq!(broad.spp, 36, "the preset's paths per cell");
    }

    #[test]
    fn lat_long_keeps_the_seeds_rule() {
        let preview = Quality::Preview.settings();
        let c = choose_grid(DirectionMap::LatLong, 0.35f32.powi(2), 48, &preview);
        assert_eq!((c.xy, c.z, c.w, c.s, c.spp), (48, 32, 16, 3, 4));
    }

    #[test]
    fn broad_lobes_take_fewer_directions_than_the_budget() {
        let paper = Quality::Paper.settings();
        let c = choose_grid(DirectionMap::Hemisphere, 0.5f32.powi(2), 256, &paper);
        assert_eq!((c.xy, c.z, c.s), (256, 12, 1), "{c:?}");
    }
}
