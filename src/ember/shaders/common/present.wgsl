// The display image written into a target of another format (a window
// surface's bgra8unorm, say). The display image holds sRGB-encoded values: an
// -srgb target encodes on write, so they are decoded first (DECODE_SRGB).
// Template values: DECODE_SRGB (bool).
#include <common/fullscreen.wgsl>
#include <common/color.wgsl>

@group(0) @binding(0) var display: texture_2d<f32>;

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let c = textureLoad(display, vec2i(in.position.xy), 0);
#if DECODE_SRGB
    return vec4f(srgb_decode(c.rgb), c.a);
#else
    return c;
#endif
}
