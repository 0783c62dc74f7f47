// The push constants of the geometry pass (`render::raster::renderer::SurfacePush`, 128 bytes).
layout(push_constant) uniform SurfacePush {
    mat4 view_proj;
    vec4 eye;            // xyz: the camera position
    uvec4 spatial_grid;  // X, Y, Z, W
    uvec4 params;        // terms, mode, kind, has raw data (MODE_ERROR)
    vec4 color;          // a shape without SLF maps: rgb its colour; a = 1 emitted (drawn as
                         // is), a = 0 a base colour (shaded by a headlight)
} push;

// params.y
#define MODE_RADIANCE 0u
#define MODE_CLUSTERS 1u
#define MODE_ERROR 2u
// params.z
#define KIND_SLF 0u
#define KIND_PLAIN 1u
