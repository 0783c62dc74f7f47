// G = F − μ in place: one workgroup per row of the piece.
#version 460
layout(local_size_x = CPCA_LOCAL_SIZE_1D) in;

layout(set = 0, binding = 0, std430) buffer Data { float data[]; };          // rows × n × 3
layout(set = 0, binding = 1, std430) readonly buffer Mean { float mean[]; }; // rows × 3

layout(push_constant) uniform Push {
    uint rows;
    uint columns;
} pc;

void main() {
    uint row = gl_WorkGroupID.x;
    uint values = pc.columns * 3u;
    for (uint i = gl_LocalInvocationID.x; i < values; i += CPCA_LOCAL_SIZE_1D) {
        data[row * values + i] -= mean[row * 3u + i % 3u];
    }
}
