//! `slfvk bench paths`: radiance samples (paths) per second of the bake at a plan's settings,
//! per shape, and the bake time that rate implies, beside the seed's figure (its data
//! generation averaged about 5.9·10⁴ radiance samples per second for the spheres on a
//! quad-core Xeon, Table 3.2: ≈1.5·10⁴ per core).
//!
//! Each shape bakes rows spread evenly over its covered texels for a fixed wall-clock budget;
//! nothing is written.

use crate::bake::plan::BakePlan;
use crate::bake::position_map::TexelKind;
use crate::bake::run::ShapeJob;
use crate::scene::Scene;
use anyhow::Result;
use rayon::prelude::*;
use std::fmt;
use std::time::{Duration, Instant};

/// The seed's data-generation rate for its spheres, per core (Table 3.2, quad-core Xeon).
pub const SEED_PATHS_PER_CORE_S: f64 = 5.9e4 / 4.0;

/// The measured rate of one shape.
#[derive(Clone, Debug)]
pub struct ShapeRate {
    pub name: String,
    pub paths: u64,
    pub seconds: f64,
    /// Paths the whole shape needs at its plan.
    pub planned_paths: u64,
}

impl ShapeRate {
    pub fn paths_per_s(&self) -> f64 {
        self.paths as f64 / self.seconds.max(1e-9)
    }
}

/// Rates of every shape and what they imply.
#[derive(Clone, Debug)]
pub struct PathsBenchReport {
    pub quality: String,
    pub threads: usize,
    pub shapes: Vec<ShapeRate>,
}

/// Bakes rows of each shape of `plan` for about `budget` each and reports the rates.
pub fn paths_benchmark(
    scene: &Scene,
    plan: &BakePlan,
    budget: Duration,
) -> Result<PathsBenchReport> {
    let integrator = plan.integrator(scene)?;
    let mut shapes = Vec::new();
    for (index, shape_plan) in plan.shapes.iter().enumerate() {
        let map = shape_plan.position_map(scene)?;
        let covered: Vec<usize> = (0..map.kinds.len())
            .filter(|&i| map.kinds[i] == TexelKind::Covered)
            .collect();
        let job = ShapeJob {
            integrator: &integrator,
            plan: shape_plan,
            map: &map,
            shape_index: index as u64,
            seed: plan.seed,
            adaptive: None,
        };
        let batch = rayon::current_num_threads().max(1) * 2;
        let started = Instant::now();
        let mut rows = 0usize;
        // Evenly spread rows (a golden-ratio stride over the covered texels), in batches.
        while started.elapsed() < budget && !covered.is_empty() {
            (rows..rows + batch).into_par_iter().for_each(|i| {
                let texel =
                    covered[(i as f64 * 0.618_034 * covered.len() as f64) as usize % covered.len()];
                std::hint::black_box(job.row(texel));
            });
            rows += batch;
        }
        shapes.push(ShapeRate {
            name: shape_plan.name.clone(),
            paths: rows as u64 * job.paths_per_row(),
            seconds: started.elapsed().as_secs_f64(),
            planned_paths: map.kinds.len() as u64 * job.paths_per_row(),
        });
    }
    Ok(PathsBenchReport {
        quality: plan.quality.name().into(),
        threads: rayon::current_num_threads(),
        shapes,
    })
}

impl fmt::Display for PathsBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "bench paths: quality {}, {} threads",
            self.quality, self.threads
        )?;
        writeln!(
            f,
            "{:<28} {:>14} {:>14} {:>12}",
            "shape", "paths/s", "paths/core-s", "bake (est.)"
        )?;
        let (mut paths, mut seconds, mut planned_seconds) = (0u64, 0f64, 0f64);
        for s in &self.shapes {
            let rate = s.paths_per_s();
            let estimate = s.planned_paths as f64 / rate.max(1e-9);
            writeln!(
                f,
                "{:<28} {:>14.0} {:>14.0} {:>11.1}s",
                s.name.chars().take(28).collect::<String>(),
                rate,
                rate / self.threads as f64,
                estimate
            )?;
            paths += s.paths;
            seconds += s.seconds;
            planned_seconds += estimate;
        }
        let rate = paths as f64 / seconds.max(1e-9);
        writeln!(
            f,
            "{:<28} {:>14.0} {:>14.0} {:>11.1}s",
            "all shapes",
            rate,
            rate / self.threads as f64,
            planned_seconds
        )?;
        writeln!(
            f,
            "seed (Table 3.2, spheres): {:.0} paths/core-s; this build: {:.1}× per core",
            SEED_PATHS_PER_CORE_S,
            rate / self.threads as f64 / SEED_PATHS_PER_CORE_S
        )
    }
}
