// Colour grading with a 3D LUT.
//
// Input domain: with ACESCCT the pass converts linear Rec.709 to linear AP1
// and encodes ACEScct (Academy S-2016-001, 2016) before the lookup, then
// decodes and converts back; otherwise the LUT sees the values as they are
// (display-referred, after tone mapping).
//
// Interpolation: trilinear from eight textureLoad taps in float32, or the
// sampler's trilinear filter with the half-texel mapping (HARDWARE), or
// tetrahedral (TETRAHEDRAL) after Kasson, Nin and Plouffe, "Performing color
// space conversions with three-dimensional linear interpolation", Journal of
// Electronic Imaging 4(3), 1995: the lattice cell is split into six
// tetrahedra around its black-white diagonal and four corners are blended.
#include <common/fullscreen.wgsl>

struct GradingUniforms {
    to_lut: mat3x3f,      // linear Rec.709 -> linear AP1 (ACESCCT only)
    from_lut: mat3x3f,    // its inverse
    domain_min: vec4f,    // w: lattice points per axis
    domain_max: vec4f,    // w: strength (0 = ungraded, 1 = graded)
    shaper_min: vec4f,    // w: shaper length
    shaper_max: vec4f,
};

@group(0) @binding(0) var src: texture_2d<f32>;
@group(0) @binding(1) var lut: texture_3d<f32>;
@group(0) @binding(2) var<uniform> u: GradingUniforms;
#if HARDWARE
@group(0) @binding(3) var lut_sampler: sampler;
#endif
#if SHAPER
@group(0) @binding(4) var shaper: texture_2d<f32>;
#endif

#if ACESCCT
fn acescct_encode(lin: vec3f) -> vec3f {
    let lo = 10.5402377416545 * lin + 0.0729055341958355;
    let hi = (log2(max(lin, vec3f(0.0078125))) + 9.72) / 17.52;
    return select(hi, lo, lin <= vec3f(0.0078125));
}

fn acescct_decode(cct: vec3f) -> vec3f {
    let lo = (cct - 0.0729055341958355) / 10.5402377416545;
    // 1.4679964 is the ACEScct code of 65504, the largest half float.
    let hi = exp2(min(cct, vec3f(1.4679964)) * 17.52 - 9.72);
    return select(hi, lo, cct <= vec3f(0.155251141552511));
}
#endif

#if SHAPER
fn apply_shaper(v: vec3f) -> vec3f {
    let m = i32(u.shaper_min.w);
    let t = clamp((v - u.shaper_min.xyz) / (u.shaper_max.xyz - u.shaper_min.xyz),
                  vec3f(0.0), vec3f(1.0)) * f32(m - 1);
    let i0 = min(vec3i(floor(t)), vec3i(m - 2));
    let f = t - vec3f(i0);
    var out: vec3f;
    for (var c = 0; c < 3; c++) {
        let a = textureLoad(shaper, vec2i(i0[c], 0), 0)[c];
        let b = textureLoad(shaper, vec2i(i0[c] + 1, 0), 0)[c];
        out[c] = mix(a, b, f[c]);
    }
    return out;
}
#endif

fn tap(i: vec3i) -> vec3f {
    return textureLoad(lut, i, 0).rgb;
}

// x: lattice coordinates in [0, N - 1].
fn lookup(x: vec3f) -> vec3f {
    let n = i32(u.domain_min.w);
#if HARDWARE
    // Texel centres sit at (i + 0.5) / N.
    let uvw = (x + 0.5) / f32(n);
    return textureSampleLevel(lut, lut_sampler, uvw, 0.0).rgb;
#else
    let i0 = min(vec3i(floor(x)), vec3i(n - 2));
    let f = x - vec3f(i0);
#if TETRAHEDRAL
    // Sorting the fractions picks the tetrahedron: the walk from black goes
    // along the largest fraction's axis, then the middle one's. The median is
    // selected, not computed, so the comparisons below see exact values; on a
    // tie the ambiguous corner's weight is zero.
    let hi = max(f.r, max(f.g, f.b));
    let lo = min(f.r, min(f.g, f.b));
    let mid = max(min(f.r, f.g), min(max(f.r, f.g), f.b));
    let ca = vec3i(f >= vec3f(hi));
    let cb = vec3i(f >= vec3f(mid));
    return (1.0 - hi) * tap(i0) + (hi - mid) * tap(i0 + ca)
        + (mid - lo) * tap(i0 + cb) + lo * tap(i0 + vec3i(1));
#else
    let c00 = mix(tap(i0), tap(i0 + vec3i(1, 0, 0)), f.r);
    let c10 = mix(tap(i0 + vec3i(0, 1, 0)), tap(i0 + vec3i(1, 1, 0)), f.r);
    let c01 = mix(tap(i0 + vec3i(0, 0, 1)), tap(i0 + vec3i(1, 0, 1)), f.r);
    let c11 = mix(tap(i0 + vec3i(0, 1, 1)), tap(i0 + vec3i(1, 1, 1)), f.r);
    return mix(mix(c00, c10, f.g), mix(c01, c11, f.g), f.b);
#endif
#endif
}

@fragment
fn fs_grading(in: FullscreenOut) -> @location(0) vec4f {
    let texel = textureLoad(src, vec2i(in.position.xy), 0);
    // NaN/Inf become 0 (tested on the bits: compilers may fold `c != c`).
    let exp_bits = bitcast<vec3u>(texel.rgb) & vec3u(0x7f800000u);
    let c = select(texel.rgb, vec3f(0.0), exp_bits == vec3u(0x7f800000u));
#if ACESCCT
    var v = acescct_encode(u.to_lut * c);
#else
    var v = c;
#endif
#if SHAPER
    v = apply_shaper(v);
#endif
    let n = u.domain_min.w;
    let x = clamp((v - u.domain_min.xyz) / (u.domain_max.xyz - u.domain_min.xyz),
                  vec3f(0.0), vec3f(1.0)) * (n - 1.0);
    var graded = lookup(x);
#if ACESCCT
    graded = u.from_lut * acescct_decode(graded);
#endif
    return vec4f(mix(c, graded, u.domain_max.w), texel.a);
}
