#version 460
#define IMAGE_FORMAT r32ui
#define IMAGE_TYPE uimage3D
#define VALUE(p, seed) uvec4(p.x + 1000u * p.y + 1000000u * p.z + seed, 0u, 0u, 0u)
#include "fill_3d.glsl"
