// Tone mapping of the HDR target into the output: exposure, the ACES fit of Narkowicz 2015
// (as `render::image_file::tone_map`), then the sRGB encoding unless the output format does it.
#version 460

layout(set = 0, binding = 0) uniform sampler2D hdr;

layout(push_constant) uniform TonemapPush {
    float exposure;      // stops
    uint apply_curve;    // 0: the HDR values are display values already (cluster/error views)
    uint encode_srgb;    // 1: the output is UNORM and wants sRGB-encoded values
    uint unused;
} push;

layout(location = 0) out vec4 out_color;

float aces(float x) {
    const float a = 2.51, b = 0.03, c = 2.43, d = 0.59, e = 0.14;
    return clamp((x * (a * x + b)) / (x * (c * x + d) + e), 0.0, 1.0);
}

float srgb_encode(float x) {
    return x <= 0.0031308 ? 12.92 * x : 1.055 * pow(x, 1.0 / 2.4) - 0.055;
}

void main() {
    vec3 c = texelFetch(hdr, ivec2(gl_FragCoord.xy), 0).rgb;
    if (push.apply_curve != 0u) {
        c = max(c * exp2(push.exposure), vec3(0.0));
        c = vec3(aces(c.r), aces(c.g), aces(c.b));
    } else {
        c = clamp(c, 0.0, 1.0);
    }
    if (push.encode_srgb != 0u) {
        c = vec3(srgb_encode(c.r), srgb_encode(c.g), srgb_encode(c.b));
    }
    out_color = vec4(c, 1.0);
}
