// The background pass: per pixel the environment map's radiance in the direction of the ray
// through the pixel centre (linear HDR), drawn before the geometry pass. The ray direction
// comes from the inverse of the view-projection *without* the eye's translation, so it is
// computed relative to the eye and loses no precision far from the origin.
#version 460

#include "environment.glsl"

layout(set = 0, binding = 0) uniform sampler2D env_map;  // RGBA32F, texelFetch only

layout(push_constant) uniform BackgroundPush {
    mat4 dir_from_clip;  // inverse(view_proj · translate(eye)): clip → eye-relative world
    uvec4 map_size;      // xy: the map's width and height
    vec4 target;         // xy: 1 / the target's width and height
} push;

layout(location = 0) out vec4 out_color;

void main() {
    vec2 ndc = 2.0 * gl_FragCoord.xy * push.target.xy - 1.0;
    // Reversed Z: depth 1 is the near plane, a finite point for every projection.
    vec4 p = push.dir_from_clip * vec4(ndc, 1.0, 1.0);
    vec3 dir = normalize(p.xyz / p.w);
    out_color = vec4(texelFetch(env_map, env_texel(dir, push.map_size.xy), 0).rgb, 1.0);
}
