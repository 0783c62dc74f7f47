// Centre update, one piece at a time: sums of each cluster's rows in row order (the row lists
// come sorted by cluster, then row), compensated (Kahan) in f32, carried across pieces in
// `sums`/`compensation`; the last piece divides by the cluster's size. No atomics: the result
// is the same on every run. An empty cluster keeps its centre.
#version 460
layout(local_size_x = CPCA_LOCAL_SIZE_1D) in;

layout(set = 0, binding = 0, std430) readonly buffer Data { float data[]; };         // piece rows × dims
layout(set = 0, binding = 1, std430) readonly buffer Rows { uint rows[]; };          // piece-local row ids, by cluster
layout(set = 0, binding = 2, std430) readonly buffer Segments { uvec2 segments[]; }; // (cluster, piece) → (start, count)
layout(set = 0, binding = 3, std430) readonly buffer Counts { uint counts[]; };      // rows per cluster
layout(set = 0, binding = 4, std430) buffer Sums { float sums[]; };                  // clusters × dims
layout(set = 0, binding = 5, std430) buffer Compensation { float compensation[]; };  // clusters × dims
layout(set = 0, binding = 6, std430) buffer Centres { float centres[]; };            // clusters × dims

layout(push_constant) uniform Push {
    uint dims;
    uint pieces;
    uint piece;
    uint flags; // bit 0: first piece, bit 1: last piece
} pc;

void main() {
    uint d = gl_GlobalInvocationID.x;
    uint cluster = gl_WorkGroupID.y;
    if (d >= pc.dims) {
        return;
    }
    uint at = cluster * pc.dims + d;
    precise float sum = 0.0;
    precise float carry = 0.0;
    if ((pc.flags & 1u) == 0u) {
        sum = sums[at];
        carry = compensation[at];
    }
    uvec2 segment = segments[cluster * pc.pieces + pc.piece];
    for (uint i = 0u; i < segment.y; ++i) {
        precise float y = data[rows[segment.x + i] * pc.dims + d] - carry;
        precise float t = sum + y;
        carry = (t - sum) - y;
        sum = t;
    }
    if ((pc.flags & 2u) != 0u) {
        uint count = counts[cluster];
        if (count > 0u) {
            centres[at] = sum / float(count);
        }
    } else {
        sums[at] = sum;
        compensation[at] = carry;
    }
}
