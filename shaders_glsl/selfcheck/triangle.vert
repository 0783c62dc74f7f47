// Passes clip-space positions and per-vertex colours through.
#version 460

layout(location = 0) in vec3 position;
layout(location = 1) in vec3 color;
layout(location = 0) out vec3 v_color;

void main() {
    v_color = color;
    gl_Position = vec4(position, 1.0);
}
