// The geometry pass: per pixel the SLF reconstruction of the visible shape in the direction
// towards the eye (linear HDR), its cluster colour, or its error against the raw bake.
#version 460

#include "surface.glsl"
#define SLF_BINDING 0
#include "reconstruct.glsl"
#include "cluster_color.glsl"
#include "alpha.glsl"
#include "fallback.glsl"

// The raw bake of the shape (RASTER_MODE_ERROR only): X×Y×(Z·W), RGB of direction column v·Z + u.
layout(set = 0, binding = 5) uniform sampler3D raw_radiance;

layout(location = 0) in vec3 v_position;
layout(location = 1) in vec3 v_normal;
layout(location = 2) in vec2 v_uv;
layout(location = 3) in vec2 v_texcoord;  // the base-colour texture's coordinates
layout(location = 4) flat in uint v_triangle;

layout(location = 0) out vec4 out_color;

// The cell integer cell index (i, j), within one cell beyond the grid, stands for: the map's
// border rule (`DirectionGrid::cell`: lat-long wraps the first axis and clamps the second,
// the hemisphere clamps both, the reflected map folds both).
ivec2 border_cell(SlfShape s, int i, int j) {
    int z = int(s.grid.x);
    int w = int(s.grid.y);
    if (s.map == SLF_MAP_LATLONG) {
        return ivec2((i + z) % z, clamp(j, 0, w - 1));
    }
    if (s.map == SLF_MAP_HEMISPHERE) {
        return ivec2(clamp(i, 0, z - 1), clamp(j, 0, w - 1));
    }
    i = clamp(i, -1, z);
    j = clamp(j, -1, w);
    if (i < 0 || i >= z) {
        i = clamp(i, 0, z - 1);
        j = w - 1 - j;
    }
    if (j < 0 || j >= w) {
        i = z - 1 - i;
        j = clamp(j, 0, w - 1);
    }
    return ivec2(i, j);
}

// The raw bake's radiance with the same interpolation as the reconstruction (all fetched).
vec3 raw_lookup(SlfShape s, vec2 uv, vec3 dir, vec3 normal) {
    uv = clamp(uv, vec2(0.0), vec2(1.0));
    float tx, ty;
    ivec2 xs = slf_neighbours(uv.x * float(s.spatial.x), s.spatial.x, tx);
    ivec2 ys = slf_neighbours(uv.y * float(s.spatial.y), s.spatial.y, ty);
    // The 4 direction cells as columns v·Z + u, and the weights between them.
    ivec4 columns = ivec4(0);
    vec2 t = vec2(0.0);
    if (s.grid.x * s.grid.y != 1u) {
        vec2 shifted = slf_cell_coords(s.map, s.grid, dir, normal) - 0.5;
        vec2 base = floor(shifted);
        t = shifted - base;
        ivec2 b = ivec2(base);
        int z = int(s.grid.x);
        ivec2 c00 = border_cell(s, b.x, b.y);
        ivec2 c10 = border_cell(s, b.x + 1, b.y);
        ivec2 c01 = border_cell(s, b.x, b.y + 1);
        ivec2 c11 = border_cell(s, b.x + 1, b.y + 1);
        columns = ivec4(c00.y * z + c00.x, c10.y * z + c10.x, c01.y * z + c01.x, c11.y * z + c11.x);
    }
    vec3 result = vec3(0.0);
    for (int j = 0; j < 2; j++) {
        for (int i = 0; i < 2; i++) {
            ivec2 p = ivec2(xs[i], ys[j]);
            vec3 top = mix(texelFetch(raw_radiance, ivec3(p, columns.x), 0).rgb,
                           texelFetch(raw_radiance, ivec3(p, columns.y), 0).rgb, t.x);
            vec3 bottom = mix(texelFetch(raw_radiance, ivec3(p, columns.z), 0).rgb,
                              texelFetch(raw_radiance, ivec3(p, columns.w), 0).rgb, t.x);
            float w = (i == 0 ? 1.0 - tx : tx) * (j == 0 ? 1.0 - ty : ty);
            result += w * mix(top, bottom, t.y);
        }
    }
    return result;
}

// Relative error as a heat map: black (0) → blue → green → yellow → red (≥ 10%).
vec3 heat(float e) {
    float x = clamp(e / 0.1, 0.0, 1.0);
    return clamp(vec3(4.0 * x - 2.0, 2.0 - abs(4.0 * x - 2.0), 2.0 - 4.0 * x), 0.0, 1.0)
        * min(1.0, 8.0 * x + 0.05);
}

void main() {
    if (!alpha_covers(v_texcoord, uvec2(gl_FragCoord.xy), v_triangle)) {
        discard;
    }
    uint mode = push.params.y;
    uint kind = push.params.z & 0xffu;
    if (kind == RASTER_KIND_PLAIN) {
        // No SLF maps (render::raster::fallback): lights show their emission; anything else
        // its base colour lit by the environment's irradiance, or under a headlight.
        vec3 n = normalize(v_normal);
        vec3 to_eye = normalize(push.eye.xyz - v_position);
        vec3 shade;
        if (push.color.a > 0.5) {
            shade = push.color.rgb;
        } else if (fallback_lit()) {
            vec3 albedo = push.color.rgb * base_texture(v_texcoord).rgb;
            shade = albedo * fallback_irradiance(dot(n, to_eye) < 0.0 ? -n : n);
        } else {
            shade = push.color.rgb * (0.2 + 0.8 * abs(dot(n, to_eye)));
        }
        out_color = vec4(mode == RASTER_MODE_RADIANCE ? shade : vec3(0.05), 1.0);
        return;
    }
    SlfShape s = SlfShape(push.spatial_grid.xy, push.spatial_grid.zw, push.params.z >> 8,
                          push.params.x);
    if (mode == RASTER_MODE_CLUSTERS) {
        out_color = vec4(cluster_color(slf_nearest_cluster(s, v_uv)), 1.0);
        return;
    }
    vec3 dir = normalize(push.eye.xyz - v_position);
    // The interpolated vertex normal: the map's normal of the point drawn (`math::direction`).
    vec3 normal = normalize(v_normal);
    vec3 radiance = slf_reconstruct(s, v_uv, dir, normal);
    if (mode == RASTER_MODE_ERROR) {
        if (push.params.w == 0u) {
            out_color = vec4(vec3(0.05), 1.0);  // no raw data for this shape
            return;
        }
        vec3 raw = raw_lookup(s, v_uv, dir, normal);
        float e = length(radiance - raw) / max(length(raw), 1e-3);
        out_color = vec4(heat(e), 1.0);
        return;
    }
    out_color = vec4(radiance, 1.0);
}
