//! What a compressed file says about itself and each shape: the public types of the format
//! (see the [module docs](super)).
#![forbid(unsafe_code)]

use std::fmt;

use anyhow::{bail, Result};

use crate::slf::container::Framing;
use crate::slf::raw::RawShapeInfo;
use crate::slf::settings::{Compression, ShapeSettings};
use crate::slf::Compressed;

/// The first 8 bytes of every compressed SLF file.
pub const MAGIC: [u8; 8] = *b"SLFCPCA\0";
/// The newest format version this build reads and writes: 2, the version of files with a
/// shape on a direction map other than lat-long (others are written as version 1).
pub const FORMAT_VERSION: u32 = 2;
/// The version that stores each shape's direction map.
pub const MAPS_VERSION: u32 = 2;

/// How the compressed format names its parts.
pub(super) const FRAMING: Framing = Framing {
    magics: &[MAGIC],
    version: FORMAT_VERSION,
    file: "compressed SLF file",
    header: "shape table",
    short: "table",
    last_piece: "map block",
};

/// How the maps' values are stored (cluster ids are always u32).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// IEEE binary32: exact.
    F32,
    /// IEEE binary16, rounded to nearest even: half the size, finite only within ±65504.
    F16,
}

impl Precision {
    /// Bytes of one stored map value: 4 or 2.
    pub fn bytes_per_value(self) -> usize {
        match self {
            Precision::F32 => 4,
            Precision::F16 => 2,
        }
    }

    pub(super) fn code(self) -> u32 {
        match self {
            Precision::F32 => 0,
            Precision::F16 => 1,
        }
    }

    pub(super) fn from_code(code: u32) -> Result<Precision> {
        match code {
            0 => Ok(Precision::F32),
            1 => Ok(Precision::F16),
            _ => bail!("unknown precision code {code} (0 = f32, 1 = f16)"),
        }
    }
}

impl fmt::Display for Precision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Precision::F32 => "f32",
            Precision::F16 => "f16",
        })
    }
}

/// One shape's grid, sampling and compression.
#[derive(Clone, Debug, PartialEq)]
pub struct CompressedShapeInfo {
    /// The shape's name (mesh/primitive), unique within a file.
    pub name: String,
    /// The bake's grid and sampling, and the compression actually used: k terms per cluster
    /// and channel, η clusters (≤ the planned η).
    pub settings: ShapeSettings,
}

impl CompressedShapeInfo {
    /// The grid of the raw shape `raw` with the terms and clusters `data` actually has.
    pub fn of(raw: &RawShapeInfo, data: &Compressed) -> Self {
        let compression = Compression {
            k: data.terms as u32,
            clusters: data.clusters as u32,
        };
        Self {
            name: raw.name.clone(),
            settings: ShapeSettings {
                compression,
                ..raw.settings
            },
        }
    }

    /// m = X·Y, the number of points.
    pub fn rows(&self) -> u64 {
        self.settings.grid.rows()
    }

    /// n = Z·W, the number of directions.
    pub fn columns(&self) -> u64 {
        self.settings.grid.columns()
    }
}

/// What the compression of one shape measured, stored beside its maps.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeFigures {
    /// Seed Eq. 2.5 memory in bytes at the stored precision.
    pub memory_bytes: u64,
    /// Bytes of the raw f32 matrix (m·n·3·4).
    pub raw_bytes: u64,
    /// raw_bytes / memory_bytes.
    pub compression_ratio: f64,
    /// The error of seed Eq. 2.4.
    pub eq24_error: f64,
    /// RMSE of the reconstruction relative to the RMS of the input.
    pub relative_rmse: f64,
    /// PSNR of the reconstruction in dB.
    pub psnr_db: f64,
    /// The extra relative RMSE of f16 storage against f32, where it was measured.
    pub f16_relative_rmse: Option<f64>,
    /// Which backend compressed the shape (`cpu`, `gpu: <device>`), ≤ 64 bytes.
    pub backend: String,
    /// Wall-clock seconds per stage (≤ 64 stages, names ≤ 64 bytes).
    pub stage_seconds: Vec<(String, f64)>,
}

/// One shape of a compressed file: its grid, figures and maps.
#[derive(Clone, Debug, PartialEq)]
pub struct SlfShape {
    /// Its name and settings.
    pub info: CompressedShapeInfo,
    /// What its compression measured.
    pub figures: ShapeFigures,
    /// Its maps.
    pub data: Compressed,
}

/// What a compressed file says about itself before its shapes.
#[derive(Clone, Debug, PartialEq)]
pub struct SlfHeader {
    /// Hash of the scene content the bake was made from.
    pub scene_hash: u64,
    /// Hash of the bake settings.
    pub settings_hash: u64,
    /// How the maps are stored.
    pub precision: Precision,
    /// The number of shapes.
    pub shape_count: u32,
}
