// SMAA T2x's temporal resolve (Jimenez et al. 2012, section 4): this
// frame's SMAA 1x image, rendered at one of two sub-pixel positions, is
// averaged with the previous frame's, rendered at the other. The previous
// image is read where the motion vectors say this pixel's surface was,
// clamped to the min-max box of this frame's 3x3 neighbourhood (so that a
// disoccluded or changed pixel does not ghost), and weighted 1/2, falling
// to 0 as the surface moves by FALLOFF pixels a frame.
#include <common/fullscreen.wgsl>

struct SmaaTemporalParams {
    // x: 1 when the previous image is valid, y: the motion in pixels at
    // which the previous image is dropped, zw: unused
    t2x: vec4f,
};

@group(0) @binding(0) var current: texture_2d<f32>;
@group(0) @binding(1) var previous: texture_2d<f32>;
@group(0) @binding(2) var motion: texture_2d<f32>;
@group(0) @binding(3) var linear_sampler: sampler;
@group(0) @binding(4) var<uniform> params: SmaaTemporalParams;

fn load_at(p: vec2i) -> vec4f {
    let last = vec2i(textureDimensions(current)) - 1;
    return textureLoad(current, clamp(p, vec2i(0), last), 0);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let size = vec2f(textureDimensions(current));
    let c = load_at(p);
    if (params.t2x.x < 0.5) {
        return c;
    }
    var lo = c;
    var hi = c;
    for (var y = -1; y <= 1; y++) {
        for (var x = -1; x <= 1; x++) {
            let n = load_at(p + vec2i(x, y));
            lo = min(lo, n);
            hi = max(hi, n);
        }
    }
    let msize = vec2f(textureDimensions(motion));
    let m = textureLoad(motion, vec2i((vec2f(p) + 0.5) * msize / size), 0).xy;
    let uv = (vec2f(p) + 0.5) / size - m;
    let moved = length(m * size);
    var w = 0.5 * clamp(1.0 - moved / max(params.t2x.y, 1e-3), 0.0, 1.0);
    if (any(uv < vec2f(0.0)) || any(uv > vec2f(1.0))) {
        w = 0.0;
    }
    let h = clamp(textureSampleLevel(previous, linear_sampler, uv, 0.0), lo, hi);
    return mix(c, h, w);
}
