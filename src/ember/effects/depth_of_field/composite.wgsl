// Depth of field, pass 6 (full resolution): the composite.
// The far field (bilinear from half resolution, premultiplied by its
// validity) replaces the sharp image by the pixel's blur_amount of its far
// CoC; the near field then goes over it by its coverage alpha. A pixel whose
// CoC is under a pixel, with no foreground reaching it, comes through
// unchanged, bit for bit.
#include <common/fullscreen.wgsl>
#include "common.wgsl"

@group(0) @binding(0) var<uniform> params: DofParams;
@group(0) @binding(1) var color_tex: texture_2d<f32>;
@group(0) @binding(2) var coc_tex: texture_2d<f32>;
@group(0) @binding(3) var far_tex: texture_2d<f32>;
@group(0) @binding(4) var near_tex: texture_2d<f32>;
@group(0) @binding(5) var smp: sampler;

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let sharp = textureLoad(color_tex, p, 0);
    let coc = textureLoad(coc_tex, p, 0).r;
    // Full-resolution pixel centre p + 0.5 sits at (p + 0.5) / 2 in the
    // half-resolution image, whatever the parity of the size.
    let uv = in.position.xy * 0.5 / params.image.zw;
    var rgb = sharp.rgb;
    let t = select(0.0, blur_amount(coc), coc > 0.0);
    if t > 0.0 {
        let far = textureSampleLevel(far_tex, smp, uv, 0.0);
        if far.a > 1e-3 {
            rgb = mix(rgb, far.rgb / far.a, t);
        }
    }
    let near = textureSampleLevel(near_tex, smp, uv, 0.0);
    rgb = rgb * (1.0 - near.a) + near.rgb;
    return vec4f(rgb, sharp.a);
}
