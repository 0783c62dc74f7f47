// One step of the block power (subspace) iteration: Y = A X for the symmetric Gram matrix A
// (dim × dim, row-major) and the block X (dim × columns, row-major, columns = k + p vectors).
// One invocation per output element (i, t); its sum over j runs in index order, in blocks of
// CPCA_TILE terms added in order (f32 with blocked summation), so the result is the same on
// every run (no reduction across invocations, no atomics). A is symmetric (gram.comp sums
// a_li·a_lj and a_lj·a_li in the same order, so exactly), hence invocation i reads column i,
// A[j][i]: neighbouring invocations read neighbouring addresses. Any dim: no strided loops.
#version 460
layout(local_size_x = CPCA_LOCAL_SIZE_1D) in;

layout(set = 0, binding = 0, std430) readonly buffer Gram { float gram[]; };     // dim × dim
layout(set = 0, binding = 1, std430) readonly buffer Block { float x[]; };       // dim × columns
layout(set = 0, binding = 2, std430) writeonly buffer Product { float y[]; };    // dim × columns

layout(push_constant) uniform Push {
    uint dim;
    uint columns;
} pc;

void main() {
    uint i = gl_GlobalInvocationID.x;
    uint t = gl_WorkGroupID.y;
    if (i >= pc.dim || t >= pc.columns) {
        return;
    }
    float acc = 0.0;
    for (uint j0 = 0u; j0 < pc.dim; j0 += CPCA_TILE) {
        uint end = min(j0 + CPCA_TILE, pc.dim);
        float partial = 0.0;
        for (uint j = j0; j < end; ++j) {
            partial += gram[j * pc.dim + i] * x[j * pc.columns + t];
        }
        acc += partial;
    }
    y[i * pc.columns + t] = acc;
}
