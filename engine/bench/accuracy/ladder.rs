//! The ladder: a log time axis from the draft setting to the error floor of the ground truth,
//! and the power law that extrapolates the error along it where the budget ends first.
//!
//! # Rungs
//!
//! Each rung makes one *move* from the previous one, in turn (skipping a knob at its cap):
//!
//! 1. **paths**: the glossy shapes' samples per sub-direction double (at 8 samples and s = 1,
//!    s becomes 2 with half the samples instead: the same ×2 paths, spread over sub-directions
//!    against aliasing of the direction cells), and the diffuse shapes' samples double while
//!    they are below the truth's;
//! 2. **X×Y**: the side grows by √2 (twice the texels);
//! 3. **Z×W**: W, then Z, doubles (twice the directions).
//!
//! With every move the compression grows too: η doubles (at most [`LadderCaps::clusters`] and
//! a quarter of the rows, X·Y/4) and k gains a term (at most [`LadderCaps::k`]). Compression
//! costs little next to the bake (a fraction of a second at the draft's size), and measured
//! on the built-in scene it, not the bake, limited the error of rungs that scaled η only with
//! X×Y and k only with Z×W (k = 9, η = 64 on one bake: relative RMSE 0.025 against 0.031 at
//! k = 5, η = 32).
//!
//! Every move about doubles the predicted bake time; a move that raises it by less than
//! [`MIN_STEP`] (a knob that no shape of the scene uses, e.g. Z×W without glossy shapes) is
//! merged into the next rung, so the ladder's predicted cost is strictly increasing.
//!
//! **The floor rung** is the first rung at which no knob can lower the error below what the
//! truth can resolve: every cell traces at least the truth's paths per pixel (its noise is at
//! most the truth's), and X×Y and Z×W have reached the caps ([`LadderCaps`], by default the
//! `final` preset's 128² and 64×32). Past it the measured error is the truth's own noise
//! floor, whatever the setting.
//!
//! # Extrapolation
//!
//! The measured error of a rung against a noisy truth is e² = e_lf² + f² (the light field's
//! own error and the truth's noise floor f, independent). [`fit_power_law`] fits
//! e_lf ≈ a·t^(−b) by least squares in log–log over the measured rungs whose error is clearly
//! above the floor, and [`PowerLaw::error_at`] predicts √((a·t^(−b))² + f²) at a rung's
//! predicted time.
#![forbid(unsafe_code)]

use super::sweep::Setting;

/// A rung must predict at least this factor more bake time than the one before.
pub const MIN_STEP: f64 = 1.5;
/// Rungs at most (a guard against caps that are never reached).
pub const MAX_RUNGS: usize = 40;

/// Where the ladder stops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LadderCaps {
    /// Paths per pixel of the ground truth: every cell reaches at least this many.
    pub truth_spp: u32,
    /// The planner's samples per point of diffuse shapes at `diffuse_scale` 1.
    pub diffuse_spp: u32,
    /// Largest X = Y.
    pub xy: u32,
    /// Largest Z and W.
    pub z: u32,
    pub w: u32,
    /// Largest k and η reached by the moves.
    pub k: u32,
    pub clusters: u32,
}

impl LadderCaps {
    /// The `final` preset's resolution (X×Y 128², Z×W 64×32), k up to 16 and η up to 256,
    /// and the truth's `truth_spp`.
    pub fn new(truth_spp: u32, diffuse_spp: u32) -> Self {
        Self {
            truth_spp,
            diffuse_spp,
            xy: 128,
            z: 64,
            w: 32,
            k: 16,
            clusters: 256,
        }
    }

    /// Whether `s` is the floor rung (module docs).
    pub fn at_floor(&self, s: &Setting) -> bool {
        self.paths_done(s) && s.xy >= self.xy && s.z >= self.z && s.w >= self.w
    }

    fn paths_done(&self, s: &Setting) -> bool {
        s.spp * s.s * s.s >= self.truth_spp && self.diffuse_done(s)
    }

    fn diffuse_done(&self, s: &Setting) -> bool {
        self.diffuse_spp.saturating_mul(s.diffuse_scale) >= self.truth_spp
    }
}

/// One move of the ladder applied to `s` (and the compression grown with it); `false` when
/// the knob is at its cap already (then nothing changes).
fn apply_move(which: usize, s: &mut Setting, caps: &LadderCaps) -> bool {
    let moved = move_knob(which, s, caps);
    if moved {
        let rows_cap = (s.xy * s.xy / 4).max(1);
        s.clusters = (s.clusters * 2)
            .min(caps.clusters)
            .min(rows_cap)
            .max(s.clusters);
        s.k = (s.k + 1).min(caps.k);
    }
    moved
}

/// The bake knob of move `which` ([`apply_move`]).
fn move_knob(which: usize, s: &mut Setting, caps: &LadderCaps) -> bool {
    match which {
        0 => {
            if caps.paths_done(s) {
                return false;
            }
            if s.spp * s.s * s.s < caps.truth_spp {
                if s.s == 1 && s.spp >= 8 {
                    s.s = 2;
                    s.spp /= 2;
                } else {
                    s.spp *= 2;
                }
            }
            if !caps.diffuse_done(s) {
                s.diffuse_scale *= 2;
            }
            true
        }
        1 => {
            if s.xy >= caps.xy {
                return false;
            }
            let grown = (f64::from(s.xy) * std::f64::consts::SQRT_2).round() as u32;
            s.xy = grown.clamp(s.xy + 1, caps.xy);
            true
        }
        _ => {
            if s.z >= caps.z && s.w >= caps.w {
                return false;
            }
            if s.w < caps.w && s.w * 2 <= s.z {
                s.w *= 2;
            } else if s.z < caps.z {
                s.z *= 2;
            } else {
                s.w = (s.w * 2).min(caps.w);
            }
            true
        }
    }
}

/// The rungs from `base` (the first rung) to the floor rung (the last), each predicting at
/// least [`MIN_STEP`]× the bake time of the one before by `cost` (seconds or paths: only
/// ratios matter). Stops early only at [`MAX_RUNGS`].
pub fn ladder(base: Setting, caps: &LadderCaps, cost: &dyn Fn(&Setting) -> f64) -> Vec<Setting> {
    let mut rungs = vec![base];
    let mut last_cost = cost(&base);
    let mut current = base;
    let mut turn = 0usize;
    while !caps.at_floor(&current) && rungs.len() < MAX_RUNGS {
        let mut moved = false;
        for attempt in 0..3 {
            if apply_move((turn + attempt) % 3, &mut current, caps) {
                turn = (turn + attempt + 1) % 3;
                moved = true;
                break;
            }
        }
        if !moved {
            break;
        }
        let c = cost(&current);
        if c >= MIN_STEP * last_cost || (caps.at_floor(&current) && c > last_cost) {
            rungs.push(current);
            last_cost = c;
        } else if caps.at_floor(&current) {
            // The last moves added (almost) no cost: the floor rung replaces the rung before.
            if rungs.len() > 1 {
                let last = rungs.len() - 1;
                rungs[last] = current;
            } else {
                rungs.push(current);
            }
        }
    }
    rungs
}

/// e_lf ≈ a·t^(−b) over time t, plus the truth's noise floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PowerLaw {
    pub a: f64,
    pub b: f64,
    /// The truth's noise floor (relative RMSE of a perfect light field against it).
    pub floor: f64,
    /// Rungs the fit used.
    pub points: usize,
}

impl PowerLaw {
    /// The predicted measured error at `seconds`: √((a·t^(−b))² + floor²).
    pub fn error_at(&self, seconds: f64) -> f64 {
        let own = self.a * seconds.powf(-self.b);
        (own * own + self.floor * self.floor).sqrt()
    }

    /// Seconds at which the light field's own error equals the floor (the measured error is
    /// then √2 × the floor); `None` when the error does not fall with time.
    pub fn seconds_to_floor(&self) -> Option<f64> {
        (self.b > 0.0 && self.floor > 0.0).then(|| (self.a / self.floor).powf(1.0 / self.b))
    }
}

/// Measured errors above this multiple of the floor take part in the fit (nearer the floor the
/// light field's own error is the small difference of two noisy figures).
pub const FIT_ABOVE_FLOOR: f64 = 1.2;

/// The least-squares fit of log e_lf = log a − b·log t over the `(seconds, error)` points with
/// error above [`FIT_ABOVE_FLOOR`] × `floor` (e_lf = √(e² − floor²)); `None` with fewer than two
/// such points at distinct times.
pub fn fit_power_law(points: &[(f64, f64)], floor: f64) -> Option<PowerLaw> {
    let floor = if floor.is_finite() {
        floor.max(0.0)
    } else {
        0.0
    };
    let used: Vec<(f64, f64)> = points
        .iter()
        .filter(|(t, e)| *t > 0.0 && e.is_finite() && *e > FIT_ABOVE_FLOOR * floor && *e > 0.0)
        .map(|&(t, e)| (t.ln(), (e * e - floor * floor).sqrt().ln()))
        .collect();
    let n = used.len() as f64;
    if used.len() < 2 {
        return None;
    }
    let mean_x = used.iter().map(|p| p.0).sum::<f64>() / n;
    let mean_y = used.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = used.iter().map(|p| (p.0 - mean_x).powi(2)).sum();
    if sxx <= 1e-12 {
        return None;
    }
    let sxy: f64 = used.iter().map(|p| (p.0 - mean_x) * (p.1 - mean_y)).sum();
    let slope = sxy / sxx;
    Some(PowerLaw {
        a: (mean_y - slope * mean_x).exp(),
        b: -slope,
        floor,
        points: used.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_recovers_a_known_power_law_with_and_without_a_floor() {
        for floor in [0.0, 0.01] {
            let law = PowerLaw {
                a: 0.8,
                b: 0.5,
                floor,
                points: 0,
            };
            let points: Vec<(f64, f64)> = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0]
                .iter()
                .map(|&t| (t, law.error_at(t)))
                .collect();
            let fit = fit_power_law(&points, floor).expect("six points fit");
            assert!((fit.a - 0.8).abs() < 1e-9, "{fit:?}");
            assert!((fit.b - 0.5).abs() < 1e-9, "{fit:?}");
            assert_eq!(fit.points, 6);
            assert!((fit.error_at(1000.0) - law.error_at(1000.0)).abs() < 1e-12);
        }
        let t = PowerLaw {
            a: 1.0,
            b: 0.5,
            floor: 0.01,
            points: 2,
        }
        .seconds_to_floor()
        .unwrap();
        assert!((t - 1e4).abs() < 1e-6, "{t}");
    }

    #[test]
    fn points_at_the_floor_are_left_out_and_one_point_does_not_fit() {
        let points = [(1.0, 0.5), (2.0, 0.3), (4.0, 0.0105), (8.0, 0.0099)];
        let fit = fit_power_law(&points, 0.01).unwrap();
        assert_eq!(fit.points, 2);
        assert!(fit_power_law(&points[..1], 0.01).is_none());
        assert!(fit_power_law(&[(1.0, 0.5), (1.0, 0.4)], 0.0).is_none());
    }
}
