// SMAA's first pass: luma edges (Jimenez et al. 2012, section 3.1), on the
// display image. For each pixel, the luma steps to its left and top
// neighbours; a step is an edge when it passes the threshold and, with
// local contrast adaptation, when it is at least 1/factor of the largest
// step around the pixel (so a faint edge beside a strong one, which the eye
// does not see, is not blended).
//
// Output: r = an edge on the pixel's left side, g = on its top side.
#include <common/fullscreen.wgsl>

struct SmaaParams {
    // x: luma threshold, y: local contrast adaptation factor (0: off),
    // zw: unused
    smaa: vec4f,
};

@group(0) @binding(0) var color: texture_2d<f32>;
@group(0) @binding(1) var<uniform> params: SmaaParams;

fn luma_at(p: vec2i) -> f32 {
    let last = vec2i(textureDimensions(color)) - 1;
    let c = textureLoad(color, clamp(p, vec2i(0), last), 0).rgb;
    return dot(c, vec3f(0.2126, 0.7152, 0.0722));
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let threshold = params.smaa.x;
    let l = luma_at(p);
    let left = luma_at(p + vec2i(-1, 0));
    let top = luma_at(p + vec2i(0, -1));
    let delta = abs(vec2f(l - left, l - top));
    // an edge is only on the image's inside: none at its left and top rows
    var edges = step(vec2f(threshold), delta) * vec2f(f32(p.x > 0), f32(p.y > 0));
    if (all(edges == vec2f(0.0))) {
        return vec4f(0.0);
    }
    let factor = params.smaa.y;
    if (factor > 0.0) {
        // the largest step at the pixel's other sides, and its neighbours'
        let right = abs(l - luma_at(p + vec2i(1, 0)));
        let bottom = abs(l - luma_at(p + vec2i(0, 1)));
        let left2 = abs(left - luma_at(p + vec2i(-2, 0)));
        let top2 = abs(top - luma_at(p + vec2i(0, -2)));
        let most = max(max(max(delta.x, delta.y), max(right, bottom)), max(left2, top2));
        edges *= step(vec2f(most), factor * delta);
    }
    return vec4f(edges, 0.0, 0.0);
}
