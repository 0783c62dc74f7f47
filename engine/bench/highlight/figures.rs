//! The highlight benchmark's numbers: the reference in batches (so it can say how noisy it is
//! itself), the ratios of the lookups to it, and `probes.csv`.
//!
//! Every figure is over one shape's probes of one class, in luminance (Rec. 709):
//!
//! - **energy ratio** Σ lum(lookup) / Σ lum(reference): how much of the highlight's (or the
//!   other directions') light the light field keeps; noise in either averages out;
//! - **median ratio** of lum(lookup) / lum(reference) over the probes whose reference is not
//!   black: what a typical probe keeps, untouched by a few bright outliers;
//! - **reference relative standard error** of Σ lum(reference): the reference is `B` batches
//!   of independent seeds ([`REFERENCE_BATCHES`]), each probe's mean has the variance
//!   s²/B of its batch means, and the probes are independent, so the sum's variance is the sum
//!   of theirs. A ratio closer to 1 than this says nothing.
#![forbid(unsafe_code)]

use super::probes::{HighlightProbe, ProbeClass, ProbeSet};
use crate::bake::adaptive::luminance;
use crate::files::write_atomically;
use crate::math::hash_words;
use crate::pipeline::probe::{probe, ProbeSource};
use crate::scene::Scene;
use crate::trace::probe::ProbeRay;
use anyhow::{bail, Result};
use glam::Vec3;
use std::io::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Batches the reference's paths are split into (fewer when it has fewer paths per probe).
pub const REFERENCE_BATCHES: u32 = 8;

/// Salt of the reference batches' seeds.
const REFERENCE_SALT: u64 = 0x6869_6768_7265_6600;

/// The path-traced radiance of every probe, with its noise.
#[derive(Clone, Debug, PartialEq)]
pub struct Reference {
    /// Per probe, the mean over every batch.
    pub radiance: Vec<Vec3>,
    /// Per probe, the estimated variance of that mean's luminance (`None` with one batch).
    pub variance: Option<Vec<f64>>,
    /// Batches and paths per batch per probe (their product is the paths per probe).
    pub batches: u32,
    pub spp_per_batch: u32,
    pub seconds: f64,
}

/// The reference radiance of `rays` on `scene` at about `spp` paths per probe: batches of
/// ⌈spp / B⌉ paths, batch `b` seeded by a hash of (`seed`, b). Stops between batches once
/// `cancel` is set.
pub fn reference(
    scene: &Scene,
    rays: &[ProbeRay],
    spp: u32,
    seed: u64,
    cancel: &AtomicBool,
) -> Result<Reference> {
    let start = Instant::now();
    let batches = REFERENCE_BATCHES.min(spp.max(1));
    let spp_per_batch = spp.div_ceil(batches).max(1);
    let mut runs = Vec::with_capacity(batches as usize);
    for b in 0..batches {
        if cancel.load(Ordering::SeqCst) {
            bail!("interrupted during the reference");
        }
        let source = ProbeSource::Reference {
            spp: spp_per_batch,
            seed: hash_words(&[seed, REFERENCE_SALT, u64::from(b)]),
        };
        runs.push(probe(scene, rays, source)?);
    }
    let n = f64::from(batches);
    let radiance: Vec<Vec3> = (0..rays.len())
        .map(|i| runs.iter().map(|r| r[i]).sum::<Vec3>() / batches as f32)
        .collect();
    let variance = (batches > 1).then(|| {
        radiance
            .iter()
            .enumerate()
            .map(|(i, mean)| {
                let m = f64::from(luminance(*mean));
                let squares: f64 = runs
                    .iter()
                    .map(|r| (f64::from(luminance(r[i])) - m).powi(2))
                    .sum();
                squares / (n - 1.0) / n
            })
            .collect()
    });
    Ok(Reference {
        radiance,
        variance,
        batches,
        spp_per_batch,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// A lookup's figures against the reference over one group of probes.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Ratios {
    /// Σ lum(lookup) / Σ lum(reference) (`None`: a black reference).
    pub energy: Option<f64>,
    /// The median of lum(lookup) / lum(reference) over probes with a reference > 0.
    pub median: Option<f64>,
}

/// One shape's probes of one class.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClassFigures {
    pub class: ProbeClass,
    pub probes: usize,
    /// Σ lum(reference) over them.
    pub reference_sum: f64,
    /// Its relative standard error (`None`: one batch, or a black sum).
    pub reference_rel_se: Option<f64>,
    pub raw: Ratios,
    pub compressed: Ratios,
}

/// The figures of shape `shape`'s probes of `class`.
pub fn class_figures(
    set: &ProbeSet,
    shape: usize,
    class: ProbeClass,
    reference: &Reference,
    raw: &[Vec3],
    compressed: &[Vec3],
) -> ClassFigures {
    let members: Vec<usize> = set
        .probes
        .iter()
        .enumerate()
        .filter(|(_, p)| p.shape == shape && p.class == class)
        .map(|(i, _)| i)
        .collect();
    let lum = |v: &[Vec3], i: usize| f64::from(luminance(v[i]));
    let reference_sum: f64 = members.iter().map(|&i| lum(&reference.radiance, i)).sum();
    let reference_rel_se = reference.variance.as_ref().and_then(|variance| {
        let var: f64 = members.iter().map(|&i| variance[i]).sum();
        (reference_sum > 0.0).then(|| var.sqrt() / reference_sum)
    });
    let ratios = |lookup: &[Vec3]| {
        let sum: f64 = members.iter().map(|&i| lum(lookup, i)).sum();
        let per_probe: Vec<f64> = members
            .iter()
            .filter(|&&i| lum(&reference.radiance, i) > 0.0)
            .map(|&i| lum(lookup, i) / lum(&reference.radiance, i))
            .collect();
        Ratios {
            energy: (reference_sum > 0.0).then(|| sum / reference_sum),
            median: median(per_probe),
        }
    };
    ClassFigures {
        class,
        probes: members.len(),
        reference_sum,
        reference_rel_se,
        raw: ratios(raw),
        compressed: ratios(compressed),
    }
}

/// The median (the mean of the middle two of an even count); `None` when empty.
pub fn median(mut values: Vec<f64>) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let mid = values.len() / 2;
    Some(if values.len().is_multiple_of(2) {
        0.5 * (values[mid - 1] + values[mid])
    } else {
        values[mid]
    })
}

/// What `probes.csv` holds: every probe and its three answers.
pub struct ProbeRows<'a> {
    pub scene: &'a Scene,
    pub probes: &'a [HighlightProbe],
    pub reference: &'a Reference,
    pub raw: &'a [Vec3],
    pub compressed: &'a [Vec3],
}

/// The columns of `probes.csv`: the probe (its point's index among its shape's points, its
/// texel, the point, the direction and the shading normal), then the reference's radiance
/// and the standard error of its luminance, the raw bake's and the compressed file's.
pub const CSV_COLUMNS: &str = "shape,class,point,texel,x,y,z,dx,dy,dz,nx,ny,nz,\
    reference_r,reference_g,reference_b,reference_luminance_se,\
    raw_r,raw_g,raw_b,compressed_r,compressed_g,compressed_b";

/// Writes `rows` to `path` (atomically): one line per probe, [`CSV_COLUMNS`].
pub fn write_probe_csv(path: &Path, rows: &ProbeRows) -> Result<()> {
    write_atomically(path, |out| {
        writeln!(out, "{CSV_COLUMNS}")?;
        for (i, p) in rows.probes.iter().enumerate() {
            let (x, d) = (p.ray.point, p.ray.direction);
            let rgb = |v: Vec3| format!("{},{},{}", v.x, v.y, v.z);
            let se = rows
                .reference
                .variance
                .as_ref()
                .map_or(String::new(), |v| v[i].sqrt().to_string());
            writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                csv_field(&rows.scene.shapes[p.shape].name),
                p.class.name(),
                p.point,
                p.texel,
                x.x,
                x.y,
                x.z,
                d.x,
                d.y,
                d.z,
                rgb(p.normal),
                rgb(rows.reference.radiance[i]),
                se,
                rgb(rows.raw[i]),
                rgb(rows.compressed[i]),
            )?;
        }
        Ok(())
    })
}

/// `text` as one CSV field: quoted (quotes doubled) when it holds a comma, quote or newline.
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians_of_odd_and_even_counts() {
        assert_eq!(median(vec![]), None);
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), Some(2.5));
    }

    #[test]
    fn csv_fields_with_commas_are_quoted() {
        assert_eq!(csv_field("sphere"), "sphere");
        assert_eq!(csv_field("a,\"b\""), "\"a,\"\"b\"\"\"");
    }
}
