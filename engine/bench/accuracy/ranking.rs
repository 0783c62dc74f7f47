//! The two judgements `report.md` is built on, as pure functions of (time, error) pairs so they
//! can be checked on points with known answers:
//!
//! - [`pareto_front`]: the points no other point beats in both time and error;
//! - [`rank_steps`]: per knob, the best move away from the base point: the most error removed
//!   per added second among the moves that cost time, and the largest gain among those that
//!   cost none (at most [`FREE_FRACTION`] of the base point's time more).
//!
//! Gains are dB of error removed, 20·log10(error before / error after); gains of at most
//! [`MIN_GAIN_DB`] are noise and never ranked.
#![forbid(unsafe_code)]

/// What a point costs and how wrong it is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tradeoff {
    /// Seconds (bake + compression + one frame).
    pub seconds: f64,
    /// Image relative RMSE against the ground truth.
    pub error: f64,
}

/// Error reductions at or below this (dB of relative RMSE) are treated as noise.
pub const MIN_GAIN_DB: f64 = 0.1;
/// Extra time up to this fraction of the base point's time counts as no extra time (the
/// compression and frame times of a few milliseconds vary by more between runs).
pub const FREE_FRACTION: f64 = 0.05;

/// The indices of the points no other point beats, i.e. is at least as good in both time and
/// error and better in one; ordered by time (equal times keep their input order). Equal points
/// do not beat each other, so both stay on the front; a NaN compares as neither better nor
/// worse.
pub fn pareto_front(points: &[Tradeoff]) -> Vec<usize> {
    let beats = |b: &Tradeoff, a: &Tradeoff| {
        b.seconds <= a.seconds && b.error <= a.error && (b.seconds < a.seconds || b.error < a.error)
    };
    let mut front: Vec<usize> = (0..points.len())
        .filter(|&i| !points.iter().any(|b| beats(b, &points[i])))
        .collect();
    front.sort_by(|&a, &b| points[a].seconds.total_cmp(&points[b].seconds));
    front
}

/// dB of error removed going from `from` to `to`.
pub fn gain_db(from: &Tradeoff, to: &Tradeoff) -> f64 {
    20.0 * (from.error / to.error).log10()
}

/// A move from the base point to another point by changing one knob.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// The knob changed (a sweep name: `spp`, `s`, `xy`, `zw`, `k`, `eta`, …).
    pub knob: &'static str,
    /// The caller's index of the point moved to.
    pub point: usize,
    pub tradeoff: Tradeoff,
}

/// A ranked move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    pub knob: &'static str,
    /// The caller's index of the point moved to.
    pub point: usize,
    /// dB of error removed over the base.
    pub gain_db: f64,
    /// `gain_db` per second of extra time; infinite for a free move.
    pub db_per_second: f64,
}

/// The ranking of `candidates` (moves away from `base`): per knob, its paid move with the most
/// dB per second and its free move with the largest gain (moves that remove at most
/// [`MIN_GAIN_DB`] are left out). Returns (paid, best dB per second first; free, largest gain
/// first); among equal figures the knob seen first in `candidates` comes first, and within a
/// knob the first of equal candidates wins.
pub fn rank_steps(base: Tradeoff, candidates: &[Candidate]) -> (Vec<Step>, Vec<Step>) {
    let slack = FREE_FRACTION * base.seconds;
    let mut knobs: Vec<&'static str> = Vec::new();
    for c in candidates {
        if !knobs.contains(&c.knob) {
            knobs.push(c.knob);
        }
    }
    let (mut paid, mut free) = (Vec::new(), Vec::new());
    for knob in knobs {
        let (mut best_paid, mut best_free): (Option<Step>, Option<Step>) = (None, None);
        for c in candidates.iter().filter(|c| c.knob == knob) {
            let gain = gain_db(&base, &c.tradeoff);
            if gain.is_nan() || gain <= MIN_GAIN_DB {
                continue;
            }
            let extra = c.tradeoff.seconds - base.seconds;
            let is_free = extra <= slack;
            let step = Step {
                knob,
                point: c.point,
                gain_db: gain,
                db_per_second: if is_free { f64::INFINITY } else { gain / extra },
            };
            if is_free {
                if best_free.is_none_or(|b| gain > b.gain_db) {
                    best_free = Some(step);
                }
            } else if best_paid.is_none_or(|b| step.db_per_second > b.db_per_second) {
                best_paid = Some(step);
            }
        }
        paid.extend(best_paid);
        free.extend(best_free);
    }
    paid.sort_by(|a, b| b.db_per_second.total_cmp(&a.db_per_second));
    free.sort_by(|a, b| b.gain_db.total_cmp(&a.gain_db));
    (paid, free)
}
