// Temporal anti-aliasing on scene-linear HDR colour (before bloom). Each frame
// is rendered with its projection jittered by a Halton(2, 3) offset; this pass
// blends it with the history (last frame's output) where the surface was:
//
//  - motion: the motion vector of the nearest surface in the 3x3
//    neighbourhood (the largest reversed-Z depth), so that edges move with
//    the object in front (depth-dilated motion, as in FSR 2);
//  - history fetch: Catmull-Rom (bicubic, B = 0, C = 1/2) at the previous
//    position in 9 bilinear taps, so the history does not blur as it is
//    resampled frame after frame (Jimenez 2016, "Filmic SMAA");
//  - disocclusion: the history stores each texel's nearest view depth in 3x3
//    (clip w); when none of the 2x2 texels around the previous position holds
//    that surface's previous depth (the previous view-projection) within
//    `depth_reject`, the surface was hidden there and the history is dropped;
//  - neighbourhood clipping: the history is clipped toward the centre of the
//    box mean +- gamma * sigma of the current 3x3 neighbourhood in YCoCg
//    (Salvi 2016, variance clipping; Karis 2014 for YCoCg and the clip), on
//    colour whose values above the display range are rolled off;
//  - blend, optionally luminance-weighted: weights divided by the largest
//    channel where it is above 1, so a very bright sample's flicker is damped
//    (Lottes; Karis 2014, who divides by 1 + luma everywhere).
//
// The current frame's weight is 1/n for a texel whose history holds n - 1
// frames, down to `blend`: a still view averages its first frames exactly
// (an exponential average from the start weighs the latest jitter offsets
// most, which shifts and aliases the image), and a disocclusion starts over.
// Where the surface moves, the weight rises toward `motion_blend` (at a
// pixel a frame).
//
// With upscaling the frame's textures are smaller than the output: each
// output pixel reads the 3x3 frame texels around its centre, weighed by
// their jittered distance to it.
//
// Bindings: 0 depth, 1 this frame's colour, 2 frame uniforms, 3 TaaParams,
// 4 the history (rgb colour, a frames), 5 motion, 6 a linear sampler, 7 the
// history's depth (clip w).
#include <common/fullscreen.wgsl>
#include <common/frame_types.wgsl>
#include <common/color.wgsl>

struct TaaParams {
    // x: the current frame's weight, y: 1 when the history holds a frame,
    // z: clip gamma, w: relative depth difference that rejects the history
    taa: vec4f,
    // x: 1 for luminance weighting, y: still clip gamma x 100
    flags: vec4u,
    // x: the current frame's weight where the surface moves a pixel a frame
    motion: vec4f,
};

@group(0) @binding(0) var depth_tex: texture_depth_2d;
@group(0) @binding(1) var current: texture_2d<f32>;
@group(0) @binding(2) var<uniform> frame: FrameUniforms;
@group(0) @binding(3) var<uniform> params: TaaParams;
@group(0) @binding(4) var history: texture_2d<f32>;
@group(0) @binding(5) var motion: texture_2d<f32>;
@group(0) @binding(6) var lin: sampler;
@group(0) @binding(7) var history_w: texture_2d<f32>;

struct TaaOut {
    @location(0) color: vec4f,
    @location(1) history: vec4f,
    @location(2) history_w: vec4f,
};

// The clip w stored for the sky (no depth): larger than any surface's.
const SKY_W: f32 = 60000.0;

fn taa_load(p: vec2i) -> vec3f {
    let last = vec2i(textureDimensions(current)) - 1;
    let c = textureLoad(current, clamp(p, vec2i(0), last), 0).rgb;
    // NaN and negative values would spread through the history for good.
    return select(max(c, vec3f(0.0)), vec3f(0.0), c != c);
}

fn taa_depth(p: vec2i) -> f32 {
    let last = vec2i(textureDimensions(depth_tex)) - 1;
    return textureLoad(depth_tex, clamp(p, vec2i(0), last), 0);
}

// View depth (clip w) of a reversed-Z depth; the sky's is SKY_W.
fn clip_w(depth: f32) -> f32 {
    let w = frame.proj[3][2] / max(depth + frame.proj[2][2], 1e-30);
    return select(SKY_W, min(w, SKY_W), depth > 0.0);
}

fn max3(c: vec3f) -> f32 {
    return max(c.r, max(c.g, c.b));
}

// The display range (largest channel up to 1) as it is, brighter colour
// rolled off to below 2 (m -> 2 - 1/m), hue kept: as ssaa.wgsl's resolve.
fn compress(c: vec3f) -> vec3f {
    let m = max3(c);
    return select(c, c * (2.0 - 1.0 / m) / m, m > 1.0);
}

fn expand(c: vec3f) -> vec3f {
    let m = min(max3(c), 1.999);
    return select(c, c / (m * (2.0 - m)), m > 1.0);
}

// A sample's weight in the blend: with luminance weighting (params.flags.x)
// 1 in the display range and 1/m above it, else 1.
fn blend_weight(c: vec3f) -> f32 {
    return select(1.0, 1.0 / max(max3(c), 1.0), params.flags.x != 0u);
}

fn to_ycocg(c: vec3f) -> vec3f {
    return vec3f(
        0.25 * c.r + 0.5 * c.g + 0.25 * c.b,
        0.5 * c.r - 0.5 * c.b,
        -0.25 * c.r + 0.5 * c.g - 0.25 * c.b,
    );
}

fn from_ycocg(c: vec3f) -> vec3f {
    return vec3f(c.x + c.y - c.z, c.x + c.z, c.x - c.y - c.z);
}

// Catmull-Rom at `uv` from 9 bilinear taps (the weights of the two middle
// texels of each axis merged into one tap between them).
fn history_bicubic(uv: vec2f) -> vec3f {
    let size = vec2f(textureDimensions(history));
    let pos = uv * size;
    let t1 = floor(pos - 0.5) + 0.5;
    let f = pos - t1;
    let w0 = f * (-0.5 + f * (1.0 - 0.5 * f));
    let w1 = 1.0 + f * f * (-2.5 + 1.5 * f);
    let w2 = f * (0.5 + f * (2.0 - 1.5 * f));
    let w3 = f * f * (-0.5 + 0.5 * f);
    let w12 = w1 + w2;
    let u0 = (t1 - 1.0) / size;
    let u12 = (t1 + w2 / w12) / size;
    let u3 = (t1 + 2.0) / size;
    var sum = vec3f(0.0);
    sum += textureSampleLevel(history, lin, vec2f(u0.x, u0.y), 0.0).rgb * w0.x * w0.y;
    sum += textureSampleLevel(history, lin, vec2f(u12.x, u0.y), 0.0).rgb * w12.x * w0.y;
    sum += textureSampleLevel(history, lin, vec2f(u3.x, u0.y), 0.0).rgb * w3.x * w0.y;
    sum += textureSampleLevel(history, lin, vec2f(u0.x, u12.y), 0.0).rgb * w0.x * w12.y;
    sum += textureSampleLevel(history, lin, vec2f(u12.x, u12.y), 0.0).rgb * w12.x * w12.y;
    sum += textureSampleLevel(history, lin, vec2f(u3.x, u12.y), 0.0).rgb * w3.x * w12.y;
    sum += textureSampleLevel(history, lin, vec2f(u0.x, u3.y), 0.0).rgb * w0.x * w3.y;
    sum += textureSampleLevel(history, lin, vec2f(u12.x, u3.y), 0.0).rgb * w12.x * w3.y;
    sum += textureSampleLevel(history, lin, vec2f(u3.x, u3.y), 0.0).rgb * w3.x * w3.y;
    let total = (w0.x + w12.x + w3.x) * (w0.y + w12.y + w3.y);
    return max(sum / total, vec3f(0.0));
}

// `h` moved toward the box's centre until it is inside the box (Playdead's
// clip, Pedersen 2016), rather than clamped per axis, which shifts hue.
fn clip_to_box(h: vec3f, lo: vec3f, hi: vec3f) -> vec3f {
    let c = 0.5 * (lo + hi);
    let e = 0.5 * (hi - lo) + 1e-6;
    let v = h - c;
    let a = abs(v / e);
    let m = max(a.x, max(a.y, a.z));
    return select(h, c + v / m, m > 1.0);
}

@fragment
fn fs_main(in: FullscreenOut) -> TaaOut {
    // p is an output pixel; the frame's own textures may be smaller (TAA's
    // upscaling): `rsize` is theirs, `size` the output's.
    let p = vec2i(in.position.xy);
    let size = vec2f(textureDimensions(history));
    let rsize = vec2f(textureDimensions(current));
    let uv = (vec2f(p) + 0.5) / size;
    let centre = uv * rsize;
    let q0 = vec2i(floor(centre));
    let offset = centre - (vec2f(q0) + 0.5);

    // The neighbourhood's moments, and its nearest surface.
    var m1 = vec3f(0.0);
    var m2 = vec3f(0.0);
    var nearest = -1.0;
    var nearest_at = q0;
    // This frame's samples lie at the pixel centres less the jitter: each
    // weighs by its distance to this pixel's centre (a Gaussian close to
    // Blackman-Harris, as Karis 2014), so the frame's estimate of the pixel
    // does not jump with the jitter.
    let jitter_px = vec2f(frame.jitter.x, -frame.jitter.y) * 0.5 * rsize;
    var filtered = vec3f(0.0);
    var filter_w = 0.0;
    var coverage = 0.0;
    for (var dy = -1; dy <= 1; dy++) {
        for (var dx = -1; dx <= 1; dx++) {
            let q = q0 + vec2i(dx, dy);
            let raw = taa_load(q);
            let c = to_ycocg(compress(raw));
            m1 += c;
            m2 += c * c;
            let dist = vec2f(f32(dx), f32(dy)) - jitter_px - offset;
            let wf = exp(-params.motion.y * dot(dist, dist));
            filtered += wf * raw;
            filter_w += wf;
            coverage = max(coverage, wf);
            let d = taa_depth(q);
            if (d > nearest) {
                nearest = d;
                nearest_at = q;
            }
        }
    }
    let mean = m1 / 9.0;
    let sigma = sqrt(max(m2 / 9.0 - mean * mean, vec3f(0.0)));
    let cur_sample = taa_load(q0);
    let cur = select(cur_sample, filtered / filter_w, params.motion.y > 0.0);
    // The box always holds this frame's own sample: a history that agrees
    // with it is never pulled away (an isolated bright texel outside the
    // neighbourhood's spread would otherwise fade toward its neighbours).
    let cur_y = to_ycocg(compress(cur_sample));
    // A still texel's box is wider (flags.y / 100 sigma): its history is the
    // same surface and its neighbourhood differs from frame to frame only by
    // the jitter, so a tight box would throw the average away at every edge.
    // The width follows the motion down to `clip_gamma` at one pixel a frame.
    let last_r = vec2i(rsize) - 1;
    let mv = textureLoad(motion, clamp(nearest_at, vec2i(0), last_r), 0).xy;
    let speed = length(mv * size);
    let gamma = mix(f32(params.flags.y) / 100.0, params.taa.z, saturate(speed));
    let lo = min(mean - gamma * sigma, cur_y);
    let hi = max(mean + gamma * sigma, cur_y);

    let last = vec2i(size) - 1;
    let prev_uv = uv - mv;

    // The nearest surface's previous depth, from the previous view-projection
    // (nearest in 3x3, here and in the history: a silhouette texel's own depth
    // flips between the two surfaces as the jitter moves, the nearest does
    // not).
    let depth = nearest;
    let here_w = clip_w(depth);
    let at = (vec2f(nearest_at) + 0.5) / rsize;
    let ndc = vec2f(at.x * 2.0 - 1.0, 1.0 - at.y * 2.0);
    let wp = frame.inv_view_proj * vec4f(ndc, max(depth, 1e-7), 1.0);
    let prev = frame.prev_view_proj * vec4f(wp.xyz / wp.w, 1.0);
    let expected = select(SKY_W, min(prev.w, SKY_W), depth > 0.0);
    let base = vec2i(floor(prev_uv * size - 0.5));
    var seen = false;
    for (var j = 0; j <= 1; j++) {
        for (var i = 0; i <= 1; i++) {
            let q = clamp(base + vec2i(i, j), vec2i(0), last);
            let hw = textureLoad(history_w, q, 0).r;
            seen = seen | (abs(hw - expected) <= params.taa.w * expected);
        }
    }
    let inside = all(prev_uv >= vec2f(0.0)) & all(prev_uv <= vec2f(1.0));
    let valid = (params.taa.y > 0.5) & inside & seen;

    let last_h = clamp(vec2i(floor(prev_uv * size)), vec2i(0), last);
    let frames = textureLoad(history, last_h, 0).a;
    let h_raw = history_bicubic(prev_uv);
    let h_ok = select(h_raw, cur, any(h_raw != h_raw));
    let h_clipped = expand(from_ycocg(clip_to_box(to_ycocg(compress(h_ok)), lo, hi)));
    let h = max(h_clipped, vec3f(0.0));

    // Upscaling: this frame's weight is its nearest sample's (how well a
    // sample covers this output pixel), and the history counts weight, not
    // frames, so each output pixel averages the samples that fell near it.
    let cov = select(1.0, max(coverage, 1e-3), params.motion.z > 0.5);
    let n = select(cov, min(frames + cov, 1.0 / params.taa.x), valid);
    // A moving surface's history is resampled every frame (and blurs a
    // little each time): it takes the larger motion weight.
    let alpha = max(cov / n, cov * mix(params.taa.x, params.motion.x, saturate(speed)));
    let wc = alpha * blend_weight(cur);
    let wh = (1.0 - alpha) * blend_weight(h);
    let res = (cur * wc + h * wh) / (wc + wh);
    var out: TaaOut;
    out.color = vec4f(res, 1.0);
    out.history = vec4f(res, n);
    out.history_w = vec4f(here_w, 0.0, 0.0, 1.0);
    return out;
}
