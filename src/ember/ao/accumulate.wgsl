// Temporal accumulation of an AO buffer (ray-traced AO, GTAO with temporal):
// where its world-space point was in the previous frame (the previous
// view-projection), kept when the depth stored there matches the point's
// previous distance (otherwise the point was hidden: a disocclusion, and the
// history restarts), and blended as an exponential moving average whose
// weight 1/n grows with the frames seen, n capped at FRAMES: the first FRAMES
// frames average exactly, later ones follow changes within about FRAMES frames.
//
// The output (and the history) holds r: the AO, g: n, b: the texel's view
// distance along the camera axis (the clip w) when written.
#include <common/fullscreen.wgsl>
#include "common.wgsl"

const FRAMES: f32 = {{FRAMES}}.0;

struct AccumulateParams {
    // x: full pixels per AO texel, y: 1 when the history holds a frame,
    // z: relative depth difference that rejects the history, w: unused
    acc: vec4f,
};

@group(0) @binding(3) var<uniform> params: AccumulateParams;
@group(0) @binding(4) var current: texture_2d<f32>;
@group(0) @binding(5) var history: texture_2d<f32>;

@fragment
fn fs_accumulate(in: FullscreenOut) -> @location(0) vec4f {
    let t = vec2i(in.position.xy);
    let full = vec2i(floor(in.position.xy * params.acc.x));
    let depth = ao_load_depth(full);
    let ao = textureLoad(current, t, 0).r;
    if (ao_is_sky(depth)) {
        return vec4f(1.0, 0.0, 0.0, 1.0);
    }
    let uv = (vec2f(full) + 0.5) / ao_frame_size();
    let w = frame.inv_view_proj * vec4f(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, depth, 1.0);
    let world = vec4f(w.xyz / w.w, 1.0);
    let here = (frame.view_proj * world).w;
    let prev = frame.prev_view_proj * world;
    // Branch-free in the uniform flag: an `if` that a uniform alone decides
    // has lavapipe compile the shader again at every bind (and keep it).
    let ok = (params.acc.y > 0.5) & (prev.w > 0.0);
    let pw = select(1.0, prev.w, ok);
    let puv = vec2f(prev.x / pw * 0.5 + 0.5, 0.5 - prev.y / pw * 0.5);
    let inside = all(puv >= vec2f(0.0)) & all(puv < vec2f(1.0));
    let size = vec2f(textureDimensions(history));
    let at = clamp(vec2i(floor(puv * size)), vec2i(0), vec2i(size) - 1);
    let h = textureLoad(history, at, 0);
    let same = abs(h.b - pw) <= params.acc.z * pw;
    let keep = ok & inside & same & (h.g > 0.5);
    let n = select(1.0, min(h.g + 1.0, FRAMES), keep);
    let mean = select(ao, mix(h.r, ao, 1.0 / n), keep);
    return vec4f(mean, n, here, 1.0);
}

// The AO alone (r16float), for a frame with no blur to do it.
@fragment
fn fs_resolve(in: FullscreenOut) -> @location(0) vec4f {
    return vec4f(textureLoad(current, vec2i(in.position.xy), 0).r, 0.0, 0.0, 1.0);
}
