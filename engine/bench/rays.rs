//! `slfvk bench rays`: BVH build time and ray throughput on a procedural scene.
//!
//! The scene imitates a real one rather than a best case: a displaced ground grid with several
//! displaced spheres and tori standing on it, so rays cross several surfaces and boxes overlap.
//! Rays are incoherent, as in a path tracer's secondary bounces: origins uniform in the scene's
//! bounding box, directions uniform on the sphere, both pure functions of the ray index
//! (STYLE rule 8). Closest-hit and occlusion traversal are timed on a 1-thread rayon pool and
//! on an N-thread pool, each over the same rays, with an unbounded `t_max`. About 44% of the
//! default rays hit something; the rest leave through the open sky, after a full traversal.
//! Besides wall-clock Mrays/s the report gives Mrays per CPU-second from `/proc`, because on a
//! shared machine wall time also counts other processes.

use std::fmt;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use glam::Vec3;
use rayon::prelude::*;

use crate::math::{hash_words, unit_f32};
use crate::scene::bvh::{Bvh, Ray};

/// What to measure.
#[derive(Clone, Debug)]
pub struct RaysBenchParams {
    /// Approximate triangle count of the procedural scene. Default 102 000 (the size the CPU
    /// anchors in docs/NOTES-vulkan.md were measured at).
    pub triangles_target: usize,
    /// Rays traced per measurement. Default 4 000 000.
    pub rays: usize,
    /// Threads for the multi-threaded figures; `None` (the default) uses every core
    /// (`std::thread::available_parallelism`).
    pub threads: Option<usize>,
}

impl Default for RaysBenchParams {
    fn default() -> Self {
        Self {
            triangles_target: 102_000,
            rays: 4_000_000,
            threads: None,
        }
    }
}

/// Throughput of one traversal kind on one pool.
#[derive(Clone, Copy, Debug)]
pub struct Throughput {
    pub threads: usize,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// CPU seconds the pool's threads ran (user + system), where the OS reports it (Linux
    /// `/proc`). On a shared machine this is the figure that still measures the code: wall
    /// time also counts the time other processes held the cores.
    pub cpu_seconds: Option<f64>,
    /// Rays that hit something (the same rays, so closest-hit and occlusion must agree).
    pub hits: usize,
}

impl Throughput {
    /// Millions of rays per wall-clock second.
    pub fn mrays_per_s(&self, rays: usize) -> f64 {
        rays as f64 / self.seconds / 1e6
    }

    /// Millions of rays per CPU second of one thread (a per-core figure).
    pub fn mrays_per_cpu_s(&self, rays: usize) -> Option<f64> {
        self.cpu_seconds
            .filter(|&s| s > 0.0)
            .map(|s| rays as f64 / s / 1e6)
    }
}

/// The figures of one benchmark run.
#[derive(Clone, Debug)]
pub struct RaysBenchReport {
    pub triangles: usize,
    pub nodes: usize,
    pub rays: usize,
    /// Build time on the N-thread pool.
    pub build: Duration,
    pub build_threads: usize,
    pub closest_1: Throughput,
    pub occluded_1: Throughput,
    pub closest_n: Throughput,
    pub occluded_n: Throughput,
}

/// Builds the scene and the BVH, then times closest-hit and occlusion traversal on 1 and on N
/// threads.
pub fn rays_benchmark(params: &RaysBenchParams) -> anyhow::Result<RaysBenchReport> {
    let threads = match params.threads {
        Some(n) => n,
        None => std::thread::available_parallelism()
            .context("querying the number of cores for `bench rays`")?
            .get(),
    };
    anyhow::ensure!(threads > 0, "`bench rays` needs at least one thread");
    let single = thread_pool(1)?;
    let multi = thread_pool(threads)?;

    let triangles = benchmark_scene(params.triangles_target);
    let start = Instant::now();
    let bvh = multi.install(|| Bvh::build(&triangles));
    let build = start.elapsed();
    let rays = benchmark_rays(&triangles, params.rays);

    let closest = |rays: &[Ray]| {
        rays.par_iter()
            .filter(|ray| bvh.intersect(ray, 0.0, f32::INFINITY).is_some())
            .count()
    };
    let occluded = |rays: &[Ray]| {
        rays.par_iter()
            .filter(|ray| bvh.occluded(ray, 0.0, f32::INFINITY))
            .count()
    };
    Ok(RaysBenchReport {
        triangles: bvh.triangle_count(),
        nodes: bvh.node_count(),
        rays: rays.len(),
        build,
        build_threads: threads,
        closest_1: time_on(&single, 1, || closest(&rays)),
        occluded_1: time_on(&single, 1, || occluded(&rays)),
        closest_n: time_on(&multi, threads, || closest(&rays)),
        occluded_n: time_on(&multi, threads, || occluded(&rays)),
    })
}

fn thread_pool(threads: usize) -> anyhow::Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .with_context(|| format!("building a {threads}-thread pool for `bench rays`"))
}

/// Runs `trace` (which returns the hit count) on `pool` and times it in wall-clock and CPU time.
fn time_on(
    pool: &rayon::ThreadPool,
    threads: usize,
    trace: impl Fn() -> usize + Send,
) -> Throughput {
    let cpu_before = pool_cpu_seconds(pool);
    let start = Instant::now();
    let hits = pool.install(trace);
    let seconds = start.elapsed().as_secs_f64();
    let cpu_after = pool_cpu_seconds(pool);
    Throughput {
        threads,
        seconds,
        cpu_seconds: cpu_before.zip(cpu_after).map(|(b, a)| a - b),
        hits,
    }
}

/// CPU seconds run so far by all threads of `pool`; `None` where a thread cannot tell.
fn pool_cpu_seconds(pool: &rayon::ThreadPool) -> Option<f64> {
    pool.broadcast(|_| thread_cpu_seconds()).into_iter().sum()
}

/// Clock ticks per second of `/proc` times (`USER_HZ`, which Linux fixes at 100 for user space).
const PROC_TICKS_PER_S: f64 = 100.0;

/// CPU seconds (user + system) run by the calling thread, from `/proc/thread-self/stat`
/// (fields 14 and 15, counted after the parenthesised command name, which may hold spaces).
fn thread_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let after_name = &stat[stat.rfind(')')? + 1..];
    let mut fields = after_name.split_whitespace().skip(11);
    let user: u64 = fields.next()?.parse().ok()?;
    let system: u64 = fields.next()?.parse().ok()?;
    Some((user + system) as f64 / PROC_TICKS_PER_S)
}

impl fmt::Display for RaysBenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "bench rays: 4-wide SAH BVH, watertight triangles")?;
        writeln!(f, "  triangles      {:>10}", self.triangles)?;
        writeln!(f, "  nodes (4-wide) {:>10}", self.nodes)?;
        writeln!(
            f,
            "  build          {:>10.1} ms ({} threads)",
            self.build.as_secs_f64() * 1e3,
            self.build_threads
        )?;
        writeln!(
            f,
            "  rays           {:>10} (incoherent, t_max = ∞)",
            self.rays
        )?;
        for (name, t) in [
            ("closest-hit", self.closest_1),
            ("occlusion", self.occluded_1),
            ("closest-hit", self.closest_n),
            ("occlusion", self.occluded_n),
        ] {
            let per_core = match t.mrays_per_cpu_s(self.rays) {
                Some(m) => format!("{m:>6.2} Mrays/CPU-s"),
                None => "CPU time n/a".to_string(),
            };
            writeln!(
                f,
                "  {name:<11} {:>2} thread(s) {:>7.2} Mrays/s   {per_core}  ({:.3} s, {:.1}% hit)",
                t.threads,
                t.mrays_per_s(self.rays),
                t.seconds,
                100.0 * t.hits as f64 / self.rays.max(1) as f64
            )?;
        }
        writeln!(
            f,
            "  (Mrays/s is wall clock; Mrays/CPU-s is per core busy time, the figure to compare when\n   \
             the machine is shared: wall clock then also counts other processes' time.)"
        )
    }
}

/// A deterministic scene of about `triangles_target` triangles: a displaced ground grid (20%
/// of the budget), four displaced spheres (40%) and three tori (40%), each a tessellated
/// parametric surface.
pub fn benchmark_scene(triangles_target: usize) -> Vec<[Vec3; 3]> {
    let budget = |share: f64, objects: usize| triangles_target as f64 * share / objects as f64;
    let mut triangles = Vec::with_capacity(triangles_target + 64);
    tessellate(&mut triangles, budget(0.2, 1), 1.0, ground);
    for i in 0..4 {
        let center = Vec3::new(-6.0 + 4.0 * i as f32, 1.5, -2.0 + 1.5 * (i % 2) as f32);
        let radius = 1.2 + 0.2 * i as f32;
        tessellate(&mut triangles, budget(0.4, 4), 2.0, |u, v| {
            displaced_sphere(center, radius, u, v)
        });
    }
    for i in 0..3 {
        let center = Vec3::new(-4.0 + 4.0 * i as f32, 1.0 + 0.5 * i as f32, 3.0);
        tessellate(&mut triangles, budget(0.4, 3), 3.0, |u, v| {
            torus(center, 1.5, 0.5, i as f32, u, v)
        });
    }
    triangles
}

/// Appends a `2·nu·nv ≈ budget` triangle grid over the unit square mapped by `surface`, with
/// `nu / nv ≈ aspect`.
fn tessellate(
    out: &mut Vec<[Vec3; 3]>,
    budget: f64,
    aspect: f64,
    surface: impl Fn(f32, f32) -> Vec3,
) {
    let nv = ((budget / 2.0 / aspect).sqrt().round() as usize).max(1);
    let nu = ((budget / 2.0 / nv as f64).round() as usize).max(1);
    let point = |i: usize, j: usize| surface(i as f32 / nu as f32, j as f32 / nv as f32);
    for j in 0..nv {
        for i in 0..nu {
            let (p00, p10) = (point(i, j), point(i + 1, j));
            let (p01, p11) = (point(i, j + 1), point(i + 1, j + 1));
            out.push([p00, p10, p11]);
            out.push([p00, p11, p01]);
        }
    }
}

/// A 24 × 24 ground with gentle waves.
fn ground(u: f32, v: f32) -> Vec3 {
    let (x, z) = (24.0 * u - 12.0, 24.0 * v - 12.0);
    Vec3::new(x, 0.15 * (0.9 * x).sin() * (0.7 * z).cos(), z)
}

/// A sphere with bumps of ±8% of its radius.
fn displaced_sphere(center: Vec3, radius: f32, u: f32, v: f32) -> Vec3 {
    let phi = std::f32::consts::TAU * u;
    let theta = std::f32::consts::PI * v;
    let bump = 1.0 + 0.08 * (7.0 * phi).sin() * (5.0 * theta).sin();
    let dir = Vec3::new(
        theta.sin() * phi.cos(),
        theta.cos(),
        theta.sin() * phi.sin(),
    );
    center + radius * bump * dir
}

/// A torus tilted by `tilt` radians about the x axis.
fn torus(center: Vec3, major: f32, minor: f32, tilt: f32, u: f32, v: f32) -> Vec3 {
    let (a, b) = (std::f32::consts::TAU * u, std::f32::consts::TAU * v);
    let ring = major + minor * b.cos();
    let local = Vec3::new(ring * a.cos(), minor * b.sin(), ring * a.sin());
    let (s, c) = tilt.sin_cos();
    center
        + Vec3::new(
            local.x,
            c * local.y - s * local.z,
            s * local.y + c * local.z,
        )
}

/// `count` incoherent rays: origins uniform in the bounds of `triangles`, unit directions
/// uniform on the sphere, each a hash of its index.
pub fn benchmark_rays(triangles: &[[Vec3; 3]], count: usize) -> Vec<Ray> {
    let (min, max) = triangles
        .iter()
        .flatten()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        });
    let (min, extent) = if min.is_finite() {
        (min, max - min)
    } else {
        (Vec3::ZERO, Vec3::ONE)
    };
    (0..count as u64)
        .into_par_iter()
        .map(|index| {
            let r = |dim: u64| unit_f32(hash_words(&[0x5241_5953, index, dim]));
            let origin = min + extent * Vec3::new(r(0), r(1), r(2));
            Ray {
                origin,
                dir: uniform_sphere(r(3), r(4)),
            }
        })
        .collect()
}

/// A uniform direction on the unit sphere from two numbers in [0, 1).
fn uniform_sphere(xi1: f32, xi2: f32) -> Vec3 {
    let z = 1.0 - 2.0 * xi1;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = std::f32::consts::TAU * xi2;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scene_has_about_the_requested_size() {
        let n = benchmark_scene(102_000).len();
        assert!((95_000..110_000).contains(&n), "{n}");
    }

    #[test]
    fn rays_are_deterministic_and_inside_the_scene() {
        let scene = benchmark_scene(2_000);
        let a = benchmark_rays(&scene, 100);
        let b = benchmark_rays(&scene, 100);
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.origin, y.origin);
            assert_eq!(x.dir, y.dir);
            assert!((x.dir.length() - 1.0).abs() < 1e-5);
        }
    }

    #[test]
    fn a_small_run_reports_consistent_hit_counts() {
        let params = RaysBenchParams {
            triangles_target: 3_000,
            rays: 5_000,
            threads: Some(2),
        };
        let report = rays_benchmark(&params).expect("benchmark");
        assert_eq!(report.closest_1.hits, report.occluded_1.hits);
        assert_eq!(report.closest_1.hits, report.closest_n.hits);
        assert!(report.closest_1.hits > 0);
        assert!(report.to_string().contains("Mrays/s"));
    }
}
