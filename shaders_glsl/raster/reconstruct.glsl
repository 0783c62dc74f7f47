// Seed Eq. 2.7 with the seamless interpolation of DESIGN §3, the GLSL twin of the Rust
// `slf::lookup::interpolate` over a `CompressedTable` (tests/raster_parity.rs keeps them equal).
//
// The includer defines SLF_BINDING (the first of five consecutive bindings of set 0) before
// including this file; the layouts are those `render::raster::textures` uploads:
//   slf_surface  X×Y×k          U: RGB of term t of texel (x, y) at (x, y, t)
//   slf_atlas    t(Z+2)×t(W+2)×k V: cluster i's Z×W tile at its corner + (1, 1), slice = term;
//                               a 1-texel gutter around every tile holding the cells the
//                               map's border rule names (lat-long: azimuth wraps, polar clamps;
//                               hemisphere: clamps; reflected: folds)
//   slf_mean     X×Y            μ: RGB
//   slf_ids      X×Y            χ: cluster id
//   slf_tiles    t×t            tile corner of cluster i at (i mod t, i div t): x | y << 16
//
// The 4 spatial neighbours are fetched (texelFetch); each is evaluated in the view direction
// from its own cluster's tile with hardware bilinear filtering between the 4 nearest direction
// cells, then the 4 results are blended bilinearly with weights computed here, in f32, exactly
// as the CPU does. Only the direction filtering runs in the texture unit, whose weights carry
// subTexelPrecisionBits fractional bits.

layout(set = 0, binding = SLF_BINDING + 0) uniform sampler3D slf_surface;
layout(set = 0, binding = SLF_BINDING + 1) uniform sampler3D slf_atlas;
layout(set = 0, binding = SLF_BINDING + 2) uniform sampler2D slf_mean;
layout(set = 0, binding = SLF_BINDING + 3) uniform usampler2D slf_ids;
layout(set = 0, binding = SLF_BINDING + 4) uniform usampler2D slf_tiles;

#define SLF_PI 3.14159265358979323846

// What the reconstruction needs to know about one shape.
struct SlfShape {
    uvec2 spatial;  // X, Y
    uvec2 grid;     // Z, W
    uint map;       // SLF_MAP_LATLONG, SLF_MAP_HEMISPHERE or SLF_MAP_REFLECTED
    uint terms;     // terms used, ≤ k (0: the mean alone)
};

// −1 for negative values, +1 otherwise (`math::direction`'s `side`: GLSL's sign(0) is 0).
float slf_side(float v) {
    return v < 0.0 ? -1.0 : 1.0;
}

// The tangent frame (t, b) of unit n, continuous but at n = −Z (`math::tangent_frame`).
void slf_tangent_frame(vec3 n, out vec3 t, out vec3 b) {
    if (n.z < -0.9999999) {
        t = vec3(0.0, -1.0, 0.0);
        b = vec3(-1.0, 0.0, 0.0);
        return;
    }
    float a = 1.0 / (1.0 + n.z);
    float c = -n.x * n.y * a;
    t = vec3(1.0 - n.x * n.x * a, c, -n.x);
    b = vec3(c, 1.0 - n.y * n.y * a, -n.y);
}

// The point of the unit square where unit direction `d` leaves a point of unit normal `n` on
// `map` (`DirectionMap::coords`).
vec2 slf_map_coords(uint map, vec3 d, vec3 n) {
    if (map == SLF_MAP_HEMISPHERE) {
        vec3 t, b;
        slf_tangent_frame(n, t, b);
        vec3 l = vec3(dot(d, t), dot(d, b), max(dot(d, n), 0.0));
        vec2 p = l.xy / (abs(l.x) + abs(l.y) + l.z);
        return vec2(p.x + p.y, p.x - p.y) * 0.5 + 0.5;
    }
    if (map == SLF_MAP_REFLECTED) {
        vec3 r = 2.0 * dot(d, n) * n - d;
        vec2 p = r.xz / (abs(r.x) + abs(r.y) + abs(r.z));
        if (r.y < 0.0) {
            p = vec2((1.0 - abs(p.y)) * slf_side(p.x), (1.0 - abs(p.x)) * slf_side(p.y));
        }
        return p * 0.5 + 0.5;
    }
    float xi1 = 1.0 + atan(d.x, -d.z) / SLF_PI;
    float xi2 = acos(clamp(d.y, -1.0, 1.0)) / SLF_PI;
    return vec2(0.5 * xi1, xi2);
}

// The continuous cell coordinates of unit direction `d` leaving a point of unit normal `n` on
// a Z×W grid of `map` (`DirectionGrid::cell_coords`): cell centres at half-integers.
vec2 slf_cell_coords(uint map, uvec2 grid, vec3 d, vec3 n) {
    return slf_map_coords(map, d, n) * vec2(grid);
}

// One spatial neighbour's radiance in direction cell coordinates `cell`.
vec3 slf_texel(SlfShape s, ivec2 texel, vec2 cell) {
    vec3 radiance = texelFetch(slf_mean, texel, 0).rgb;
    if (s.terms == 0u) {
        return radiance;
    }
    uint cluster = texelFetch(slf_ids, texel, 0).r;
    uint t = uint(textureSize(slf_tiles, 0).x);
    uint packed_corner = texelFetch(slf_tiles, ivec2(cluster % t, cluster / t), 0).r;
    vec2 corner = vec2(float(packed_corner & 0xffffu), float(packed_corner >> 16));
    vec3 atlas = vec3(textureSize(slf_atlas, 0));
    // Texel (corner + 1 + u) has its centre at corner + 1 + u + ½, i.e. at cell coordinate u + ½.
    vec2 at = (corner + 1.0 + cell) / atlas.xy;
    for (uint term = 0u; term < s.terms; term++) {
        vec3 u = texelFetch(slf_surface, ivec3(texel, int(term)), 0).rgb;
        vec3 v = textureLod(slf_atlas, vec3(at, (float(term) + 0.5) / atlas.z), 0.0).rgb;
        radiance += u * v;
    }
    return radiance;
}

// The bilinear neighbours of continuous coordinate `c` on `size` texels (centres at i + ½),
// clamped at the borders, and the weight of the second (`lookup::neighbours`).
ivec2 slf_neighbours(float c, uint size, out float weight) {
    float shifted = c - 0.5;
    float base = floor(shifted);
    weight = shifted - base;
    int i = int(base);
    int last = int(size) - 1;
    return ivec2(clamp(i, 0, last), clamp(i + 1, 0, last));
}

// The interpolated radiance at lightmap coordinate `uv` in world direction `dir` (unit,
// outgoing: from the surface towards the viewer) at a point of unit shading normal `normal`
// (the direction maps other than lat-long place `dir` by it).
vec3 slf_reconstruct(SlfShape s, vec2 uv, vec3 dir, vec3 normal) {
    uv = clamp(uv, vec2(0.0), vec2(1.0));
    float tx, ty;
    ivec2 xs = slf_neighbours(uv.x * float(s.spatial.x), s.spatial.x, tx);
    ivec2 ys = slf_neighbours(uv.y * float(s.spatial.y), s.spatial.y, ty);
    // A 1×1 grid is view independent: its one cell, at its centre.
    vec2 cell = s.grid.x * s.grid.y == 1u ? vec2(0.5) : slf_cell_coords(s.map, s.grid, dir, normal);
    vec3 a = slf_texel(s, ivec2(xs.x, ys.x), cell);
    vec3 b = slf_texel(s, ivec2(xs.y, ys.x), cell);
    vec3 c = slf_texel(s, ivec2(xs.x, ys.y), cell);
    vec3 d = slf_texel(s, ivec2(xs.y, ys.y), cell);
    return mix(mix(a, b, tx), mix(c, d, tx), ty);
}

// The cluster id of the texel nearest to `uv` (the cluster view, seed Fig. 3.2).
uint slf_nearest_cluster(SlfShape s, vec2 uv) {
    ivec2 texel = ivec2(clamp(uv, vec2(0.0), vec2(1.0)) * vec2(s.spatial));
    texel = min(texel, ivec2(s.spatial) - 1);
    return texelFetch(slf_ids, texel, 0).r;
}
