// Ground-truth ambient occlusion: Jimenez, Wu, Pesce and Jarabo, "Practical
// Realtime Strategies for Accurate Indirect Occlusion" (Activision technical
// memo ATVI-TR-16-01, 2016), read beside Intel's XeGTAO (Strugar and
// McCalla, github.com/GameTechDev/XeGTAO) for the practical details.
//
// Each pixel's hemisphere is cut into SLICES planes through the view vector V.
// In a slice, directions are w(theta) = cos(theta) V + sin(theta) d for a unit
// d perpendicular to V, and the cosine-weighted visibility of the slice is
//   integral over [h1, h2] of cos(theta - gamma) |sin(theta)| d theta
// times |n_p|, the length of the normal projected into the slice (at angle
// gamma from V); |sin(theta)| is the Jacobian of these polar coordinates
// about V. h1 < 0 < h2 are the horizons on either side, found by marching
// STEPS samples each way over the depth buffer, and the integral is in closed
// form (as in the paper): a(h) = (cos gamma + 2 h sin gamma
// - cos(2 h - gamma)) / 4 for each side.
//
// Choices here, for the definition every method shares (the cosine-weighted
// open fraction of the normal's hemisphere within the world radius, a hard
// cutoff):
// - slices are spaced uniformly in their angle about V (not on screen): the
//   closed form integrates over that angle, and away from the screen centre
//   the two differ;
// - a sample farther than the radius in 3-D does not raise a horizon (no
//   falloff);
// - samples lie exactly on the slice's screen line with the depth
//   interpolated bilinearly (reversed-Z depth is affine over a plane on
//   screen), so that a plane's horizons lie exactly in its tangent plane;
//   where the four depths are not of one surface, the nearest texel's
//   surface continued to the sample's ray along its tangent plane instead,
//   so that no sample stands in the gap between surfaces (a test of the step
//   to the nearest texel against its tangent plane missed the gaps on
//   surfaces seen at grazing angles, where a step along the view ray is a
//   step almost within the plane: a one-pixel rail 3 m in front of a ground
//   seen at 10 degrees darkened the ground to 0.48 where it is open);
// - horizons start at the hemisphere's edges gamma -+ pi/2, so they never
//   pass below it;
// - the result is the slices' sum divided by the same sum for open horizons,
//   cos(gamma) + gamma sin(gamma) each, rather than by the slice count: the
//   two agree in the limit of many slices, and the ratio makes an open plane
//   exactly 1 with any number of them;
// - the thickness heuristic (the paper's idea, in XeGTAO's spirit):
//   a sample within the radius but below the running horizon pulls the
//   horizon toward it by a fraction, as if the occluder seen so far had
//   ended, so thin objects do not occlude as if infinitely deep.
#include <common/fullscreen.wgsl>
#include "common.wgsl"

const SLICES: u32 = {{SLICES}}u;
const STEPS: u32 = {{STEPS}}u;
// Sample spacing along a slice: offset = lerp(1 px, radius, s^SAMPLE_POWER)
// for s uniform in (0, 1] (1: evenly spaced; above 1 they crowd toward the
// centre, as in XeGTAO).
const SAMPLE_POWER: f32 = {{SAMPLE_POWER}};
// Whether the pass also writes bent normals (fs_bent).
const BENT: bool = {{BENT}};
const HALF_PI: f32 = 1.57079632679490;

struct GtaoParams {
    // x: radius (view units), y: the fraction of the gap to a lower sample
    // the horizon gives up at each step (from the thickness), z: full pixels
    // per AO texel, w: unused
    ao: vec4f,
};

@group(0) @binding(3) var<uniform> params: GtaoParams;
@group(0) @binding(4) var gtao_points: sampler;

// The relative spread of four neighbouring depths (reversed Z, so of 1/z)
// within which they are taken for one surface without looking further.
const EDGE_SPREAD: f32 = 0.02;

// A sample that does not count: cosines are at least -1.
const NO_SAMPLE: f32 = -2.0;

// The cosine with `v` of the direction from `p` to the surface point `q`, or
// NO_SAMPLE beyond the radius (the hard cutoff: nothing farther occludes).
fn gtao_cos(q: vec3f, p: vec3f, v: vec3f, radius: f32) -> f32 {
    let delta = q - p;
    let dd = dot(delta, delta);
    let r2 = radius * radius;
    if (dd > r2 || dd < 1e-12 * r2) {
        return NO_SAMPLE;
    }
    return dot(delta, v) * inverseSqrt(dd);
}

// The horizon cosine of the depth buffer's surface at full-resolution pixel
// coordinates `px` (continuous, pixel centres at .5), seen from `p`. The four
// nearest depths interpolated bilinearly at `px` give a point exactly on the
// slice line, and on a plane exactly on it (reversed-Z depth is affine over a
// plane on screen), so a plane's samples lie on its tangent line in the
// slice. Where the four depths are more than EDGE_SPREAD apart (a silhouette,
// or a surface seen at a grazing angle) the interpolated point may hang in
// the empty space between two surfaces, so the nearest texel's surface is
// continued along its tangent plane to the ray through `px` (gtao_on_plane):
// exact on a plane, and on the nearer surface across a silhouette. NO_SAMPLE
// where one of the four is the sky.
fn gtao_sample_cos(px: vec2f, p: vec3f, v: vec3f, radius: f32, size: vec2f) -> f32 {
    let g = px - 0.5;
    let i = vec2i(floor(g));
    let t = g - floor(g);
    // the four texels in one gather (clamped to the frame by the sampler):
    // w (i, j), z (i + 1, j), x (i, j + 1), y (i + 1, j + 1)
    let q4 = textureGather(ao_depth, gtao_points, (vec2f(i) + 1.0) / size);
    let d00 = q4.w;
    let d10 = q4.z;
    let d01 = q4.x;
    let d11 = q4.y;
    let lo = min(min(d00, d10), min(d01, d11));
    if (ao_is_sky(lo)) {
        return NO_SAMPLE;
    }
    let d = mix(mix(d00, d10, t.x), mix(d01, d11, t.x), t.y);
    let interpolated = ao_view_position(px / size, d);
    let hi = max(max(d00, d10), max(d01, d11));
    if (hi - lo <= EDGE_SPREAD * hi) {
        // four depths within a few percent of each other (of 1/z): one
        // surface, and the interpolated point is on it
        return gtao_cos(interpolated, p, v, radius);
    }
    let right = t.x >= 0.5;
    let below = t.y >= 0.5;
    let nd = select(select(d00, d10, right), select(d01, d11, right), below);
    let nc = i + vec2i(select(0, 1, right), select(0, 1, below));
    let nearest = ao_view_position((vec2f(nc) + 0.5) / size, nd);
    return gtao_cos(gtao_on_plane(px / size, nearest, ao_view_normal(nc), d), p, v, radius);
}

// The point on the view ray through screen `uv` where it meets the plane
// through `q` with normal `n` (the nearest texel's surface, continued by up
// to half a pixel); `q` itself where the ray runs within a degree of the plane
// or the normal is missing. `d` is any depth on that ray.
fn gtao_on_plane(uv: vec2f, q: vec3f, n: vec3f, d: f32) -> vec3f {
    let r = ao_view_position(uv, d);
    let nr = dot(n, r);
    let ok = abs(nr) > 0.0175 * length(r) && dot(n, n) > 0.25;
    return select(q, r * (dot(n, q) / nr), ok);
}

// One horizon step: the running horizon cosine `hc` of a side (from `low`,
// the hemisphere's edge) after the sample at pixel coordinates `px`. A higher
// sample raises it; a lower one within the radius pulls it back by `pull`
// of the gap (the thickness heuristic); off the screen, beyond the radius or
// on the sky, nothing changes.
fn gtao_step(hc: f32, low: f32, px: vec2f, p: vec3f, v: vec3f, radius: f32, size: vec2f,
             pull: f32) -> f32 {
    let inside = all(px >= vec2f(0.0)) && all(px <= size);
    let shc = select(NO_SAMPLE, gtao_sample_cos(px, p, v, radius, size), inside);
    let pulled = select(mix(hc, max(shc, low), pull), hc, shc == NO_SAMPLE);
    return select(pulled, shc, shc > hc);
}

// The cosine-weighted visibility of one side of a slice, from V (theta = 0)
// to the horizon at angle h >= 0, with the normal at angle gamma on the same
// side: the integral over [0, h] of cos(theta - gamma) sin(theta).
fn gtao_arc(h: f32, gamma: f32) -> f32 {
    return 0.25 * (cos(gamma) + 2.0 * h * sin(gamma) - cos(2.0 * h - gamma));
}

// The same arc's cosine-weighted mean direction, unnormalized, in the slice's
// (V, d) coordinates: the integrals over [0, h] of cos(theta - gamma)
// sin(theta) times cos(theta) and times sin(theta).
fn gtao_arc_direction(h: f32, gamma: f32) -> vec2f {
    let c = cos(h);
    let s = sin(h);
    let c3 = c * c * c;
    let s3 = s * s * s;
    let along_v = cos(gamma) * (1.0 - c3) / 3.0 + sin(gamma) * s3 / 3.0;
    let along_d = cos(gamma) * s3 / 3.0 + sin(gamma) * (2.0 / 3.0 - c + c3 / 3.0);
    return vec2f(along_v, along_d);
}

// Multi-bounce approximation (Jimenez et al. 2016):
// a cubic fit, per albedo, of the visibility after interreflections in the
// occluded part of the hemisphere. For the ambient light of a surface of
// diffuse colour `albedo` with visibility `v`; the frame's own shading applies
// the same fit (diffuse_occlusion in common/occlusion.wgsl) under
// Gtao.multi_bounce, and this one is for passes that read the AO themselves.
fn gtao_multi_bounce(v: f32, albedo: vec3f) -> vec3f {
    let a = 2.0404 * albedo - 0.3324;
    let b = -4.7951 * albedo + 0.6417;
    let c = 2.7552 * albedo + 0.6903;
    return max(vec3f(v), ((a * v + b) * v + c) * v);
}

struct GtaoResult {
    visibility: f32,
    bent_view: vec3f,
};

fn gtao(t: vec2f) -> GtaoResult {
    var out: GtaoResult;
    out.visibility = 1.0;
    out.bent_view = vec3f(0.0);
    let full = vec2i(floor(t * params.ao.z));
    let depth = ao_load_depth(full);
    let n = ao_view_normal(full);
    if (ao_is_sky(depth) || dot(n, n) < 0.25) {
        return out;
    }
    out.bent_view = n;
    let p = ao_view_position_at(full);
    let v = normalize(-p);
    let radius = params.ao.x;
    let pull = params.ao.y;
    let radius_px = radius * ao_pixels_per_unit(p.z);
    if (radius_px < 1.0) {
        // the radius spans less than a pixel: nothing on screen can occlude
        return out;
    }
    let size = ao_frame_size();
    let centre = vec2f(full) + 0.5;
    // screen pixels per unit of x/(-z) and y/(-z)
    let px_scale = 0.5 * size * vec2f(frame.proj[0][0], -frame.proj[1][1]);
    // a basis of the plane perpendicular to V
    let helper = select(vec3f(0.0, 1.0, 0.0), vec3f(1.0, 0.0, 0.0), abs(v.y) > 0.9);
    let e1 = normalize(cross(v, helper));
    let e2 = cross(v, e1);
    let xi = ao_noise2(t);
    var vis_sum = 0.0;
    var open_sum = 0.0;
    var bent = vec3f(0.0);
    for (var i = 0u; i < SLICES; i++) {
        let psi = (f32(i) + xi.x) * AO_PI / f32(SLICES);
        let d = cos(psi) * e1 + sin(psi) * e2;
        // the slice's direction on screen: the derivative of the projection
        // of p + s d at s = 0, (d.xy (-p.z) + p.xy d.z) / p.z^2, in pixels
        let sd = (-d.xy * p.z + p.xy * d.z) * px_scale;
        let omega = sd / max(length(sd), 1e-12);
        let axis = normalize(cross(d, v));
        let np = n - axis * dot(n, axis);
        let np_len = length(np);
        let cos_g = clamp(dot(np, v) / max(np_len, 1e-8), 0.0, 1.0);
        let gamma = select(-1.0, 1.0, dot(np, d) >= 0.0) * acos(cos_g);
        // cosines (with V) of the horizons on the +d and -d sides, from the
        // hemisphere's edges
        let low_pos = cos(gamma + HALF_PI);
        let low_neg = cos(gamma - HALF_PI);
        var hc_pos = low_pos;
        var hc_neg = low_neg;
        for (var j = 0u; j < STEPS; j++) {
            // per-step jitter decorrelated by the golden ratio (as XeGTAO)
            let jitter = fract(xi.y + f32(i + j * SLICES) * 0.618033988749895);
            var s = (f32(j) + jitter) / f32(STEPS);
            if (SAMPLE_POWER == 1.5) {
                s = s * sqrt(s);
            } else if (SAMPLE_POWER != 1.0) {
                s = pow(s, SAMPLE_POWER);
            }
            let offset = mix(1.0, radius_px, s) * omega;
            hc_pos = gtao_step(hc_pos, low_pos, centre + offset, p, v, radius, size, pull);
            hc_neg = gtao_step(hc_neg, low_neg, centre - offset, p, v, radius, size, pull);
        }
        let h_pos = acos(clamp(hc_pos, -1.0, 1.0));
        let h_neg = acos(clamp(hc_neg, -1.0, 1.0));
        // the -d side mirrored: theta -> -theta, gamma -> -gamma
        vis_sum += np_len * (gtao_arc(h_pos, gamma) + gtao_arc(h_neg, -gamma));
        open_sum += np_len * (cos_g + gamma * sin(gamma));
        if (BENT) {
            let a = gtao_arc_direction(h_pos, gamma);
            let b = gtao_arc_direction(h_neg, -gamma);
            bent += np_len * ((a.x + b.x) * v + (a.y - b.y) * d);
        }
    }
    out.visibility = clamp(vis_sum / max(open_sum, 1e-6), 0.0, 1.0);
    if (BENT && dot(bent, bent) > 1e-12) {
        out.bent_view = normalize(bent);
    }
    return out;
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    return vec4f(gtao(in.position.xy).visibility, 0.0, 0.0, 1.0);
}

struct GtaoTargets {
    @location(0) ao: vec4f,
    // r: the visibility, gba: the world-space bent normal (zero where nothing
    // was drawn): an AO buffer with its bent normal (BENT_AO_FORMAT)
    @location(1) bent: vec4f,
};

@fragment
fn fs_bent(in: FullscreenOut) -> GtaoTargets {
    let r = gtao(in.position.xy);
    var out: GtaoTargets;
    out.ao = vec4f(r.visibility, 0.0, 0.0, 1.0);
    // the view matrix is a rotation and translation: its inverse rotation is
    // the transpose
    let m = frame.view;
    let rot = transpose(mat3x3f(m[0].xyz, m[1].xyz, m[2].xyz));
    out.bent = vec4f(r.visibility, rot * r.bent_view);
    return out;
}
