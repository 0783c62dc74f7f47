//! Position maps (DESIGN §1): coverage and the fill rule, texel conventions, the gutter,
//! validation and determinism, on shapes built by hand.

use glam::{Vec2, Vec3};
use slfvk::bake::position_map::{rasterize, PositionMap, PositionMapParams, TexelKind};
use slfvk::scene::Shape;

const SIZES: [(u32, u32); 7] = [
    (1, 1),
    (2, 2),
    (3, 5),
    (16, 16),
    (17, 9),
    (64, 64),
    (128, 31),
];

/// A parallelogram over the whole UV square: UV (u, v) ↦ `origin + u·e1 + v·e2`. `split`
/// picks the diagonal, `shared` whether the two triangles share vertices or duplicate them.
fn unit_quad(split: bool, shared: bool) -> Shape {
    let (origin, e1, e2) = quad_frame();
    let uvs = [Vec2::ZERO, Vec2::X, Vec2::ONE, Vec2::Y];
    let triangles: [[u32; 3]; 2] = if split {
        [[0, 1, 2], [0, 2, 3]]
    } else {
        [[0, 1, 3], [1, 2, 3]]
    };
    let (uv0, triangles) = if shared {
        (uvs.to_vec(), triangles.to_vec())
    } else {
        let flat: Vec<Vec2> = triangles
            .iter()
            .flatten()
            .map(|&v| uvs[v as usize])
            .collect();
        (flat, vec![[0, 1, 2], [3, 4, 5]])
    };
    let positions = uv0
        .iter()
        .map(|uv| origin + uv.x * e1 + uv.y * e2)
        .collect();
    Shape {
        name: "quad".into(),
        normals: vec![e1.cross(e2).normalize(); uv0.len()],
        positions,
        uv0,
        triangles,
        ..Default::default()
    }
}

fn quad_frame() -> (Vec3, Vec3, Vec3) {
    (
        Vec3::new(1.0, -2.0, 0.5),
        Vec3::new(2.0, 0.5, 0.25),
        Vec3::new(-0.5, 1.5, 1.0),
    )
}

/// One triangle with the given UVs, lying in a tilted plane of world space.
fn triangle(name: &str, uvs: [Vec2; 3]) -> Shape {
    let (origin, e1, e2) = quad_frame();
    Shape {
        name: name.into(),
        positions: uvs
            .iter()
            .map(|uv| origin + uv.x * e1 + uv.y * e2)
            .collect(),
        normals: vec![e1.cross(e2).normalize(); 3],
        uv0: uvs.to_vec(),
        triangles: vec![[0, 1, 2]],
        ..Default::default()
    }
}

fn params(gutter: u32) -> PositionMapParams {
    PositionMapParams {
        gutter,
        ..Default::default()
    }
}

fn count(map: &PositionMap, kind: TexelKind) -> usize {
    map.kinds.iter().filter(|&&k| k == kind).count()
}

/// The warnings about overlap (others, such as triangles too small to cover a centre, are
/// expected at low resolution).
fn overlap_warnings(map: &PositionMap) -> Vec<&String> {
    map.warnings
        .iter()
        .filter(|w| w.contains("overlap"))
        .collect()
}

fn error_text(result: anyhow::Result<PositionMap>) -> String {
    match result {
        Ok(map) => panic!(
            "expected an error, got a map with warnings {:?}",
            map.warnings
        ),
        Err(error) => format!("{error:#}"),
    }
}

#[test]
fn unit_quad_covers_every_texel_once_at_its_centre() {
    let (origin, e1, e2) = quad_frame();
    for (split, shared) in [(true, true), (false, true), (true, false), (false, false)] {
        let shape = unit_quad(split, shared);
        for (x, y) in SIZES {
            let map = rasterize(&shape, x, y, &PositionMapParams::default()).unwrap();
            assert_eq!((map.width, map.height), (x, y));
            assert_eq!(map.samples.len(), (x * y) as usize);
            // A centre on the diagonal claimed twice would warn of overlap; claimed by
            // neither, it would not be covered.
            assert!(
                overlap_warnings(&map).is_empty(),
                "{x}×{y}: {:?}",
                map.warnings
            );
            assert_eq!(count(&map, TexelKind::Covered), (x * y) as usize, "{x}×{y}");
            if x * y > 1 {
                assert!(map.warnings.is_empty(), "{x}×{y}: {:?}", map.warnings);
            }
            assert_eq!(map.covered_fraction(), 1.0);
            for ty in 0..y {
                for tx in 0..x {
                    let centre = map.texel_centre(tx, ty);
                    let sample = map.samples[map.index(tx, ty)].unwrap();
                    let expected = origin + centre.x * e1 + centre.y * e2;
                    assert!(
                        sample.position.distance(expected) < 1e-5,
                        "{x}×{y} texel ({tx}, {ty}): {} vs {expected}",
                        sample.position
                    );
                    assert!(sample.uv0.distance(centre) < 1e-6);
                    assert_eq!(sample.uv1, Vec2::ZERO);
                }
            }
        }
    }
}

#[test]
fn row_zero_is_near_v_zero() {
    let shape = triangle(
        "top",
        [Vec2::ZERO, Vec2::new(1.0, 0.0), Vec2::new(0.0, 0.4)],
    );
    let map = rasterize(&shape, 10, 10, &params(0)).unwrap();
    for (texel, kind) in map.kinds.iter().enumerate() {
        let row = texel / 10;
        if *kind == TexelKind::Covered {
            assert!(row < 4, "texel {texel} covered");
        }
    }
    assert_eq!(map.kinds[0], TexelKind::Covered);
}

#[test]
fn half_square_covers_half_the_texels() {
    let shape = triangle("half", [Vec2::ZERO, Vec2::X, Vec2::Y]);
    for n in [8u32, 33, 64, 255] {
        let map = rasterize(&shape, n, n, &params(0)).unwrap();
        let covered = count(&map, TexelKind::Covered) as f64;
        let area = 0.5 * f64::from(n * n);
        // Only the centres in the band along the hypotenuse are in doubt: at most n.
        assert!(
            (covered - area).abs() <= f64::from(n) / 2.0 + 1.0,
            "{n}²: {covered} vs {area}"
        );
        // Every centre strictly inside is covered; strictly outside is not.
        for (texel, kind) in map.kinds.iter().enumerate() {
            let (x, y) = (texel as u32 % n, texel as u32 / n);
            let sum = x + y + 1; // (u + v)·n at the centre
            match sum.cmp(&n) {
                std::cmp::Ordering::Less => assert_eq!(*kind, TexelKind::Covered),
                std::cmp::Ordering::Greater => assert_eq!(*kind, TexelKind::Empty),
                std::cmp::Ordering::Equal => {}
            }
        }
    }
}

/// A skewed triangle well inside the square.
fn skewed_uvs() -> [Vec2; 3] {
    [
        Vec2::new(0.21, 0.17),
        Vec2::new(0.83, 0.31),
        Vec2::new(0.37, 0.79),
    ]
}

#[test]
fn skewed_triangle_coverage_matches_its_area() {
    let [a, b, c] = skewed_uvs();
    let shape = triangle("skewed", [a, b, c]);
    for (x, y) in [(32u32, 32u32), (100, 60), (257, 511)] {
        let map = rasterize(&shape, x, y, &params(0)).unwrap();
        let scale = Vec2::new(x as f32, y as f32);
        let (a, b, c) = (a * scale, b * scale, c * scale);
        let area = f64::from((b - a).perp_dot(c - a).abs() / 2.0);
        let perimeter = f64::from(a.distance(b) + b.distance(c) + c.distance(a));
        let covered = count(&map, TexelKind::Covered) as f64;
        assert!(
            (covered - area).abs() <= perimeter / 2.0,
            "{x}×{y}: {covered} covered, area {area}"
        );
    }
}

/// The Chebyshev distance from each texel to the nearest covered one (brute force).
fn chebyshev_to_covered(map: &PositionMap) -> Vec<u32> {
    let covered: Vec<(i64, i64)> = (0..map.height)
        .flat_map(|y| (0..map.width).map(move |x| (x, y)))
        .filter(|&(x, y)| map.kinds[map.index(x, y)] == TexelKind::Covered)
        .map(|(x, y)| (i64::from(x), i64::from(y)))
        .collect();
    (0..map.height)
        .flat_map(|y| (0..map.width).map(move |x| (i64::from(x), i64::from(y))))
        .map(|(x, y)| {
            covered
                .iter()
                .map(|&(cx, cy)| (cx - x).abs().max((cy - y).abs()) as u32)
                .min()
                .unwrap_or(u32::MAX)
        })
        .collect()
}

#[test]
fn gutter_ring_has_the_requested_width() {
    let shape = triangle("ring", skewed_uvs());
    for gutter in 0..=3 {
        let map = rasterize(&shape, 48, 40, &params(gutter)).unwrap();
        let distance = chebyshev_to_covered(&map);
        assert!(count(&map, TexelKind::Gutter) > 0 || gutter == 0);
        for (texel, &d) in distance.iter().enumerate() {
            let expected = match d {
                0 => TexelKind::Covered,
                d if d <= gutter => TexelKind::Gutter,
                _ => TexelKind::Empty,
            };
            assert_eq!(map.kinds[texel], expected, "gutter {gutter}, texel {texel}");
            assert_eq!(map.samples[texel].is_some(), expected != TexelKind::Empty);
        }
    }
}

/// The distance from `p` to segment `a b`.
fn segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let t = ((p - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
    p.distance(a + t * (b - a))
}

#[test]
fn gutter_samples_are_the_closest_surface_points() {
    let uvs = skewed_uvs();
    let shape = triangle("gutter", uvs);
    let (origin, e1, e2) = quad_frame();
    let plane_normal = e1.cross(e2).normalize();
    let map = rasterize(&shape, 64, 64, &params(3)).unwrap();
    for y in 0..64 {
        for x in 0..64 {
            let texel = map.index(x, y);
            let Some(sample) = map.samples[texel] else {
                continue;
            };
            assert_eq!(sample.triangle, 0);
            let b = sample.barycentric;
            assert!(b.min_element() >= 0.0 && b.x + b.y <= 1.0 + 1e-6, "{b}");
            assert!((sample.position - origin).dot(plane_normal).abs() < 1e-5);
            assert!(sample.normal.distance(plane_normal) < 1e-5);
            assert!(sample.geometric_normal.distance(plane_normal) < 1e-5);
            if map.kinds[texel] == TexelKind::Gutter {
                let centre = map.texel_centre(x, y);
                let boundary = [(0, 1), (1, 2), (2, 0)]
                    .map(|(i, j)| segment_distance(centre, uvs[i], uvs[j]))
                    .into_iter()
                    .fold(f32::MAX, f32::min);
                let reach = centre.distance(sample.uv0);
                assert!((reach - boundary).abs() < 1e-5, "texel ({x}, {y})");
                assert!(reach <= 3.0 * 2f32.sqrt() / 64.0 + 1e-6);
            }
        }
    }
}

#[test]
fn overlapping_charts_are_an_error_naming_the_shape() {
    let uvs = skewed_uvs();
    let mut shape = triangle("stacked", uvs);
    shape
        .positions
        .extend(shape.positions.clone().iter().map(|p| *p + Vec3::Z));
    shape.normals.extend(shape.normals.clone());
    shape.uv0.extend(uvs);
    shape.triangles.push([3, 4, 5]);
    let message = error_text(rasterize(&shape, 32, 32, &PositionMapParams::default()));
    assert!(message.contains("'stacked'"), "{message}");
    assert!(message.contains("overlap"), "{message}");
}

#[test]
fn a_small_overlap_is_a_warning_below_the_threshold() {
    let mut shape = unit_quad(true, true);
    // A sliver around the centre of texel (10, 10) of a 256² map.
    let centre = Vec2::splat(10.5 / 256.0);
    let d = 0.4 / 256.0;
    let start = shape.positions.len() as u32;
    for offset in [Vec2::new(-d, -d), Vec2::new(d, -d), Vec2::new(0.0, d)] {
        shape.uv0.push(centre + offset);
        shape
            .positions
            .push(Vec3::new(0.0, 0.0, 5.0) + offset.extend(0.0));
        shape.normals.push(Vec3::Z);
    }
    shape.triangles.push([start, start + 1, start + 2]);
    let map = rasterize(&shape, 256, 256, &PositionMapParams::default()).unwrap();
    assert!(
        map.warnings
            .iter()
            .any(|w| w.contains("overlap") && w.contains("'quad'")),
        "{:?}",
        map.warnings
    );
    // The lower triangle index owns the double-claimed texel.
    assert!(map.samples[map.index(10, 10)].unwrap().triangle < 2);
    let strict = PositionMapParams {
        max_overlap_fraction: 0.0,
        ..Default::default()
    };
    assert!(error_text(rasterize(&shape, 256, 256, &strict)).contains("overlap"));
}

#[test]
fn uvs_outside_the_unit_square_are_an_error() {
    let shape = triangle("outside", [Vec2::ZERO, Vec2::new(1.25, 0.5), Vec2::Y]);
    let message = error_text(rasterize(&shape, 16, 16, &PositionMapParams::default()));
    assert!(message.contains("'outside'"), "{message}");
    assert!(message.contains("1 of 3"), "{message}");
    assert!(message.contains("1.25"), "{message}");
    assert!(message.contains("TEXCOORD_0"), "{message}");

    let negative = triangle("negative", [Vec2::new(-0.5, 0.0), Vec2::X, Vec2::Y]);
    let message = error_text(rasterize(&negative, 16, 16, &PositionMapParams::default()));
    assert!(message.contains("-0.5"), "{message}");

    let rounded = triangle("rounded", [Vec2::ZERO, Vec2::new(1.00005, 0.0), Vec2::Y]);
    assert!(rasterize(&rounded, 16, 16, &PositionMapParams::default()).is_ok());
}

#[test]
fn lightmap_set_is_texcoord_1_when_present() {
    let mut shape = triangle("two sets", [Vec2::ZERO, Vec2::new(2.0, 0.0), Vec2::Y]);
    shape.uv1 = vec![Vec2::ZERO, Vec2::X, Vec2::Y];
    let map = rasterize(&shape, 8, 8, &PositionMapParams::default()).unwrap();
    let sample = map.samples[map.index(1, 1)].unwrap();
    assert!(sample.uv1.distance(map.texel_centre(1, 1)) < 1e-6);
    assert!(sample.uv0.distance(Vec2::new(2.0 * 1.5 / 8.0, 1.5 / 8.0)) < 1e-6);

    shape.uv1[1] = Vec2::new(0.5, 3.0);
    let message = error_text(rasterize(&shape, 8, 8, &PositionMapParams::default()));
    assert!(message.contains("TEXCOORD_1"), "{message}");
}

#[test]
fn missing_or_nan_uvs_are_an_error() {
    let mut shape = triangle("bare", [Vec2::ZERO, Vec2::X, Vec2::Y]);
    shape.uv0.clear();
    let message = error_text(rasterize(&shape, 8, 8, &PositionMapParams::default()));
    assert!(
        message.contains("'bare'") && message.contains("no lightmap UVs"),
        "{message}"
    );

    let nan = triangle("nan", [Vec2::ZERO, Vec2::new(f32::NAN, 0.5), Vec2::Y]);
    let message = error_text(rasterize(&nan, 8, 8, &PositionMapParams::default()));
    assert!(
        message.contains("'nan'") && message.contains("not finite"),
        "{message}"
    );
}

#[test]
fn bad_sizes_and_indices_are_errors() {
    let shape = unit_quad(true, true);
    let defaults = PositionMapParams::default();
    assert!(error_text(rasterize(&shape, 0, 8, &defaults)).contains("'quad'"));
    assert!(error_text(rasterize(&shape, 8, 0, &defaults)).contains("no texels"));
    assert!(error_text(rasterize(&shape, 1 << 14, 1 << 14, &defaults)).contains("limit"));
    assert!(error_text(rasterize(&shape, 1 << 17, 1, &defaults)).contains("axis"));
    assert!(error_text(rasterize(&shape, 8, 8, &params(1000))).contains("gutter"));

    let mut broken = shape.clone();
    broken.triangles.push([0, 1, 9]);
    assert!(error_text(rasterize(&broken, 8, 8, &defaults)).contains("vertex 9"));
    let mut short = shape;
    short.normals.pop();
    assert!(error_text(rasterize(&short, 8, 8, &defaults)).contains("normals"));
}

#[test]
fn degenerate_triangles_are_skipped_with_a_warning() {
    let mut shape = unit_quad(true, true);
    // Zero UV area: repeated UVs (and positions).
    shape.triangles.push([0, 1, 1]);
    // Zero world area with a real UV area, overlapping the quad if it were rasterised.
    shape.uv0.push(Vec2::new(0.5, 0.5));
    shape.positions.push(shape.positions[0]);
    shape.normals.push(shape.normals[0]);
    shape.triangles.push([0, 4, 3]);
    let map = rasterize(&shape, 16, 16, &params(2)).unwrap();
    let text = map.warnings.join("\n");
    assert!(text.contains("1 triangles with zero UV area"), "{text}");
    assert!(text.contains("1 triangles with zero world area"), "{text}");
    assert!(overlap_warnings(&map).is_empty(), "{text}");
    assert_eq!(count(&map, TexelKind::Covered), 256);
}

#[test]
fn mirrored_uv_triangles_rasterise_like_others() {
    let [a, b, c] = skewed_uvs();
    let forward = rasterize(&triangle("cw", [a, b, c]), 40, 40, &params(1)).unwrap();
    let mirrored = rasterize(&triangle("ccw", [a, c, b]), 40, 40, &params(1)).unwrap();
    assert_eq!(forward.kinds, mirrored.kinds);
    for (texel, (f, m)) in forward.samples.iter().zip(&mirrored.samples).enumerate() {
        let (Some(f), Some(m)) = (f, m) else {
            assert_eq!(f.is_some(), m.is_some());
            continue;
        };
        assert!(f.position.distance(m.position) < 1e-5, "texel {texel}");
        // Vertices 1 and 2 swap, so do their weights.
        assert!(
            f.barycentric
                .distance(Vec2::new(m.barycentric.y, m.barycentric.x))
                < 1e-6
        );
        assert!(f.geometric_normal.distance(-m.geometric_normal) < 1e-6);
    }
}

/// A closed cylinder side: `segments` columns of quads, the seam vertices duplicated with
/// u = 0 and u = 1.
fn cylinder(segments: u32, rings: u32, radius: f32) -> Shape {
    let mut shape = Shape {
        name: "cylinder".into(),
        ..Default::default()
    };
    for j in 0..=rings {
        for i in 0..=segments {
            let (u, v) = (i as f32 / segments as f32, j as f32 / rings as f32);
            let angle = u * std::f32::consts::TAU;
            let normal = Vec3::new(angle.cos(), 0.0, angle.sin());
            shape.positions.push(radius * normal + Vec3::Y * v * 2.0);
            shape.normals.push(normal);
            shape.uv0.push(Vec2::new(u, v));
        }
    }
    let row = segments + 1;
    for j in 0..rings {
        for i in 0..segments {
            let (a, b) = (j * row + i, j * row + i + 1);
            let (c, d) = (a + row, b + row);
            // Wound so the geometric normal points outwards.
            shape.triangles.extend([[a, d, b], [a, c, d]]);
        }
    }
    shape
}

#[test]
fn cylinder_seam_has_no_overlap_and_renormalised_normals() {
    let radius = 0.75;
    let shape = cylinder(24, 3, radius);
    let chord = radius * (std::f32::consts::PI / 24.0).cos();
    for (x, y) in [(96, 32), (100, 37), (24, 3), (7, 5)] {
        let map = rasterize(&shape, x, y, &PositionMapParams::default()).unwrap();
        assert!(
            overlap_warnings(&map).is_empty(),
            "{x}×{y}: {:?}",
            map.warnings
        );
        assert_eq!(count(&map, TexelKind::Covered), (x * y) as usize);
        for sample in map.samples.iter().flatten() {
            let r = Vec2::new(sample.position.x, sample.position.z).length();
            assert!(r <= radius + 1e-5 && r >= chord - 1e-5, "radius {r}");
            // Interpolating between vertex normals 15° apart shortens them; the sample
            // renormalises.
            assert!((sample.normal.length() - 1.0).abs() < 1e-5);
            assert!(sample.normal.dot(sample.geometric_normal) > 0.95);
        }
    }
}

#[test]
fn normals_are_renormalised() {
    let mut shape = unit_quad(true, true);
    let tilt = [-1.0f32, 1.0, 1.0, -1.0];
    for (normal, t) in shape.normals.iter_mut().zip(tilt) {
        *normal = Vec3::new(t, 0.0, 1.0).normalize();
    }
    let map = rasterize(&shape, 16, 16, &PositionMapParams::default()).unwrap();
    for sample in map.samples.iter().flatten() {
        assert!((sample.normal.length() - 1.0).abs() < 1e-5);
    }
    // Midway between the tilts the interpolated normal is short (cos 45°) before
    // renormalisation and points straight up after it.
    let middle = map.samples[map.index(8, 3)].unwrap();
    let expected_x = (middle.uv0.x * 2.0 - 1.0) * 0.5f32.sqrt();
    let expected = Vec3::new(expected_x, 0.0, 0.5f32.sqrt()).normalize();
    assert!(middle.normal.distance(expected) < 1e-5);
}

#[test]
fn missing_normals_fall_back_to_the_geometric_normal() {
    let mut shape = unit_quad(true, true);
    shape.normals.clear();
    let map = rasterize(&shape, 8, 8, &PositionMapParams::default()).unwrap();
    for sample in map.samples.iter().flatten() {
        assert_eq!(sample.normal, sample.geometric_normal);
    }
}

/// A grid of `n × n` quads over the UV square, 2n² triangles, its inner vertices moved by a
/// deterministic jitter of up to ±`jitter` cells; the world surface is a height field.
fn jittered_grid(n: u32, jitter: f32) -> Shape {
    let mut shape = Shape {
        name: "grid".into(),
        ..Default::default()
    };
    for j in 0..=n {
        for i in 0..=n {
            let jitter = |k: u32| {
                let h = slfvk::math::hash_words(&[u64::from(i), u64::from(j), u64::from(k)]);
                (slfvk::math::unit_f32(h) - 0.5) * 2.0 * jitter / n as f32
            };
            let inner = |t: u32| t > 0 && t < n;
            let u = i as f32 / n as f32 + if inner(i) { jitter(0) } else { 0.0 };
            let v = j as f32 / n as f32 + if inner(j) { jitter(1) } else { 0.0 };
            shape.uv0.push(Vec2::new(u, v));
            shape
                .positions
                .push(Vec3::new(u, (u * 7.0).sin() * (v * 5.0).cos() * 0.1, v));
            shape
                .normals
                .push(Vec3::new(u - 0.5, 1.0, v - 0.5).normalize());
        }
    }
    let row = n + 1;
    for j in 0..n {
        for i in 0..n {
            let (a, b) = (j * row + i, j * row + i + 1);
            let (c, d) = (a + row, b + row);
            // Alternate the diagonal so both orientations of shared edges occur.
            if (i + j) % 2 == 0 {
                shape.triangles.extend([[a, b, d], [a, d, c]]);
            } else {
                shape.triangles.extend([[a, b, c], [b, d, c]]);
            }
        }
    }
    shape
}

#[test]
fn jittered_grid_is_covered_without_overlap() {
    let shape = jittered_grid(20, 0.3);
    for (x, y) in [(64, 64), (200, 150), (40, 40)] {
        let map = rasterize(&shape, x, y, &PositionMapParams::default()).unwrap();
        assert!(
            overlap_warnings(&map).is_empty(),
            "{x}×{y}: {:?}",
            map.warnings
        );
        assert_eq!(count(&map, TexelKind::Covered), (x * y) as usize);
    }
}

#[test]
fn regular_grid_gives_centres_on_edges_and_vertices_one_owner() {
    // With 4 cells and X ≡ 2 (mod 4), centres fall on the vertical grid lines, the
    // horizontal ones and the vertices where six triangles meet.
    let shape = jittered_grid(4, 0.0);
    for (x, y) in [(2, 2), (6, 6), (10, 18), (6, 7), (9, 6)] {
        let map = rasterize(&shape, x, y, &PositionMapParams::default()).unwrap();
        assert!(
            overlap_warnings(&map).is_empty(),
            "{x}×{y}: {:?}",
            map.warnings
        );
        assert_eq!(count(&map, TexelKind::Covered), (x * y) as usize, "{x}×{y}");
    }
}

#[test]
fn maps_do_not_depend_on_the_thread_count() {
    let mut shape = jittered_grid(16, 0.3);
    // Shrink the layout so the map has gutter and empty texels too.
    for uv in &mut shape.uv0 {
        *uv = *uv * 0.7 + Vec2::splat(0.1);
    }
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| rasterize(&shape, 97, 83, &params(3)).unwrap())
    };
    let reference = run(1);
    assert!(count(&reference, TexelKind::Gutter) > 0);
    assert!(count(&reference, TexelKind::Empty) > 0);
    for threads in [2, 3, 8] {
        let map = run(threads);
        assert_eq!(map.kinds, reference.kinds);
        assert_eq!(map.samples, reference.samples);
        assert_eq!(map.warnings, reference.warnings);
    }
}
