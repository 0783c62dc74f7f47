// The other factor of a term from its eigenvectors E (dim × terms):
// mode 0 (E over columns): out[(out_row + r)][t] = Σ_j A[r][j] E[j][t]   (U = A E),
// mode 1 (E over rows):    out[j][t]             = Σ_r A[r][j] E[r][t]   (V = Aᵀ E).
#version 460
layout(local_size_x = CPCA_LOCAL_SIZE_1D) in;

layout(set = 0, binding = 0, std430) readonly buffer Chunk { float a[]; };       // rows × cols
layout(set = 0, binding = 1, std430) readonly buffer Vectors { float e[]; };     // dim × terms
layout(set = 0, binding = 2, std430) writeonly buffer Out { float result[]; };

layout(push_constant) uniform Push {
    uint rows;
    uint cols;
    uint terms;
    uint mode;
    uint out_row;
} pc;

void main() {
    uint index = gl_GlobalInvocationID.x;
    uint k = pc.terms;
    if (pc.mode == 0u) {
        if (index >= pc.rows) {
            return;
        }
        for (uint t = 0u; t < k; ++t) {
            float acc = 0.0;
            for (uint j = 0u; j < pc.cols; ++j) {
                acc += a[index * pc.cols + j] * e[j * k + t];
            }
            result[(pc.out_row + index) * k + t] = acc;
        }
    } else {
        if (index >= pc.cols) {
            return;
        }
        for (uint t = 0u; t < k; ++t) {
            float acc = 0.0;
            for (uint r = 0u; r < pc.rows; ++r) {
                acc += a[r * pc.cols + index] * e[r * k + t];
            }
            result[index * k + t] = acc;
        }
    }
}
