// Sky background: the same hemisphere the ambient term integrates, plus a sun
// disc, drawn at the far plane (reversed Z: depth 0) where nothing was drawn.
#include <common/lighting.wgsl>
#include <common/far_triangle.wgsl>

@fragment
fn fs_sky(in: FarOut) -> @location(0) vec4f {
    return vec4f(sky_background(in.ndc) * frame.camera_pos.w, 1.0);
}
