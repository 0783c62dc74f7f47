//! Accessor data read with every offset, stride, count and index checked before use (the
//! `gltf` crate's reader panics on some malformed files): float vectors with the spec's
//! normalisation, vertex indices, sparse substitution, and all-zero accessors without a view.

use anyhow::{anyhow, ensure, Context, Result};
use gltf::accessor::{DataType, Dimensions};
use gltf::Accessor;

use super::document::BufferData;

/// The most accessor components (elements × components) one accessor may declare.
pub(super) const MAX_ACCESSOR_COMPONENTS: usize = 1 << 28;
/// The most components of an accessor without a buffer view: its zeros are allocated from a
/// count in the JSON alone, so the bound is tighter than for data the file actually holds.
pub const MAX_ZERO_ACCESSOR_COMPONENTS: usize = 1 << 24;

/// Reads a float vector accessor (`N` components), converting normalized integers per the
/// glTF spec (§3.11) and plain integers (`KHR_mesh_quantization`) by value.
pub(super) fn read_vectors<const N: usize>(
    accessor: &Accessor,
    buffers: &[BufferData],
) -> Result<Vec<[f32; N]>> {
    let dims = accessor.dimensions().multiplicity();
    ensure!(
        dims == N && !matches!(accessor.dimensions(), Dimensions::Mat2),
        "accessor {} is {:?}, expected {N} components",
        accessor.index(),
        accessor.dimensions()
    );
    let ty = accessor.data_type();
    let normalized = accessor.normalized();
    let components = read_components(accessor, buffers)?;
    Ok(components
        .chunks_exact(N)
        .map(|c| std::array::from_fn(|i| to_float(c[i], ty, normalized)))
        .collect())
}

/// A component's float value: normalized integers map to [0, 1] or [−1, 1].
pub(super) fn to_float(value: f64, ty: DataType, normalized: bool) -> f32 {
    if !normalized {
        return value as f32;
    }
    let scaled = match ty {
        DataType::I8 => (value / 127.0).max(-1.0),
        DataType::U8 => value / 255.0,
        DataType::I16 => (value / 32767.0).max(-1.0),
        DataType::U16 => value / 65535.0,
        DataType::U32 => value / f64::from(u32::MAX),
        DataType::F32 => value,
    };
    scaled as f32
}

/// Reads an index accessor and checks every index against the vertex count.
pub(super) fn read_indices(
    accessor: &Accessor,
    buffers: &[BufferData],
    vertex_count: usize,
) -> Result<Vec<u32>> {
    ensure!(
        accessor.dimensions() == Dimensions::Scalar
            && matches!(
                accessor.data_type(),
                DataType::U8 | DataType::U16 | DataType::U32
            ),
        "index accessor {} is {:?} {:?}, expected unsigned integer scalars",
        accessor.index(),
        accessor.dimensions(),
        accessor.data_type()
    );
    let indices = read_components(accessor, buffers)?;
    indices
        .iter()
        .enumerate()
        .map(|(i, &index)| {
            ensure!(
                (index as usize) < vertex_count,
                "index {i} is {index}, but there are only {vertex_count} vertices"
            );
            Ok(index as u32)
        })
        .collect()
}

/// All components of an accessor (elements × components, row-major), with sparse
/// substitution, as f64 (exact for every glTF component type).
fn read_components(accessor: &Accessor, buffers: &[BufferData]) -> Result<Vec<f64>> {
    let dims = accessor.dimensions().multiplicity();
    let count = accessor.count();
    let total = count
        .checked_mul(dims)
        .filter(|&n| n <= MAX_ACCESSOR_COMPONENTS)
        .ok_or_else(|| {
            anyhow!(
                "accessor {} declares too many elements ({count})",
                accessor.index()
            )
        })?;
    let ty = accessor.data_type();
    let mut values = match accessor.view() {
        Some(view) => {
            let layout = Layout {
                offset: accessor.offset(),
                stride: view.stride(),
                count,
                dims,
                ty,
            };
            read_strided(view_bytes(&view, buffers)?, &layout)
                .with_context(|| format!("accessor {}", accessor.index()))?
        }
        None => {
            ensure!(
                total <= MAX_ZERO_ACCESSOR_COMPONENTS,
                "accessor {} has no buffer view but declares {count} elements (more than \
                 {MAX_ZERO_ACCESSOR_COMPONENTS} components of zeros)",
                accessor.index()
            );
            vec![0.0; total]
        }
    };
    if let Some(sparse) = accessor.sparse() {
        apply_sparse(&mut values, &sparse, dims, ty, buffers)
            .with_context(|| format!("sparse accessor {}", accessor.index()))?;
    }
    Ok(values)
}

/// Overwrites the elements a sparse accessor lists.
fn apply_sparse(
    values: &mut [f64],
    sparse: &gltf::accessor::sparse::Sparse,
    dims: usize,
    ty: DataType,
    buffers: &[BufferData],
) -> Result<()> {
    use gltf::accessor::sparse::IndexType;
    let count = sparse.count();
    let indices = sparse.indices();
    let index_type = match indices.index_type() {
        IndexType::U8 => DataType::U8,
        IndexType::U16 => DataType::U16,
        IndexType::U32 => DataType::U32,
    };
    let index_layout = Layout {
        offset: indices.offset(),
        stride: None,
        count,
        dims: 1,
        ty: index_type,
    };
    let sparse_indices = read_strided(view_bytes(&indices.view(), buffers)?, &index_layout)?;
    let value_layout = Layout {
        offset: sparse.values().offset(),
        stride: None,
        count,
        dims,
        ty,
    };
    let sparse_values = read_strided(view_bytes(&sparse.values().view(), buffers)?, &value_layout)?;
    let elements = values.len() / dims.max(1);
    for (k, &index) in sparse_indices.iter().enumerate() {
        let index = index as usize;
        ensure!(
            index < elements,
            "sparse index {index} is out of range ({elements} elements)"
        );
        values[index * dims..(index + 1) * dims]
            .copy_from_slice(&sparse_values[k * dims..(k + 1) * dims]);
    }
    Ok(())
}

/// The bytes of a buffer view, checked against its buffer.
pub(super) fn view_bytes<'b>(
    view: &gltf::buffer::View,
    buffers: &'b [BufferData],
) -> Result<&'b [u8]> {
    let index = view.buffer().index();
    let buffer = buffers
        .get(index)
        .ok_or_else(|| anyhow!("buffer view {} refers to a missing buffer", view.index()))?
        .as_ref()
        .map_err(|reason| anyhow!("buffer {index} could not be loaded: {reason}"))?;
    view.offset()
        .checked_add(view.length())
        .and_then(|end| buffer.get(view.offset()..end))
        .ok_or_else(|| {
            anyhow!(
                "buffer view {} (bytes {}+{}) lies outside its buffer of {} bytes",
                view.index(),
                view.offset(),
                view.length(),
                buffer.len()
            )
        })
}

/// Where an accessor's elements lie in a view.
struct Layout {
    offset: usize,
    stride: Option<usize>,
    count: usize,
    dims: usize,
    ty: DataType,
}

/// Reads `count` elements of `dims` components from `bytes`, checking the byte range first.
fn read_strided(bytes: &[u8], layout: &Layout) -> Result<Vec<f64>> {
    let size = layout.ty.size();
    let element = size * layout.dims;
    let stride = layout.stride.unwrap_or(element);
    ensure!(
        stride >= element,
        "byte stride {stride} is smaller than the element size {element}"
    );
    if layout.count == 0 {
        return Ok(Vec::new());
    }
    let end = (layout.count - 1)
        .checked_mul(stride)
        .and_then(|s| s.checked_add(layout.offset))
        .and_then(|s| s.checked_add(element))
        .filter(|&end| end <= bytes.len())
        .ok_or_else(|| {
            anyhow!(
                "{} elements of {element} bytes (stride {stride}, offset {}) overrun a view of {} bytes",
                layout.count,
                layout.offset,
                bytes.len()
            )
        })?;
    let data = &bytes[layout.offset..end];
    let mut values = Vec::with_capacity(layout.count * layout.dims);
    for e in 0..layout.count {
        let start = e * stride;
        for c in 0..layout.dims {
            let at = start + c * size;
            values.push(component(&data[at..at + size], layout.ty));
        }
    }
    Ok(values)
}

/// One little-endian component; `bytes` has exactly the component's size (checked by the
/// caller's range check).
fn component(bytes: &[u8], ty: DataType) -> f64 {
    let mut word = [0u8; 4];
    word[..bytes.len()].copy_from_slice(bytes);
    match ty {
        DataType::I8 => f64::from(word[0] as i8),
        DataType::U8 => f64::from(word[0]),
        DataType::I16 => f64::from(i16::from_le_bytes([word[0], word[1]])),
        DataType::U16 => f64::from(u16::from_le_bytes([word[0], word[1]])),
        DataType::U32 => f64::from(u32::from_le_bytes(word)),
        DataType::F32 => f64::from(f32::from_le_bytes(word)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalized_components_follow_the_spec() {
        assert_eq!(to_float(-128.0, DataType::I8, true), -1.0);
        assert_eq!(to_float(127.0, DataType::I8, true), 1.0);
        assert_eq!(to_float(255.0, DataType::U8, true), 1.0);
        assert_eq!(to_float(32767.0, DataType::I16, true), 1.0);
        assert_eq!(to_float(65535.0, DataType::U16, true), 1.0);
        assert_eq!(to_float(7.0, DataType::U16, false), 7.0);
    }

    #[test]
    fn strided_reads_are_bounds_checked() {
        let bytes = [0u8; 10];
        let layout = Layout {
            offset: 0,
            stride: Some(4),
            count: 3,
            dims: 1,
            ty: DataType::F32,
        };
        assert!(read_strided(&bytes, &layout).is_err());
        let short_stride = Layout {
            stride: Some(2),
            count: 1,
            ..layout
        };
        assert!(read_strided(&bytes, &short_stride).is_err());
    }
}
