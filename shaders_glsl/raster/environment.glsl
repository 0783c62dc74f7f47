// The environment map's texel for an escaping direction: the GLSL twin of
// `scene::EnvironmentMap::texel_of` (lat-long of `math::latlong_coords`, nearest texel, row 0
// straight up). tests/raster_environment.rs compares it with the CPU lookup pixel by pixel.

#define ENV_PI 3.14159265358979323846

// (column, row) of the texel unit direction `d` falls in, on a `size` (width, height) map.
ivec2 env_texel(vec3 d, uvec2 size) {
    float xi1 = 1.0 + atan(d.x, -d.z) / ENV_PI;
    float xi2 = acos(clamp(d.y, -1.0, 1.0)) / ENV_PI;
    float u = clamp(0.5 * xi1, 0.0, 1.0);
    int x = min(int(u * float(size.x)), int(size.x) - 1);
    int y = min(int(xi2 * float(size.y)), int(size.y) - 1);
    return ivec2(x, y);
}
