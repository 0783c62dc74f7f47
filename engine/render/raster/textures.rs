//! One compressed shape as the textures of DESIGN §3, and their upload.
//!
//! The layouts (what `shaders_glsl/raster/reconstruct.glsl` reads):
//! - **surface map** U: 3D X×Y×k; texel (x, y, t) = RGB of term t of texel (x, y).
//! - **view atlas** V: 3D (t·(Z+2))×(t·(W+2))×k with t = ⌈√η⌉ tiles per side; cluster i's Z×W
//!   tile has its corner at ((i mod t)·(Z+2), (i div t)·(W+2)) and its cell (u, v) at corner +
//!   (1 + u, 1 + v); slice = term. The 1-texel gutter around every tile keeps hardware
//!   bilinear filtering inside the tile and makes it cross the map's borders as the CPU lookup
//!   does: each gutter texel copies the cell the map's border rule names
//!   (`DirectionGrid::cell`: on the lat-long map gutter columns copy the opposite edge column,
//!   the azimuth wrapping, and gutter rows the edge row, the polar angle clamping; the
//!   hemisphere clamps both; the reflected map folds both, as the octahedron's edges do).
//!   Tiles of unused clusters (η < t²) stay zero.
//! - **mean map** μ: 2D X×Y, RGB (alpha 1).
//! - **cluster ids** χ: 2D X×Y, R32UI.
//! - **cluster map**: 2D t×t, R32UI; entry (i mod t, i div t) is cluster i's tile corner as
//!   `x | y << 16` (the atlas is at most 65535 texels wide, far above any device limit).
//!
//! The float maps are RGBA16F when the `.slf` stores f16 (its values are f16 already, so the
//! upload is exact) and RGBA32F when it stores f32. A view-independent shape (a 1×1 grid)
//! whose every U·V product is zero — what compression of a one-column matrix gives, its
//! residual being zero — needs the mean alone: [`ShapeLayout::mean_only`].
#![forbid(unsafe_code)]

use crate::gpu::{Device, Format, Image, ImageDesc};
use crate::math::{DirectionGrid, DirectionMap};
use crate::slf::compressed::{CompressedShapeInfo, Precision};
use crate::slf::settings::Grid;
use crate::slf::Compressed;
use anyhow::{bail, Context, Result};
use half::f16;
use std::sync::Arc;

/// Texels of the gutter on each side of a view-atlas tile.
pub const GUTTER: u32 = 1;

/// The texel layouts of one shape, on the CPU (RGBA texels, x fastest, then y, then depth).
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeLayout {
    /// X, Y.
    pub spatial: [u32; 2],
    /// Z, W.
    pub grid: [u32; 2],
    /// The direction map Z×W lies on (the reconstruction places the view direction by it).
    pub map: DirectionMap,
    /// k.
    pub terms: u32,
    /// Tiles per side of the atlas, ⌈√η⌉.
    pub tiles_per_side: u32,
    /// Whether the mean alone reconstructs the shape (no surface map, no atlas).
    pub mean_only: bool,
    pub mean: Vec<[f32; 4]>,
    pub cluster_ids: Vec<u32>,
    /// Empty when `mean_only`.
    pub surface: Vec<[f32; 4]>,
    /// Empty when `mean_only`.
    pub atlas: Vec<[f32; 4]>,
    /// t² packed tile corners.
    pub tile_corners: Vec<u32>,
}

/// ⌈√η⌉ in integers.
pub fn tiles_per_side(clusters: u32) -> u32 {
    let mut t = (f64::from(clusters).sqrt() as u32).max(1);
    while t * t < clusters {
        t += 1;
    }
    while t > 1 && (t - 1) * (t - 1) >= clusters {
        t -= 1;
    }
    t
}

impl ShapeLayout {
    /// The layouts of `data`, a shape of grid `info`; errors name the shape.
    pub fn new(info: &CompressedShapeInfo, data: &Compressed) -> Result<Self> {
        let name = &info.name;
        let Grid { x, y, z, w, map } = info.settings.grid;
        check_maps(info, data)?;
        let (rows, k) = (data.rows, data.terms);
        let clusters = u32::try_from(data.clusters.max(1))
            .with_context(|| format!("shape {name:?}: {} clusters", data.clusters))?;
        let t = tiles_per_side(clusters);
        check_atlas_side(name, t, [z, w])?;
        let k32 = u32::try_from(k).with_context(|| format!("shape {name:?}: {k} terms"))?;
        let mean_only = data.columns == 1 && products_vanish(data);
        let mean = (0..rows)
            .map(|r| {
                let m = &data.mean[r * 3..r * 3 + 3];
                [m[0], m[1], m[2], 1.0]
            })
            .collect();
        let (surface, atlas) = if mean_only || k == 0 {
            (Vec::new(), Vec::new())
        } else {
            let grid = info.settings.grid.directions(1);
            (surface_texels(data, rows), atlas_texels(data, grid, t))
        };
        Ok(Self {
            spatial: [x, y],
            grid: [z, w],
            map,
            terms: k32,
            tiles_per_side: t,
            mean_only: mean_only || k == 0,
            mean,
            cluster_ids: data.cluster_of.clone(),
            surface,
            atlas,
            tile_corners: tile_corners(t, [z, w]),
        })
    }

    /// Extent of the view atlas.
    pub fn atlas_extent(&self) -> [u32; 3] {
        let t = self.tiles_per_side;
        [
            t * (self.grid[0] + 2 * GUTTER),
            t * (self.grid[1] + 2 * GUTTER),
            self.terms,
        ]
    }

    /// Extent of the surface map.
    pub fn surface_extent(&self) -> [u32; 3] {
        [self.spatial[0], self.spatial[1], self.terms]
    }
}

/// The maps of `data` have the sizes `info`'s grid gives, and every cluster id is in range.
fn check_maps(info: &CompressedShapeInfo, data: &Compressed) -> Result<()> {
    let name = &info.name;
    let Grid { x, y, z, w, .. } = info.settings.grid;
    let (rows, columns, k) = (data.rows, data.columns, data.terms);
    if rows as u64 != info.rows() || columns as u64 != info.columns() || rows == 0 {
        bail!(
            "shape {name:?}: maps of {rows} points × {columns} directions for a {x}×{y} \
             surface and a {z}×{w} grid"
        );
    }
    let lengths = [
        (data.mean.len(), rows * 3),
        (data.cluster_of.len(), rows),
        (data.surface.len(), rows * k * 3),
        (data.view.len(), data.clusters * columns * k * 3),
    ];
    if lengths.iter().any(|(got, want)| got != want) {
        bail!("shape {name:?}: map lengths (got, expected) {lengths:?} disagree");
    }
    if let Some(id) = data
        .cluster_of
        .iter()
        .find(|&&id| id as usize >= data.clusters)
    {
        bail!(
            "shape {name:?}: cluster id {id} of {} clusters",
            data.clusters
        );
    }
    Ok(())
}

/// The atlas of `t`×`t` tiles of Z×W plus gutters fits the 16 bits a tile corner has per axis.
fn check_atlas_side(name: &str, t: u32, [z, w]: [u32; 2]) -> Result<()> {
    let atlas_side = |cells: u32| u64::from(t) * (u64::from(cells) + 2 * u64::from(GUTTER));
    if atlas_side(z).max(atlas_side(w)) > u64::from(u16::MAX) {
        bail!(
            "shape {name:?}: a view atlas of {}×{} texels ({t}×{t} tiles of {z}×{w} plus \
             gutters) exceeds the 65535 texels a tile corner can address",
            atlas_side(z),
            atlas_side(w)
        );
    }
    Ok(())
}

/// The t² packed tile corners `x | y << 16` of the atlas, cluster i at (i mod t, i div t).
fn tile_corners(t: u32, [z, w]: [u32; 2]) -> Vec<u32> {
    let tile_stride = [z + 2 * GUTTER, w + 2 * GUTTER];
    (0..t * t)
        .map(|i| {
            let cx = (i % t) * tile_stride[0];
            let cy = (i / t) * tile_stride[1];
            cx | (cy << 16)
        })
        .collect()
}

/// Whether U·V is zero for every point, term, direction and channel.
fn products_vanish(data: &Compressed) -> bool {
    let k = data.terms;
    (0..data.rows).all(|row| {
        let cluster = data.cluster_of[row] as usize;
        (0..data.columns).all(|column| {
            (0..k * 3).all(|i| {
                let (t, c) = (i / 3, i % 3);
                data.surface[(row * k + t) * 3 + c]
                    * data.view[((cluster * data.columns + column) * k + t) * 3 + c]
                    == 0.0
            })
        })
    })
}

/// U as X×Y×k RGBA texels.
fn surface_texels(data: &Compressed, rows: usize) -> Vec<[f32; 4]> {
    let k = data.terms;
    let mut texels = Vec::with_capacity(rows * k);
    for t in 0..k {
        for row in 0..rows {
            let u = &data.surface[(row * k + t) * 3..(row * k + t) * 3 + 3];
            texels.push([u[0], u[1], u[2], 0.0]);
        }
    }
    texels
}

/// V of every cluster tiled into the atlas, gutters filled.
fn atlas_texels(data: &Compressed, grid: DirectionGrid, t: u32) -> Vec<[f32; 4]> {
    let k = data.terms;
    let (stride_x, stride_y) = (
        (grid.z + 2 * GUTTER) as usize,
        (grid.w + 2 * GUTTER) as usize,
    );
    let (width, height) = (t as usize * stride_x, t as usize * stride_y);
    let mut texels = vec![[0.0; 4]; width * height * k];
    for cluster in 0..data.clusters {
        let corner_x = (cluster % t as usize) * stride_x;
        let corner_y = (cluster / t as usize) * stride_y;
        for gy in 0..stride_y as i64 {
            for gx in 0..stride_x as i64 {
                // Gutter texels hold the cells the map's border rule names (lat-long: the
                // azimuth wraps and the polar angle clamps; hemisphere: clamps; reflected:
                // folds), so hardware filtering across a border is the CPU's.
                let (u, v) = grid.cell(gx - 1, gy - 1);
                let column = grid.column(u, v);
                for term in 0..k {
                    let at = ((cluster * data.columns + column) * k + term) * 3;
                    let value = &data.view[at..at + 3];
                    let index =
                        (term * height + corner_y + gy as usize) * width + corner_x + gx as usize;
                    texels[index] = [value[0], value[1], value[2], 0.0];
                }
            }
        }
    }
    texels
}

/// The map texel format for a stored precision.
pub fn map_format(precision: Precision) -> Format {
    match precision {
        Precision::F32 => Format::Rgba32Float,
        Precision::F16 => Format::Rgba16Float,
    }
}

/// Texels as the bytes of `format` (RGBA16F or RGBA32F).
pub fn texel_bytes(texels: &[[f32; 4]], format: Format) -> Result<Vec<u8>> {
    match format {
        Format::Rgba32Float => Ok(bytemuck::cast_slice(texels).to_vec()),
        Format::Rgba16Float => Ok(texels
            .iter()
            .flatten()
            .flat_map(|&v| f16::from_f32(v).to_le_bytes())
            .collect()),
        other => bail!("SLF maps are RGBA16F or RGBA32F, not {other:?}"),
    }
}

/// One shape's maps on the GPU. A mean-only shape has no surface map or atlas of its own
/// (the scene binds shared 1×1×1 placeholders).
pub struct ShapeTextures {
    pub layout_info: LayoutInfo,
    /// Shared (`Arc`) with the shape's descriptor set, which keeps its images alive.
    pub surface: Option<Arc<Image>>,
    pub atlas: Option<Arc<Image>>,
    pub mean: Arc<Image>,
    pub cluster_ids: Arc<Image>,
    pub tile_corners: Arc<Image>,
}

/// What the shaders need to know besides the images.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayoutInfo {
    pub spatial: [u32; 2],
    pub grid: [u32; 2],
    pub map: DirectionMap,
    pub terms: u32,
    pub mean_only: bool,
}

impl ShapeTextures {
    /// Creates the images of `layout` and uploads them (waiting for each copy). Every error
    /// names the shape `name`: an extent over a device limit, a format the device lacks,
    /// memory.
    pub fn upload(
        device: &Arc<Device>,
        name: &str,
        layout: &ShapeLayout,
        format: Format,
    ) -> Result<Self> {
        let upload = |desc, map, bytes: &[u8]| upload_map(device, name, desc, map, bytes);
        let [x, y] = layout.spatial;
        let t = layout.tiles_per_side;
        let mean = upload(
            ImageDesc::new_2d(format, [x, y]),
            "mean map",
            &texel_bytes(&layout.mean, format)?,
        )?;
        let cluster_ids = upload(
            ImageDesc::new_2d(Format::R32Uint, [x, y]),
            "cluster ids",
            bytemuck::cast_slice(&layout.cluster_ids),
        )?;
        let tile_corners = upload(
            ImageDesc::new_2d(Format::R32Uint, [t, t]),
            "cluster map",
            bytemuck::cast_slice(&layout.tile_corners),
        )?;
        let (surface, atlas) = if layout.mean_only {
            (None, None)
        } else {
            let surface = upload(
                ImageDesc::new_3d(format, layout.surface_extent()),
                "surface map",
                &texel_bytes(&layout.surface, format)?,
            )?;
            let atlas = upload(
                ImageDesc::new_3d(format, layout.atlas_extent()),
                "view atlas",
                &texel_bytes(&layout.atlas, format)?,
            )?;
            (Some(surface), Some(atlas))
        };
        Ok(Self {
            layout_info: LayoutInfo {
                spatial: layout.spatial,
                grid: layout.grid,
                map: layout.map,
                terms: layout.terms,
                mean_only: layout.mean_only,
            },
            surface,
            atlas,
            mean,
            cluster_ids,
            tile_corners,
        })
    }
}

/// Creates the image `desc` named after the shape `name` and its `map`, and uploads `bytes`
/// (waiting for the copy); errors name the map, the shape, the format, extent and size.
fn upload_map(
    device: &Arc<Device>,
    name: &str,
    desc: ImageDesc,
    map: &str,
    bytes: &[u8],
) -> Result<Arc<Image>> {
    let context = || {
        format!(
            "the {map} of shape {name:?} ({:?} {:?}, {} bytes)",
            desc.format,
            desc.extent,
            desc.byte_size()
        )
    };
    let image = Image::new(device, desc, &format!("{name} {map}"))
        .with_context(|| format!("creating {}", context()))?;
    device
        .write_image(&image, bytes)
        .with_context(|| format!("uploading {}", context()))?;
    Ok(Arc::new(image))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::slf::settings::{Compression, Sampling, ShapeSettings};

    #[test]
    fn tiles_per_side_is_the_ceiling_of_the_square_root() {
        let expected = [
            (1, 1),
            (2, 2),
            (4, 2),
            (5, 3),
            (9, 3),
            (10, 4),
            (256, 16),
            (257, 17),
        ];
        for (clusters, t) in expected {
            assert_eq!(tiles_per_side(clusters), t, "η = {clusters}");
        }
    }

    /// V(cluster, u, v, term) = 100·cluster + 10·v + u + term/10 in every channel.
    fn tagged(z: u32, w: u32, clusters: usize) -> (CompressedShapeInfo, Compressed) {
        let columns = (z * w) as usize;
        let k = 2;
        let view = (0..clusters * columns * k)
            .flat_map(|i| {
                let (term, column, cluster) = (i % k, (i / k) % columns, i / (k * columns));
                let (u, v) = (column as u32 % z, column as u32 / z);
                [100.0 * cluster as f32 + 10.0 * v as f32 + u as f32 + term as f32 / 10.0; 3]
            })
            .collect();
        let data = Compressed {
            rows: 2,
            columns,
            terms: k,
            clusters,
            mean: vec![0.0; 6],
            cluster_of: vec![0, (clusters - 1) as u32],
            surface: vec![1.0; 2 * k * 3],
            view,
        };
        let info = CompressedShapeInfo {
            name: "tagged".into(),
            settings: ShapeSettings {
                grid: Grid {
                    x: 2,
                    y: 1,
                    z,
                    w,
                    map: DirectionMap::LatLong,
                },
                sampling: Sampling { s: 1, spp: 1 },
                compression: Compression {
                    k: k as u32,
                    clusters: clusters as u32,
                },
            },
        };
        (info, data)
    }

    #[test]
    fn atlas_gutters_wrap_the_azimuth_and_clamp_the_polar_angle() {
        let (z, w) = (4, 3);
        let (info, data) = tagged(z, w, 3);
        let layout = ShapeLayout::new(&info, &data).unwrap();
        assert_eq!(layout.tiles_per_side, 2);
        let [width, height, depth] = layout.atlas_extent();
        assert_eq!([width, height, depth], [12, 10, 2]);
        let at =
            |x: u32, y: u32, term: u32| layout.atlas[((term * height + y) * width + x) as usize][0];
        // Cluster 2 sits in tile (0, 1): corner (0, 5).
        let (cx, cy) = (0, 5);
        assert_eq!(layout.tile_corners[2], cx | (cy << 16));
        let cell = |u: u32, v: u32| 200.0 + 10.0 * v as f32 + u as f32 + 0.1;
        assert_eq!(at(cx + 1, cy + 1, 1), cell(0, 0));
        // Left gutter = last column, right gutter = first column (wrap).
        assert_eq!(at(cx, cy + 2, 1), cell(z - 1, 1));
        assert_eq!(at(cx + z + 1, cy + 2, 1), cell(0, 1));
        // Top gutter = first row, bottom gutter = last row (clamp); corners do both.
        assert_eq!(at(cx + 2, cy, 1), cell(1, 0));
        assert_eq!(at(cx + 2, cy + w + 1, 1), cell(1, w - 1));
        assert_eq!(at(cx, cy, 1), cell(z - 1, 0));
        assert_eq!(at(cx + z + 1, cy + w + 1, 1), cell(0, w - 1));
        // The unused fourth tile stays zero.
        assert_eq!(at(6 + 2, 5 + 2, 0), 0.0);
    }

    #[test]
    fn maps_that_disagree_with_their_grid_are_errors_naming_the_shape() {
        let (mut info, data) = tagged(4, 3, 2);
        info.settings.grid.z = 5;
        let error = ShapeLayout::new(&info, &data).unwrap_err().to_string();
        assert!(error.contains("\"tagged\""), "{error}");
        let (info, mut data) = tagged(4, 3, 2);
        data.cluster_of[1] = 7;
        let error = ShapeLayout::new(&info, &data).unwrap_err().to_string();
        assert!(error.contains("cluster id 7"), "{error}");
    }
}
