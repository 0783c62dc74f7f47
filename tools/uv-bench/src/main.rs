//! Measures xatlas-rs and uvunwrap on every triangle primitive of the glTF files given: time,
//! atlas utilisation, mean and max L2 stretch (Sander et al. 2001), chart count.
use std::time::Instant;

thread_local!(static COLLAPSED: std::cell::Cell<usize> = const { std::cell::Cell::new(0) });

struct Mesh {
    name: String,
    positions: Vec<[f32; 3]>,
    indices: Vec<u32>,
}

fn load(path: &str) -> Vec<Mesh> {
    let (doc, buffers, _) = gltf::import(path).expect("import");
    let mut out = Vec::new();
    for mesh in doc.meshes() {
        for (p, prim) in mesh.primitives().enumerate() {
            let r = prim.reader(|b| Some(&buffers[b.index()]));
            let positions: Vec<[f32; 3]> = r.read_positions().expect("positions").collect();
            let indices: Vec<u32> = match r.read_indices() {
                Some(i) => i.into_u32().collect(),
                None => (0..positions.len() as u32).collect(),
            };
            let file = std::path::Path::new(path)
                .file_name()
                .unwrap()
                .to_string_lossy();
            out.push(Mesh {
                name: format!("{file}:{}#{p}", mesh.name().unwrap_or("?")),
                positions,
                indices,
            });
        }
    }
    out
}

/// Sander et al. 2001: per-triangle L2 stretch sqrt((Γ²+γ²)/2) of the UV→3D map; the mesh norm is
/// the 3D-area-weighted RMS, both scaled by sqrt(ΣA_uv/ΣA_3d) so 1 is the best possible.
/// Returns (mean, max, uv area).
fn stretch(pos: &[[f32; 3]], uv: &[[f32; 2]], tri: &[[u32; 3]]) -> (f64, f64, f64) {
    let (mut sum_a3, mut sum_auv, mut sum_l2) = (0.0f64, 0.0f64, 0.0f64);
    let mut per = Vec::new();
    for t in tri {
        let q: Vec<[f64; 3]> = t
            .iter()
            .map(|&i| pos[i as usize].map(|x| x as f64))
            .collect();
        let p: Vec<[f64; 2]> = t
            .iter()
            .map(|&i| uv[i as usize].map(|x| x as f64))
            .collect();
        let e1 = [q[1][0] - q[0][0], q[1][1] - q[0][1], q[1][2] - q[0][2]];
        let e2 = [q[2][0] - q[0][0], q[2][1] - q[0][1], q[2][2] - q[0][2]];
        let c = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let a3 = 0.5 * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        let auv = 0.5
            * ((p[1][0] - p[0][0]) * (p[2][1] - p[0][1])
                - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]));
        if a3 <= 0.0 {
            continue;
        }
        if auv.abs() < 1e-30 {
            // Collapsed in UV (a sliver the unwrapper dropped): counted, not in the max.
            per.push((f64::NAN, a3));
            sum_a3 += a3;
            continue;
        }
        let (s, tt) = ([p[0][0], p[1][0], p[2][0]], [p[0][1], p[1][1], p[2][1]]);
        let mut ss = [0.0; 3];
        let mut st = [0.0; 3];
        for k in 0..3 {
            ss[k] =
                (q[0][k] * (tt[1] - tt[2]) + q[1][k] * (tt[2] - tt[0]) + q[2][k] * (tt[0] - tt[1]))
                    / (2.0 * auv);
            st[k] = (q[0][k] * (s[2] - s[1]) + q[1][k] * (s[0] - s[2]) + q[2][k] * (s[1] - s[0]))
                / (2.0 * auv);
        }
        let a: f64 = ss.iter().map(|x| x * x).sum();
        let cc: f64 = st.iter().map(|x| x * x).sum();
        let l2sq = (a + cc) / 2.0;
        sum_l2 += l2sq * a3;
        sum_a3 += a3;
        sum_auv += auv.abs();
        per.push((l2sq.sqrt(), a3));
    }
    let norm = (sum_auv / sum_a3).sqrt();
    let mean = (sum_l2 / sum_a3).sqrt() * norm;
    let max = per
        .iter()
        .filter(|(l, _)| !l.is_nan())
        .map(|(l, _)| l * norm)
        .fold(0.0f64, f64::max);
    let collapsed = per.iter().filter(|(l, _)| l.is_nan()).count();
    COLLAPSED.with(|c| c.set(collapsed));
    (mean, max, sum_auv)
}

/// World-space length of the seams: edges of the input mesh whose two sides landed on different
/// output vertices (a chart boundary), where the bake sees two texels for one surface point and
/// shows whatever differs between them. `xref` maps output vertices to input ones. Input
/// vertices at one position count as one (glTF meshes split vertices for normals and UVs, which
/// the unwrappers see as boundaries).
fn seam_length(positions: &[[f32; 3]], xref: &[u32], out: &[[u32; 3]]) -> f64 {
    use std::collections::{BTreeMap, BTreeSet};
    let mut first: BTreeMap<[u32; 3], u32> = BTreeMap::new();
    let welded: Vec<u32> = (0..positions.len() as u32)
        .map(|i| {
            *first
                .entry(positions[i as usize].map(f32::to_bits))
                .or_insert(i)
        })
        .collect();
    let xref: Vec<u32> = xref.iter().map(|&i| welded[i as usize]).collect();
    let mut sides: BTreeMap<(u32, u32), BTreeSet<(u32, u32)>> = BTreeMap::new();
    for t in out {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let (ia, ib) = (xref[a as usize], xref[b as usize]);
            let key = (ia.min(ib), ia.max(ib));
            let side = if ia <= ib { (a, b) } else { (b, a) };
            sides.entry(key).or_default().insert(side);
        }
    }
    sides
        .iter()
        .filter(|(_, s)| s.len() > 1)
        .map(|(&(a, b), _)| {
            let (p, q) = (positions[a as usize], positions[b as usize]);
            let d = [0, 1, 2].map(|k| f64::from(p[k] - q[k]));
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        })
        .sum()
}

fn tris(idx: &[u32]) -> Vec<[u32; 3]> {
    idx.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

fn run_uvunwrap(m: &Mesh) -> (f64, usize, f64, f64, f64, f64) {
    let t = Instant::now();
    let opts = uvunwrap::Options {
        density: uvunwrap::Density::Auto { page_size: 128 },
        padding: 2,
        ..Default::default()
    };
    let atlas = uvunwrap::generate(&[uvunwrap::MeshInput::new(&m.positions, &m.indices)], &opts)
        .expect("uvunwrap");
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let out = &atlas.meshes[0];
    let pos: Vec<[f32; 3]> = out
        .vertices
        .iter()
        .map(|v| m.positions[v.xref as usize])
        .collect();
    let uv: Vec<[f32; 2]> = out.vertices.iter().map(|v| v.uv).collect();
    let (mean, max, auv) = stretch(&pos, &uv, &tris(&out.indices));
    let xref: Vec<u32> = out.vertices.iter().map(|v| v.xref).collect();
    let seam = seam_length(&m.positions, &xref, &tris(&out.indices));
    let util = auv; // UVs span the (cropped) width × height page
    assert_eq!(
        atlas.page_count, 1,
        "{}: {} pages",
        m.name, atlas.page_count
    );
    (ms, atlas.chart_count as usize, util, mean, max, seam)
}

/// xatlas through its C++ API directly: xatlas-rs 0.1.3's own bindings do not link on Linux
/// (MSVC-mangled names) and no longer match its vendored header (field order of ChartOptions,
/// AddMesh's arguments), so only its build script (which compiles xatlas.cpp) is used.
mod ffi {
    use std::os::raw::c_void;
    #[repr(C)]
    pub struct ChartOptions {
        pub max_chart_area: f32,
        pub max_boundary_length: f32,
        pub proxy_fit: f32,
        pub roundness: f32,
        pub straightness: f32,
        pub normal_seam: f32,
        pub texture_seam: f32,
        pub max_threshold: f32,
        pub grow_face_count: u32,
        pub max_iterations: u32,
    }
    #[repr(C)]
    pub struct PackOptions {
        pub attempts: i32,
        pub texels_per_unit: f32,
        pub resolution: u32,
        pub max_chart_size: u32,
        pub block_align: bool,
        pub conservative: bool,
        pub padding: u32,
    }
    #[repr(C)]
    pub struct MeshDecl {
        pub vertex_count: u32,
        pub positions: *const c_void,
        pub position_stride: u32,
        pub normals: *const c_void,
        pub normal_stride: u32,
        pub uvs: *const c_void,
        pub uv_stride: u32,
        pub index_count: u32,
        pub indices: *const c_void,
        pub index_offset: i32,
        pub index_format: i32,
        pub face_ignore: *const bool,
    }
    #[repr(C)]
    pub struct Vertex {
        pub atlas_index: i32,
        pub uv: [f32; 2],
        pub xref: u32,
    }
    #[repr(C)]

    pub struct Mesh {
        pub charts: *mut c_void,
        pub chart_count: u32,
        pub indices: *mut u32,
        pub index_count: u32,
        pub vertices: *mut Vertex,
        pub vertex_count: u32,
    }
    #[repr(C)]
    pub struct Atlas {
        pub width: u32,
        pub height: u32,
        pub atlas_count: u32,
        pub chart_count: u32,
        pub mesh_count: u32,
        pub meshes: *mut Mesh,
        pub utilization: *mut f32,
        pub texels_per_unit: f32,
    }
    extern "C" {
        #[link_name = "_ZN6xatlas6CreateEv"]
        pub fn create() -> *mut Atlas;
        #[link_name = "_ZN6xatlas7DestroyEPNS_5AtlasE"]
        pub fn destroy(a: *mut Atlas);
        #[link_name = "_ZN6xatlas7AddMeshEPNS_5AtlasERKNS_8MeshDeclE"]
        pub fn add_mesh(a: *mut Atlas, d: *const MeshDecl) -> i32;
        #[link_name = "_ZN6xatlas8GenerateEPNS_5AtlasENS_12ChartOptionsEPFvPKfPfjPKjjbENS_11PackOptionsEPFvNS_16ProgressCategory4EnumEiPvESD_"]
        pub fn generate(
            a: *mut Atlas,
            c: ChartOptions,
            p: *const c_void,
            o: PackOptions,
            f: *const c_void,
            u: *mut c_void,
        );
    }
}

fn run_xatlas(m: &Mesh) -> (f64, usize, f64, f64, f64, f64) {
    let _link = xatlas_rs::IndexFormat::Uint32; // links libxatlas.a
                                                // xatlas with a fixed resolution spills into several pages on small meshes: give it the
                                                // density that puts the surface on about 0.6 · 128² texels, one page that grows to fit.
    let area: f64 = tris(&m.indices)
        .iter()
        .map(|t| {
            let q = t.map(|i| m.positions[i as usize].map(f64::from));
            let (a, b) = (
                [0, 1, 2].map(|k| q[1][k] - q[0][k]),
                [0, 1, 2].map(|k| q[2][k] - q[0][k]),
            );
            let c = [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ];
            0.5 * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt()
        })
        .sum();
    let tpu = (128.0 * 0.6f64.sqrt() / area.sqrt()) as f32;
    let t = Instant::now();
    let decl = ffi::MeshDecl {
        vertex_count: m.positions.len() as u32,
        positions: m.positions.as_ptr().cast(),
        position_stride: 12,
        normals: std::ptr::null(),
        normal_stride: 0,
        uvs: std::ptr::null(),
        uv_stride: 0,
        index_count: m.indices.len() as u32,
        indices: m.indices.as_ptr().cast(),
        index_offset: 0,
        index_format: 1,
        face_ignore: std::ptr::null(),
    };
    let chart = ffi::ChartOptions {
        max_chart_area: 0.0,
        max_boundary_length: 0.0,
        proxy_fit: 2.0,
        roundness: 0.01,
        straightness: 6.0,
        normal_seam: 4.0,
        texture_seam: 0.5,
        max_threshold: 2.0,
        grow_face_count: 32,
        max_iterations: 1,
    };
    let pack = ffi::PackOptions {
        attempts: 4096,
        texels_per_unit: tpu,
        resolution: 0,
        max_chart_size: 1024,
        block_align: false,
        conservative: false,
        padding: 2,
    };
    // SAFETY: the declarations above follow vendor/xatlas.h; the slices outlive the calls.
    let (w, h, charts, pos, uv, idx, xref) = unsafe {
        let a = ffi::create();
        assert_eq!(ffi::add_mesh(a, &decl), 0, "{}: AddMesh failed", m.name);
        ffi::generate(
            a,
            chart,
            std::ptr::null(),
            pack,
            std::ptr::null(),
            std::ptr::null_mut(),
        );
        let atlas = &*a;
        assert!(
            atlas.atlas_count <= 1,
            "{}: {} pages",
            m.name,
            atlas.atlas_count
        );
        let mesh = &*atlas.meshes;
        let verts = std::slice::from_raw_parts(mesh.vertices, mesh.vertex_count as usize);
        let idx = std::slice::from_raw_parts(mesh.indices, mesh.index_count as usize).to_vec();
        let (w, h) = (atlas.width as f32, atlas.height as f32);
        let pos: Vec<[f32; 3]> = verts.iter().map(|v| m.positions[v.xref as usize]).collect();
        let xref: Vec<u32> = verts.iter().map(|v| v.xref).collect();
        let uv: Vec<[f32; 2]> = verts.iter().map(|v| [v.uv[0] / w, v.uv[1] / h]).collect();
        let r = (w, h, atlas.chart_count as usize, pos, uv, idx, xref);
        ffi::destroy(a);
        r
    };
    let ms = t.elapsed().as_secs_f64() * 1e3;
    let _ = (w, h);
    let (mean, max, auv) = stretch(&pos, &uv, &tris(&idx));
    let seam = seam_length(&m.positions, &xref, &tris(&idx));
    (ms, charts, auv, mean, max, seam)
}

fn main() {
    println!("| mesh | triangles | crate | time ms | charts | utilisation | mean L2 | max L2 | seam m | collapsed |");
    println!("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|");
    for path in std::env::args().skip(1) {
        for m in load(&path) {
            let n = m.indices.len() / 3;
            for name in ["xatlas-rs", "uvunwrap"] {
                let (ms, charts, util, mean, max, seam) = if name == "uvunwrap" {
                    run_uvunwrap(&m)
                } else {
                    run_xatlas(&m)
                };
                let collapsed = COLLAPSED.with(|c| c.get());
                println!("| {} | {n} | {name} | {ms:.1} | {charts} | {:.1} % | {mean:.3} | {max:.2} | {seam:.3} | {collapsed} |", m.name, util * 100.0);
            }
        }
    }
}
