// Shared body of the fill_3d_*.comp shaders: writes value(x, y, z) into every texel of a 3D
// storage image. The includer defines IMAGE_FORMAT, IMAGE_TYPE and VALUE_TYPE. The value
// function is mirrored in engine/diagnose/selfcheck.rs (expected_texel), which checks it.

layout(local_size_x = SELFCHECK_LOCAL_SIZE_3D, local_size_y = SELFCHECK_LOCAL_SIZE_3D,
       local_size_z = SELFCHECK_LOCAL_SIZE_3D) in;

layout(set = 0, binding = 0, IMAGE_FORMAT) uniform writeonly IMAGE_TYPE target;

layout(push_constant) uniform Push {
    uvec3 extent;
    uint seed;
} push;

void main() {
    uvec3 p = gl_GlobalInvocationID;
    if (any(greaterThanEqual(p, push.extent))) {
        return;
    }
    imageStore(target, ivec3(p), VALUE(p, push.seed));
}
