// mean[r][c] = (1/n) Σ_j F[r][j][c]: one workgroup per row of the piece, a tree reduction.
#version 460
layout(local_size_x = CPCA_REDUCE_SIZE) in;

layout(set = 0, binding = 0, std430) readonly buffer Data { float data[]; };   // rows × n × 3
layout(set = 0, binding = 1, std430) writeonly buffer Mean { float mean[]; };  // rows × 3

layout(push_constant) uniform Push {
    uint rows;
    uint columns;
} pc;

#include "reduce.glsl"

void main() {
    uint row = gl_WorkGroupID.x;
    uint tid = gl_LocalInvocationID.x;
    vec3 sum = vec3(0.0);
    for (uint j = tid; j < pc.columns; j += CPCA_REDUCE_SIZE) {
        uint base = (row * pc.columns + j) * 3u;
        sum += vec3(data[base], data[base + 1u], data[base + 2u]);
    }
    for (uint c = 0u; c < 3u; ++c) {
        float total = reduce_sum(sum[c]);
        if (tid == 0u) {
            mean[row * 3u + c] = total / float(pc.columns);
        }
    }
}
