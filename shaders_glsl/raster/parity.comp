// The parity kernel of tests/raster_parity.rs: evaluates `slf_reconstruct` of reconstruct.glsl
// (the function the fragment shader uses) at a list of (uv, direction, normal) points.
#version 460

// 64 invocations: the test dispatches ⌈count / 64⌉ groups.
layout(local_size_x = 64) in;

#define SLF_BINDING 0
#include "reconstruct.glsl"

// Per point: uv in xy; the unit direction in the next vec4's xyz; the unit normal in the
// third's.
layout(set = 0, binding = 5, std430) readonly buffer Points {
    vec4 points[];
};
layout(set = 0, binding = 6, std430) writeonly buffer Radiance {
    vec4 radiance[];
};

layout(push_constant) uniform ParityPush {
    uvec4 spatial_grid;  // X, Y, Z, W
    uint terms;
    uint count;
    uint map;            // SLF_MAP_*
} push;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= push.count) {
        return;
    }
    SlfShape s = SlfShape(push.spatial_grid.xy, push.spatial_grid.zw, push.map, push.terms);
    vec2 uv = points[3u * i].xy;
    vec3 dir = points[3u * i + 1u].xyz;
    vec3 normal = points[3u * i + 2u].xyz;
    radiance[i] = vec4(slf_reconstruct(s, uv, dir, normal), 0.0);
}
