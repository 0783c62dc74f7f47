// κ balancing, one workgroup per term t: u_t *= κ, v_t /= κ with κ = sqrt(max|v_t| / max|u_t|),
// so max|u_t| = max|v_t|. Zero terms stay zero.
#version 460
layout(local_size_x = CPCA_REDUCE_SIZE) in;

layout(set = 0, binding = 0, std430) buffer Surface { float u[]; }; // u_rows × terms
layout(set = 0, binding = 1, std430) buffer View { float v[]; };    // v_rows × terms

layout(push_constant) uniform Push {
    uint u_rows;
    uint v_rows;
    uint terms;
} pc;

#include "reduce.glsl"

void main() {
    uint t = gl_WorkGroupID.x;
    uint tid = gl_LocalInvocationID.x;
    float max_u = 0.0;
    for (uint r = tid; r < pc.u_rows; r += CPCA_REDUCE_SIZE) {
        max_u = max(max_u, abs(u[r * pc.terms + t]));
    }
    float max_v = 0.0;
    for (uint r = tid; r < pc.v_rows; r += CPCA_REDUCE_SIZE) {
        max_v = max(max_v, abs(v[r * pc.terms + t]));
    }
    max_u = reduce_max(max_u);
    max_v = reduce_max(max_v);
    if (max_u > 0.0 && max_v > 0.0) {
        float kappa = sqrt(max_v / max_u);
        for (uint r = tid; r < pc.u_rows; r += CPCA_REDUCE_SIZE) {
            u[r * pc.terms + t] *= kappa;
        }
        for (uint r = tid; r < pc.v_rows; r += CPCA_REDUCE_SIZE) {
            v[r * pc.terms + t] /= kappa;
        }
    }
}
