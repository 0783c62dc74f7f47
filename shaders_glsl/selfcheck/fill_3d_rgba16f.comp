#version 460
#define IMAGE_FORMAT rgba16f
#define IMAGE_TYPE image3D
#define VALUE(p, seed) vec4(float(p.x + seed), float(p.y), float(p.z), 0.5 * float(p.x) + 0.25 * float(p.y) + 0.125 * float(p.z))
#include "fill_3d.glsl"
