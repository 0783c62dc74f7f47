// output[i] = input[i] ^ key: a bit-exact buffer round trip through a shader.
#version 460

layout(local_size_x = SELFCHECK_LOCAL_SIZE_1D) in;

layout(set = 0, binding = 0, std430) readonly buffer Input {
    uint words_in[];
};
layout(set = 0, binding = 1, std430) writeonly buffer Output {
    uint words_out[];
};

layout(push_constant) uniform Push {
    uint count;
    uint key;
} push;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i < push.count) {
        words_out[i] = words_in[i] ^ push.key;
    }
}
