//! The ground truth every point is measured against, computed once and cached in the output
//! folder: a reference image and a set of probes, both path-traced with many samples.
//!
//! - **Image.** One primary ray through each pixel centre of the scene camera (the raster
//!   renderer's sampling). A pixel whose ray hits the front of a light-field shape (or either
//!   side of a transmissive one) is a *field pixel*: the truth is `truth_spp` paths of
//!   L(x→ω) at the hit, a light-field render answers it by a lookup. Every other pixel (a
//!   miss, an unbaked shape, a back face) is answered by the path tracer in the real
//!   renderers; here it copies the truth, so it adds no error and the image error measures the
//!   light field alone, without Monte Carlo noise of the fallback.
//! - **Probes.** Points drawn uniformly by area over the light-field shapes, each with an
//!   outgoing direction drawn uniformly over the hemisphere of its geometric normal (the
//!   directions a camera can see, not only the ones this camera sees).
//!
//! - **Noise floor.** Each value's paths are also summed in two halves (the first ⌊spp/2⌋
//!   and the rest); the difference d of the two half means has four times the variance of the
//!   whole mean (for even spp), so |d|²/4 estimates each pixel's squared noise, and
//!   [`Truth::image_floor`] = √(Σ |d|²/4 / Σ |L|²) over the measured pixels
//!   ([`Truth::measured`]: light-field pixels that do not emit) is the image relative RMSE a
//!   perfect light field would still measure against this truth: the error floor of the study.
//!
//! Every random number is a function of the seed and the pixel or probe index. The cache file
//! `truth-<key>.bin` carries the key (scene hash, sizes, samples, seed, bounces) and is used
//! only when the key matches.
#![forbid(unsafe_code)]

use crate::files::write_bytes_atomically;
use crate::math::{hash_words, unit_f32};
use crate::scene::bvh::Ray;
use crate::scene::Scene;
use crate::trace::integrator::Integrator;
use crate::trace::sampler::Sampler;
use crate::trace::tracer::{SurfaceHit, Tracer};
use anyhow::{bail, Context, Result};
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

const MAGIC: &[u8; 8] = b"SLFVKGT2";
const PROBE_STREAM: u64 = 0x9b0e;
const TRUTH_STREAM: u64 = 0x7a17;
/// The shape of a camera hit the light field does not answer.
const NOT_FIELD: usize = usize::MAX;

/// What the ground truth is made of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TruthDesc {
    /// Reference image size.
    pub width: u32,
    pub height: u32,
    /// Paths per pixel and per probe.
    pub spp: u32,
    /// Number of probes.
    pub probes: u32,
    pub seed: u64,
    /// The path tracer's safety cap on bounces (the CLI passes
    /// [`SAFETY_MAX_BOUNCES`](crate::trace::integrator::SAFETY_MAX_BOUNCES): Russian roulette
    /// ends paths).
    pub max_bounces: u32,
}

/// A surface point a light field answers: the shape, its lightmap UV, the outgoing direction
/// and the shading normal the direction maps are placed by.
#[derive(Clone, Copy, Debug)]
pub struct FieldQuery {
    pub shape: usize,
    pub uv: Vec2,
    pub wo: Vec3,
    pub normal: Vec3,
}

/// The ground truth of a scene.
pub struct Truth {
    /// Per pixel (row-major, top first): the query when it is a field pixel.
    pub pixels: Vec<Option<FieldQuery>>,
    pub image: Vec<Vec3>,
    /// Per pixel: the mean of the first half of its paths minus the mean of the second half
    /// (zero with one path).
    pub image_half_difference: Vec<Vec3>,
    pub probes: Vec<FieldQuery>,
    pub probe_radiance: Vec<Vec3>,
    /// Paths traced to make it and the seconds it took (when first computed).
    pub paths: u64,
    pub seconds: f64,
    /// Whether it came from the cache.
    pub cached: bool,
}

impl Truth {
    /// Paths per second of the path tracer on this scene, as measured by the truth.
    pub fn paths_per_second(&self) -> f64 {
        self.paths as f64 / self.seconds.max(1e-9)
    }

    /// Per pixel, whether the study measures it: a light-field pixel whose shape does not emit
    /// (an emitter's radiance is its own, not the light field's, and the light's brightness
    /// would swamp every other pixel's error), as `bench chain` measures.
    pub fn measured(&self, scene: &Scene) -> Vec<bool> {
        (self.pixels.iter())
            .map(|q| {
                q.is_some_and(|q| {
                    let material = scene.shapes[q.shape].material;
                    !scene.materials[material].is_emissive()
                })
            })
            .collect()
    }

    /// The image relative RMSE of a perfect light field against this truth over the measured
    /// pixels (module docs, "Noise floor"); 0 with one path per pixel (no estimate).
    pub fn image_floor(&self, scene: &Scene) -> f64 {
        let measured = self.measured(scene);
        self.floor_over((0..measured.len()).filter(|&p| measured[p]))
    }

    /// [`Truth::image_floor`] over the pixels `pixels` (indices into [`Truth::image`]).
    pub fn floor_over(&self, pixels: impl IntoIterator<Item = usize>) -> f64 {
        let (mut energy, mut noise) = (0.0f64, 0.0f64);
        for p in pixels {
            energy += f64::from(self.image[p].length_squared());
            noise += f64::from(self.image_half_difference[p].length_squared()) / 4.0;
        }
        if energy > 0.0 {
            (noise / energy).sqrt()
        } else {
            0.0
        }
    }
}

/// The cache file of `desc` for `scene` in `dir`.
fn cache_path(dir: &Path, key: u64) -> PathBuf {
    dir.join(format!("truth-{key:016x}.bin"))
}

fn cache_key(scene: &Scene, desc: &TruthDesc) -> u64 {
    hash_words(&[
        scene.content_hash(),
        u64::from(desc.width),
        u64::from(desc.height),
        u64::from(desc.spp),
        u64::from(desc.probes),
        desc.seed,
        u64::from(desc.max_bounces),
    ])
}

/// The ground truth of `scene` for the light-field shapes `field_shapes` (scene shape
/// indices), from the cache in `dir` or computed (and cached).
pub fn ground_truth(
    integrator: &Integrator<'_>,
    field_shapes: &[usize],
    desc: &TruthDesc,
    dir: &Path,
) -> Result<Truth> {
    if desc.width == 0 || desc.height == 0 || desc.spp == 0 {
        bail!(
            "ground truth {}×{} with {} spp: every value must be at least 1",
            desc.width,
            desc.height,
            desc.spp
        );
    }
    let scene = integrator.tracer.scene;
    let started = Instant::now();
    let pixel_hits = camera_hits(&integrator.tracer, field_shapes, desc)?;
    let probe_hits = probe_points(&integrator.tracer, field_shapes, desc)?;
    let key = cache_key(scene, desc);
    let path = cache_path(dir, key);
    let count = pixel_hits.len() + probe_hits.len();
    let (values, paths, seconds, cached) = match read_cache(&path, key, 2 * count) {
        Some((values, paths, seconds)) => (values, paths, seconds, true),
        None => {
            let (values, paths) = trace_truth(integrator, desc, &pixel_hits, &probe_hits);
            let seconds = started.elapsed().as_secs_f64();
            write_cache(&path, key, &values, paths, seconds)?;
            (values, paths, seconds, false)
        }
    };
    let (means, halves) = values.split_at(count);
    let (image, probe_radiance) = means.split_at(pixel_hits.len());
    Ok(Truth {
        pixels: pixel_hits.iter().map(field_query).collect(),
        image: image.to_vec(),
        image_half_difference: halves[..pixel_hits.len()].to_vec(),
        probes: probe_hits.iter().map(|(q, _)| *q).collect(),
        probe_radiance: probe_radiance.to_vec(),
        paths,
        seconds,
        cached,
    })
}

/// `desc.spp` paths of L(x→ω) at every camera hit (pixels first, then the probes; a miss is
/// black), then every value's half difference (module docs), and the paths traced. Sample
/// sequences are seeded by the value's index.
fn trace_truth(
    integrator: &Integrator<'_>,
    desc: &TruthDesc,
    pixel_hits: &[Option<(FieldQuery, SurfaceHit)>],
    probe_hits: &[(FieldQuery, SurfaceHit)],
) -> (Vec<Vec3>, u64) {
    let estimate = |index: usize, hit: &SurfaceHit, wo: Vec3| {
        let mut sampler = Sampler::new(hash_words(&[desc.seed, TRUTH_STREAM, index as u64]));
        let (mut sum, mut first) = (Vec3::ZERO, Vec3::ZERO);
        let half = desc.spp / 2;
        for s in 0..desc.spp {
            if s == half {
                first = sum;
            }
            sampler.start(s);
            sum += integrator.radiance_from(hit, wo, &mut sampler);
        }
        let difference = if half == 0 {
            Vec3::ZERO
        } else {
            first / half as f32 - (sum - first) / (desc.spp - half) as f32
        };
        (sum / desc.spp as f32, difference)
    };
    let all: Vec<Option<(FieldQuery, SurfaceHit)>> = pixel_hits
        .iter()
        .copied()
        .chain(probe_hits.iter().map(|&h| Some(h)))
        .collect();
    let (mut values, halves): (Vec<Vec3>, Vec<Vec3>) = all
        .par_iter()
        .enumerate()
        .map(|(i, h)| h.map_or((Vec3::ZERO, Vec3::ZERO), |(q, hit)| estimate(i, &hit, q.wo)))
        .unzip();
    values.extend(halves);
    let traced = all.iter().filter(|h| h.is_some()).count() as u64;
    (values, traced * u64::from(desc.spp))
}

/// Per pixel centre, the primary ray's hit (`None`: a miss) with its query; a hit that is not
/// a field pixel carries the shape [`NOT_FIELD`]. Every hit is path-traced for the truth, so
/// the truth image is a whole picture.
fn camera_hits(
    tracer: &Tracer<'_>,
    field_shapes: &[usize],
    desc: &TruthDesc,
) -> Result<Vec<Option<(FieldQuery, SurfaceHit)>>> {
    let scene = tracer.scene;
    let camera = scene.camera_or_default(None)?;
    let (w, h) = (desc.width, desc.height);
    let aspect = w as f32 / h as f32;
    Ok((0..w * h)
        .into_par_iter()
        .map(|i| {
            let film = Vec2::new(
                ((i % w) as f32 + 0.5) / w as f32,
                ((i / w) as f32 + 0.5) / h as f32,
            );
            let ray = camera.ray(film, aspect);
            let dir = ray.dir.normalize_or_zero();
            let hit = tracer.intersect(
                &Ray {
                    origin: ray.origin,
                    dir,
                },
                f32::INFINITY,
            )?;
            let wo = -dir;
            let shape = hit.shape as usize;
            let material = &scene.materials[scene.shapes[shape].material];
            let front = wo.dot(hit.geometric_normal) > 0.0 || material.transmission > 0.0;
            let uv = hit.lightmap_uv(&scene.shapes[shape]);
            let query = FieldQuery {
                shape,
                uv,
                wo,
                normal: hit.shading_normal,
            };
            let field = front && field_shapes.contains(&shape);
            Some((
                FieldQuery {
                    shape: if field { shape } else { NOT_FIELD },
                    ..query
                },
                hit,
            ))
        })
        .collect())
}

/// The query of a pixel the light field answers.
fn field_query(hit: &Option<(FieldQuery, SurfaceHit)>) -> Option<FieldQuery> {
    hit.map(|(q, _)| q).filter(|q| q.shape != NOT_FIELD)
}

/// `desc.probes` points uniform by area over `field_shapes`, each with a direction uniform
/// over its upper hemisphere.
fn probe_points(
    tracer: &Tracer<'_>,
    field_shapes: &[usize],
    desc: &TruthDesc,
) -> Result<Vec<(FieldQuery, SurfaceHit)>> {
    let scene = tracer.scene;
    let mut triangles = Vec::new();
    let mut cumulative = Vec::new();
    let mut total = 0.0f64;
    for &s in field_shapes {
        let shape = &scene.shapes[s];
        for t in 0..shape.triangles.len() {
            let [a, b, c] = shape.triangle(t);
            let area = f64::from((b - a).cross(c - a).length() * 0.5);
            if area > 0.0 {
                total += area;
                triangles.push((s, t));
                cumulative.push(total);
            }
        }
    }
    if triangles.is_empty() && desc.probes > 0 {
        bail!("no light-field shape has a triangle of non-zero area to put probes on");
    }
    let draw = |i: u32, d: u64| unit_f32(hash_words(&[desc.seed, PROBE_STREAM, u64::from(i), d]));
    Ok((0..desc.probes)
        .map(|i| {
            let pick = f64::from(draw(i, 0)) * total;
            let index = cumulative
                .partition_point(|&c| c < pick)
                .min(triangles.len() - 1);
            let (shape, triangle) = triangles[index];
            let (r1, r2) = (draw(i, 1).sqrt(), draw(i, 2));
            let barycentric = Vec2::new(r1 * (1.0 - r2), r1 * r2);
            let hit = tracer.surface(shape as u32, triangle as u32, barycentric);
            let wo = hemisphere(hit.geometric_normal, draw(i, 3), draw(i, 4));
            let uv = hit.lightmap_uv(&scene.shapes[shape]);
            (
                FieldQuery {
                    shape,
                    uv,
                    wo,
                    normal: hit.shading_normal,
                },
                hit,
            )
        })
        .collect())
}

/// A direction uniform over the hemisphere about `n` from two uniform numbers.
fn hemisphere(n: Vec3, u1: f32, u2: f32) -> Vec3 {
    let cos_theta = u1.max(1e-3);
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    let phi = std::f32::consts::TAU * u2;
    let (t, b) = n.any_orthonormal_pair();
    (t * sin_theta * phi.cos() + b * sin_theta * phi.sin() + n * cos_theta).normalize()
}

/// The cached values when `path` holds `count` of them for `key`; anything else is a miss.
fn read_cache(path: &Path, key: u64, count: usize) -> Option<(Vec<Vec3>, u64, f64)> {
    let bytes = std::fs::read(path).ok()?;
    let header = 8 + 8 + 8 + 8 + 8;
    if bytes.len() != header + count * 12 || &bytes[..8] != MAGIC {
        return None;
    }
    let word = |at: usize| u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap_or([0; 8]));
    if word(8) != key || word(16) != count as u64 {
        return None;
    }
    let paths = word(24);
    let seconds = f64::from_bits(word(32));
    let values = bytes[header..]
        .chunks_exact(12)
        .map(|c| {
            let f = |j: usize| f32::from_le_bytes([c[j], c[j + 1], c[j + 2], c[j + 3]]);
            Vec3::new(f(0), f(4), f(8))
        })
        .collect();
    Some((values, paths, seconds))
}

fn write_cache(path: &Path, key: u64, values: &[Vec3], paths: u64, seconds: f64) -> Result<()> {
    let mut bytes = Vec::with_capacity(40 + values.len() * 12);
    bytes.extend_from_slice(MAGIC);
    for word in [key, values.len() as u64, paths, seconds.to_bits()] {
        bytes.extend_from_slice(&word.to_le_bytes());
    }
    for v in values {
        for c in v.to_array() {
            bytes.extend_from_slice(&c.to_le_bytes());
        }
    }
    write_bytes_atomically(path, &bytes).context("caching the ground truth")
}
