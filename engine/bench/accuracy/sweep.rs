//! The sweep: the settings of one point, the points around a base setting, and the plan that
//! fits them into a time budget.
//!
//! A [`Setting`] fixes every knob of the chain. The bake knobs (samples per direction, s,
//! X×Y, Z×W) and the compression knobs (k, η) act on the view-dependent (glossy) shapes; X×Y
//! acts on every shape, because spatial detail (the checker wall) lives on diffuse ones too.
//! View-independent shapes otherwise keep the planner's choice (one direction, k = η = 1).
//!
//! Points are one-at-a-time sweeps around the base plus a k × η grid, in priority order (the
//! cheap compression sweeps first, then the bake sweeps, the grid last), duplicates removed.
//! [`fit_budget`] walks them in that order and keeps each point whose estimated cost still
//! fits; a bake shared by several points (k, η, precision and lookup do not change the bake)
//! is paid once.
#![forbid(unsafe_code)]

use std::fmt;

/// How the light field is looked up at a surface point.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Lookup {
    /// DESIGN §3: 4 spatial neighbours, each filtered between 4 direction cells, blended.
    Interpolated,
    /// The nearest texel in its nearest direction cell (the bench's "interpolation off"; the
    /// renderers always interpolate).
    Nearest,
}

impl Lookup {
    pub fn name(self) -> &'static str {
        match self {
            Lookup::Interpolated => "bilinear",
            Lookup::Nearest => "nearest",
        }
    }
}

/// The bake knobs of a [`Setting`]: points with equal keys share one bake.
pub type BakeKey = [u32; 7];

/// Every knob of one point of the sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Setting {
    /// Path samples per sub-direction of a glossy shape.
    pub spp: u32,
    /// Super-sampling: s×s sub-directions per direction cell.
    pub s: u32,
    /// X = Y, spatial samples per side (every shape).
    pub xy: u32,
    /// Direction grid Z×W of glossy shapes.
    pub z: u32,
    pub w: u32,
    /// PCA terms k and clusters η of glossy shapes.
    pub k: u32,
    pub clusters: u32,
    /// Maps stored in f16 (else f32).
    pub f16: bool,
    pub lookup: Lookup,
    /// The planner's samples per point of view-independent shapes, times this (1: the plan's).
    pub diffuse_scale: u32,
    /// Adaptive sampling to this relative error per cell, in percent (`--target-error`);
    /// 0: the fixed samples of `spp`.
    pub adaptive_pct: u32,
    /// The raw bake denoised before compression (`compress --denoise on`).
    pub denoise: bool,
}

impl Setting {
    /// The built-in scene's draft plan for its glossy shapes: X×Y 32², Z×W 16×8, s 1,
    /// 4 samples, k 4, η 16, f32, bilinear.
    pub fn draft() -> Self {
        Self {
            spp: 4,
            s: 1,
            xy: 32,
            z: 16,
            w: 8,
            k: 4,
            clusters: 16,
            f16: false,
            lookup: Lookup::Interpolated,
            diffuse_scale: 1,
            adaptive_pct: 0,
            denoise: false,
        }
    }

    /// What the bake depends on: points with equal keys share one bake.
    pub fn bake_key(&self) -> BakeKey {
        [
            self.spp,
            self.s,
            self.xy,
            self.z,
            self.w,
            self.diffuse_scale,
            self.adaptive_pct,
        ]
    }

    /// What the compressed file depends on.
    pub fn compress_key(&self) -> (BakeKey, u32, u32, bool, bool) {
        (
            self.bake_key(),
            self.k,
            self.clusters,
            self.f16,
            self.denoise,
        )
    }

    /// Bytes per stored map value.
    pub fn bytes_per_value(&self) -> usize {
        if self.f16 {
            2
        } else {
            4
        }
    }

    /// The knobs in which `self` differs from `base`.
    pub fn differences(&self, base: &Setting) -> Vec<&'static str> {
        let mut out = Vec::new();
        let pairs = [
            ("spp", self.spp != base.spp),
            ("s", self.s != base.s),
            ("xy", self.xy != base.xy),
            ("zw", (self.z, self.w) != (base.z, base.w)),
            ("k", self.k != base.k),
            ("eta", self.clusters != base.clusters),
            ("precision", self.f16 != base.f16),
            ("lookup", self.lookup != base.lookup),
            ("diffuse_spp", self.diffuse_scale != base.diffuse_scale),
            ("adaptive", self.adaptive_pct != base.adaptive_pct),
            ("denoise", self.denoise != base.denoise),
        ];
        for (name, differs) in pairs {
            if differs {
                out.push(name);
            }
        }
        out
    }
}

impl fmt::Display for Setting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "spp {} s {} X×Y {}² Z×W {}×{} k {} η {} {} {}",
            self.spp,
            self.s,
            self.xy,
            self.z,
            self.w,
            self.k,
            self.clusters,
            if self.f16 { "f16" } else { "f32" },
            self.lookup.name()
        )?;
        if self.diffuse_scale != 1 {
            write!(f, " diffuse spp ×{}", self.diffuse_scale)?;
        }
        if self.adaptive_pct != 0 {
            write!(f, " adaptive {}%", self.adaptive_pct)?;
        }
        if self.denoise {
            write!(f, " denoised")?;
        }
        Ok(())
    }
}

/// One point of the sweep and the sweep that introduced it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepPoint {
    pub setting: Setting,
    /// `base` or a name of [`SWEEPS`].
    pub sweep: &'static str,
}

/// The names `--sweeps` accepts: the one-at-a-time sweeps around the base ([`sweep_points`])
/// and the phases of the study (`ladder`, `adaptive`, `frame`: [`super::study`]).
pub const SWEEPS: [&str; 12] = [
    "k",
    "eta",
    "precision",
    "lookup",
    "spp",
    "s",
    "xy",
    "zw",
    "k×eta",
    "ladder",
    "adaptive",
    "frame",
];

/// PCA terms of the k sweep (seed Fig. 3.4).
pub const TERMS: [u32; 6] = [1, 2, 3, 5, 7, 9];

/// The points around `base`, in priority order, without duplicates; `only` keeps the named
/// sweeps (the base point is always first).
pub fn sweep_points(base: Setting, only: Option<&[String]>) -> Vec<SweepPoint> {
    let wanted = |name: &str| only.is_none_or(|o| o.iter().any(|n| n == name));
    let mut points = vec![SweepPoint {
        setting: base,
        sweep: "base",
    }];
    for (sweep, settings) in sweeps_around(base) {
        if !wanted(sweep) {
            continue;
        }
        for setting in settings {
            if !points.iter().any(|p| p.setting == setting) {
                points.push(SweepPoint { setting, sweep });
            }
        }
    }
    points
}

/// Every sweep around `base` in priority order (the cheap compression sweeps first, then the
/// bake sweeps, the k × η grid last), each with its settings.
fn sweeps_around(base: Setting) -> Vec<(&'static str, Vec<Setting>)> {
    let with = |f: &dyn Fn(&mut Setting)| {
        let mut s = base;
        f(&mut s);
        s
    };
    let each = |values: &[u32], f: &dyn Fn(&mut Setting, u32)| -> Vec<Setting> {
        values.iter().map(|&v| with(&|s| f(s, v))).collect()
    };
    let zw = [(8, 4), (16, 8), (32, 16)].map(|(z, w)| {
        with(&|s| {
            s.z = z;
            s.w = w;
        })
    });
    let mut grid = Vec::new();
    for k in [1, 3, 9] {
        for clusters in [1, 4, 64] {
            grid.push(with(&|s| {
                s.k = k;
                s.clusters = clusters;
            }));
        }
    }
    vec![
        ("k", each(&TERMS, &|s, k| s.k = k)),
        ("eta", each(&[1, 4, 16, 64], &|s, c| s.clusters = c)),
        ("precision", vec![with(&|s| s.f16 = true)]),
        ("lookup", vec![with(&|s| s.lookup = Lookup::Nearest)]),
        ("spp", each(&[1, 2, 4, 8, 16], &|s, n| s.spp = n)),
        ("s", each(&[1, 2, 3, 5], &|s, n| s.s = n)),
        ("xy", each(&[16, 32, 64], &|s, n| s.xy = n)),
        ("zw", zw.to_vec()),
        ("k×eta", grid),
    ]
}

/// The estimated cost of one point: its bake (paid once per bake key) and the rest.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointCost {
    pub bake_key: BakeKey,
    pub bake_seconds: f64,
    /// Compression, the frame and the error evaluation.
    pub other_seconds: f64,
}

/// Which points fit `budget_seconds` (walked in order; the first point is always kept, since
/// every other point is measured against it), and the total estimated cost of those kept.
pub fn fit_budget(costs: &[PointCost], budget_seconds: f64) -> (Vec<bool>, f64) {
    let mut baked: Vec<BakeKey> = Vec::new();
    let mut total = 0.0;
    let mut keep = Vec::with_capacity(costs.len());
    for (i, cost) in costs.iter().enumerate() {
        let bake = if baked.contains(&cost.bake_key) {
            0.0
        } else {
            cost.bake_seconds
        };
        let fits = i == 0 || total + bake + cost.other_seconds <= budget_seconds;
        if fits {
            total += bake + cost.other_seconds;
            if bake > 0.0 || !baked.contains(&cost.bake_key) {
                baked.push(cost.bake_key);
            }
        }
        keep.push(fits);
    }
    (keep, total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweeps_start_at_the_base_and_hold_no_duplicates() {
        let points = sweep_points(Setting::draft(), None);
        assert_eq!(points[0].sweep, "base");
        for (i, a) in points.iter().enumerate() {
            assert!(points[i + 1..].iter().all(|b| b.setting != a.setting));
        }
        let only = vec!["k".to_string()];
        let k = sweep_points(Setting::draft(), Some(&only));
        assert_eq!(k.len(), 1 + TERMS.len(), "the base k = 4 is not in TERMS");
    }

    #[test]
    fn a_shared_bake_is_paid_once_and_a_small_budget_keeps_fewer_points() {
        let cost = |key: u32, bake: f64| PointCost {
            bake_key: [key, 0, 0, 0, 0, 0, 0],
            bake_seconds: bake,
            other_seconds: 1.0,
        };
        let costs = [cost(0, 10.0), cost(0, 10.0), cost(1, 10.0), cost(2, 100.0)];
        let (keep, total) = fit_budget(&costs, 1e9);
        assert_eq!(keep, [true; 4]);
        assert_eq!(total, 10.0 + 1.0 + 1.0 + 11.0 + 101.0);
        let (keep, total) = fit_budget(&costs, 24.0);
        assert_eq!(keep, [true, true, true, false]);
        assert_eq!(total, 23.0);
        let (keep, _) = fit_budget(&costs, 0.0);
        assert_eq!(keep, [true, false, false, false]);
    }
}
