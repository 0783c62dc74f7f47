//! Images on disk: `.exr` holds linear radiance (f32 RGB), `.png` a tone-mapped sRGB image
//! (exposure, then the ACES filmic curve fit of Narkowicz 2015, then the sRGB encoding).
//! Both are written atomically.

use crate::files::{write_atomically, write_bytes_atomically};
use anyhow::{bail, Context, Result};
use glam::Vec3;
use std::path::Path;

/// A linear RGB image, row-major, top row first.
#[derive(Clone, Debug)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Vec3>,
}

/// ACES filmic fit (Narkowicz 2015): maps [0, ∞) to [0, 1).
fn aces(x: f32) -> f32 {
    let (a, b, c, d, e) = (2.51, 0.03, 2.43, 0.59, 0.14);
    ((x * (a * x + b)) / (x * (c * x + d) + e)).clamp(0.0, 1.0)
}

/// The sRGB encoding of a linear value in [0, 1].
pub fn srgb_encode(x: f32) -> f32 {
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// 8-bit sRGB of a linear radiance value after `exposure` stops.
pub fn tone_map(c: Vec3, exposure: f32) -> [u8; 3] {
    let scale = 2f32.powf(exposure);
    (c * scale)
        .to_array()
        .map(|v| (srgb_encode(aces(v.max(0.0))) * 255.0 + 0.5) as u8)
}

impl Image {
    /// Writes `.exr` (linear) or `.png` (tone-mapped with `exposure` stops), by extension.
    pub fn write(&self, path: &Path, exposure: f32) -> Result<()> {
        let extension = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match extension.as_deref() {
            Some("exr") => self.write_exr(path),
            Some("png") => self.write_png(path, exposure),
            _ => bail!("{}: unknown image type (use .exr or .png)", path.display()),
        }
    }

    fn write_exr(&self, path: &Path) -> Result<()> {
        let (w, h) = (self.width as usize, self.height as usize);
        write_atomically(path, |out| {
            let channels = exr::prelude::SpecificChannels::rgb(|p: exr::prelude::Vec2<usize>| {
                let c = self.pixels[p.y() * w + p.x()];
                (c.x, c.y, c.z)
            });
            let image = exr::prelude::Image::from_channels((w, h), channels);
            let mut buffer = std::io::Cursor::new(Vec::new());
            exr::prelude::WritableImage::write(&image)
                .to_buffered(&mut buffer)
                .map_err(|e| anyhow::anyhow!("encoding EXR: {e}"))?;
            std::io::Write::write_all(out, buffer.get_ref()).context("writing EXR")?;
            Ok(())
        })
    }

    fn write_png(&self, path: &Path, exposure: f32) -> Result<()> {
        let mut bytes = Vec::new();
        {
            let mut encoder = png::Encoder::new(&mut bytes, self.width, self.height);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
            let mut writer = encoder.write_header().context("encoding PNG")?;
            let data: Vec<u8> = self
                .pixels
                .iter()
                .flat_map(|&c| tone_map(c, exposure))
                .collect();
            writer.write_image_data(&data).context("encoding PNG")?;
        }
        write_bytes_atomically(path, &bytes)
    }
}
