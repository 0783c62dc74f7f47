//! The BVH against an independent brute-force reference, plus the properties the bake relies
//! on: watertight edges and vertices, `t` limits, bad input, determinism across thread counts.
//! Speed is measured by `slfvk bench rays`, never asserted here.

use glam::{DVec3, Vec3};
use slfvk::bench::rays::{benchmark_rays, benchmark_scene};
use slfvk::math::{hash_words, unit_f32};
use slfvk::scene::bvh::{Bvh, Hit, Ray};

/// A seeded uniform number in [0, 1).
fn rand(seed: u64, index: u64, dim: u64) -> f32 {
    unit_f32(hash_words(&[seed, index, dim]))
}

fn rand_vec(seed: u64, index: u64, dim: u64) -> Vec3 {
    Vec3::new(
        rand(seed, index, dim),
        rand(seed, index, dim + 1),
        rand(seed, index, dim + 2),
    )
}

/// `n` triangles of varying size scattered in the unit cube.
fn random_triangles(seed: u64, n: usize) -> Vec<[Vec3; 3]> {
    (0..n as u64)
        .map(|i| {
            let center = rand_vec(seed, i, 0);
            let size = 0.02 + 0.3 * rand(seed, i, 3);
            let corner = |d| center + size * (rand_vec(seed, i, d) - 0.5);
            [corner(10), corner(20), corner(30)]
        })
        .collect()
}

/// Rays from around the unit cube in random directions, with unnormalised lengths.
fn random_rays(seed: u64, n: usize) -> Vec<Ray> {
    (0..n as u64)
        .map(|i| Ray {
            origin: rand_vec(seed, i, 40) * 1.6 - 0.3,
            dir: (rand_vec(seed, i, 50) - 0.5) * (0.5 + 3.0 * rand(seed, i, 60)),
        })
        .collect()
}

/// Möller–Trumbore in f64: an independent reference for `t` (no watertightness claims).
fn reference_t(ray: &Ray, tri: &[Vec3; 3]) -> Option<f64> {
    let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
    let [v0, v1, v2] = tri.map(|v| v.as_dvec3());
    let (e1, e2) = (v1 - v0, v2 - v0);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let s = o - v0;
    let u = s.dot(p) / det;
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    let in_triangle = (0.0..=1.0).contains(&u) && v >= 0.0 && u + v <= 1.0;
    in_triangle.then(|| e2.dot(q) / det)
}

/// The closest reference hit `(t, prim)` in `(t_min, t_max)`.
fn reference_closest(ray: &Ray, tris: &[[Vec3; 3]], t_min: f32, t_max: f32) -> Option<(f64, u32)> {
    tris.iter()
        .enumerate()
        .filter_map(|(i, tri)| reference_t(ray, tri).map(|t| (t, i as u32)))
        .filter(|&(t, _)| t > t_min as f64 && t < t_max as f64)
        .min_by(|a, b| a.0.total_cmp(&b.0))
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-5 * a.abs().max(b.abs()).max(1e-3)
}

/// Checks one ray against the reference; returns whether it hit.
fn check_against_reference(
    bvh: &Bvh,
    tris: &[[Vec3; 3]],
    ray: &Ray,
    t_min: f32,
    t_max: f32,
) -> bool {
    let got = bvh.intersect(ray, t_min, t_max);
    let want = reference_closest(ray, tris, t_min, t_max);
    assert_eq!(
        bvh.occluded(ray, t_min, t_max),
        got.is_some(),
        "occluded disagrees with intersect for {ray:?} in ({t_min}, {t_max})"
    );
    match (got, want) {
        (None, None) => false,
        (Some(hit), Some((t, prim))) => {
            assert!(
                hit.t > t_min && hit.t < t_max,
                "{hit:?} outside ({t_min}, {t_max})"
            );
            assert!(
                close(hit.t as f64, t),
                "t {} vs reference {t} for {ray:?}",
                hit.t
            );
            let prim_t = reference_t(ray, &tris[hit.prim as usize]);
            assert!(
                hit.prim == prim || prim_t.is_some_and(|pt| close(pt, t)),
                "prim {} vs reference {prim} (not a tie) for {ray:?}",
                hit.prim
            );
            check_barycentrics(ray, &tris[hit.prim as usize], &hit);
            true
        }
        (got, want) => panic!("BVH {got:?} vs reference {want:?} for {ray:?}"),
    }
}

/// The barycentrics must reconstruct the point at distance `t`.
fn check_barycentrics(ray: &Ray, tri: &[Vec3; 3], hit: &Hit) {
    let [v0, v1, v2] = tri.map(|v| v.as_dvec3());
    let (u, v) = (hit.u as f64, hit.v as f64);
    let p = (1.0 - u - v) * v0 + u * v1 + v * v2;
    let q = ray.origin.as_dvec3() + hit.t as f64 * ray.dir.as_dvec3();
    let scale = 1.0 + q.abs().max_element();
    assert!(
        (p - q).length() < 1e-4 * scale,
        "barycentric point {p} vs ray point {q}"
    );
}

#[test]
fn matches_brute_force_on_random_scenes() {
    for (seed, n) in [
        (1, 0),
        (2, 1),
        (3, 2),
        (4, 7),
        (5, 100),
        (6, 1000),
        (7, 5000),
    ] {
        let tris = random_triangles(seed, n);
        let bvh = Bvh::build(&tris);
        assert_eq!(bvh.triangle_count(), n);
        let mut hits = 0;
        for (i, ray) in random_rays(seed + 100, 600).iter().enumerate() {
            let t_min = if i % 3 == 0 {
                0.2 * rand(seed, i as u64, 70)
            } else {
                0.0
            };
            let t_max = if i % 4 == 0 {
                rand(seed, i as u64, 71)
            } else {
                f32::INFINITY
            };
            hits += check_against_reference(&bvh, &tris, ray, t_min, t_max) as usize;
        }
        if n >= 1000 {
            assert!(
                hits > 100,
                "only {hits} hits with {n} triangles: a weak test"
            );
        }
    }
}

#[test]
fn t_limits_are_exclusive_and_select_the_next_surface() {
    // Two parallel squares at z = 1 and z = 2, each two triangles.
    let square = |z: f32| {
        let p = |x: f32, y: f32| Vec3::new(x, y, z);
        [
            [p(-1., -1.), p(1., -1.), p(1., 1.)],
            [p(-1., -1.), p(1., 1.), p(-1., 1.)],
        ]
    };
    let tris: Vec<[Vec3; 3]> = square(1.0).into_iter().chain(square(2.0)).collect();
    let bvh = Bvh::build(&tris);
    let ray = Ray {
        origin: Vec3::new(0.1, 0.3, 0.0),
        dir: Vec3::Z,
    };
    let first = bvh
        .intersect(&ray, 0.0, f32::INFINITY)
        .expect("first square");
    assert_eq!(first.t, 1.0);
    assert!(first.prim < 2);
    let second = bvh
        .intersect(&ray, 1.0, f32::INFINITY)
        .expect("second square");
    assert_eq!(second.t, 2.0);
    assert!(second.prim >= 2);
    assert!(
        bvh.intersect(&ray, 0.0, 1.0).is_none(),
        "t_max is exclusive"
    );
    assert!(!bvh.occluded(&ray, 0.0, 1.0));
    assert!(bvh.occluded(&ray, 1.0, 2.5));
    assert!(
        bvh.intersect(&ray, 2.0, f32::INFINITY).is_none(),
        "t_min is exclusive"
    );
    assert!(
        bvh.intersect(&ray, 1.5, 1.2).is_none(),
        "an empty interval hits nothing"
    );
}

/// A closed icosphere with shared vertices: 20·4^levels triangles.
fn icosphere(levels: u32) -> (Vec<Vec3>, Vec<[usize; 3]>) {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut verts: Vec<Vec3> = [
        (-1., t, 0.),
        (1., t, 0.),
        (-1., -t, 0.),
        (1., -t, 0.),
        (0., -1., t),
        (0., 1., t),
        (0., -1., -t),
        (0., 1., -t),
        (t, 0., -1.),
        (t, 0., 1.),
        (-t, 0., -1.),
        (-t, 0., 1.),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut faces = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut midpoints = std::collections::HashMap::new();
        let mut midpoint = |a: usize, b: usize, verts: &mut Vec<Vec3>| {
            *midpoints.entry((a.min(b), a.max(b))).or_insert_with(|| {
                verts.push(((verts[a] + verts[b]) * 0.5).normalize());
                verts.len() - 1
            })
        };
        faces = faces
            .iter()
            .flat_map(|&[a, b, c]| {
                let ab = midpoint(a, b, &mut verts);
                let bc = midpoint(b, c, &mut verts);
                let ca = midpoint(c, a, &mut verts);
                [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
            })
            .collect();
    }
    (verts, faces)
}

/// A closed cube of side 2 with each face split into `n × n` quads, vertices shared exactly
/// (the grid coordinates are computed once per lattice point).
fn subdivided_cube(n: usize) -> (Vec<Vec3>, Vec<[usize; 3]>) {
    let coord = |i: usize| -1.0 + 2.0 * i as f32 / n as f32;
    let mut index = std::collections::HashMap::new();
    let mut verts = Vec::new();
    let mut vertex = |p: [usize; 3]| {
        *index.entry(p).or_insert_with(|| {
            verts.push(Vec3::new(coord(p[0]), coord(p[1]), coord(p[2])));
            verts.len() - 1
        })
    };
    let mut faces = Vec::new();
    for axis in 0..3 {
        for side in [0, n] {
            for i in 0..n {
                for j in 0..n {
                    let at = |a: usize, b: usize| {
                        let mut p = [0; 3];
                        p[axis] = side;
                        p[(axis + 1) % 3] = a;
                        p[(axis + 2) % 3] = b;
                        p
                    };
                    let q =
                        [at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)].map(&mut vertex);
                    faces.push([q[0], q[1], q[2]]);
                    faces.push([q[0], q[2], q[3]]);
                }
            }
        }
    }
    (verts, faces)
}

/// Every ray from inside a closed mesh towards a vertex or an edge midpoint must hit it.
fn assert_watertight(name: &str, verts: &[Vec3], faces: &[[usize; 3]], origins: &[Vec3]) {
    let tris: Vec<[Vec3; 3]> = faces.iter().map(|f| f.map(|i| verts[i])).collect();
    let bvh = Bvh::build(&tris);
    let edge_midpoints = faces
        .iter()
        .flat_map(|&[a, b, c]| [(a, b), (b, c), (c, a)])
        .map(|(a, b)| (verts[a] + verts[b]) * 0.5);
    let targets: Vec<Vec3> = verts.iter().copied().chain(edge_midpoints).collect();
    let mut misses = 0;
    for &origin in origins {
        for &target in &targets {
            let ray = Ray {
                origin,
                dir: target - origin,
            };
            let closest = bvh.intersect(&ray, 0.0, f32::INFINITY);
            let any = bvh.occluded(&ray, 0.0, f32::INFINITY);
            misses += (closest.is_none() || !any) as usize;
        }
    }
    let rays = origins.len() * targets.len();
    assert_eq!(
        misses, 0,
        "{name}: {misses} of {rays} rays through edges/vertices leaked"
    );
}

#[test]
fn rays_through_shared_edges_and_vertices_never_leak() {
    let origins: Vec<Vec3> = std::iter::once(Vec3::ZERO)
        .chain((0..6).map(|i| (rand_vec(9, i, 0) - 0.5) * 0.8))
        .chain([Vec3::new(0.25, 0.0, 0.0), Vec3::new(0.0, 0.0, -0.5)])
        .collect();
    let (verts, faces) = icosphere(3);
    assert_watertight("icosphere", &verts, &faces, &origins);
    let (verts, faces) = subdivided_cube(7);
    assert_watertight("cube", &verts, &faces, &origins);
}

#[test]
fn degenerate_nan_and_overflowing_triangles_never_crash() {
    let good = [
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(1.0, 0.0, 1.0),
        Vec3::new(0.0, 1.0, 1.0),
    ];
    let p = Vec3::new(0.2, 0.2, 0.5);
    let bad = [
        [p, p, p],
        [Vec3::ZERO, Vec3::X, 2.0 * Vec3::X],
        [Vec3::new(f32::NAN, 0.0, 0.0), Vec3::X, Vec3::Y],
        [Vec3::ZERO, Vec3::new(f32::INFINITY, 0.0, 0.0), Vec3::Y],
        [Vec3::splat(f32::NAN); 3],
        [
            Vec3::new(0.0, 0.0, 0.5),
            Vec3::new(1.0, 0.0, 0.5),
            Vec3::new(0.5, 0.0, 0.5),
        ],
    ];
    let only_bad = Bvh::build(&bad);
    assert_eq!(only_bad.triangle_count(), bad.len());
    let mut mixed = bad.to_vec();
    mixed.push(good);
    mixed.extend(bad);
    let bvh = Bvh::build(&mixed);
    for ray in random_rays(11, 2000) {
        assert!(only_bad.intersect(&ray, 0.0, f32::INFINITY).is_none());
        assert!(!only_bad.occluded(&ray, 0.0, f32::INFINITY));
        if let Some(hit) = bvh.intersect(&ray, 0.0, f32::INFINITY) {
            assert_eq!(
                hit.prim as usize,
                bad.len(),
                "a degenerate triangle was hit: {hit:?}"
            );
        }
    }
    let huge: Vec<[Vec3; 3]> = (0..64)
        .map(|i| {
            let s = f32::MAX * (0.5 + i as f32 / 200.0);
            [
                Vec3::new(-s, -s, i as f32),
                Vec3::new(s, -s, 0.0),
                Vec3::new(0.0, s, -s),
            ]
        })
        .collect();
    let huge_bvh = Bvh::build(&huge);
    for ray in random_rays(12, 200) {
        let _ = huge_bvh.intersect(&ray, 0.0, f32::INFINITY);
        let _ = huge_bvh.occluded(&ray, 0.0, f32::INFINITY);
    }
    let down = Ray {
        origin: Vec3::new(0.2, 0.2, 2.0),
        dir: -Vec3::Z,
    };
    assert_eq!(
        bvh.intersect(&down, 0.0, f32::INFINITY).map(|h| h.prim),
        Some(bad.len() as u32)
    );
}

#[test]
fn empty_input_hits_nothing() {
    let bvh = Bvh::build(&[]);
    assert_eq!(bvh.triangle_count(), 0);
    assert!(bvh.node_count() >= 1);
    let ray = Ray {
        origin: Vec3::ZERO,
        dir: Vec3::ONE,
    };
    assert!(bvh.intersect(&ray, 0.0, f32::INFINITY).is_none());
    assert!(!bvh.occluded(&ray, 0.0, f32::INFINITY));
}

/// Bitwise traversal results, so two BVHs can be compared exactly.
fn fingerprint(bvh: &Bvh, rays: &[Ray]) -> Vec<Option<(u32, u32, u32, u32)>> {
    rays.iter()
        .map(|ray| {
            bvh.intersect(ray, 0.0, f32::INFINITY)
                .map(|h| (h.t.to_bits(), h.prim, h.u.to_bits(), h.v.to_bits()))
        })
        .collect()
}

#[test]
fn build_is_identical_on_one_and_two_threads() {
    let tris = benchmark_scene(30_000);
    let rays = benchmark_rays(&tris, 20_000);
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        let bvh = pool.install(|| Bvh::build(&tris));
        (bvh.node_count(), fingerprint(&bvh, &rays))
    };
    let (one, two) = (on(1), on(2));
    assert_eq!(one.0, two.0, "node counts differ");
    assert!(
        one.1 == two.1,
        "traversal results differ between 1 and 2 threads"
    );
    assert!(one.1.iter().filter(|h| h.is_some()).count() > 1000);
}

#[test]
fn large_coordinates_stay_watertight() {
    // The same cube far from the origin: rounding grows, edges must still not leak.
    let (verts, faces) = subdivided_cube(5);
    let offset = DVec3::new(1000.0, -2000.0, 500.0).as_vec3();
    let verts: Vec<Vec3> = verts.iter().map(|&v| v * 10.0 + offset).collect();
    let origins = [offset, offset + Vec3::new(3.0, -2.0, 1.0)];
    assert_watertight("far cube", &verts, &faces, &origins);
}
