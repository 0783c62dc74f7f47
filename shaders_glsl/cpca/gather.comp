// Copies one channel of listed rows of a piece into consecutive rows of a cluster matrix:
// dst[dst_row + r][j] = src[list[list_offset + r]][j][channel]. One workgroup row per row.
#version 460
layout(local_size_x = CPCA_LOCAL_SIZE_1D) in;

layout(set = 0, binding = 0, std430) readonly buffer Source { float src[]; };   // piece rows × n × 3
layout(set = 0, binding = 1, std430) readonly buffer List { uint list[]; };     // piece-local row ids
layout(set = 0, binding = 2, std430) writeonly buffer Dest { float dst[]; };    // chunk rows × n

layout(push_constant) uniform Push {
    uint columns;
    uint list_offset;
    uint count;
    uint dst_row;
    uint channel;
} pc;

void main() {
    uint j = gl_GlobalInvocationID.x;
    uint r = gl_WorkGroupID.y;
    if (j >= pc.columns || r >= pc.count) {
        return;
    }
    uint source_row = list[pc.list_offset + r];
    dst[(pc.dst_row + r) * pc.columns + j] = src[(source_row * pc.columns + j) * 3u + pc.channel];
}
