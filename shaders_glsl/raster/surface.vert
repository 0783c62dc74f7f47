// World-space triangles with lightmap UVs, normals and the base-colour texture's coordinates
// (for the alpha test), projected by the view.
#version 460

#include "surface.glsl"

layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec2 lightmap_uv;
layout(location = 3) in vec2 texcoord;

layout(location = 0) out vec3 v_position;
layout(location = 1) out vec3 v_normal;
layout(location = 2) out vec2 v_uv;
layout(location = 3) out vec2 v_texcoord;
// The triangle's index in the shape (draws are non-indexed, three vertices per triangle):
// gl_PrimitiveID in a fragment shader would need the geometry-shader feature.
layout(location = 4) flat out uint v_triangle;

void main() {
    v_position = position;
    v_normal = normal;
    v_uv = lightmap_uv;
    v_texcoord = texcoord;
    v_triangle = uint(gl_VertexIndex) / 3u;
    gl_Position = push.view_proj * vec4(position, 1.0);
}
