//! Radiance at surface points and directions (`slfvk probe`, DESIGN §5): path-traced (the
//! ground truth) or looked up in a `.slf` / `.slfraw` of the same scene.
//!
//! Each probe's surface is found by tracing towards the point ([`locate`]); a lookup finds the
//! hit's shape in the file by name and addresses its maps with the shape's lightmap UV (the
//! UV set the bake used), interpolating as the renderers do.
#![forbid(unsafe_code)]

use crate::scene::Scene;
use crate::slf::compressed::{CompressedShapeInfo, SlfReader};
use crate::slf::lookup::{interpolate, CompressedTable, RadianceTable, RawTable};
use crate::slf::raw::{RawReader, RawShapeInfo};
use crate::slf::Compressed;
use crate::trace::integrator::{Integrator, PathParams};
use crate::trace::probe::{locate, probe_reference, ProbeRay};
use crate::trace::tracer::{SurfaceHit, Tracer};
use anyhow::{bail, Result};
use glam::{Vec2, Vec3};
use std::path::Path;

/// Where probe answers come from.
#[derive(Clone, Copy, Debug)]
pub enum ProbeSource<'a> {
    /// Path tracing, `spp` paths per probe seeded by `seed`.
    Reference { spp: u32, seed: u64 },
    /// A lookup in a compressed `.slf` (reconstruction with interpolation).
    Compressed(&'a Path),
    /// A lookup in a raw bake `.slfraw` (interpolation of the uncompressed data).
    Raw(&'a Path),
}

/// The radiance leaving each probe's surface point towards its direction, from `source`.
pub fn probe(scene: &Scene, rays: &[ProbeRay], source: ProbeSource) -> Result<Vec<Vec3>> {
    let tracer = Tracer::new(scene);
    let hits = locate(&tracer, rays)?;
    match source {
        ProbeSource::Compressed(path) => probe_file(scene, path, true, rays, &hits),
        ProbeSource::Raw(path) => probe_file(scene, path, false, rays, &hits),
        ProbeSource::Reference { spp, seed } => {
            let integrator = Integrator::new(tracer, PathParams::default());
            if integrator.lights.is_empty() {
                bail!(
                    "scene {:?} has no light: every probe would be black",
                    scene.name
                );
            }
            Ok(probe_reference(&integrator, rays, &hits, spp, seed))
        }
    }
}

/// A shape's radiance from a `.slf` or `.slfraw` file.
enum ShapeTable {
    Raw {
        info: RawShapeInfo,
        data: Vec<f32>,
    },
    Compressed {
        info: CompressedShapeInfo,
        data: Compressed,
    },
}

impl ShapeTable {
    /// The interpolated radiance at lightmap `uv` towards `dir`, at a point of shading normal
    /// `normal`.
    fn lookup(&self, uv: Vec2, dir: Vec3, normal: Vec3) -> Vec3 {
        match self {
            ShapeTable::Raw { info, data } => interpolate(
                &RawTable {
                    settings: info.settings,
                    data,
                },
                uv,
                dir,
                normal,
            ),
            ShapeTable::Compressed { info, data } => {
                let table = CompressedTable {
                    settings: info.settings,
                    data,
                    terms: data.terms,
                };
                interpolate(&table as &dyn RadianceTable, uv, dir, normal)
            }
        }
    }
}

/// Every shape of a `.slf` (`compressed`) or `.slfraw` file by name.
fn load_tables(path: &Path, compressed: bool) -> Result<Vec<(String, ShapeTable)>> {
    if compressed {
        let reader = SlfReader::open(path)?;
        (0..reader.shapes().len())
            .map(|i| {
                let shape = reader.read_shape(i)?;
                Ok((
                    shape.info.name.clone(),
                    ShapeTable::Compressed {
                        info: shape.info,
                        data: shape.data,
                    },
                ))
            })
            .collect()
    } else {
        let reader = RawReader::open(path)?;
        let shapes = reader.header().shapes.clone();
        shapes
            .into_iter()
            .enumerate()
            .map(|(i, info)| {
                Ok((
                    info.name.clone(),
                    ShapeTable::Raw {
                        data: reader.read_shape(i)?,
                        info,
                    },
                ))
            })
            .collect()
    }
}

/// Probe answers looked up in a `.slf` (`compressed`) or `.slfraw` file baked from `scene`:
/// each hit's shape is found by name, its lightmap UV addresses the maps.
fn probe_file(
    scene: &Scene,
    path: &Path,
    compressed: bool,
    rays: &[ProbeRay],
    hits: &[SurfaceHit],
) -> Result<Vec<Vec3>> {
    let tables = load_tables(path, compressed)?;
    rays.iter()
        .zip(hits)
        .enumerate()
        .map(|(i, (probe, hit))| {
            let shape = &scene.shapes[hit.shape as usize];
            let Some((_, table)) = tables.iter().find(|(name, _)| name == &shape.name) else {
                bail!(
                    "probe data row {}: shape {:?} is not in {}",
                    i + 1,
                    shape.name,
                    path.display()
                );
            };
            let uv = if shape.uv1.is_empty() {
                hit.uv0
            } else {
                hit.uv1
            };
            Ok(table.lookup(uv, probe.direction, hit.shading_normal))
        })
        .collect()
}
