// Per-view uniforms and the scene's light list (bind group 0), shared by all paths.
#include <common/frame_types.wgsl>

@group(0) @binding(0) var<uniform> frame: FrameUniforms;
@group(0) @binding(1) var<storage, read> lights: array<Light>;

// Screen uv ((0, 0) the top-left corner) of normalized device coordinates.
fn ndc_to_uv(ndc: vec2f) -> vec2f {
    return vec2f(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
}

// Normalized device coordinates of screen uv.
fn uv_to_ndc(uv: vec2f) -> vec2f {
    return vec2f(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0);
}

// The unit world direction of the camera's ray through `ndc` (to the far
// plane of reversed Z, at infinity).
fn view_ray(ndc: vec2f) -> vec3f {
    let far = frame.inv_view_proj * vec4f(ndc, 1e-4, 1.0);
    return normalize(far.xyz / far.w - frame.camera_pos.xyz);
}
