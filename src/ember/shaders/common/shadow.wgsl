// Directional shadow map lookup: percentage-closer filtering ("Rendering
// Antialiased Shadows with Depth Maps", Reeves et al. 1987) over a grid of
// hardware-bilinear comparison taps, with normal-offset biasing.
#include <common/frame.wgsl>

@group(0) @binding(2) var shadow_map: texture_depth_2d;
@group(0) @binding(3) var shadow_sampler: sampler_comparison;

fn sun_shadow(world_pos: vec3f, normal: vec3f) -> f32 {
    if (frame.sun_color.w < 0.5) {
        return 1.0;
    }
    let nol = clamp(dot(normal, frame.sun_dir.xyz), 0.0, 1.0);
    let offset = normal * frame.shadow_params.z * (1.0 - nol);
    let p = frame.shadow_view_proj * vec4f(world_pos + offset, 1.0);
    let ndc = p.xyz / p.w;
    let uv = vec2f(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
    if (any(uv < vec2f(0.0)) || any(uv > vec2f(1.0)) || ndc.z > 1.0) {
        return 1.0;
    }
    let depth = ndc.z - frame.shadow_params.y;
    let texel = frame.shadow_params.x;
    let radius = frame.shadow_params.w;
    var sum = 0.0;
    for (var y = -1; y <= 1; y++) {
        for (var x = -1; x <= 1; x++) {
            let o = vec2f(f32(x), f32(y)) * texel * radius;
            sum += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + o, depth);
        }
    }
    return sum / 9.0;
}
