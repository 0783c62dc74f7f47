//! Point queries of the path-traced radiance L(x→ω) (`slfvk probe --reference`, DESIGN §5).
//!
//! Input CSV: header `x,y,z,dx,dy,dz`; each row a point on a surface and the outgoing
//! direction. The surface is found by tracing from `x + ε·d` towards `−d` with ε = 1e-4 of the
//! scene's diagonal; no surface within 2ε is an error naming the row. Output: the same
//! columns plus `r,g,b`. Directions below an opaque surface have zero radiance, as in the bake.

use super::integrator::Integrator;
use super::sampler::Sampler;
use super::tracer::{SurfaceHit, Tracer};
use crate::files::write_atomically;
use crate::math::hash_words;
use crate::scene::bvh::Ray;
use anyhow::{bail, Context, Result};
use glam::Vec3;
use rayon::prelude::*;
use std::io::Write as _;
use std::path::Path;

/// One probe: a surface point and an outgoing direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProbeRay {
    pub point: Vec3,
    pub direction: Vec3,
}

/// Reads a probe CSV, naming the file and line of anything malformed.
pub fn read_probe_csv(path: &Path) -> Result<Vec<ProbeRay>> {
    let text = read_regular_text(path)?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        bail!(
            "{}: empty file (expected the header x,y,z,dx,dy,dz)",
            path.display()
        );
    };
    let columns: Vec<&str> = header.split(',').map(str::trim).collect();
    if columns != ["x", "y", "z", "dx", "dy", "dz"] {
        bail!(
            "{}: header is {header:?}, expected x,y,z,dx,dy,dz",
            path.display()
        );
    }
    lines
        .map(|(number, line)| {
            let at = || format!("{} line {}", path.display(), number + 1);
            parse_probe_row(line, at)
        })
        .collect()
}

/// The text of a regular file; a device or pipe (`--rays /dev/zero`) would be read until
/// memory runs out, so it is refused.
fn read_regular_text(path: &Path) -> Result<String> {
    let metadata =
        std::fs::metadata(path).with_context(|| format!("reading {}", path.display()))?;
    if !metadata.is_file() {
        bail!("{}: not a regular file", path.display());
    }
    std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))
}

/// One data row: six finite numbers with a non-zero direction (normalised); `at` names the
/// file and line in errors.
fn parse_probe_row(line: &str, at: impl Fn() -> String) -> Result<ProbeRay> {
    let values: Vec<f32> = line
        .split(',')
        .map(|v| v.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{}: not six numbers: {line:?}", at()))?;
    let [x, y, z, dx, dy, dz] = values[..] else {
        bail!("{}: {} values, expected 6", at(), values.len());
    };
    let direction = Vec3::new(dx, dy, dz);
    if !values.iter().all(|v| v.is_finite()) || direction.length_squared() == 0.0 {
        bail!("{}: non-finite value or zero direction", at());
    }
    Ok(ProbeRay {
        point: Vec3::new(x, y, z),
        direction: direction.normalize(),
    })
}

/// The surface point of every probe: traced from `x + ε·d` towards `−d` (ε = 1e-4 of the
/// scene's diagonal); no surface within 2ε is an error naming the probe's data row.
pub fn locate(tracer: &Tracer<'_>, rays: &[ProbeRay]) -> Result<Vec<SurfaceHit>> {
    let epsilon = 1e-4 * scene_diagonal(tracer.scene);
    rays.par_iter()
        .enumerate()
        .map(|(i, probe)| {
            let ray = Ray {
                origin: probe.point + probe.direction * epsilon,
                dir: -probe.direction,
            };
            tracer.intersect(&ray, 2.0 * epsilon).with_context(|| {
                format!(
                    "probe data row {}: no surface within {:.3e} of ({}, {}, {})",
                    i + 1,
                    2.0 * epsilon,
                    probe.point.x,
                    probe.point.y,
                    probe.point.z
                )
            })
        })
        .collect()
}

/// The path-traced radiance of every probe at its located surface point, `spp` paths each.
/// Directions below an opaque surface have zero radiance.
pub fn probe_reference(
    integrator: &Integrator<'_>,
    rays: &[ProbeRay],
    hits: &[SurfaceHit],
    spp: u32,
    seed: u64,
) -> Vec<Vec3> {
    let scene = integrator.tracer.scene;
    rays.par_iter()
        .zip(hits)
        .enumerate()
        .map(|(i, (probe, hit))| {
            let material = &scene.materials[scene.shapes[hit.shape as usize].material];
            if material.transmission == 0.0 && probe.direction.dot(hit.geometric_normal) <= 0.0 {
                return Vec3::ZERO;
            }
            let mut sampler = Sampler::new(hash_words(&[seed, 0x9e0b, i as u64]));
            let mut sum = Vec3::ZERO;
            for s in 0..spp {
                sampler.start(s);
                sum += integrator.radiance_from(hit, probe.direction, &mut sampler);
            }
            sum / spp.max(1) as f32
        })
        .collect()
}

/// Writes the probes with their radiance as CSV (atomically).
pub fn write_probe_csv(path: &Path, rays: &[ProbeRay], radiance: &[Vec3]) -> Result<()> {
    write_atomically(path, |out| {
        writeln!(out, "x,y,z,dx,dy,dz,r,g,b")?;
        for (p, l) in rays.iter().zip(radiance) {
            let (x, d) = (p.point, p.direction);
            writeln!(
                out,
                "{},{},{},{},{},{},{},{},{}",
                x.x, x.y, x.z, d.x, d.y, d.z, l.x, l.y, l.z
            )?;
        }
        Ok(())
    })
}

fn scene_diagonal(scene: &crate::scene::Scene) -> f32 {
    match scene.bounds() {
        Some((lo, hi)) => (hi - lo).length().max(1e-6),
        None => 1.0,
    }
}
