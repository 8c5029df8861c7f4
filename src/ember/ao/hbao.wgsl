// Horizon-based ambient occlusion (Bavoil, Sainz and Dimitrov, "Image-Space
// Horizon-Based Ambient Occlusion", SIGGRAPH 2008 talks): the depth buffer is
// a height field; DIRECTIONS screen-space directions, turned per pixel by the
// noise, are marched for STEPS steps each (the first at a jittered distance)
// over the world radius projected at the pixel's depth, and along each the
// highest horizon among the samples within `radius` in 3-D is found.
//
// Every screen direction from the pixel is a half-plane through the view
// vector v (the points that project onto that screen ray), so the hemisphere
// is covered by the half-planes around v, each parametrised by its elevation
// alpha above the image plane (alpha = pi/2 is v itself); the solid-angle
// element is cos(alpha) d(alpha) d(theta). The paper integrates the
// unoccluded solid angle, sin(h) - sin(t) per direction, from the tangent
// angle t to the horizon h; the definition here is cosine-weighted, so each
// half-plane instead contributes the integral of n . w over its open part:
//   open(x) = integral_x^{pi/2} (a cos(alpha) + b sin(alpha)) cos(alpha) d(alpha)
//           = (a (pi/2 - x - sin(x) cos(x)) + b cos(x)^2) / 2,
// with a = n . d (d the direction's unit vector in the image plane, made
// orthogonal to v) and b = n . v, and the tangent angle where
// a cos(t) + b sin(t) = 0. AO = sum open(h) / sum open(t) over the directions:
// the same directions measure the whole hemisphere, so an open surface is 1
// and a fully occluded one 0 exactly.
//
// The radius is a hard cutoff by default (the definition); ATTENUATION adds
// the paper's W(r) = 1 - r^2 / R^2, applied to each rise of the horizon.
#include <common/fullscreen.wgsl>
#include "common.wgsl"

const DIRECTIONS: u32 = {{DIRECTIONS}}u;
const STEPS: u32 = {{STEPS}}u;
const ATTENUATION: bool = {{ATTENUATION}};

// The least n . v a normal is given: a shading normal facing away from the
// camera (smoothed or mapped normals at a silhouette) is tilted toward it, so
// that every half-plane has a tangent angle below v.
const MIN_NV: f32 = 0.05;

struct HbaoParams {
    // x: radius (view units), y: full pixels per AO texel, zw: unused
    ao: vec4f,
};

@group(0) @binding(3) var<uniform> params: HbaoParams;

// The cosine-weighted open measure of one half-plane above elevation x (see
// the header).
fn hbao_open(x: f32, a: f32, b: f32) -> f32 {
    let s = sin(x);
    let c = cos(x);
    return 0.5 * (a * (0.5 * AO_PI - x - s * c) + b * c * c);
}

// Sine of a sample's elevation in the direction's half-plane (d, v). A pixel
// centre lies up to half a pixel off the screen ray, along e = d x v; on a
// tilted surface that offset alone would raise or lower it against the
// tangent, so the sample is first slid back into the half-plane along the
// tangent plane (along e - (n.e / n.v) v, which keeps its height above the
// tangent plane). Behind v (w . d < 0) it lies beyond the pole, so it hides
// the whole half-plane (above) or nothing (below).
fn hbao_sin_elevation(w: vec3f, d: vec3f, v: vec3f, n: vec3f) -> f32 {
    let e = cross(d, v);
    let wv = dot(w, v) + dot(w, e) * dot(n, e) / dot(n, v);
    let wd = dot(w, d);
    let behind = select(-1.0, 1.0, wv > 0.0);
    return select(behind, wv * inverseSqrt(max(wv * wv + wd * wd, 1e-20)), wd > 0.0);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let t = in.position.xy;
    let full = vec2i(floor(t * params.ao.y));
    let depth = ao_load_depth(full);
    if (ao_is_sky(depth)) {
        return vec4f(1.0, 0.0, 0.0, 1.0);
    }
    let size = ao_frame_size();
    let p = ao_view_position_at(full);
    let v = normalize(-p);
    // (a pixel without a normal gets v itself from the tilt below)
    var n = ao_view_normal(full);
    let nv = dot(n, v);
    if (nv < MIN_NV) {
        n = normalize(n + v * (MIN_NV - nv));
    }
    let b = dot(n, v);
    let radius = params.ao.x;
    let r2 = radius * radius;
    // the march's screen length: the radius projected at the pixel's depth
    let reach = radius * ao_pixels_per_unit(p.z);
    let xi = ao_noise2(t);
    let centre = vec2f(full) + 0.5;
    var open = 0.0;
    var total = 0.0;
    for (var i = 0u; i < DIRECTIONS; i++) {
        let phi = 2.0 * AO_PI * (f32(i) + xi.x) / f32(DIRECTIONS);
        let dir = vec2f(cos(phi), sin(phi));
        // the screen direction in view space (y up), orthogonal to v: with
        // square pixels it spans the half-plane with v exactly
        let ds = vec3f(dir.x, -dir.y, 0.0);
        let d = normalize(ds - v * dot(ds, v));
        let a = dot(n, d);
        let tangent = atan2(-a, b);
        let whole = hbao_open(tangent, a, b);
        total += whole;
        var sin_h = sin(tangent);
        var angle_h = tangent;
        var hidden = 0.0;
        for (var j = 0u; j < STEPS; j++) {
            // from one pixel out to the reach, the start jittered per pixel
            let s = 1.0 + max(reach - 1.0, 0.0) * (f32(j) + xi.y) / f32(STEPS);
            let q = vec2i(floor(centre + dir * s));
            if (any(q < vec2i(0)) || any(vec2f(q) >= size)) {
                break;
            }
            let sd = ao_load_depth(q);
            if (ao_is_sky(sd)) {
                continue;
            }
            let w = ao_view_position((vec2f(q) + 0.5) / size, sd) - p;
            let l2 = dot(w, w);
            // the hard cutoff: only samples within the radius occlude
            if (l2 >= r2) {
                continue;
            }
            let sin_s = hbao_sin_elevation(w, d, v, n);
            if (sin_s > sin_h) {
                if (ATTENUATION) {
                    let angle = asin(sin_s);
                    hidden += (1.0 - l2 / r2) * (hbao_open(angle_h, a, b) - hbao_open(angle, a, b));
                    angle_h = angle;
                }
                sin_h = sin_s;
            }
        }
        if (ATTENUATION) {
            open += whole - hidden;
        } else {
            open += hbao_open(asin(sin_h), a, b);
        }
    }
    let ao = clamp(open / max(total, 1e-8), 0.0, 1.0);
    return vec4f(ao, 0.0, 0.0, 1.0);
}
