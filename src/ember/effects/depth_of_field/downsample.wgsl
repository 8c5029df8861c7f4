// Depth of field, pass 2 (half resolution): colour and CoC of each 2x2 block.
// The block takes the CoC of largest magnitude (a near CoC over a sharp or
// far neighbour, so the foreground's reach is never lost), and its colour
// favours the pixels whose CoC is like that one, so that a sharp object does
// not leak into the blur of the layer beside it.
#include <common/fullscreen.wgsl>
#include "common.wgsl"

@group(0) @binding(0) var<uniform> params: DofParams;
@group(0) @binding(1) var color_tex: texture_2d<f32>;
@group(0) @binding(2) var coc_tex: texture_2d<f32>;

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let base = vec2i(in.position.xy) * 2;
    let last = vec2i(params.image.xy) - 1;
    var rgb: array<vec3f, 4>;
    var coc: array<f32, 4>;
    var pick = 0.0;
    for (var i = 0; i < 4; i++) {
        let q = min(base + vec2i(i & 1, i >> 1u), last);
        rgb[i] = textureLoad(color_tex, q, 0).rgb;
        coc[i] = textureLoad(coc_tex, q, 0).r;
        if abs(coc[i]) > abs(pick) {
            pick = coc[i];
        }
    }
    var sum = vec3f(0.0);
    var wsum = 0.0;
    for (var i = 0; i < 4; i++) {
        let w = 1.0 / (1.0 + abs(coc[i] - pick));
        sum += rgb[i] * w;
        wsum += w;
    }
    return vec4f(sum / wsum, pick);
}
