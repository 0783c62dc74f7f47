// Samples a 3D texture with linear filtering halfway between texel centres i and i+1 on every
// axis (normalised coordinate (i + 1) / extent) and writes the result to a buffer, one vec4
// per sample point, x fastest. Checks sampler3D filtering against the exact trilinear value.
#version 460

layout(local_size_x = SELFCHECK_LOCAL_SIZE_3D, local_size_y = SELFCHECK_LOCAL_SIZE_3D,
       local_size_z = SELFCHECK_LOCAL_SIZE_3D) in;

layout(set = 0, binding = 0) uniform sampler3D volume;
layout(set = 0, binding = 1, std430) writeonly buffer Samples {
    vec4 samples[];
};

layout(push_constant) uniform Push {
    uvec3 extent;   // of the texture; the sample grid is extent - 1
} push;

void main() {
    uvec3 p = gl_GlobalInvocationID;
    uvec3 grid = push.extent - 1u;
    if (any(greaterThanEqual(p, grid))) {
        return;
    }
    vec3 coord = (vec3(p) + 1.0) / vec3(push.extent);
    samples[p.x + grid.x * (p.y + grid.y * p.z)] = textureLod(volume, coord, 0.0);
}
