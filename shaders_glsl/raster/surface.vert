// World-space triangles with lightmap UVs and normals, projected by the view.
#version 460

#include "surface.glsl"

layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec2 lightmap_uv;

layout(location = 0) out vec3 v_position;
layout(location = 1) out vec3 v_normal;
layout(location = 2) out vec2 v_uv;

void main() {
    v_position = position;
    v_normal = normal;
    v_uv = lightmap_uv;
    gl_Position = push.view_proj * vec4(position, 1.0);
}
