//! How a highlight run reads: its `Display` (the per-shape lines, the markdown table of every
//! shape and class, issue 17's table) and `highlight.json`.
#![forbid(unsafe_code)]

use super::figures::{ClassFigures, Ratios};
use super::probes::{ProbeClass, OFF_FACTOR};
use super::{FieldOrigin, HighlightReport, ShapeReport};
use serde_json::{json, Value};
use std::fmt;

/// A ratio as a percentage, `–` when there is none.
fn percent(value: Option<f64>) -> String {
    value.map_or("–".to_string(), |v| format!("{:.1}%", 100.0 * v))
}

impl ShapeReport {
    /// The figures of `class`.
    pub fn class(&self, class: ProbeClass) -> &ClassFigures {
        &self.classes[usize::from(class == ProbeClass::Off)]
    }

    /// `name (roughness r)`, as the tables label a shape.
    fn label(&self) -> String {
        format!("{} ({:.2})", self.draw.name, self.draw.roughness)
    }

    /// The settings line: points of eligible texels, grid, k and η, the highlight's size.
    fn describe(&self) -> String {
        let d = &self.draw;
        let grid = self
            .settings
            .map_or("not in the raw bake".to_string(), |s| {
                format!("{}, s {}, spp {}", s.grid, s.sampling.s, s.sampling.spp)
            });
        let terms = self.compression.map_or("not in the .slf".to_string(), |c| {
            format!("k {}, η {}", c.k, c.clusters)
        });
        format!(
            "{}: {} points drawn from the {} of its {} covered texels that see the light; {grid}; \
             {terms}; roughness {:.2}, highlight radius {:.3} rad (off probes ≥ {:.3} rad from \
             the mirror direction); {} mirror and {} off probes ({} mirror, {} off not possible, \
             {} on another shape)",
            d.name,
            d.points,
            d.eligible,
            d.covered,
            d.roughness,
            d.highlight_radius,
            OFF_FACTOR * d.highlight_radius,
            self.class(ProbeClass::Mirror).probes,
            self.class(ProbeClass::Off).probes,
            d.mirror_missing,
            d.off_missing,
            d.dropped
        )
    }
}

impl HighlightReport {
    /// The figures as JSON (`highlight.json`); ratios with no value are `null`.
    pub fn to_json(&self) -> Value {
        let ratios = |r: &Ratios| json!({"energy": r.energy, "median": r.median});
        let shapes: Vec<Value> = self
            .shapes
            .iter()
            .map(|s| {
                let classes: Vec<Value> = s
                    .classes
                    .iter()
                    .map(|c| {
                        json!({
                            "class": c.class.name(),
                            "probes": c.probes,
                            "reference_luminance_sum": c.reference_sum,
                            "reference_rel_se": c.reference_rel_se,
                            "raw": ratios(&c.raw),
                            "compressed": ratios(&c.compressed),
                        })
                    })
                    .collect();
                let d = &s.draw;
                json!({
                    "name": d.name,
                    "roughness": d.roughness,
                    "highlight_radius_rad": d.highlight_radius,
                    "covered_texels": d.covered,
                    "eligible_texels": d.eligible,
                    "points": d.points,
                    "missing": {"mirror": d.mirror_missing, "off": d.off_missing, "other_shape": d.dropped},
                    "grid": s.settings.map(|g| json!({
                        "x": g.grid.x, "y": g.grid.y, "z": g.grid.z, "w": g.grid.w,
                        "s": g.sampling.s, "spp": g.sampling.spp,
                    })),
                    "compression": s.compression.map(|c| json!({"k": c.k, "clusters": c.clusters})),
                    "classes": classes,
                })
            })
            .collect();
        let l = &self.light.light;
        let (origin, bake_seconds, bake_paths) = match self.field.origin {
            FieldOrigin::Baked { seconds, paths } => ("baked", Some(seconds), Some(paths)),
            FieldOrigin::Reused => ("reused", None, None),
            FieldOrigin::Given => ("given", None, None),
        };
        json!({
            "scene": self.scene,
            "scene_hash": format!("{:016x}", self.scene_hash),
            "seed": self.seed,
            "quality": self.field.quality,
            "light": {
                "name": l.name,
                "kind": self.light_kind,
                "centre": l.centre.to_array(),
                "radius": l.radius,
                "power": l.power,
                "lights_in_scene": self.light.count,
            },
            "field": {
                "raw": self.field.raw.display().to_string(),
                "slf": self.field.slf.display().to_string(),
                "origin": origin,
                "bake_seconds": bake_seconds,
                "bake_paths": bake_paths,
                "compress_seconds": self.field.compress_seconds,
            },
            "reference": {
                "probes": self.probes,
                "batches": self.batches,
                "spp_per_batch": self.spp_per_batch,
                "seconds": self.reference_seconds,
            },
            "shapes": shapes,
        })
    }

    /// Issue 17's table: one row per file, the mirror and off energy of every shape.
    fn issue_table(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let names: Vec<String> = self.shapes.iter().map(ShapeReport::label).collect();
        writeln!(
            f,
            "| {} | energy kept in the mirror directions of the light ({}) | other directions |",
            self.field.quality,
            names.join(" / ")
        )?;
        writeln!(f, "|---|---|---|")?;
        let row = |pick: fn(&ClassFigures) -> Option<f64>, class| {
            self.shapes
                .iter()
                .map(|s| percent(pick(s.class(class))))
                .collect::<Vec<_>>()
                .join(" / ")
        };
        let raw = |c: &ClassFigures| c.raw.energy;
        let compressed = |c: &ClassFigures| c.compressed.energy;
        writeln!(
            f,
            "| raw bake | {} | {} |",
            row(raw, ProbeClass::Mirror),
            row(raw, ProbeClass::Off)
        )?;
        writeln!(
            f,
            "| after CPCA | {} | {} |",
            row(compressed, ProbeClass::Mirror),
            row(compressed, ProbeClass::Off)
        )
    }
}

impl fmt::Display for HighlightReport {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let l = &self.light.light;
        let others = if self.light.count > 1 {
            format!(
                ", the brightest of the scene's {} lights by emitted power",
                self.light.count
            )
        } else {
            String::new()
        };
        writeln!(
            f,
            "scene {:?}: light {:?} ({}, centre ({:.3}, {:.3}, {:.3}), radius {:.3} m, power \
             {:.3} W{others})",
            self.scene,
            l.name,
            self.light_kind,
            l.centre.x,
            l.centre.y,
            l.centre.z,
            l.radius,
            l.power
        )?;
        let origin = match self.field.origin {
            FieldOrigin::Baked { seconds, paths } => {
                format!(
                    "baked now, {seconds:.1} s, {:.2} M paths",
                    paths as f64 * 1e-6
                )
            }
            FieldOrigin::Reused => "the bake already in the output folder".to_string(),
            FieldOrigin::Given => "given".to_string(),
        };
        let compress = self
            .field
            .compress_seconds
            .map_or(String::new(), |s| format!("; compressed (CPU) {s:.1} s"));
        writeln!(
            f,
            "light field at {}: {} ({origin}), {}{compress}",
            self.field.quality,
            self.field.raw.display(),
            self.field.slf.display()
        )?;
        writeln!(
            f,
            "reference: {} probes × {} paths ({} batches of {}), {:.1} s",
            self.probes,
            self.batches * self.spp_per_batch,
            self.batches,
            self.spp_per_batch,
            self.reference_seconds
        )?;
        for shape in &self.shapes {
            writeln!(f, "{}", shape.describe())?;
        }
        writeln!(f)?;
        writeln!(
            f,
            "| shape (roughness) | class | probes | raw: energy | raw: median | compressed: \
             energy | compressed: median | reference ±1σ |"
        )?;
        writeln!(f, "|---|---|---|---|---|---|---|---|")?;
        for shape in &self.shapes {
            for c in &shape.classes {
                writeln!(
                    f,
                    "| {} | {} | {} | {} | {} | {} | {} | {} |",
                    shape.label(),
                    c.class.name(),
                    c.probes,
                    percent(c.raw.energy),
                    percent(c.raw.median),
                    percent(c.compressed.energy),
                    percent(c.compressed.median),
                    c.reference_rel_se
                        .map_or("–".to_string(), |se| format!("{:.2}%", 100.0 * se))
                )?;
            }
        }
        writeln!(f)?;
        self.issue_table(f)?;
        writeln!(f)?;
        write!(
            f,
            "wrote {} and {}",
            self.out.join("highlight.json").display(),
            self.out.join("probes.csv").display()
        )
    }
}
