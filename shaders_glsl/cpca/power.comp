// Rank-k eigenvectors of one symmetric Gram matrix (dim × dim) by power iteration with
// projection deflation, in one workgroup: term t starts from a hashed vector (or, warm, from
// the host's previous Rayleigh–Ritz basis), orthogonalised
// against terms < t; each step y = C x, then y is made orthogonal to terms < t by modified
// Gram–Schmidt, twice ("twice is enough" in f32: the iteration on (I − BBᵀ)C(I − BBᵀ)),
// λ = x·y, x = y/‖y‖; it stops when λ changes by ≤ tolerance·|λ| or after max_iterations.
// A zero ‖y‖ ends the spectrum: that term and every later one are zero. Terms ≥ active_terms
// are zero. Output e: dim × terms (the host then applies Rayleigh–Ritz to span(e)).
#version 460
layout(local_size_x = CPCA_REDUCE_SIZE) in;

layout(set = 0, binding = 0, std430) readonly buffer Gram { float gram[]; };      // dim × dim
layout(set = 0, binding = 1, std430) buffer Vectors { float e[]; };               // dim × terms
layout(set = 0, binding = 2, std430) buffer Scratch { float y[]; };               // dim

layout(push_constant) uniform Push {
    uint dim;
    uint terms;
    uint active_terms;
    uint max_iterations;
    float tolerance;
    // 1: start every term from the vectors already in `e` (the host's Rayleigh–Ritz basis of
    // the previous round) instead of hashed vectors.
    uint warm;
} pc;

#include "reduce.glsl"

uint hash_u32(uint x) {
    x ^= x >> 16;
    x *= 0x7feb352du;
    x ^= x >> 15;
    x *= 0x846ca68bu;
    x ^= x >> 16;
    return x;
}

// Scales term t by `factor` (0 clears it).
void scale_term(uint t, float factor) {
    for (uint i = gl_LocalInvocationID.x; i < pc.dim; i += CPCA_REDUCE_SIZE) {
        e[i * pc.terms + t] *= factor;
    }
    sync_workgroup();
}

// Removes from `y` (when from_scratch) or from term t its components along terms < t.
void orthogonalise(uint t, bool from_scratch) {
    uint k = pc.terms;
    for (uint s = 0u; s < t; ++s) {
        float partial = 0.0;
        for (uint i = gl_LocalInvocationID.x; i < pc.dim; i += CPCA_REDUCE_SIZE) {
            partial += e[i * k + s] * (from_scratch ? y[i] : e[i * k + t]);
        }
        float d = reduce_sum(partial);
        for (uint i = gl_LocalInvocationID.x; i < pc.dim; i += CPCA_REDUCE_SIZE) {
            if (from_scratch) {
                y[i] -= d * e[i * k + s];
            } else {
                e[i * k + t] -= d * e[i * k + s];
            }
        }
        sync_workgroup();
    }
}

float norm_of_term(uint t) {
    float partial = 0.0;
    for (uint i = gl_LocalInvocationID.x; i < pc.dim; i += CPCA_REDUCE_SIZE) {
        float v = e[i * pc.terms + t];
        partial += v * v;
    }
    return sqrt(reduce_sum(partial));
}

void main() {
    uint tid = gl_LocalInvocationID.x;
    uint k = pc.terms;
    bool exhausted = false;
    for (uint t = 0u; t < k; ++t) {
        if (t < pc.active_terms && !exhausted) {
            if (pc.warm == 0u) {
                for (uint i = tid; i < pc.dim; i += CPCA_REDUCE_SIZE) {
                    e[i * k + t] = float(hash_u32(i * 0x9e3779b9u + t * 0x85ebca6bu + 1u)) * (1.0 / 4294967296.0) - 0.5;
                }
            }
            sync_workgroup();
            orthogonalise(t, false);
            orthogonalise(t, false);
            float norm = norm_of_term(t);
            if (norm > 0.0) {
                scale_term(t, 1.0 / norm);
            } else {
                exhausted = true;
            }
            float previous = 0.0;
            for (uint it = 0u; it < pc.max_iterations && !exhausted; ++it) {
                for (uint i = tid; i < pc.dim; i += CPCA_REDUCE_SIZE) {
                    float acc = 0.0;
                    for (uint j = 0u; j < pc.dim; ++j) {
                        acc += gram[i * pc.dim + j] * e[j * k + t];
                    }
                    y[i] = acc;
                }
                sync_workgroup();
                orthogonalise(t, true);
                orthogonalise(t, true);
                float rayleigh = 0.0;
                float norm2 = 0.0;
                for (uint i = tid; i < pc.dim; i += CPCA_REDUCE_SIZE) {
                    rayleigh += e[i * k + t] * y[i];
                    norm2 += y[i] * y[i];
                }
                float lambda = reduce_sum(rayleigh);
                norm2 = reduce_sum(norm2);
                if (!(norm2 > 0.0)) {
                    exhausted = true;
                    break;
                }
                float inv = inversesqrt(norm2);
                for (uint i = tid; i < pc.dim; i += CPCA_REDUCE_SIZE) {
                    e[i * k + t] = y[i] * inv;
                }
                sync_workgroup();
                if (it > 0u && abs(lambda - previous) <= pc.tolerance * abs(lambda)) {
                    break;
                }
                previous = lambda;
            }
        } else {
            exhausted = true;
        }
        if (exhausted) {
            scale_term(t, 0.0);
        }
    }
}
