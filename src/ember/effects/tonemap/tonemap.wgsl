// Tone mapping and output encoding: exposure, one operator, then sRGB, PQ or
// scene-linear output. The numpy mirror is ember/reference/tonemap.py.
//
// Operators and their sources:
// - linear: clamp to [0, 1].
// - reinhard, reinhard_extended: Reinhard, Stark, Shirley, Ferwerda,
//   "Photographic Tone Reproduction for Digital Images", SIGGRAPH 2002
//   (per channel; the extended form maps the white point to 1).
// - hable: Hable, "Uncharted 2: HDR Lighting", GDC 2010 (filmic curve A..F, W).
// - aces_narkowicz: Narkowicz, "ACES Filmic Tone Mapping Curve", 2015.
// - aces_hill: Hill, BakingLab ACES.hlsl, 2016.
// - aces: Academy Color Encoding System 1.x CTL (aces-dev): RRT (glow module,
//   red modifier, global desaturation, segmented spline C5) and the SDR video
//   ODT (segmented spline C9 for 48 nits, dim surround, ODT desaturation,
//   D60 -> D65 Bradford CAT, Rec.709 primaries, clamp); with the pq1000 output,
//   the ACES 1.1 HDR ODT (single-stage tone scale, 1000 nits, Rec.2020
//   limited, ST 2084).
// - agx: Sobotka, AgX (2022), polynomial sigmoid formulation with inset and
//   outset matrices and the default, punchy and golden looks.
// - pbr_neutral: Khronos, "PBR Neutral Tone Mapping", 2024.
// Encodings: IEC 61966-2-1 (sRGB) and SMPTE ST 2084:2014 (PQ).
#include <common/fullscreen.wgsl>
#include <common/color.wgsl>

struct TonemapUniforms {
    p0: vec4f,     // x: exposure multiplier, y: Reinhard white point
    hable0: vec4f, // A, B, C, D
    hable1: vec4f, // E, F, W, unused
};

@group(0) @binding(0) var hdr: texture_2d<f32>;
@group(0) @binding(1) var<uniform> params: TonemapUniforms;
#if AUTO_EXPOSURE
// The automatic exposure's state (ember.effects.exposure): [1] is the scale,
// [4] the pre-exposure the HDR colour already holds.
@group(0) @binding(2) var<storage, read> exposure_state: array<f32, 5>;
#endif

// 0 linear, 1 reinhard, 2 reinhard_extended, 3 hable, 4 aces_narkowicz,
// 5 aces_hill, 6 aces, 7 agx, 8 pbr_neutral.
const OPERATOR: i32 = {{OPERATOR}};
// 0 srgb, 1 pq1000, 2 linear.
const OUTPUT: i32 = {{OUTPUT}};

// Matrices are generated from the primaries by ember.reference.tonemap.
const REC709_TO_AP0 = {{REC709_TO_AP0}};
const AP0_TO_AP1 = {{AP0_TO_AP1}};
const RRT_SAT = {{RRT_SAT}};
const ODT_SAT = {{ODT_SAT}};
const AP1_TO_REC709_D65 = {{AP1_TO_REC709_D65}};
const AP1_TO_REC2020_NOCAT = {{AP1_TO_REC2020_NOCAT}};
const REC2020_LIM_TO_DISPLAY = {{REC2020_LIM_TO_DISPLAY}};
const REC709_TO_REC2020 = {{REC709_TO_REC2020}};
const AP1_Y = {{AP1_Y}};
const AGX_INSET = {{AGX_INSET}};
const AGX_OUTSET = {{AGX_OUTSET}};
const AGX_SLOPE = {{AGX_SLOPE}};
const AGX_POWER: f32 = {{AGX_POWER}};
const AGX_SAT: f32 = {{AGX_SAT}};

// -- simple curves -----------------------------------------------------------

fn tm_linear(c: vec3f) -> vec3f {
    return clamp(c, vec3f(0.0), vec3f(1.0));
}

fn tm_reinhard(c: vec3f) -> vec3f {
    return c / (1.0 + c);
}

fn tm_reinhard_extended(c: vec3f, white: f32) -> vec3f {
    return min(c * (1.0 + c / (white * white)) / (1.0 + c), vec3f(1.0));
}

fn hable_curve(x: vec3f) -> vec3f {
    let a = params.hable0.x;
    let b = params.hable0.y;
    let c = params.hable0.z;
    let d = params.hable0.w;
    let e = params.hable1.x;
    let f = params.hable1.y;
    return (x * (a * x + c * b) + d * e) / (x * (a * x + b) + d * f) - e / f;
}

fn tm_hable(c: vec3f) -> vec3f {
    let w = hable_curve(vec3f(params.hable1.z));
    return clamp(hable_curve(c) / w, vec3f(0.0), vec3f(1.0));
}

fn tm_aces_narkowicz(c: vec3f) -> vec3f {
    // Narkowicz pre-exposes by 0.6 so that the fit follows the RRT+ODT.
    let x = 0.6 * c;
    let y = (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14);
    return clamp(y, vec3f(0.0), vec3f(1.0));
}

const HILL_IN = mat3x3f(
    vec3f(0.59719, 0.07600, 0.02840),
    vec3f(0.35458, 0.90834, 0.13383),
    vec3f(0.04823, 0.01566, 0.83777));
const HILL_OUT = mat3x3f(
    vec3f(1.60475, -0.10208, -0.00327),
    vec3f(-0.53108, 1.10813, -0.07276),
    vec3f(-0.07367, -0.00605, 1.07602));

fn tm_aces_hill(c: vec3f) -> vec3f {
    let v = HILL_IN * c;
    let a = v * (v + 0.0245786) - 0.000090537;
    let b = v * (0.983729 * v + 0.4329510) + 0.238081;
    return clamp(HILL_OUT * (a / b), vec3f(0.0), vec3f(1.0));
}

// -- ACES 1.x ------------------------------------------------------------------

// A segmented quadratic B-spline in log10-log10 (ACESlib.Tonescales.ctl).
struct AcesSpline {
    low: array<f32, 10>,
    high: array<f32, 10>,
    log_x: vec3f,   // log10 of the min, mid and max points
    log_y: vec3f,
    slope_low: f32,
    slope_high: f32,
    knots: i32,
};

const C5_RRT = {{C5_RRT}};
const C9_ODT = {{C9_ODT}};
const SSTS_1000 = {{SSTS_1000}};

fn spline_half(logx: f32, x0: f32, x1: f32, coefs: array<f32, 10>, knots: i32) -> f32 {
    var cf = coefs;
    let kc = f32(knots - 1) * (logx - x0) / (x1 - x0);
    let j = clamp(i32(floor(kc)), 0, knots - 2);
    let t = kc - f32(j);
    let c0 = cf[j];
    let c1 = cf[j + 1];
    let c2 = cf[j + 2];
    return t * t * (0.5 * c0 - c1 + 0.5 * c2) + t * (c1 - c0) + 0.5 * (c0 + c1);
}

fn spline_eval(x: f32, s: AcesSpline) -> f32 {
    let logx = log2(max(x, 5.96046448e-08)) * 0.30102999566398120;
    var logy: f32;
    if (logx <= s.log_x.x) {
        logy = (logx - s.log_x.x) * s.slope_low + s.log_y.x;
    } else if (logx < s.log_x.y) {
        logy = spline_half(logx, s.log_x.x, s.log_x.y, s.low, s.knots);
    } else if (logx < s.log_x.z) {
        logy = spline_half(logx, s.log_x.y, s.log_x.z, s.high, s.knots);
    } else {
        logy = (logx - s.log_x.z) * s.slope_high + s.log_y.z;
    }
    return exp2(logy * 3.32192809488736235);
}

fn spline_eval3(c: vec3f, s: AcesSpline) -> vec3f {
    return vec3f(spline_eval(c.x, s), spline_eval(c.y, s), spline_eval(c.z, s));
}

fn rgb_to_saturation(c: vec3f) -> f32 {
    let mx = max(c.x, max(c.y, c.z));
    let mn = min(c.x, min(c.y, c.z));
    return (max(mx, 1e-10) - max(mn, 1e-10)) / max(mx, 1e-2);
}

fn rgb_to_yc(c: vec3f) -> f32 {
    let chroma = sqrt(max(c.z * (c.z - c.y) + c.y * (c.y - c.x) + c.x * (c.x - c.z), 0.0));
    return (c.x + c.y + c.z + 1.75 * chroma) / 3.0;
}

fn sigmoid_shaper(x: f32) -> f32 {
    let t = max(1.0 - abs(x / 2.0), 0.0);
    return (1.0 + sign(x) * (1.0 - t * t)) / 2.0;
}

fn glow_fwd(yc: f32, gain: f32, mid: f32) -> f32 {
    if (yc <= 2.0 / 3.0 * mid) {
        return gain;
    }
    if (yc >= 2.0 * mid) {
        return 0.0;
    }
    return gain * (mid / yc - 0.5);
}

fn rgb_to_hue(c: vec3f) -> f32 {
    if (c.x == c.y && c.y == c.z) {
        return 0.0;
    }
    var h = degrees(atan2(sqrt(3.0) * (c.y - c.z), 2.0 * c.x - c.y - c.z));
    if (h < 0.0) {
        h += 360.0;
    }
    return h;
}

fn cubic_basis_shaper(x: f32, w: f32) -> f32 {
    if (x <= -w / 2.0 || x >= w / 2.0) {
        return 0.0;
    }
    let kc = (x + w / 2.0) * 4.0 / w;
    let j = i32(floor(kc));
    let t = kc - f32(j);
    let t2 = t * t;
    let t3 = t2 * t;
    var y = 0.0;
    if (j == 0) {
        y = t3 / 6.0;
    } else if (j == 1) {
        y = (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0;
    } else if (j == 2) {
        y = (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0;
    } else if (j == 3) {
        y = (-t3 + 3.0 * t2 - 3.0 * t + 1.0) / 6.0;
    }
    return y * 1.5;
}

// RRT up to the tone scale: ACES2065-1 in, desaturated AP1 out.
fn rrt_sweeteners(aces_in: vec3f) -> vec3f {
    var aces = aces_in;
    let sat = rgb_to_saturation(aces);
    let s = sigmoid_shaper((sat - 0.4) / 0.2);
    aces *= 1.0 + glow_fwd(rgb_to_yc(aces), 0.05 * s, 0.08);
    var hue = rgb_to_hue(aces);
    if (hue > 180.0) {
        hue -= 360.0;
    }
    let w = cubic_basis_shaper(hue, 135.0);
    aces.x += w * sat * (0.03 - aces.x) * (1.0 - 0.82);
    aces = max(aces, vec3f(0.0));
    let ap1 = max(AP0_TO_AP1 * aces, vec3f(0.0));
    return RRT_SAT * ap1;
}

fn dark_to_dim(lin: vec3f) -> vec3f {
    let y = dot(lin, AP1_Y);
    if (y <= 0.0) {
        return vec3f(0.0);
    }
    return lin * pow(y, 0.9811 - 1.0);
}

fn tm_aces(c: vec3f) -> vec3f {
    let ap1 = rrt_sweeteners(REC709_TO_AP0 * c);
    let y = spline_eval3(spline_eval3(ap1, C5_RRT), C9_ODT);
    let lin = ODT_SAT * dark_to_dim((y - 0.02) / (48.0 - 0.02));
    return clamp(AP1_TO_REC709_D65 * lin, vec3f(0.0), vec3f(1.0));
}

// ST 2084 inverse EOTF of absolute luminance in cd/m^2.
fn pq_encode(nits: vec3f) -> vec3f {
    let m1 = 2610.0 / 16384.0;
    let m2 = 2523.0 / 4096.0 * 128.0;
    let c1 = 3424.0 / 4096.0;
    let c2 = 2413.0 / 4096.0 * 32.0;
    let c3 = 2392.0 / 4096.0 * 32.0;
    let lp = pow(clamp(nits / 10000.0, vec3f(0.0), vec3f(1.0)), vec3f(m1));
    return pow((c1 + c2 * lp) / (1.0 + c3 * lp), vec3f(m2));
}

fn aces_hdr_pq1000(c: vec3f) -> vec3f {
    let ap1 = rrt_sweeteners(REC709_TO_AP0 * c);
    let y = spline_eval3(ap1, SSTS_1000);
    let lin = (y - 0.0001) / (1000.0 - 0.0001);
    let lim = clamp(AP1_TO_REC2020_NOCAT * lin, vec3f(0.0), vec3f(1.0));
    return pq_encode(max(REC2020_LIM_TO_DISPLAY * lim, vec3f(0.0)) * 1000.0);
}

// -- AgX -------------------------------------------------------------------------

fn tm_agx(c: vec3f) -> vec3f {
    let min_ev = -12.47393;
    let max_ev = 4.026069;
    var x = AGX_INSET * max(c, vec3f(0.0));
    x = clamp(log2(max(x, vec3f(1e-10))), vec3f(min_ev), vec3f(max_ev));
    x = (x - min_ev) / (max_ev - min_ev);
    let x2 = x * x;
    let x4 = x2 * x2;
    x = 15.5 * x4 * x2 - 40.14 * x4 * x + 31.96 * x4 - 6.868 * x2 * x
        + 0.4298 * x2 + 0.1191 * x - 0.00232;
    let luma = dot(x, LUMA_REC709);
    x = pow(max(x * AGX_SLOPE, vec3f(0.0)), vec3f(AGX_POWER));
    x = luma + AGX_SAT * (x - luma);
    x = AGX_OUTSET * x;
    return clamp(pow(max(x, vec3f(0.0)), vec3f(2.2)), vec3f(0.0), vec3f(1.0));
}

// -- Khronos PBR Neutral -----------------------------------------------------------

fn tm_pbr_neutral(color: vec3f) -> vec3f {
    let start = 0.8 - 0.04;
    let desat = 0.15;
    let x = min(color.r, min(color.g, color.b));
    let offset = select(0.04, x - 6.25 * x * x, x < 0.08);
    var c = color - offset;
    let peak = max(c.r, max(c.g, c.b));
    if (peak < start) {
        return c;
    }
    let d = 1.0 - start;
    let new_peak = 1.0 - d * d / (peak + d - start);
    c *= new_peak / peak;
    let g = 1.0 - 1.0 / (desat * (peak - new_peak) + 1.0);
    return mix(c, vec3f(new_peak), g);
}

fn tonemap(c: vec3f) -> vec3f {
    switch OPERATOR {
        case 0: { return tm_linear(c); }
        case 1: { return tm_reinhard(c); }
        case 2: { return tm_reinhard_extended(c, params.p0.y); }
        case 3: { return tm_hable(c); }
        case 4: { return tm_aces_narkowicz(c); }
        case 5: { return tm_aces_hill(c); }
        case 6: { return tm_aces(c); }
        case 7: { return tm_agx(c); }
        default: { return tm_pbr_neutral(c); }
    }
}

@fragment
fn fs_tonemap(in: FullscreenOut) -> @location(0) vec4f {
    let texel = textureLoad(hdr, vec2i(in.position.xy), 0);
    // NaN/Inf never reach the display; tested on the bits because WGSL lets
    // compilers assume floats are finite.
    let exp_bits = bitcast<vec3u>(texel.rgb) & vec3u(0x7f800000u);
    let safe = select(texel.rgb, vec3f(0.0), exp_bits == vec3u(0x7f800000u));
    var k = params.p0.x;
#if AUTO_EXPOSURE
    k *= exposure_state[1] / exposure_state[4];
#endif
    let c = max(safe, vec3f(0.0)) * k;
    if (OUTPUT == 2) {
        return vec4f(c, texel.a);
    }
    if (OUTPUT == 1 && OPERATOR == 6) {
        return vec4f(aces_hdr_pq1000(c), 1.0);
    }
    let d = clamp(tonemap(c), vec3f(0.0), vec3f(1.0));
    if (OUTPUT == 1) {
        // SDR operators in a PQ container: display white at 100 nits.
        return vec4f(pq_encode(max(REC709_TO_REC2020 * d, vec3f(0.0)) * 100.0), 1.0);
    }
    return vec4f(srgb_encode(d), 1.0);
}
