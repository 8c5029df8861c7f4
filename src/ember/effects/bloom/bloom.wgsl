// Bloom: bright pass, separable Gaussian, pyramid down/upsampling and composite.
//
// Bright pass: threshold on Rec.709 luminance with the quadratic soft knee of
// Unity's PostProcessing v2 bloom prefilter (also used by Bevy's bloom,
// "bloom/downsampling_pass.wgsl", soft_threshold).
// Pyramid: Jorge Jimenez, "Next Generation Post Processing in Call of Duty:
// Advanced Warfare", SIGGRAPH 2014 Advances in Real-Time Rendering: 13-tap
// downsample built from five overlapping 2x2 boxes, the Karis average
// (per-box weight 1 / (1 + luma)) on the first level against fireflies, and a
// 3x3 tent upsample accumulated level by level.
// Gaussian: the lecture's separable blur, a 1-4-6-4-1 binomial kernel or weights
// from the normal distribution, horizontal then vertical.
//
// No branch of the composite depends on a uniform: the tent is a pipeline
// variant (TENT) and the energy flag a factor. lavapipe (Mesa 22.x) compiles
// a fresh copy of a shader, with the uniform values folded in, each time it
// binds one whose uniform-driven branches fold away most of its code
// (lvp_execute.c, update_inline_shader_state), and never frees the copies:
// a branch on the tent flag leaked about 1 MB of compiled code per frame.
#include <common/fullscreen.wgsl>
#include <common/color.wgsl>
#include <common/frame_types.wgsl>
#include "bright.wgsl"

struct BloomParams {
    texel: vec4f,          // xy: 1 / size of tex_a, zw: 1 / size of tex_b
    bright: vec4f,         // x: threshold, y: knee width, z: first-level flag, w: box scale
    mix: vec4f,            // x: weight/intensity, y: energy flag (0 or 1), z: unused, w: tex_b scale
    blur: vec4f,           // xy: blur direction (texels), z: radius in taps, w: karis flag
    weights: array<vec4f, 16>,  // blur weights w[0..63], w[i] for offset +-i
};

@group(0) @binding(0) var tex_a: texture_2d<f32>;
@group(0) @binding(1) var lin: sampler;
@group(0) @binding(2) var<uniform> params: BloomParams;
@group(0) @binding(3) var tex_b: texture_2d<f32>;
// For bright_pass: camera_pos.w is the pre-exposure the HDR colour
// holds, so the threshold (in scene units) is exposed with it.
@group(0) @binding(4) var<uniform> frame: FrameUniforms;

fn bright_pass(c: vec3f) -> vec3f {
    let pre = frame.camera_pos.w;
    return soft_threshold(c, params.bright.x * pre, params.bright.y * pre);
}

fn sample_a(uv: vec2f, off: vec2f) -> vec3f {
    return textureSampleLevel(tex_a, lin, uv + off * params.texel.xy, 0.0).rgb;
}

fn box_weight(c: vec3f) -> f32 {
    // Karis average, first level only.
    if (params.blur.w > 0.5) {
        return 1.0 / (1.0 + luminance(c));
    }
    return 1.0;
}

fn prefiltered(uv: vec2f, off: vec2f) -> vec3f {
    let c = sample_a(uv, off);
    if (params.bright.z > 0.5) {
        return bright_pass(c);
    }
    return c;
}

@fragment
fn fs_downsample(in: FullscreenOut) -> @location(0) vec4f {
    let uv = in.position.xy * params.texel.zw;  // destination pixel centre
    let a = prefiltered(uv, vec2f(-2.0, -2.0));
    let b = prefiltered(uv, vec2f(0.0, -2.0));
    let c = prefiltered(uv, vec2f(2.0, -2.0));
    let d = prefiltered(uv, vec2f(-1.0, -1.0));
    let e = prefiltered(uv, vec2f(1.0, -1.0));
    let f = prefiltered(uv, vec2f(-2.0, 0.0));
    let g = prefiltered(uv, vec2f(0.0, 0.0));
    let h = prefiltered(uv, vec2f(2.0, 0.0));
    let i = prefiltered(uv, vec2f(-1.0, 1.0));
    let j = prefiltered(uv, vec2f(1.0, 1.0));
    let k = prefiltered(uv, vec2f(-2.0, 2.0));
    let l = prefiltered(uv, vec2f(0.0, 2.0));
    let m = prefiltered(uv, vec2f(2.0, 2.0));
    let box0 = (d + e + i + j) * 0.25;
    let box1 = (a + b + f + g) * 0.25;
    let box2 = (b + c + g + h) * 0.25;
    let box3 = (f + g + k + l) * 0.25;
    let box4 = (g + h + l + m) * 0.25;
    let w0 = 0.5 * box_weight(box0);
    let w1 = 0.125 * box_weight(box1);
    let w2 = 0.125 * box_weight(box2);
    let w3 = 0.125 * box_weight(box3);
    let w4 = 0.125 * box_weight(box4);
    let sum = box0 * w0 + box1 * w1 + box2 * w2 + box3 * w3 + box4 * w4;
    return vec4f(sum / (w0 + w1 + w2 + w3 + w4), 1.0);
}

fn tent_b(uv: vec2f) -> vec3f {
    let t = params.texel.zw;
    var acc = vec3f(0.0);
    for (var y = -1; y <= 1; y++) {
        for (var x = -1; x <= 1; x++) {
            let w = f32((2 - abs(x)) * (2 - abs(y)));
            let s = textureSampleLevel(tex_b, lin, uv + vec2f(f32(x), f32(y)) * t, 0.0);
            acc += s.rgb * w;
        }
    }
    return acc / 16.0;
}

@fragment
fn fs_upsample(in: FullscreenOut) -> @location(0) vec4f {
    let c = textureLoad(tex_a, vec2i(in.position.xy), 0).rgb;
    let uv = in.position.xy * params.texel.xy;
    return vec4f(c * params.mix.x + tent_b(uv) * params.mix.w, 1.0);
}

@fragment
fn fs_prefilter(in: FullscreenOut) -> @location(0) vec4f {
    // Box average of the scale x scale source block, then the bright pass.
    let s = i32(params.bright.w);
    let base = vec2i(in.position.xy) * s;
    let last = vec2i(textureDimensions(tex_a)) - 1;
    var acc = vec3f(0.0);
    for (var y = 0; y < s; y++) {
        for (var x = 0; x < s; x++) {
            acc += textureLoad(tex_a, min(base + vec2i(x, y), last), 0).rgb;
        }
    }
    return vec4f(bright_pass(acc / f32(s * s)), 1.0);
}

fn blur_weight(i: i32) -> f32 {
    return params.weights[i / 4][i % 4];
}

@fragment
fn fs_blur(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let dir = vec2i(params.blur.xy);
    let r = i32(params.blur.z);
    let last = vec2i(textureDimensions(tex_a)) - 1;
    var acc = textureLoad(tex_a, p, 0).rgb * blur_weight(0);
    for (var i = 1; i <= r; i++) {
        let lo = clamp(p - dir * i, vec2i(0), last);
        let hi = clamp(p + dir * i, vec2i(0), last);
        acc += (textureLoad(tex_a, lo, 0).rgb + textureLoad(tex_a, hi, 0).rgb)
            * blur_weight(i);
    }
    return vec4f(acc, 1.0);
}

@fragment
fn fs_composite(in: FullscreenOut) -> @location(0) vec4f {
    let c = textureLoad(tex_a, vec2i(in.position.xy), 0);
    let uv = in.position.xy * params.texel.xy;
#if TENT
    var bloom = tent_b(uv);
#else
    var bloom = textureSampleLevel(tex_b, lin, uv, 0.0).rgb;
#endif
    bloom *= params.mix.w;
    let k = params.mix.x;
    // Energy conserving (mix.y = 1): the bright part is replaced by its
    // spread-out copy, mix(hdr, bloom, k) when the threshold is 0. Additive
    // (mix.y = 0): the bright pass of the sanitized, finite input times 0 is
    // exactly 0, so the sum is c + k * bloom to the bit.
    let rgb = c.rgb + k * (bloom - params.mix.y * bright_pass(c.rgb));
    return vec4f(rgb, c.a);
}
