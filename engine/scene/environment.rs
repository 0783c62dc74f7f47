//! The environment: radiance `Le(ω)` arriving from infinitely far away, seen by every ray
//! that leaves the scene (DESIGN §5: radiance arriving from −ω is `Le(ω)` for an escaping
//! ray of direction ω).
//!
//! Two kinds: a uniform radiance (`--env white` is radiance 1, the white-furnace convention a
//! scene without any light is lit by), and an equirectangular map read from `.exr` (crate
//! `exr`) or Radiance `.hdr` (crate `image`), multiplied by `--env-scale`. The map uses the
//! seed's lat-long parameterisation of [`crate::math::latlong_coords`]:
//! `u = 0.5 + atan2(Dx, −Dz)/(2π)`, `v = arccos(Dy)/π`, texel row 0 at the top (v = 0, +Y).
//! Lookups are nearest-texel: the map *is* a piecewise-constant function, the same function
//! the tracer's importance sampling distribution is built from, so the two agree exactly.

use crate::math::latlong_coords;
use anyhow::{bail, ensure, Context, Result};
use glam::Vec3;
use std::path::Path;

/// What an escaping ray sees.
#[derive(Clone, Debug, PartialEq)]
pub enum Environment {
    /// The same radiance from every direction.
    Uniform(Vec3),
    /// An equirectangular radiance map.
    Map(EnvironmentMap),
}

/// An equirectangular map of linear radiance, the scale already applied.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvironmentMap {
    /// The file it came from (for messages and `Display`).
    pub source: String,
    pub width: u32,
    pub height: u32,
    /// The scale applied to the file's values (`--env-scale`).
    pub scale: f32,
    /// Row-major, top row (straight up) first; finite and ≥ 0.
    pub texels: Vec<Vec3>,
}

impl Environment {
    /// The white furnace: radiance 1 from every direction.
    pub const WHITE: Environment = Environment::Uniform(Vec3::ONE);

    /// `Le(ω)` for an escaping ray of unit direction `dir`.
    pub fn radiance(&self, dir: Vec3) -> Vec3 {
        match self {
            Environment::Uniform(l) => *l,
            Environment::Map(map) => {
                let (x, y) = map.texel_of(dir);
                map.texels[y * map.width as usize + x]
            }
        }
    }

    /// Reads an equirectangular map from `path` (`.exr` or `.hdr`) and multiplies it by
    /// `scale`.
    pub fn load_map(path: &Path, scale: f32) -> Result<Environment> {
        ensure!(
            scale.is_finite() && scale >= 0.0,
            "--env-scale {scale}: must be a finite number ≥ 0"
        );
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let (width, height, texels) = match ext.as_deref() {
            Some("exr") => read_exr(path),
            Some("hdr") => read_hdr(path),
            _ => bail!(
                "environment map {}: expected a .exr or .hdr file",
                path.display()
            ),
        }
        .with_context(|| format!("reading environment map {}", path.display()))?;
        EnvironmentMap::new(path.display().to_string(), width, height, texels, scale)
            .map(Environment::Map)
    }
}

impl EnvironmentMap {
    /// A map of `width × height` texels (row-major, top row first) times `scale`; refuses an
    /// empty map, a texel count that does not match, and texels that are negative or not
    /// finite (naming the first).
    pub fn new(
        source: String,
        width: u32,
        height: u32,
        texels: Vec<Vec3>,
        scale: f32,
    ) -> Result<Self> {
        ensure!(
            width > 0 && height > 0,
            "environment map {source}: {width}×{height} has no texels"
        );
        ensure!(
            texels.len() == width as usize * height as usize,
            "environment map {source}: {} texels for {width}×{height}",
            texels.len()
        );
        if let Some(i) = texels
            .iter()
            .position(|t| !t.is_finite() || t.min_element() < 0.0)
        {
            bail!(
                "environment map {source}: texel ({}, {}) is {:?}; radiance must be finite and ≥ 0",
                i % width as usize,
                i / width as usize,
                texels[i]
            );
        }
        let texels = texels.into_iter().map(|t| t * scale).collect();
        Ok(Self {
            source,
            width,
            height,
            scale,
            texels,
        })
    }

    /// The (column, row) of the texel direction `dir` falls in.
    pub fn texel_of(&self, dir: Vec3) -> (usize, usize) {
        let (xi1, xi2) = latlong_coords(dir);
        let u = (0.5 * xi1).clamp(0.0, 1.0);
        let x = ((u * self.width as f32) as usize).min(self.width as usize - 1);
        let y = ((xi2 * self.height as f32) as usize).min(self.height as usize - 1);
        (x, y)
    }
}

impl std::fmt::Display for Environment {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Environment::Uniform(l) if *l == Vec3::ONE => write!(f, "white (uniform radiance 1)"),
            Environment::Uniform(l) => write!(f, "uniform radiance ({}, {}, {})", l.x, l.y, l.z),
            Environment::Map(m) => write!(
                f,
                "map {} ({}×{}, scale {})",
                m.source, m.width, m.height, m.scale
            ),
        }
    }
}

type Texels = (u32, u32, Vec<Vec3>);

/// The first RGB(A) layer of an OpenEXR file (alpha ignored).
fn read_exr(path: &Path) -> Result<Texels> {
    use exr::prelude::*;
    let image = read_first_rgba_layer_from_file(
        path,
        |resolution, _| {
            let (w, h) = (resolution.width(), resolution.height());
            (w, vec![glam::Vec3::ZERO; w * h])
        },
        |(w, texels), position, (r, g, b, _a): (f32, f32, f32, f32)| {
            texels[position.y() * *w + position.x()] = glam::Vec3::new(r, g, b);
        },
    )?;
    let size = image.layer_data.size;
    let (_, texels) = image.layer_data.channel_data.pixels;
    Ok((dimension(size.width())?, dimension(size.height())?, texels))
}

/// A Radiance RGBE file, decoded to linear floats.
fn read_hdr(path: &Path) -> Result<Texels> {
    let image = image::ImageReader::open(path)?
        .with_guessed_format()?
        .decode()?
        .to_rgb32f();
    let (w, h) = image.dimensions();
    let texels = image
        .pixels()
        .map(|p| Vec3::new(p.0[0], p.0[1], p.0[2]))
        .collect();
    Ok((w, h, texels))
}

fn dimension(n: usize) -> Result<u32> {
    u32::try_from(n).with_context(|| format!("{n} texels is too wide"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lookup_follows_the_equirect_convention() {
        // 4×2: column 2 (u ∈ [0.5, 0.75)) of the top row is where −Z tilted up lands.
        let texels = (0..8).map(|i| Vec3::splat(i as f32)).collect();
        let map = EnvironmentMap::new("t".into(), 4, 2, texels, 2.0).unwrap();
        let env = Environment::Map(map);
        let up_front = Vec3::new(0.01, 1.0, -1.0).normalize();
        assert_eq!(env.radiance(up_front), Vec3::splat(4.0), "texel (2, 0) × 2");
        // +X is u = 0.75: column 3; below the horizon: row 1.
        let down_right = Vec3::new(1.0, -0.5, 0.0).normalize();
        assert_eq!(
            env.radiance(down_right),
            Vec3::splat(14.0),
            "texel (3, 1) × 2"
        );
    }

    #[test]
    fn bad_maps_are_refused_with_the_texel() {
        let err = EnvironmentMap::new("m.exr".into(), 2, 1, vec![Vec3::ONE, Vec3::NAN], 1.0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("m.exr") && err.contains("(1, 0)"), "{err}");
        assert!(EnvironmentMap::new("m".into(), 0, 1, vec![], 1.0).is_err());
        assert!(Environment::load_map(Path::new("x.png"), 1.0).is_err());
        assert!(Environment::load_map(Path::new("x.exr"), f32::NAN).is_err());
    }
}
