// Contrast Adaptive Sharpening (ember.effects.cas): the sharpen-only
// ("noScaling") filter of AMD FidelityFX CAS 1.20190610 by T. Lottes (2019),
// https://github.com/GPUOpen-Effects/FidelityFX-CAS, ffx-cas/ffx_cas.h
// (CasSetup, CasFilter), as built with CAS_BETTER_DIAGONALS (3x3 soft
// min/max) and CAS_GO_SLOWER (exact reciprocal and square root instead of the
// bit-trick approximations).
//
//   a b c     mn = min(b d e f h) + min(a..i)   (per channel, 2x the soft min)
//   d e f     mx = max(b d e f h) + max(a..i)   (2x the soft max)
//   g h i     amp = sqrt(saturate(min(mn, 2 - mx) / mx))
//
//   w = amp.g * peak, peak = -1 / mix(8, 5, sharpness)
//   out = saturate((w * (b + d + f + h) + e) / (1 + 4 w))
//
// As in the reference's default path the green channel's weight filters all
// three channels. A black neighbourhood (mx = 0) gets amp = 0 instead of 0/0.
// The reference is a linear filter for input in [0, 1]: with `decode_srgb`
// the sRGB-encoded display colour is decoded on load and encoded on store.

fn cas_load(p: vec2i) -> vec3f {
    let c = load_color(p).rgb;
    if (params.decode_srgb != 0u) {
        return srgb_decode(c);
    }
    return c;
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let a = cas_load(p + vec2i(-1, -1));
    let b = cas_load(p + vec2i(0, -1));
    let c = cas_load(p + vec2i(1, -1));
    let d = cas_load(p + vec2i(-1, 0));
    let e = cas_load(p);
    let f = cas_load(p + vec2i(1, 0));
    let g = cas_load(p + vec2i(-1, 1));
    let h = cas_load(p + vec2i(0, 1));
    let i = cas_load(p + vec2i(1, 1));

    let mn_cross = min(min(min(b, d), min(e, f)), h);
    let mx_cross = max(max(max(b, d), max(e, f)), h);
    let mn = mn_cross + min(min(mn_cross, min(a, c)), min(g, i));
    let mx = mx_cross + max(max(mx_cross, max(a, c)), max(g, i));

    let amp = sqrt(saturate(min(mn, 2.0 - mx) / max(mx, vec3f(1e-30))));
    let peak = -1.0 / mix(8.0, 5.0, params.sharpness);
    let w = amp.g * peak;
    var out = saturate((w * (b + d + f + h) + e) / (1.0 + 4.0 * w));
    if (params.decode_srgb != 0u) {
        out = srgb_encode(out);
    }
    return vec4f(out, load_color(p).a);
}
