// Minimal display transform: exposure, a filmic tone curve and the sRGB
// encoding. The tone curve is Stephen Hill's fit of the ACES 1.0 RRT+ODT
// (sRGB, 100 nits), "BakingLab" (2016): input-matrix, rational fit, output-matrix.
#include <common/fullscreen.wgsl>
#include <common/color.wgsl>

struct DisplayUniforms {
    exposure: vec4f,   // x: linear exposure multiplier
};

@group(0) @binding(0) var hdr: texture_2d<f32>;
@group(0) @binding(1) var<uniform> params: DisplayUniforms;

// sRGB -> ACES AP1-ish rendering space (RRT_SAT folded in), column-major.
const ACES_IN = mat3x3f(
    vec3f(0.59719, 0.07600, 0.02840),
    vec3f(0.35458, 0.90834, 0.13383),
    vec3f(0.04823, 0.01566, 0.83777));
const ACES_OUT = mat3x3f(
    vec3f(1.60475, -0.10208, -0.00327),
    vec3f(-0.53108, 1.10813, -0.07276),
    vec3f(-0.07367, -0.00605, 1.07602));

fn rrt_odt_fit(v: vec3f) -> vec3f {
    let a = v * (v + 0.0245786) - 0.000090537;
    let b = v * (0.983729 * v + 0.4329510) + 0.238081;
    return a / b;
}

fn aces_fitted(c: vec3f) -> vec3f {
    return clamp(ACES_OUT * rrt_odt_fit(ACES_IN * c), vec3f(0.0), vec3f(1.0));
}

@fragment
fn fs_display(in: FullscreenOut) -> @location(0) vec4f {
    let c = textureLoad(hdr, vec2i(in.position.xy), 0).rgb;
    // NaN/Inf never reach the display. Tested on the bits: WGSL lets compilers
    // assume floats are finite, so `c != c` may be folded away.
    let exp_bits = bitcast<vec3u>(c) & vec3u(0x7f800000u);
    let safe = select(c, vec3f(0.0), exp_bits == vec3u(0x7f800000u));
    let mapped = aces_fitted(max(safe, vec3f(0.0)) * params.exposure.x);
    return vec4f(srgb_encode(mapped), 1.0);
}
