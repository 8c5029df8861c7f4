// Analytic fog, shared by the fog pass (opaque surfaces and the sky, over the
// depth) and the transparent surfaces' shading: the in-scattered amount along
// the view ray in closed form, and the colour it blends toward. The numpy twin
// is ember/effects/fog/__init__.py (depth_fog_amount, height_fog_amount); the
// parameters are FrameUniforms' fog_* members. +Y is up.
//
// Height fog's density is D(h) = D_max * exp(-sigma * max(h - H_s, 0)); along
// a segment from height h0 to h1 of length L its integral is D_max * L times
// the fraction below H_s plus, for the part above it, the fraction above times
// exp(-sigma * (lower end - H_s)) * (1 - exp(-x)) / x with x = sigma * rise:
// taken from the part's lower end so no exponent grows, and by its series
// where x is small (a nearly level ray), so there is no division by zero.
//
// Volumetric fog (kind 3) is read from the froxel grid's integration: a 3D
// texture whose texel (x, y, k) holds the in-scattered light (rgb,
// pre-exposed) and the transmittance (a) from the camera to the far end of
// depth slice k, one trilinear lookup at a pixel's uv and slice coordinate.
// Slice k's far end is at view depth near for k = 0, and at
// near * (far / near)^(k / (n - 1)) for the rest (fog_grid: near, far, n).
// Without volumetric fog the texture is 1x1x1 texel of (0, 0, 0, 1).
#include <common/lighting.wgsl>

@group(0) @binding(12) var fog_volume: texture_3d<f32>;
@group(0) @binding(13) var fog_volume_sampler: sampler;

const FOG_PI: f32 = 3.14159265358979;
// Below it (1 - exp(-x)) / x is its series (the same as SERIES_BELOW).
const FOG_SERIES_BELOW: f32 = 1e-2;

fn fog_one_minus_exp_over(x: f32) -> f32 {
    if (x < FOG_SERIES_BELOW) {
        return 1.0 - x * (1.0 / 2.0 - x * (1.0 / 6.0 - x * (1.0 / 24.0 - x / 120.0)));
    }
    return (1.0 - exp(-x)) / x;
}

// One layer's optical depth along a segment (layer: density, falloff, height).
// No branch tests the uniforms alone (see light_cell in common/light_grid.wgsl:
// lavapipe would compile the transparent pass again at every bind).
fn fog_layer_depth(h0: f32, h1: f32, len: f32, layer: vec4f) -> f32 {
    let density = layer.x;
    let falloff = layer.y;
    let hs = layer.z;
    let lo = min(h0, h1);
    let hi = max(h0, h1);
    let rise = hi - lo;
    let start = max(lo, hs);
    let level = rise <= 0.0;
    let safe = select(rise, 1.0, level);
    let below = select(clamp(hs - lo, 0.0, safe) / safe, select(0.0, 1.0, lo <= hs), level);
    let above = select(clamp(hi - start, 0.0, safe) / safe, select(0.0, 1.0, lo > hs), level);
    let x = falloff * max(hi - start, 0.0);
    let part = exp(-falloff * (start - hs)) * fog_one_minus_exp_over(x);
    return density * max(len, 0.0) * (below + above * part);
}

// The fog's in-scattered amount (0-1) along unit `dir` from the camera to `dist`.
fn fog_amount(dir: vec3f, dist: f32) -> f32 {
    let kind = frame.fog_params.x;
    let start = frame.fog_params.z;
    let cutoff = frame.fog_params.w;
    // Depth fog: linear, exp or exp2 of the distance past the start.
    let s = max(dist - start, 0.0);
    let mode = frame.fog_params.y;
    let k = frame.fog_layer0.x * s;
    let linear = clamp(s / max(frame.fog_layer0.y - start, 1e-6), 0.0, 1.0);
    let by_depth = select(select(1.0 - exp(-k * k), 1.0 - exp(-k), mode < 1.5),
                          linear, mode < 0.5);
    // Height fog: both layers from the start to the surface.
    let t0 = min(start, dist);
    let cy = frame.camera_pos.y;
    let h0 = cy + t0 * dir.y;
    let h1 = cy + dist * dir.y;
    let len = dist - t0;
    let tau = fog_layer_depth(h0, h1, len, frame.fog_layer0)
            + fog_layer_depth(h0, h1, len, frame.fog_layer1);
    let a = select(by_depth, 1.0 - exp(-tau), kind > 1.5);
    let none = kind < 0.5 || kind > 2.5 || (cutoff > 0.0 && dist > cutoff);
    return select(min(a, frame.fog_extra.x), 0.0, none);
}

// The sky's radiance toward `dir`, at the horizon for rays below it.
fn fog_sky(dir: vec3f) -> vec3f {
    let l = length(dir.xz);
    let h = select(vec2f(1.0, 0.0), dir.xz / l, l > 1e-6);
    let d = select(dir, vec3f(h.x, 0.0, h.y), dir.y < 0.0);
#if IBL
    return env_background(d);
#else
    return sky_radiance(d);
#endif
}

// The fog's radiance toward the camera along `dir` (not pre-exposed): its
// colour or the sky's, plus the sun's normalised lobe.
fn fog_color(dir: vec3f) -> vec3f {
    let c = select(frame.fog_color.rgb, fog_sky(dir), frame.fog_color.w > 0.5);
    let n = frame.fog_extra.w;
    let cos_sun = max(dot(dir, frame.sun_dir.xyz), 0.0);
    // frame.sun_dir.w is 1 with a sun, else 0 (and so is the lobe).
    let k = frame.fog_extra.z * frame.sun_dir.w * (n + 1.0) / (2.0 * FOG_PI);
    return c + frame.sun_color.rgb * (k * pow(cos_sun, n));
}

// Analytic fog along unit `dir` to `dist`: the light it adds (rgb,
// pre-exposed) and the share of the colour behind it that shows (a).
fn fog_analytic(dir: vec3f, dist: f32) -> vec4f {
    let a = fog_amount(dir, dist);
    return vec4f(fog_color(dir) * (frame.camera_pos.w * a), 1.0 - a);
}

// The continuous slice coordinate (0 at the camera, k + 1 at slice k's far
// end, n at the grid's far end) of view depth `d`.
fn fog_slice_of(d: f32) -> f32 {
    let near = max(frame.fog_grid.x, 1e-6);
    let n = max(frame.fog_grid.z, 1.0);
    let dd = min(d, 1e30);
    let s = select(1.0 + log(max(dd, near) / near) * frame.fog_grid.w, dd / near, dd < near);
    return clamp(s, 0.0, n);
}

// The view depth at slice coordinate `s` (fog_slice_of's inverse).
fn fog_slice_depth(s: f32) -> f32 {
    let near = frame.fog_grid.x;
    return select(near * exp((s - 1.0) / max(frame.fog_grid.w, 1e-12)), s * near, s < 1.0);
}

// The volumetric fog's in-scattered light (rgb, pre-exposed) and
// transmittance (a) from the camera to view depth `d` at screen `uv`.
fn fog_volume_at(uv: vec2f, d: f32) -> vec4f {
    let n = max(frame.fog_grid.z, 1.0);
    let s = fog_slice_of(d);
    let w = (max(s, 1.0) - 0.5) / n;
    let v = textureSampleLevel(fog_volume, fog_volume_sampler, vec3f(uv, w), 0.0);
    // Inside the first slice: from nothing at the camera to its far end.
    return mix(vec4f(0.0, 0.0, 0.0, 1.0), v, clamp(s, 0.0, 1.0));
}

// The camera's forward axis in world space.
fn fog_forward() -> vec3f {
    return -vec3f(frame.view[0].z, frame.view[1].z, frame.view[2].z);
}

// What the fog does to what lies along unit `dir` at distance `dist` (view
// depth `depth`, screen `uv`): colour * a + rgb, pre-exposed (analytic fog's
// blend toward its colour, then the volume's light and transmittance).
fn fog_transfer(dir: vec3f, dist: f32, depth: f32, uv: vec2f) -> vec4f {
    let a = fog_analytic(dir, dist);
    let v = fog_volume_at(uv, depth);
    return vec4f(a.rgb * v.a + v.rgb, a.a * v.a);
}

// A pre-exposed colour seen at world position `p` and pixel `frag_xy`,
// fogged (unchanged without fog: an amount of 0 and the neutral volume).
fn apply_fog(color: vec3f, p: vec3f, frag_xy: vec2f) -> vec3f {
    let to_p = p - frame.camera_pos.xyz;
    let dist = length(to_p);
    let dir = to_p / max(dist, 1e-6);
    let t = fog_transfer(dir, dist, dot(to_p, fog_forward()), frag_xy * frame.viewport.zw);
    return color * t.a + t.rgb;
}
