//! Reading a compressed file: the table at once, each shape's maps on demand ("Reading" in
//! the [module docs](super)).
#![forbid(unsafe_code)]

use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use half::f16;
use half::slice::HalfFloatSliceExt;

use super::checks::{check_cluster_ids, check_finite};
use super::info::{CompressedShapeInfo, Precision, ShapeFigures, SlfHeader, SlfShape};
use super::maps::{BlockEntry, Map};
use super::table::read_table;
use crate::slf::container::{self, check_crc, f32_from_le_in_place, read_at, SharedFile};
use crate::slf::settings::Compression;
use crate::slf::Compressed;

/// Reads a compressed SLF file: the table at once, each shape's maps on demand.
pub struct SlfReader {
    path: PathBuf,
    file: SharedFile,
    header: SlfHeader,
    shapes: Vec<(CompressedShapeInfo, ShapeFigures)>,
    blocks: Vec<[BlockEntry; 4]>,
}

impl SlfReader {
    /// Opens `path`, validating the preamble, the shape table, every block's placement and the
    /// file length. Nothing is allocated from a number in the file before it is bounded.
    pub fn open(path: &Path) -> Result<SlfReader> {
        let context = || format!("reading compressed SLF {}", path.display());
        let (mut file, len) = container::open(path).with_context(context)?;
        let table = read_table(&mut file, len).with_context(context)?;
        let (header, entries) = (table.header, table.entries);
        Ok(SlfReader {
            path: path.to_path_buf(),
            file: SharedFile::new(file),
            header,
            blocks: entries.iter().map(|entry| entry.blocks).collect(),
            shapes: entries
                .into_iter()
                .map(|entry| (entry.info, entry.figures))
                .collect(),
        })
    }

    /// Hashes, precision and shape count.
    pub fn header(&self) -> &SlfHeader {
        &self.header
    }

    /// Every shape's info and figures, in file order, without the maps.
    pub fn shapes(&self) -> &[(CompressedShapeInfo, ShapeFigures)] {
        &self.shapes
    }

    /// The index of the shape named `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.shapes.iter().position(|(info, _)| info.name == name)
    }

    /// The file this reader reads.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Shape `index` with its maps decoded to f32 (from f16 when stored so), every block's CRC,
    /// every cluster id and every value checked.
    pub fn read_shape(&self, index: usize) -> Result<SlfShape> {
        let (info, figures) = self.shapes.get(index).with_context(|| {
            format!(
                "{}: shape {index} does not exist ({} shapes)",
                self.path.display(),
                self.shapes.len()
            )
        })?;
        let blocks = &self.blocks[index];
        let context = || format!("{}: shape {index} '{}'", self.path.display(), info.name);
        let Compression { k, clusters } = info.settings.compression;
        let mut file = self.file.lock();
        let floats = |file: &mut File, map: Map| -> Result<Vec<f32>> {
            let block = &blocks[map as usize];
            let values = read_floats(file, block, self.header.precision)
                .with_context(|| format!("reading the {}", map.name()))?;
            check_finite(&values, map)?;
            Ok(values)
        };
        // In file order: mean, cluster ids, surface, view.
        let mean = floats(&mut file, Map::Mean).with_context(context)?;
        let cluster_of = read_ids(&mut file, &blocks[Map::ClusterIds as usize])
            .and_then(|ids| check_cluster_ids(&ids, clusters).map(|()| ids))
            .map(|ids| {
                if k == 0 {
                    vec![0; info.rows() as usize]
                } else {
                    ids
                }
            })
            .with_context(|| format!("{}: the {}", context(), Map::ClusterIds.name()))?;
        let surface = floats(&mut file, Map::Surface).with_context(context)?;
        let view = floats(&mut file, Map::View).with_context(context)?;
        // Dimensions are bounded by `validate_info`, so these fit a usize on 64-bit targets.
        let data = Compressed {
            rows: info.rows() as usize,
            columns: info.columns() as usize,
            terms: k as usize,
            clusters: clusters as usize,
            mean,
            cluster_of,
            surface,
            view,
        };
        Ok(SlfShape {
            info: info.clone(),
            figures: figures.clone(),
            data,
        })
    }
}

/// Reads a float block (validated against the file length by `check_placement`) and checks
/// its CRC.
fn read_floats(file: &mut File, block: &BlockEntry, precision: Precision) -> Result<Vec<f32>> {
    let count = value_count(block, precision.bytes_per_value())?;
    match precision {
        Precision::F32 => {
            let mut values = vec![0f32; count];
            read_block(file, block, bytemuck::cast_slice_mut(&mut values))?;
            f32_from_le_in_place(&mut values);
            Ok(values)
        }
        Precision::F16 => {
            let mut halves = vec![f16::ZERO; count];
            read_block(file, block, bytemuck::cast_slice_mut(&mut halves))?;
            if cfg!(target_endian = "big") {
                for half in &mut halves {
                    *half = f16::from_bits(u16::from_le(half.to_bits()));
                }
            }
            let mut values = vec![0f32; count];
            halves.convert_to_f32_slice(&mut values);
            Ok(values)
        }
    }
}

fn read_ids(file: &mut File, block: &BlockEntry) -> Result<Vec<u32>> {
    let mut ids = vec![0u32; value_count(block, 4)?];
    read_block(file, block, bytemuck::cast_slice_mut(&mut ids))?;
    for id in &mut ids {
        *id = u32::from_le(*id);
    }
    Ok(ids)
}

fn value_count(block: &BlockEntry, value_bytes: usize) -> Result<usize> {
    usize::try_from(block.len / value_bytes as u64)
        .with_context(|| format!("a block of {} bytes does not fit in memory", block.len))
}

fn read_block(file: &mut File, block: &BlockEntry, target: &mut [u8]) -> Result<()> {
    read_at(file, block.offset, target)?;
    check_crc(target, block.crc)
        .with_context(|| format!("corrupt block at {}+{} bytes", block.offset, block.len))
}
