// The alpha test of the geometry pass (`render::raster::material`): base-colour alpha
// (factor × texture, `scene::Texture::sample`'s wrap and filter) against the material's mode;
// `base_texture` also gives the fallback's colour (fallback.glsl).

layout(set = 0, binding = 6) uniform sampler2D base_map;      // RGBA32F base-colour texture
layout(set = 0, binding = 7) uniform sampler2D alpha_params;  // 2×1 RGBA32F

// `wrap_index` of scene/texture.rs: integer texel coordinate into 0..n by the wrap mode.
int alpha_wrap(int i, int n, uint mode) {
    if (mode == RASTER_WRAP_CLAMP) {
        return clamp(i, 0, n - 1);
    }
    if (mode == RASTER_WRAP_MIRROR) {
        int period = ((i % (2 * n)) + 2 * n) % (2 * n);
        return period < n ? period : 2 * n - 1 - period;
    }
    return ((i % n) + n) % n;
}

vec4 alpha_texel(ivec2 ij, ivec2 size, uvec2 wrap) {
    ivec2 p = ivec2(alpha_wrap(ij.x, size.x, wrap.x), alpha_wrap(ij.y, size.y, wrap.y));
    return texelFetch(base_map, p, 0);
}

// The texture at texture coordinates `uv`, nearest or bilinear.
vec4 alpha_sample(vec2 uv, bool bilinear, uvec2 wrap) {
    ivec2 size = textureSize(base_map, 0);
    vec2 p = uv * vec2(size);
    if (!bilinear) {
        return alpha_texel(ivec2(floor(p)), size, wrap);
    }
    p -= 0.5;
    vec2 p0 = floor(p);
    vec2 f = p - p0;
    ivec2 i = ivec2(p0);
    vec4 top = mix(alpha_texel(i, size, wrap), alpha_texel(i + ivec2(1, 0), size, wrap), f.x);
    vec4 bottom = mix(alpha_texel(i + ivec2(0, 1), size, wrap),
                       alpha_texel(i + ivec2(1, 1), size, wrap), f.x);
    return mix(top, bottom, f.y);
}

// Wellons' lowbias32, as `cluster_hash`.
uint alpha_hash(uint x) {
    x ^= x >> 16;
    x *= 0x7feb352du;
    x ^= x >> 15;
    x *= 0x846ca68bu;
    x ^= x >> 16;
    return x;
}

// The base-colour texture at texture coordinates `uv` (opaque white without one).
vec4 base_texture(vec2 uv) {
    vec4 p0 = texelFetch(alpha_params, ivec2(0, 0), 0);
    vec4 p1 = texelFetch(alpha_params, ivec2(1, 0), 0);
    return p1.z > 0.5 ? alpha_sample(uv, p0.w > 0.5, uvec2(p1.xy)) : vec4(1.0);
}

// Whether the fragment at `pixel` of `triangle`, texture coordinates `uv`, is covered.
bool alpha_covers(vec2 uv, uvec2 pixel, uint triangle) {
    vec4 p0 = texelFetch(alpha_params, ivec2(0, 0), 0);
    uint mode = uint(p0.x);
    if (mode == RASTER_ALPHA_OPAQUE) {
        return true;  // one fetch for an opaque shape
    }
    vec4 p1 = texelFetch(alpha_params, ivec2(1, 0), 0);
    float alpha = p0.z * base_texture(uv).a;
    if (mode == RASTER_ALPHA_MASK) {
        return alpha >= p0.y;
    }
    uint h = alpha_hash(pixel.x ^ alpha_hash(pixel.y ^ alpha_hash(triangle ^ alpha_hash(uint(p1.w)))));
    return float(h >> 8) * (1.0 / 16777216.0) < alpha;
}
