// The push constants of the geometry pass (`render::raster::slf_renderer::SurfacePush`, 128 bytes).
layout(push_constant) uniform SurfacePush {
    mat4 view_proj;
    vec4 eye;            // xyz: the camera position
    uvec4 spatial_grid;  // X, Y, Z, W
    uvec4 params;        // terms, mode, kind | direction map << 8, has raw data (RASTER_MODE_ERROR)
    vec4 color;          // a shape without SLF maps: rgb its colour; a = 1 emitted (drawn as
                         // is), a = 0 a base colour (shaded by a headlight)
} push;

// params.y is one of RASTER_MODE_RADIANCE, RASTER_MODE_CLUSTERS, RASTER_MODE_ERROR and params.z
// one of RASTER_KIND_SLF, RASTER_KIND_PLAIN: `#define`s from `engine/shader_constants.rs`.
