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
// Thin features (an equivalent of FSR 2's locks): a line thinner than a
// pixel is drawn in some of the jitter's frames and not in others, so the
// 3x3 neighbourhood of a frame that missed it holds no trace of it (the
// clip would throw its history away) and its nearest depth flips between
// the line and the surface behind it (the disocclusion test would too):
// the line flickers or vanishes. Where this frame's 3x3 lumas show a ridge
// (the centre brighter or darker than both opposite neighbours along a row,
// a column or a diagonal, by THIN_CONTRAST of the brightest) that is not a
// step in depth (a surface's lit rim), the texel is locked for lock_frames
// frames, with the view depth of the farthest surface around it (the
// surface the line lies on), in the history's depth texture, reprojected
// with it. A locked history is kept through the disocclusion test and the
// neighbourhood clip where its depths are the line's and that surface's,
// whichever each frame saw; the history of a surface that has gone is not.
// This frame's ridge locks the texel for the frames after it.
//
// Reactive mask: where transparent surfaces cover the pixel (their largest
// alpha, written by the transparent pass), the history is the blend of what
// was in front and behind at the opaque surface's previous position, which
// the motion vectors do not follow: the current frame's weight rises to
// `reactive` times that alpha, so a moving glass pane does not smear (FSR 2's
// reactive mask).
//
// Bindings: 0 depth, 1 this frame's colour, 2 frame uniforms, 3 TaaParams,
// 4 the history (rgb colour, a frames), 5 motion, 6 a linear sampler, 7 the
// history's depth (r: clip w; g, b: the thin-feature lock's lifetime and its
// surface's clip w), 8 the reactive mask (a 1x1 zero without one).
#include <common/fullscreen.wgsl>
#include <common/frame_types.wgsl>
#include <common/color.wgsl>

struct TaaParams {
    // x: the current frame's weight, y: 1 when the history holds a frame,
    // z: clip gamma, w: relative depth difference that rejects the history
    taa: vec4f,
    // x: 1 for luminance weighting, y: still clip gamma x 100, z: frames a
    // thin-feature lock lasts (0: no locks)
    flags: vec4u,
    // x: the current frame's weight where the surface moves a pixel a frame,
    // y: filter sharpness, z: 1 when upscaling, w: the reactive mask's scale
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
@group(0) @binding(8) var reactive_mask: texture_2d<f32>;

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

// Whether c is a ridge between a and b: beyond both on the same side, by
// THIN_CONTRAST of the brightest of the three.
const THIN_CONTRAST: f32 = 0.1;

fn ridge(a: f32, c: f32, b: f32) -> bool {
    let da = c - a;
    let db = c - b;
    let t = THIN_CONTRAST * max(max(a, b), max(c, 1e-3));
    return da * db > 0.0 && min(abs(da), abs(db)) > t;
}

// Whether two reversed-Z depths are one surface's (within 5 %).
fn same_depth(a: f32, b: f32) -> bool {
    return abs(a - b) <= 0.05 * max(a, b);
}

// A thin feature across the 3x3 texels i, 4 (the centre), j: a luma ridge
// that is not a step in depth, where a surface's lit rim would be (the
// centre on one side's surface and not the other's): a line is nearer than
// both sides or on the surface of both.
fn thin_at(luma: ptr<function, array<f32, 9>>, d: ptr<function, array<f32, 9>>,
           i: i32, j: i32) -> bool {
    let step_in_depth = same_depth((*d)[i], (*d)[4]) != same_depth((*d)[j], (*d)[4]);
    return ridge((*luma)[i], (*luma)[4], (*luma)[j]) && !step_in_depth;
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
    var luma: array<f32, 9>;
    var depths: array<f32, 9>;
    var farthest = 1.0;
    for (var dy = -1; dy <= 1; dy++) {
        for (var dx = -1; dx <= 1; dx++) {
            let q = q0 + vec2i(dx, dy);
            let raw = taa_load(q);
            let c = to_ycocg(compress(raw));
            let d = taa_depth(q);
            luma[(dy + 1) * 3 + dx + 1] = c.x;
            depths[(dy + 1) * 3 + dx + 1] = d;
            farthest = min(farthest, d);
            m1 += c;
            m2 += c * c;
            let dist = vec2f(f32(dx), f32(dy)) - jitter_px - offset;
            let wf = exp(-params.motion.y * dot(dist, dist));
            filtered += wf * raw;
            filter_w += wf;
            coverage = max(coverage, wf);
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
    let still_gamma = f32(params.flags.y) / 100.0;
    let gamma = mix(still_gamma, params.taa.z, saturate(speed));
    let prev_at = clamp(vec2i(floor((uv - mv) * size)), vec2i(0), vec2i(size) - 1);
    let thin = params.flags.z > 0u && (thin_at(&luma, &depths, 3, 5)
        || thin_at(&luma, &depths, 1, 7) || thin_at(&luma, &depths, 0, 8)
        || thin_at(&luma, &depths, 2, 6));
    // the history texel's lock: its lifetime left and the view depth of the
    // surface its line lies on (this frame's ridge only locks the texel for
    // the frames to come)
    let hist_lock = select(vec4f(0.0), textureLoad(history_w, prev_at, 0), params.taa.y > 0.5);
    let held = hist_lock.g;
    let held_far = hist_lock.b;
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
    let tol = params.taa.w;
    var seen = false;
    var hist_near = false;  // a history texel nearer than the line's surface
    var hist_far = false;   // one on the line's surface
    for (var j = 0; j <= 1; j++) {
        for (var i = 0; i <= 1; i++) {
            let q = clamp(base + vec2i(i, j), vec2i(0), last);
            let hw = textureLoad(history_w, q, 0).r;
            seen = seen | (abs(hw - expected) <= tol * expected);
            hist_near = hist_near | (hw < held_far * (1.0 - tol));
            hist_far = hist_far | (abs(hw - held_far) <= tol * held_far);
        }
    }
    // A locked history is kept where its depths are the line's and its
    // surface's, whichever of the two each frame saw: this frame sees the
    // surface and the history held the line, or this frame sees the line
    // (nearer) and the history only the surface, or both see the surface.
    // A history of another surface (one that has gone) is not.
    let on_surface = abs(expected - held_far) <= tol * held_far;
    let sees_behind = on_surface & hist_near;
    let sees_line = hist_far & (expected < held_far * (1.0 - tol));
    let locked = (held > 0.0) & ((on_surface & seen) | sees_behind | sees_line);
    // The lock goes on with the surface (and its lifetime runs down).
    let kept = max(held - 1.0 / max(f32(params.flags.z), 1.0), 0.0);
    let lock = select(kept, 1.0, thin);
    let lock_far = select(held_far, clip_w(farthest), thin);
    seen = seen | locked;
    let inside = all(prev_uv >= vec2f(0.0)) & all(prev_uv <= vec2f(1.0));
    let valid = (params.taa.y > 0.5) & inside & seen;

    let last_h = clamp(vec2i(floor(prev_uv * size)), vec2i(0), last);
    let frames = textureLoad(history, last_h, 0).a;
    let h_raw = history_bicubic(prev_uv);
    let h_ok = select(h_raw, cur, any(h_raw != h_raw));
    let h_y = to_ycocg(compress(h_ok));
    let h_clipped = expand(from_ycocg(select(clip_to_box(h_y, lo, hi), h_y, locked)));
    let h = max(h_clipped, vec3f(0.0));

    // Upscaling: this frame's weight is its nearest sample's (how well a
    // sample covers this output pixel), and the history counts weight, not
    // frames, so each output pixel averages the samples that fell near it.
    let cov = select(1.0, max(coverage, 1e-3), params.motion.z > 0.5);
    let n = select(cov, min(frames + cov, 1.0 / params.taa.x), valid);
    // A moving surface's history is resampled every frame (and blurs a
    // little each time): it takes the larger motion weight.
    let blended = max(cov / n, cov * mix(params.taa.x, params.motion.x, saturate(speed)));
    let rlast = vec2i(textureDimensions(reactive_mask)) - 1;
    let react = textureLoad(reactive_mask, clamp(q0, vec2i(0), rlast), 0).r;
    let alpha = max(blended, min(params.motion.w * react, 1.0));
    let wc = alpha * blend_weight(cur);
    let wh = (1.0 - alpha) * blend_weight(h);
    let res = (cur * wc + h * wh) / (wc + wh);
    var out: TaaOut;
    out.color = vec4f(res, 1.0);
    // a reactive texel's history counts as the frames its weight implies
    out.history = vec4f(res, select(n, min(n, 1.0 / alpha), alpha > blended));
    out.history_w = vec4f(here_w, select(0.0, lock, inside), lock_far, 1.0);
    return out;
}
