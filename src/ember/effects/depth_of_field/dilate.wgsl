// Depth of field, passes 3 and 4 (half resolution): the near CoC, dilated.
// A sharp pixel behind an out-of-focus foreground must gather that
// foreground, so its gather radius is the largest near radius that reaches
// it: a separable maximum (rows, then columns) over the samples q whose own
// radius covers the offset, r_q + 0.5 >= |offset|. The result is a radius in
// half-resolution texels.
#include <common/fullscreen.wgsl>
#include "common.wgsl"

@group(0) @binding(0) var<uniform> params: DofParams;
@group(0) @binding(1) var src: texture_2d<f32>;

fn near_radius(q: vec2i) -> f32 {
    let t = textureLoad(src, q, 0);
#if VERTICAL
    return t.r;
#else
    return half_radius(min(t.a, 0.0));
#endif
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let last = vec2i(params.image.zw) - 1;
#if VERTICAL
    let step = vec2i(0, 1);
#else
    let step = vec2i(1, 0);
#endif
    let reach = i32(ceil(params.gather.y));
    var r = 0.0;
    for (var k = -reach; k <= reach; k++) {
        let rq = near_radius(clamp(p + step * k, vec2i(0), last));
        if rq + 0.5 >= f32(abs(k)) {
            r = max(r, rq);
        }
    }
    return vec4f(r, 0.0, 0.0, 1.0);
}
