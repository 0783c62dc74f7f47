// Workgroup reductions over CPCA_REDUCE_SIZE invocations: a fixed tree, so the result does not
// depend on timing. Call from uniform control flow; every invocation gets the result.
shared float reduce_scratch[CPCA_REDUCE_SIZE];

float reduce_tree(float value, bool take_max) {
    uint tid = gl_LocalInvocationID.x;
    reduce_scratch[tid] = value;
    barrier();
    for (uint stride = CPCA_REDUCE_SIZE / 2u; stride > 0u; stride >>= 1u) {
        if (tid < stride) {
            float other = reduce_scratch[tid + stride];
            reduce_scratch[tid] = take_max ? max(reduce_scratch[tid], other)
                                           : reduce_scratch[tid] + other;
        }
        barrier();
    }
    float result = reduce_scratch[0];
    barrier();
    return result;
}

float reduce_sum(float value) { return reduce_tree(value, false); }
float reduce_max(float value) { return reduce_tree(value, true); }

// Makes this workgroup's buffer writes visible to its other invocations.
void sync_workgroup() {
    memoryBarrierBuffer();
    memoryBarrierShared();
    barrier();
}
