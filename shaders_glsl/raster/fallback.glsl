// The fallback light of a shape the light field lacks (`render::raster::fallback`): E(n)/π of
// the environment from nine SH coefficients in texels 3..12 of `alpha_params` (alpha.glsl),
// the twin of `fallback_irradiance`. Texel 2's x is 1 when the shape is lit this way.

bool fallback_lit() {
    return texelFetch(alpha_params, ivec2(2, 0), 0).x > 0.5;
}

vec3 fallback_irradiance(vec3 n) {
    float basis[9] = float[9](
        0.282095,
        0.488603 * n.y,
        0.488603 * n.z,
        0.488603 * n.x,
        1.092548 * n.x * n.y,
        1.092548 * n.y * n.z,
        0.315392 * (3.0 * n.z * n.z - 1.0),
        1.092548 * n.x * n.z,
        0.546274 * (n.x * n.x - n.y * n.y));
    vec3 sum = vec3(0.0);
    for (int i = 0; i < 9; i++) {
        sum += texelFetch(alpha_params, ivec2(3 + i, 0), 0).rgb * basis[i];
    }
    return max(sum, vec3(0.0));
}
