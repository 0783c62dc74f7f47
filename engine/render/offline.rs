//! The CPU offline renderer (`slfvk render --slf`, DESIGN §3 "Offline renderer"): a ray
//! caster that shows a scene from its surface light field.
//!
//! Per pixel, `spp` primary rays jittered inside the pixel by the same per-pixel Sobol
//! streams as the path-traced reference ([`super::reference`]): the same seed gives the same
//! rays, so the two images differ only where the light field answers. A ray's answer:
//!
//! - a hit on the front of a shape present in the light field (matched by shape name) → its
//!   lightmap UV at the hit, then [`interpolate`] (DESIGN §3: each of the 4 spatial neighbours
//!   reconstructed from its own cluster in the outgoing direction, then blended) towards the
//!   camera, `ω = −ray direction`, the direction the bake stores `L(x→ω)` in (it is the
//!   outgoing direction of [`Integrator::radiance_from`]); a compressed shape uses
//!   `min(terms, k)` of its terms;
//! - a hit on the back of an opaque light-field shape (the bake stores no radiance below an
//!   opaque surface, yet both sides of a surface scatter, see `trace::shading`), on a shape not
//!   in the light field, or a miss → the path tracer's answer for that ray, so lights and
//!   unbaked shapes still look right: a shape the plan excluded is path-traced with the
//!   reference integrator (`tests/render_offline.rs` checks those answers equal the
//!   reference's exactly), and a miss shows the scene's environment (black without one), the
//!   same background the raster renderer draws (`render::raster`, `tests/raster_environment.rs`).
//!
//! A [`LightField`] is a `.slf` (compressed) or a `.slfraw` (the uncompressed reference,
//! "raw mode"). Its shapes are read on first use and kept for the renderer's lifetime, each
//! read at most once even when many threads hit it together. A file baked from another scene
//! (its scene hash differs from [`Scene::content_hash`]) is refused unless forced.
#![forbid(unsafe_code)]

use super::image_file::Image;
use crate::math::hash_words;
use crate::scene::bvh::Ray;
use crate::scene::Scene;
use crate::slf::compressed::{CompressedShapeInfo, SlfReader};
use crate::slf::lookup::{interpolate, CompressedTable, RawTable};
use crate::slf::raw::{RawReader, RawShapeInfo};
use crate::slf::Compressed;
use crate::trace::integrator::Integrator;
use crate::trace::sampler::Sampler;
use anyhow::{bail, Result};
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

/// The per-pixel stream of [`super::reference::render_reference`], so both renderers jitter
/// a pixel's rays identically for one seed.
const PIXEL_STREAM: u64 = 0x1ef;

/// The file format of a light field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldFormat {
    /// A compressed `.slf`: mean + clustered PCA terms, a runtime number of terms ≤ k.
    Compressed,
    /// A raw bake `.slfraw`: the radiance matrices F themselves (the uncompressed reference).
    Raw,
}

impl FieldFormat {
    /// The file extension users pass for this format.
    pub fn extension(self) -> &'static str {
        match self {
            FieldFormat::Compressed => "slf",
            FieldFormat::Raw => "slfraw",
        }
    }
}

enum Reader {
    Compressed(SlfReader),
    Raw(RawReader),
}

/// One shape's light field in memory.
enum ShapeField {
    Compressed {
        info: CompressedShapeInfo,
        data: Compressed,
    },
    Raw {
        info: RawShapeInfo,
        data: Vec<f32>,
    },
}

impl ShapeField {
    /// Radiance at lightmap `uv` towards `wo` (unit) from a point of shading normal `normal`,
    /// with `terms` terms when compressed.
    fn radiance(&self, uv: Vec2, wo: Vec3, normal: Vec3, terms: usize) -> Vec3 {
        match self {
            ShapeField::Compressed { info, data } => {
                let table = CompressedTable {
                    settings: info.settings,
                    data,
                    terms: terms.min(data.terms),
                };
                interpolate(&table, uv, wo, normal)
            }
            ShapeField::Raw { info, data } => {
                let table = RawTable {
                    settings: info.settings,
                    data,
                };
                interpolate(&table, uv, wo, normal)
            }
        }
    }
}

/// A `.slf` or `.slfraw` file opened for one scene: which scene shapes it covers, and each
/// covered shape's maps once first needed.
pub struct LightField {
    path: PathBuf,
    reader: Reader,
    /// Per scene shape: the index of the file's shape of the same name.
    file_shape: Vec<Option<usize>>,
    /// Per file shape: its maps after the first read, or the read's error message (kept so
    /// every later hit reports the same failure instead of reading again).
    loaded: Vec<OnceLock<std::result::Result<ShapeField, String>>>,
    /// The most terms any shape stores (0 for a raw bake).
    max_terms: usize,
}

impl LightField {
    /// Opens `path` as `format` for `scene`. Refuses a file baked from another scene (its
    /// scene hash differs) unless `force`, and a file none of whose shapes is in the scene.
    pub fn open(path: &Path, format: FieldFormat, scene: &Scene, force: bool) -> Result<Self> {
        let (reader, scene_hash, names, max_terms) = match format {
            FieldFormat::Compressed => {
                let reader = SlfReader::open(path)?;
                let names: Vec<String> = reader
                    .shapes()
                    .iter()
                    .map(|(i, _)| i.name.clone())
                    .collect();
                let max_terms = reader
                    .shapes()
                    .iter()
                    .map(|(i, _)| i.settings.compression.k as usize)
                    .max()
                    .unwrap_or(0);
                let hash = reader.header().scene_hash;
                (Reader::Compressed(reader), hash, names, max_terms)
            }
            FieldFormat::Raw => {
                let reader = RawReader::open(path)?;
                let names: Vec<String> = reader
                    .header()
                    .shapes
                    .iter()
                    .map(|s| s.name.clone())
                    .collect();
                let hash = reader.header().scene_hash;
                (Reader::Raw(reader), hash, names, 0)
            }
        };
        let expected = scene.content_hash();
        if scene_hash != expected && !force {
            bail!(
                "{} was baked from another scene (scene hash {scene_hash:016x}; scene {:?} has \
                 {expected:016x}): bake this scene again, or force it (--force) to match shapes by name",
                path.display(),
                scene.name
            );
        }
        let file_shape: Vec<Option<usize>> = scene
            .shapes
            .iter()
            .map(|shape| names.iter().position(|n| n == &shape.name))
            .collect();
        if !names.is_empty() && file_shape.iter().all(Option::is_none) {
            bail!(
                "{}: none of its shapes ({}) is in scene {:?}",
                path.display(),
                names.join(", "),
                scene.name
            );
        }
        Ok(Self {
            path: path.to_path_buf(),
            reader,
            file_shape,
            loaded: names.iter().map(|_| OnceLock::new()).collect(),
            max_terms,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether it is a compressed `.slf` or a raw `.slfraw`.
    pub fn format(&self) -> FieldFormat {
        match self.reader {
            Reader::Compressed(_) => FieldFormat::Compressed,
            Reader::Raw(_) => FieldFormat::Raw,
        }
    }

    /// The most PCA terms any shape stores: the largest `--terms` that means something
    /// (0 for a raw bake, which has no terms).
    pub fn max_terms(&self) -> usize {
        self.max_terms
    }

    /// How many of the scene's shapes this file covers.
    pub fn covered_shapes(&self) -> usize {
        self.file_shape.iter().flatten().count()
    }

    /// The radiance leaving scene shape `shape` at lightmap coordinate `uv` towards `wo`
    /// (unit, away from the surface) from a point of unit shading normal `normal` (the
    /// tracer's `SurfaceHit::shading_normal`: the direction maps are placed by it), with `terms`
    /// terms (clamped to each shape's k; ignored for a raw bake); `None` when the shape is not
    /// in the file. The first call for a shape reads its maps.
    pub fn radiance(
        &self,
        shape: usize,
        uv: Vec2,
        wo: Vec3,
        normal: Vec3,
        terms: usize,
    ) -> Result<Option<Vec3>> {
        let Some(index) = self.file_shape.get(shape).copied().flatten() else {
            return Ok(None);
        };
        match self.loaded[index].get_or_init(|| self.read(index).map_err(|e| format!("{e:#}"))) {
            Ok(field) => Ok(Some(field.radiance(uv, wo, normal, terms))),
            Err(message) => bail!("{message}"),
        }
    }

    fn read(&self, index: usize) -> Result<ShapeField> {
        Ok(match &self.reader {
            Reader::Compressed(reader) => {
                let shape = reader.read_shape(index)?;
                ShapeField::Compressed {
                    info: shape.info,
                    data: shape.data,
                }
            }
            Reader::Raw(reader) => ShapeField::Raw {
                info: reader.header().shapes[index].clone(),
                data: reader.read_shape(index)?,
            },
        })
    }
}

/// Settings of an offline render.
#[derive(Clone, Copy, Debug)]
pub struct OfflineParams {
    pub width: u32,
    pub height: u32,
    /// Primary rays per pixel (antialiasing; also the paths per pixel where the path tracer
    /// answers).
    pub spp: u32,
    /// `--camera N`; `None`: the first camera or a framing default.
    pub camera: Option<usize>,
    pub seed: u64,
    /// PCA terms used, ≤ the file's largest k (each shape uses at most its own k); `None`:
    /// all. 0 shows the mean map alone. Must be `None` for a raw bake.
    pub terms: Option<usize>,
    /// Bounces of the path tracer where it answers.
    pub max_bounces: u32,
    /// Jitter the primary rays within the pixel (antialiasing); `false` casts every sample
    /// through the pixel centre, as the raster renderer samples, so the two compare pixel
    /// for pixel.
    pub jitter: bool,
}

/// Where one primary ray's answer came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Answer {
    /// Reconstructed from the light field.
    LightField,
    /// Path-traced: a miss, a shape not in the light field, or the back of an opaque one.
    PathTraced,
}

/// An offline image and how its samples were answered.
#[derive(Clone, Debug)]
pub struct OfflineRender {
    pub image: Image,
    /// Primary rays answered from the light field.
    pub field_samples: u64,
    /// Primary rays answered by the path tracer.
    pub traced_samples: u64,
}

/// The ray caster over one scene and its light field.
pub struct OfflineRenderer<'s> {
    integrator: Integrator<'s>,
    field: &'s LightField,
    terms: usize,
    /// Per scene shape: whether light passes through it (its bake holds both hemispheres).
    transmissive: Vec<bool>,
}

impl<'s> OfflineRenderer<'s> {
    /// A renderer of `scene` from `field` (opened for this scene) with `terms` terms (see
    /// [`OfflineParams::terms`]).
    pub fn new(
        scene: &'s Scene,
        field: &'s LightField,
        terms: Option<usize>,
        max_bounces: u32,
    ) -> Result<Self> {
        let terms = match (field.format(), terms) {
            (FieldFormat::Raw, Some(t)) => bail!(
                "{} is a raw bake (every value, no PCA terms): terms {t} applies to a \
                 compressed .slf only",
                field.path().display()
            ),
            (FieldFormat::Raw, None) => 0,
            (FieldFormat::Compressed, None) => field.max_terms(),
            (FieldFormat::Compressed, Some(t)) if t > field.max_terms() => bail!(
                "terms {t} exceeds k = {}, the most terms a shape of {} stores",
                field.max_terms(),
                field.path().display()
            ),
            (FieldFormat::Compressed, Some(t)) => t,
        };
        let transmissive = scene
            .shapes
            .iter()
            .map(|s| scene.materials[s.material].transmission > 0.0)
            .collect();
        Ok(Self {
            integrator: Integrator::with_max_bounces(scene, max_bounces),
            field,
            terms,
            transmissive,
        })
    }

    /// The terms each compressed shape uses at most.
    pub fn terms(&self) -> usize {
        self.terms
    }

    /// The radiance arriving along `ray` (towards its origin) and where it came from; the
    /// path tracer draws from `sampler` (started on the sample) when it answers.
    pub fn radiance_along(&self, ray: &Ray, sampler: &mut Sampler) -> Result<(Vec3, Answer)> {
        let dir = ray.dir.normalize_or_zero();
        let ray = Ray {
            origin: ray.origin,
            dir,
        };
        let Some(hit) = self.integrator.tracer.intersect(&ray, f32::INFINITY) else {
            return Ok((self.integrator.lights.escaped(dir), Answer::PathTraced));
        };
        let wo = -dir;
        let shape = hit.shape as usize;
        let front = wo.dot(hit.geometric_normal) > 0.0;
        if front || self.transmissive[shape] {
            let uv = hit.lightmap_uv(&self.integrator.tracer.scene.shapes[shape]);
            let normal = hit.shading_normal;
            if let Some(radiance) = self.field.radiance(shape, uv, wo, normal, self.terms)? {
                return Ok((radiance, Answer::LightField));
            }
        }
        Ok((
            self.integrator.radiance_from(&hit, wo, sampler),
            Answer::PathTraced,
        ))
    }

    /// Renders the image `params` describes (its `terms` and `max_bounces` are this
    /// renderer's).
    pub fn render(&self, params: &OfflineParams) -> Result<OfflineRender> {
        self.render_until(params, &AtomicBool::new(false))
    }

    /// [`Self::render`], stopping with an error as soon as `cancel` becomes true (read
    /// before every pixel).
    pub fn render_until(
        &self,
        params: &OfflineParams,
        cancel: &AtomicBool,
    ) -> Result<OfflineRender> {
        super::check_render_size(params.width, params.height, params.spp)?;
        let scene = self.integrator.tracer.scene;
        let camera = scene.camera_or_default(params.camera)?;
        let (w, h) = (params.width, params.height);
        let aspect = w as f32 / h as f32;
        let pixels: Vec<(Vec3, u32)> = (0..w * h)
            .into_par_iter()
            .map(|i| {
                if cancel.load(Ordering::Relaxed) {
                    bail!("the light-field render was interrupted");
                }
                let (x, y) = (i % w, i / w);
                let mut sampler =
                    Sampler::new(hash_words(&[params.seed, PIXEL_STREAM, u64::from(i)]));
                let mut sum = Vec3::ZERO;
                let mut from_field = 0;
                for s in 0..params.spp {
                    sampler.start(s);
                    let [jx, jy] = sampler.next_2d();
                    let (jx, jy) = if params.jitter { (jx, jy) } else { (0.5, 0.5) };
                    let film = Vec2::new((x as f32 + jx) / w as f32, (y as f32 + jy) / h as f32);
                    let (radiance, answer) =
                        self.radiance_along(&camera.ray(film, aspect), &mut sampler)?;
                    sum += radiance;
                    from_field += u32::from(answer == Answer::LightField);
                }
                Ok((sum / params.spp as f32, from_field))
            })
            .collect::<Result<_>>()?;
        let field_samples: u64 = pixels.iter().map(|&(_, n)| u64::from(n)).sum();
        Ok(OfflineRender {
            image: Image {
                width: w,
                height: h,
                pixels: pixels.into_iter().map(|(c, _)| c).collect(),
            },
            field_samples,
            traced_samples: u64::from(w) * u64::from(h) * u64::from(params.spp) - field_samples,
        })
    }
}

/// Renders `scene` from `field` (see the module docs).
pub fn render_offline(
    scene: &Scene,
    field: &LightField,
    params: &OfflineParams,
) -> Result<OfflineRender> {
    super::check_render_size(params.width, params.height, params.spp)?;
    OfflineRenderer::new(scene, field, params.terms, params.max_bounces)?.render(params)
}
