// Gram matrix of a chunk A (rows × cols, row-major), tiled in shared memory:
// mode 0: C = AᵀA (cols × cols), mode 1: C = AAᵀ (rows × rows). With `accumulate`, C += …,
// so GᵀG of a cluster larger than one buffer is summed chunk by chunk. Products are summed
// per CPCA_TILE-long block, then the blocks in order (f32 with blocked summation).
#version 460
layout(local_size_x = CPCA_TILE, local_size_y = CPCA_TILE) in;

layout(set = 0, binding = 0, std430) readonly buffer Chunk { float a[]; };
layout(set = 0, binding = 1, std430) buffer Gram { float gram[]; };

layout(push_constant) uniform Push {
    uint rows;
    uint cols;
    uint mode;
    uint accumulate;
} pc;

shared float tile_i[CPCA_TILE][CPCA_TILE + 1u];
shared float tile_j[CPCA_TILE][CPCA_TILE + 1u];

// Element (l, i) of the factor whose columns are the Gram's indices.
float factor(uint l, uint i) {
    return pc.mode == 0u ? a[l * pc.cols + i] : a[i * pc.cols + l];
}

void main() {
    uint dim = pc.mode == 0u ? pc.cols : pc.rows;
    uint inner = pc.mode == 0u ? pc.rows : pc.cols;
    uint lx = gl_LocalInvocationID.x;
    uint ly = gl_LocalInvocationID.y;
    uint base_i = gl_WorkGroupID.y * CPCA_TILE;
    uint base_j = gl_WorkGroupID.x * CPCA_TILE;
    uint i = base_i + ly;
    uint j = base_j + lx;
    bool inside = i < dim && j < dim;
    float acc = (inside && pc.accumulate != 0u) ? gram[i * dim + j] : 0.0;
    for (uint l0 = 0u; l0 < inner; l0 += CPCA_TILE) {
        uint l = l0 + lx;
        tile_i[ly][lx] = (l < inner && base_i + ly < dim) ? factor(l, base_i + ly) : 0.0;
        tile_j[ly][lx] = (l < inner && base_j + ly < dim) ? factor(l, base_j + ly) : 0.0;
        barrier();
        float partial = 0.0;
        for (uint t = 0u; t < CPCA_TILE; ++t) {
            partial += tile_i[ly][t] * tile_j[lx][t];
        }
        acc += partial;
        barrier();
    }
    if (inside) {
        gram[i * dim + j] = acc;
    }
}
