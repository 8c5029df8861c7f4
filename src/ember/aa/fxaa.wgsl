// FXAA 3.11, the "quality" algorithm (T. Lottes, NVIDIA 2011: the FXAA 3.11
// whitepaper and its PC quality path), on the display image (sRGB-encoded,
// display-referred, after tone mapping):
//
//  1. luma of the pixel M and its four neighbours; a pixel whose local
//     contrast (max - min) is below max(threshold_min, max * threshold) is
//     left alone;
//  2. the edge's direction from the second differences of the 3x3 lumas
//     (|N + S - 2M| and its columns for a horizontal edge);
//  3. the side of the edge the steeper neighbour is on; the search starts
//     half a pixel toward it, on the edge itself;
//  4. the edge-end search: along the edge both ways, by the preset's steps,
//     until the (bilinear) luma leaves the average of the two sides by a
//     quarter of the gradient;
//  5. the blend: from the nearer end's distance, 0.5 - d / (d1 + d2), kept
//     only where the luma at that end moves the other way than the centre
//     (the pixel is on the span that ends there), or the sub-pixel blend
//     when that is larger: smoothstep(|lowpass(3x3) - M| / range)^2 * subpix;
//  6. one bilinear fetch offset by the blend across the edge.
//
// Template values: STEP_COUNT (int), STEPS (the steps, comma-separated).
#include <common/fullscreen.wgsl>

struct FxaaParams {
    // x: relative edge threshold, y: absolute edge threshold, z: sub-pixel
    // amount, w: unused
    fxaa: vec4f,
};

@group(0) @binding(0) var color: texture_2d<f32>;
@group(0) @binding(1) var color_sampler: sampler;
@group(0) @binding(2) var<uniform> params: FxaaParams;

const STEP_COUNT: i32 = {{STEP_COUNT}};

// Perceptual luma of display values (the reference's weights).
fn fxaa_luma(c: vec3f) -> f32 {
    return dot(c, vec3f(0.299, 0.587, 0.114));
}

fn fxaa_load(p: vec2i) -> vec4f {
    let last = vec2i(textureDimensions(color)) - 1;
    return textureLoad(color, clamp(p, vec2i(0), last), 0);
}

fn fxaa_luma_at(p: vec2i) -> f32 {
    return fxaa_luma(fxaa_load(p).rgb);
}

fn fxaa_luma_uv(uv: vec2f) -> f32 {
    return fxaa_luma(textureSampleLevel(color, color_sampler, uv, 0.0).rgb);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    var steps = array<f32, STEP_COUNT>({{STEPS}});
    let inv = 1.0 / vec2f(textureDimensions(color));
    let p = vec2i(in.position.xy);
    let uv = (vec2f(p) + 0.5) * inv;
    let centre = fxaa_load(p);
    let m = fxaa_luma(centre.rgb);
    let n = fxaa_luma_at(p + vec2i(0, -1));
    let s = fxaa_luma_at(p + vec2i(0, 1));
    let e = fxaa_luma_at(p + vec2i(1, 0));
    let w = fxaa_luma_at(p + vec2i(-1, 0));
    let lo = min(m, min(min(n, s), min(e, w)));
    let hi = max(m, max(max(n, s), max(e, w)));
    let range = hi - lo;
    if (range < max(params.fxaa.y, hi * params.fxaa.x)) {
        return centre;
    }
    let nw = fxaa_luma_at(p + vec2i(-1, -1));
    let ne = fxaa_luma_at(p + vec2i(1, -1));
    let sw = fxaa_luma_at(p + vec2i(-1, 1));
    let se = fxaa_luma_at(p + vec2i(1, 1));

    // 2. a horizontal edge changes along y: second differences down each column
    let edge_h = abs(nw + sw - 2.0 * w) + 2.0 * abs(n + s - 2.0 * m)
        + abs(ne + se - 2.0 * e);
    let edge_v = abs(nw + ne - 2.0 * n) + 2.0 * abs(w + e - 2.0 * m)
        + abs(sw + se - 2.0 * s);
    let horizontal = edge_h >= edge_v;

    // 5b. sub-pixel blend from the 3x3 low-pass
    let lowpass = (2.0 * (n + s + e + w) + nw + ne + sw + se) / 12.0;
    let sub_a = saturate(abs(lowpass - m) / range);
    let sub_b = (3.0 - 2.0 * sub_a) * sub_a * sub_a;
    let sub = sub_b * sub_b * params.fxaa.z;

    // 3. the steeper side (up/left is the negative one)
    let l_neg = select(w, n, horizontal);
    let l_pos = select(e, s, horizontal);
    let g_neg = abs(l_neg - m);
    let g_pos = abs(l_pos - m);
    let to_neg = g_neg >= g_pos;
    let gradient = 0.25 * max(g_neg, g_pos);
    let across = select(inv.x, inv.y, horizontal) * select(1.0, -1.0, to_neg);
    let side_avg = 0.5 * (select(l_pos, l_neg, to_neg) + m);
    let across_v = select(vec2f(across, 0.0), vec2f(0.0, across), horizontal);
    let along = select(vec2f(0.0, inv.y), vec2f(inv.x, 0.0), horizontal);
    let start = uv + 0.5 * across_v;

    // 4. the edge-end search, both ways
    var uv_neg = start - along * steps[0];
    var uv_pos = start + along * steps[0];
    var end_neg = fxaa_luma_uv(uv_neg) - side_avg;
    var end_pos = fxaa_luma_uv(uv_pos) - side_avg;
    var done_neg = abs(end_neg) >= gradient;
    var done_pos = abs(end_pos) >= gradient;
    for (var i = 1; i < STEP_COUNT; i++) {
        if (done_neg && done_pos) {
            break;
        }
        if (!done_neg) {
            uv_neg -= along * steps[i];
            end_neg = fxaa_luma_uv(uv_neg) - side_avg;
            done_neg = abs(end_neg) >= gradient;
        }
        if (!done_pos) {
            uv_pos += along * steps[i];
            end_pos = fxaa_luma_uv(uv_pos) - side_avg;
            done_pos = abs(end_pos) >= gradient;
        }
    }

    // 5a. the blend from the nearer end
    let d_neg = select(uv.y - uv_neg.y, uv.x - uv_neg.x, horizontal);
    let d_pos = select(uv_pos.y - uv.y, uv_pos.x - uv.x, horizontal);
    let centre_below = m < side_avg;
    let neg_nearer = d_neg < d_pos;
    let end = select(end_pos, end_neg, neg_nearer);
    let good = (end < 0.0) != centre_below;
    let span_offset = 0.5 - min(d_neg, d_pos) / (d_neg + d_pos);
    let offset = max(select(0.0, span_offset, good), sub);

    // 6. one fetch across the edge
    let out = textureSampleLevel(color, color_sampler, uv + offset * across_v, 0.0);
    return vec4f(out.rgb, centre.a);
}
