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

#[cfg(test)]
mod tests {
    //! Alpha as authored ([`AlphaMode`], tested in `Tracer`): probes behind a cut-out.
    use super::*;
    use crate::scene::{AlphaMode, Material, Scene, Shape, Texture, TextureRef, Wrap};
    use crate::trace::integrator::PathParams;
    use glam::{Affine2, Vec2, Vec4};

    /// A horizontal 2 m square at height `y`, facing up (or down), UVs u = (x + 1)/2.
    fn square(material: usize, y: f32, up: bool) -> Shape {
        let mut positions = vec![
            Vec3::new(-1.0, y, 1.0),
            Vec3::new(1.0, y, 1.0),
            Vec3::new(1.0, y, -1.0),
            Vec3::new(-1.0, y, -1.0),
        ];
        if !up {
            positions.reverse();
        }
        let uv0 = positions
            .iter()
            .map(|p| Vec2::new((p.x + 1.0) / 2.0, (1.0 - p.z) / 2.0))
            .collect();
        Shape {
            name: format!("square{material}"),
            material,
            normals: vec![if up { Vec3::Y } else { Vec3::NEG_Y }; 4],
            positions,
            uv0,
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            ..Default::default()
        }
    }

    fn black(emissive: f32) -> Material {
        Material {
            base_color: Vec4::new(0.0, 0.0, 0.0, 1.0),
            metallic: 0.0,
            specular: 0.0,
            emissive: Vec3::splat(emissive),
            ..Default::default()
        }
    }

    /// A white floor at y = 0, a black occluder of `occluder` at y = 1 whose base-colour
    /// texture is opaque for x < 0 and a hole (α 0) for x > 0, a light of radiance 1 at y = 2
    /// facing down, all 2 m squares: the floor sees the light only through the occluder.
    fn sandwich(occluder: Material) -> Scene {
        let floor = Material {
            base_color: Vec4::new(0.8, 0.8, 0.8, 1.0),
            ..black(0.0)
        };
        let occluder = Material {
            base_color_texture: Some(TextureRef {
                texture: 0,
                texcoord: 0,
                transform: Affine2::IDENTITY,
            }),
            ..occluder
        };
        Scene {
            name: "sandwich".into(),
            shapes: vec![
                square(0, 0.0, true),
                square(1, 1.0, false),
                square(2, 2.0, false),
            ],
            materials: vec![floor, occluder, black(1.0)],
            textures: vec![Texture {
                name: "cut-out".into(),
                width: 2,
                height: 1,
                texels: vec![Vec4::new(1.0, 1.0, 1.0, 1.0), Vec4::new(1.0, 1.0, 1.0, 0.0)],
                wrap: [Wrap::ClampToEdge; 2],
                linear: false,
            }],
            ..Default::default()
        }
    }

    /// The path-traced radiance leaving the floor upwards at (x, 0, 0).
    fn floor_radiance(scene: &Scene, x: f32) -> f32 {
        let integrator = Integrator::new(Tracer::new(scene), PathParams::default());
        let rays = [ProbeRay {
            point: Vec3::new(x, 0.0, 0.0),
            direction: Vec3::Y,
        }];
        let hits = locate(&integrator.tracer, &rays).unwrap();
        probe_reference(&integrator, &rays, &hits, 4096, 7)[0].x
    }

    #[test]
    fn an_alpha_mask_cut_out_lets_light_through_and_blend_lets_through_one_minus_alpha() {
        let opaque = sandwich(black(0.0));
        assert_eq!(
            floor_radiance(&opaque, 0.5),
            0.0,
            "opaque occluder: no light"
        );
        let mask = sandwich(Material {
            alpha_mode: AlphaMode::Mask(0.5),
            ..black(0.0)
        });
        let (under_hole, under_cover) = (floor_radiance(&mask, 0.5), floor_radiance(&mask, -0.5));
        assert!(under_hole > 0.05, "through the hole: {under_hole}");
        assert!(
            under_cover < 0.7 * under_hole,
            "half covered: {under_cover} vs {under_hole}"
        );
        // Without the texture, α = 0.5 everywhere: below a cutoff of 0.6 the whole occluder is
        // a hole, and BLEND passes half the light.
        let hole = |mode| {
            let mut s = sandwich(Material {
                alpha_mode: mode,
                base_color: Vec4::new(0.0, 0.0, 0.0, 0.5),
                ..black(0.0)
            });
            s.materials[1].base_color_texture = None;
            s
        };
        let open = floor_radiance(&hole(AlphaMode::Mask(0.6)), 0.5);
        let half = floor_radiance(&hole(AlphaMode::Blend), -0.5);
        assert!(open > under_hole, "{open} vs {under_hole}");
        assert!(
            (half / open - 0.5).abs() < 0.05,
            "BLEND α 0.5: {half} of {open}"
        );
    }
}
