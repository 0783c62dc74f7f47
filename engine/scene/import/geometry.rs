//! A primitive's geometry: its checked local attributes ([`LocalMesh`]), triangle lists from
//! strips and fans, unusable and zero-area triangles dropped, and the world-space shape with
//! normals through the inverse transpose and tangents from the file or from the UVs.

use anyhow::{anyhow, bail, Context, Result};
use glam::{Mat3, Mat4, Vec2, Vec3, Vec4};
use gltf::mesh::{Mode, Semantic};
use gltf::Accessor;

use super::accessors::{read_indices, read_vectors};
use super::document::BufferData;
use super::draco::DracoPrimitive;
use crate::scene::Shape;

/// The largest vertex coordinate magnitude kept: differences and cross products of
/// coordinates up to this stay finite in f32 (2·10^15 squared is ~4·10^30 < 3.4·10^38).
pub const MAX_COORDINATE: f32 = 1e15;

/// A primitive's checked attributes in its local space.
pub(super) struct LocalMesh {
    positions: Vec<Vec3>,
    normals: Option<Vec<Vec3>>,
    pub(super) tangents: Option<Vec<Vec4>>,
    uv0: Vec<Vec2>,
    uv1: Vec<Vec2>,
    pub(super) triangles: Vec<[u32; 3]>,
}

/// Triangles [`LocalMesh::retain_usable_triangles`] dropped, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct Dropped {
    /// With a vertex whose world position is not finite or beyond [`MAX_COORDINATE`].
    unusable_vertex: usize,
    /// With zero (or non-finite) world area.
    zero_area: usize,
}

impl Dropped {
    pub(super) fn total(&self) -> usize {
        self.unusable_vertex + self.zero_area
    }

    /// The reasons with their counts, `None` when nothing was dropped.
    pub(super) fn describe(&self) -> Option<String> {
        let reasons: Vec<String> = [
            (
                self.unusable_vertex,
                format!("with a NaN, infinite or huge (> {MAX_COORDINATE:e}) vertex"),
            ),
            (self.zero_area, "with zero area".to_string()),
        ]
        .into_iter()
        .filter(|(count, _)| *count > 0)
        .map(|(count, why)| format!("{count} {why}"))
        .collect();
        (!reasons.is_empty()).then(|| reasons.join(", "))
    }
}

/// Where a primitive's attributes come from: its accessors, or the decoded Draco stream for
/// the semantics the extension carries.
struct Source<'a> {
    primitive: &'a gltf::Primitive<'a>,
    buffers: &'a [BufferData],
    draco: Option<&'a DracoPrimitive>,
}

impl Source<'_> {
    /// `semantic`'s vectors when the primitive has the attribute. An accessor the file reads
    /// must have the vertex count `count`; for one the Draco stream carries, the decoded count
    /// wins (the accessor's only describes it).
    fn attribute<const N: usize>(
        &self,
        semantic: Semantic,
        count: usize,
    ) -> Result<Option<Vec<[f32; N]>>> {
        let Some(accessor) = self.primitive.get(&semantic) else {
            return Ok(None);
        };
        let decoded = self.draco.is_some_and(|d| d.carries(&semantic.to_string()));
        if accessor.count() != count && !decoded {
            bail!(
                "{} has {} elements but POSITION has {count}",
                semantic.to_string(),
                accessor.count()
            );
        }
        self.vectors::<N>(&semantic, &accessor).map(Some)
    }

    /// `semantic`'s vectors, read as `accessor` declares them.
    fn vectors<const N: usize>(
        &self,
        semantic: &Semantic,
        accessor: &Accessor,
    ) -> Result<Vec<[f32; N]>> {
        let what = semantic.to_string();
        let decoded = match self.draco {
            Some(draco) => draco.vectors::<N>(&what, accessor)?,
            None => None,
        };
        match decoded {
            Some(values) => Ok(values),
            None => {
                read_vectors::<N>(accessor, self.buffers).with_context(|| format!("reading {what}"))
            }
        }
    }
}

impl LocalMesh {
    /// Reads and checks a primitive's attributes and triangles in its local space, from its
    /// accessors or, for a `KHR_draco_mesh_compression` primitive, its decoded Draco stream
    /// (which may decode at most `max_vertices` vertices).
    pub(super) fn read(
        primitive: &gltf::Primitive,
        document: &gltf::Document,
        buffers: &[BufferData],
        max_vertices: usize,
    ) -> Result<Self> {
        let draco = DracoPrimitive::decode(primitive, document, buffers, max_vertices)?;
        let source = Source {
            primitive,
            buffers,
            draco: draco.as_ref(),
        };
        let positions_accessor = primitive
            .get(&Semantic::Positions)
            .ok_or_else(|| anyhow!("the primitive has no POSITION attribute"))?;
        let positions: Vec<Vec3> = source
            .vectors::<3>(&Semantic::Positions, &positions_accessor)?
            .into_iter()
            .map(Vec3::from)
            .collect();
        let count = positions.len();
        let normals = source
            .attribute::<3>(Semantic::Normals, count)?
            .map(|v| v.into_iter().map(Vec3::from).collect());
        let tangents = source
            .attribute::<4>(Semantic::Tangents, count)?
            .map(|v| v.into_iter().map(Vec4::from).collect());
        let uv = |set| -> Result<Vec<Vec2>> {
            let uv = source.attribute::<2>(Semantic::TexCoords(set), count)?;
            Ok(uv.unwrap_or_default().into_iter().map(Vec2::from).collect())
        };
        let (uv0, uv1) = (uv(0)?, uv(1)?);
        let triangles = match (&draco, primitive.indices()) {
            (Some(draco), _) => draco.triangles()?,
            (None, Some(a)) => {
                let indices = read_indices(&a, buffers, count).context("reading indices")?;
                assemble_triangles(&indices, primitive.mode())
            }
            (None, None) => {
                let indices: Vec<u32> = (0..count as u32).collect();
                assemble_triangles(&indices, primitive.mode())
            }
        };
        Ok(Self {
            positions,
            normals,
            tangents,
            uv0,
            uv1,
            triangles,
        })
    }

    /// Keeps the triangles whose world-space corners (under `world`) are finite, within
    /// [`MAX_COORDINATE`], and span a positive area; when an unusable vertex exists, every
    /// vertex no kept triangle uses is removed too, so no stage sees its position.
    pub(super) fn retain_usable_triangles(&mut self, world: Mat4) -> Dropped {
        let usable: Vec<bool> = self
            .positions
            .iter()
            .map(|&p| {
                let p = world.transform_point3(p);
                p.is_finite() && p.abs().max_element() <= MAX_COORDINATE
            })
            .collect();
        let mut dropped = Dropped::default();
        let positions = &self.positions;
        self.triangles.retain(|t| {
            if !t.iter().all(|&i| usable[i as usize]) {
                dropped.unusable_vertex += 1;
                return false;
            }
            let [a, b, c] = t.map(|i| world.transform_point3(positions[i as usize]));
            let area = (b - a).cross(c - a).length_squared();
            if !(area.is_finite() && area > 0.0) {
                dropped.zero_area += 1;
                return false;
            }
            true
        });
        if usable.iter().any(|&u| !u) {
            self.remove_unused_vertices();
        }
        dropped
    }

    /// Renumbers the vertices the triangles use, in order, and drops the rest from every
    /// attribute.
    fn remove_unused_vertices(&mut self) {
        let mut new_index = vec![u32::MAX; self.positions.len()];
        let mut kept = Vec::new();
        for t in &mut self.triangles {
            for i in t.iter_mut() {
                let slot = &mut new_index[*i as usize];
                if *slot == u32::MAX {
                    *slot = kept.len() as u32;
                    kept.push(*i as usize);
                }
                *i = *slot;
            }
        }
        fn pick<T: Copy>(values: &[T], kept: &[usize]) -> Vec<T> {
            if values.is_empty() {
                Vec::new()
            } else {
                kept.iter().map(|&i| values[i]).collect()
            }
        }
        self.positions = pick(&self.positions, &kept);
        self.normals = self.normals.as_deref().map(|n| pick(n, &kept));
        self.tangents = self.tangents.as_deref().map(|t| pick(t, &kept));
        self.uv0 = pick(&self.uv0, &kept);
        self.uv1 = pick(&self.uv1, &kept);
    }
}

/// Triangle lists from TRIANGLES, TRIANGLE_STRIP or TRIANGLE_FAN indices (spec §3.7.2.1);
/// incomplete trailing triangles and the degenerate joins of strips and fans are dropped.
fn assemble_triangles(indices: &[u32], mode: Mode) -> Vec<[u32; 3]> {
    let n = indices.len();
    match mode {
        Mode::TriangleStrip => (2..n)
            .map(|i| {
                let (a, b, c) = (indices[i - 2], indices[i - 1], indices[i]);
                if i % 2 == 0 {
                    [a, b, c]
                } else {
                    [b, a, c]
                }
            })
            .filter(|[a, b, c]| a != b && b != c && a != c)
            .collect(),
        Mode::TriangleFan => (2..n)
            .map(|i| [indices[i - 1], indices[i], indices[0]])
            .filter(|[a, b, c]| a != b && b != c && a != c)
            .collect(),
        _ => indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect(),
    }
}

/// Fills a shape's world-space positions, normals, UVs and triangles from a local mesh.
pub(super) fn to_world(shape: &mut Shape, local: &LocalMesh, world: Mat4) {
    let linear = Mat3::from_mat4(world);
    let normal_matrix = linear.inverse().transpose();
    shape.positions = local
        .positions
        .iter()
        .map(|&p| world.transform_point3(p))
        .collect();
    shape.triangles = local.triangles.clone();
    if linear.determinant() < 0.0 {
        for t in &mut shape.triangles {
            t.swap(1, 2);
        }
    }
    let computed = area_weighted_normals(&shape.positions, &shape.triangles);
    shape.normals = match &local.normals {
        Some(normals) => normals
            .iter()
            .zip(&computed)
            .map(|(&n, &fallback)| {
                let n = (normal_matrix * n).normalize_or_zero();
                if n == Vec3::ZERO {
                    fallback
                } else {
                    n
                }
            })
            .collect(),
        None => computed,
    };
    shape.uv0 = local.uv0.clone();
    shape.uv1 = local.uv1.clone();
}

/// Unit vertex normals as the area-weighted sum of the adjacent face normals (+Z for vertices
/// with no area around them).
pub(crate) fn area_weighted_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut sums = vec![Vec3::ZERO; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let face = (b - a).cross(c - a);
        for &i in t {
            sums[i as usize] += face;
        }
    }
    sums.into_iter()
        .map(|n| n.try_normalize().unwrap_or(Vec3::Z))
        .collect()
}

/// File tangents in world space: `xyz` by the model matrix, handedness flipped by a mirroring
/// transform, re-orthogonalised against the world normal.
pub(super) fn world_tangents(tangents: &[Vec4], world: Mat4, normals: &[Vec3]) -> Vec<Vec4> {
    let linear = Mat3::from_mat4(world);
    let sign = linear.determinant().signum();
    tangents
        .iter()
        .zip(normals)
        .map(|(t, &n)| {
            let tangent = orthonormal_tangent(linear * t.truncate(), n);
            tangent.extend(if t.w < 0.0 { -sign } else { sign })
        })
        .collect()
}

/// `t` made perpendicular to unit `n` and normalised; any perpendicular when `t` is degenerate.
fn orthonormal_tangent(t: Vec3, n: Vec3) -> Vec3 {
    (t - n * n.dot(t))
        .try_normalize()
        .unwrap_or_else(|| n.any_orthonormal_vector())
}

/// Per-vertex tangents from the UV set `texcoord` (falling back to the other set), the usual
/// per-triangle UV-gradient accumulation with Gram–Schmidt; handedness from the bitangent.
pub(super) fn compute_tangents(shape: &Shape, texcoord: u32) -> Vec<Vec4> {
    let uvs = match (texcoord, shape.uv0.is_empty(), shape.uv1.is_empty()) {
        (1, _, false) | (_, true, false) => &shape.uv1,
        _ => &shape.uv0,
    };
    let mut tangent_sums = vec![Vec3::ZERO; shape.positions.len()];
    let mut bitangent_sums = vec![Vec3::ZERO; shape.positions.len()];
    if !uvs.is_empty() {
        for t in &shape.triangles {
            let [p0, p1, p2] = t.map(|i| shape.positions[i as usize]);
            let [w0, w1, w2] = t.map(|i| uvs[i as usize]);
            let (e1, e2) = (p1 - p0, p2 - p0);
            let (d1, d2) = (w1 - w0, w2 - w0);
            let det = d1.x * d2.y - d2.x * d1.y;
            if det.abs() < 1e-20 {
                continue;
            }
            let tangent = (e1 * d2.y - e2 * d1.y) / det;
            let bitangent = (e2 * d1.x - e1 * d2.x) / det;
            for &i in t {
                tangent_sums[i as usize] += tangent;
                bitangent_sums[i as usize] += bitangent;
            }
        }
    }
    shape
        .normals
        .iter()
        .enumerate()
        .map(|(i, &n)| {
            let tangent = orthonormal_tangent(tangent_sums[i], n);
            let handedness = if n.cross(tangent).dot(bitangent_sums[i]) < 0.0 {
                -1.0
            } else {
                1.0
            };
            tangent.extend(handedness)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strips_and_fans_become_lists() {
        let strip = assemble_triangles(&[0, 1, 2, 3, 4], Mode::TriangleStrip);
        assert_eq!(strip, vec![[0, 1, 2], [2, 1, 3], [2, 3, 4]]);
        let fan = assemble_triangles(&[0, 1, 2, 3], Mode::TriangleFan);
        assert_eq!(fan, vec![[1, 2, 0], [2, 3, 0]]);
        let list = assemble_triangles(&[0, 1, 2, 3], Mode::Triangles);
        assert_eq!(list, vec![[0, 1, 2]]);
    }

    fn local_quad() -> LocalMesh {
        LocalMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y],
            normals: Some(vec![Vec3::Z; 4]),
            tangents: None,
            uv0: vec![Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y],
            uv1: Vec::new(),
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        }
    }

    #[test]
    fn triangles_with_unusable_vertices_go_with_the_vertices() {
        let mut mesh = local_quad();
        mesh.positions[1] = Vec3::new(f32::NAN, 0.0, 0.0);
        let dropped = mesh.retain_usable_triangles(Mat4::IDENTITY);
        assert_eq!(
            dropped,
            Dropped {
                unusable_vertex: 1,
                zero_area: 0
            }
        );
        assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
        assert_eq!(
            mesh.positions,
            vec![Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), Vec3::Y]
        );
        assert_eq!(mesh.uv0, vec![Vec2::ZERO, Vec2::ONE, Vec2::Y]);
        assert_eq!(mesh.normals.as_ref().map(Vec::len), Some(3));
        // A transform can make finite positions unusable too.
        let mut mesh = local_quad();
        let dropped = mesh.retain_usable_triangles(Mat4::from_scale(Vec3::splat(1e30)));
        assert_eq!(dropped.unusable_vertex, 2);
        assert!(mesh.triangles.is_empty() && mesh.positions.is_empty());
    }

    #[test]
    fn zero_area_triangles_are_dropped_and_the_vertices_kept() {
        let mut mesh = local_quad();
        mesh.triangles.extend([[0, 0, 1], [0, 1, 1]]);
        mesh.positions[3] = Vec3::new(2.0, 2.0, 0.0); // collinear with 0 and 2
        let dropped = mesh.retain_usable_triangles(Mat4::IDENTITY);
        assert_eq!(
            dropped,
            Dropped {
                unusable_vertex: 0,
                zero_area: 3
            }
        );
        assert_eq!(mesh.triangles, vec![[0, 1, 2]]);
        assert_eq!(
            mesh.positions.len(),
            4,
            "no unusable vertex: no renumbering"
        );
    }
}
