// Visibility-bitmask AO (Therrien, Levesque and Gilet, "Screen Space Indirect
// Lighting with Visibility Bitmask", 2023): GTAO's slices (Jimenez et al.,
// "Practical Real-Time Strategies for Accurate Indirect Occlusion", 2016),
// but instead of one horizon per side each slice keeps a 32-bit field of
// angular sectors of its hemisphere, and every depth sample occludes only the
// sectors its slab covers: the segment from the visible surface to
// `thickness` behind it along the view direction. Light passes behind thin
// objects, where a horizon would treat them as infinitely deep.
//
// The measure. In the slice of screen direction phi, a direction at the
// signed angle t from the view vector V carries the cosine weight
// cos(t - g) |sin t| dt, with g the angle of the normal projected into the
// slice (length l); the pixel's AO is the average over slices of
// l * integral(visible, cos(t - g) |sin t| dt) (GTAO's eq. 10). Its
// antiderivative from 0 is
//     G(t) = sign(t) (cos g - cos(2t - g) + 2 t sin g) / 4
// and the slice's hemisphere [g - pi/2, g + pi/2] has the measure
// W = cos g + g sin g. The sectors are equal parts of that measure (sector k
// spans G^-1 of [k, k + 1] / 32 of it), so the fraction of clear bits is the
// slice's cosine-weighted visibility, and slices are averaged with the weight
// l W, which makes an open surface read exactly 1 whatever the slice count.
//
// The radius is a hard cutoff in view (world) units: each slab is clipped to
// the ball of `radius` around the pixel's point before its angles are taken.
#include <common/fullscreen.wgsl>
#include "common.wgsl"

// Pipeline constants: a loop bound from a uniform would have lavapipe compile
// the shader again at every bind.
const SLICES: u32 = {{SLICES}}u;
const STEPS: u32 = {{STEPS}}u;
const SECTORS: f32 = 32.0;
const HALF_PI: f32 = 1.57079632679490;

struct VbaoParams {
    // x: radius (view units), y: slab thickness (view units), z: full pixels
    // per AO texel, w: unused
    ao: vec4f,
};

@group(0) @binding(3) var<uniform> params: VbaoParams;

// The cosine-weighted measure of the slice from the view vector to the angle
// t, for a projected normal at the angle g (see the header): G(t), given
// cos g and sin g.
fn vbao_measure(t: f32, g: f32, cg: f32, sg: f32) -> f32 {
    let v = 0.25 * (cg - cos(2.0 * t - g)) + 0.5 * t * sg;
    return select(-v, v, t >= 0.0);
}

// One slice: the slice plane's normal (`axis`), the shear into the plane
// (see fs_main), the projected normal's angle g from V and its frame (`up`
// along it, `across` along the horizon), and the measure below the
// hemisphere (G(g - pi/2)) and of it (W).
struct Slice {
    axis: vec3f,
    shear: vec3f,
    up: vec3f,
    across: vec3f,
    g: f32,
    cg: f32,
    sg: f32,
    g_lo: f32,
    w: f32,
};

// atan2(y, x) for x >= 0, in [-pi/2, pi/2], within 0.0015 rad: the
// polynomial of Rajan, Wang, Inkol and Joyal ("Efficient approximations for
// the arctangent function", IEEE Signal Processing Magazine, 2006) on the
// smaller over the larger of |x| and |y|. A sector is at least 0.046 rad wide
// (W / 32 of the measure, whose density is at most (1 + |sin g|) / 2), so the
// error moves a sector bound by under 4% of a sector.
fn vbao_atan2(y: f32, x: f32) -> f32 {
    let ax = abs(x);
    let ay = abs(y);
    let z = min(ax, ay) / max(max(ax, ay), 1e-20);
    var r = 0.78539816 * z - z * (z - 1.0) * (0.2447 + 0.0663 * z);
    r = select(r, HALF_PI - r, ay > ax);
    return select(r, -r, y < 0.0);
}

// The fraction of the slice's cosine-weighted measure from the bottom of its
// hemisphere up to the direction of the in-slice point `q` (at or above the
// horizon): (G(t) - G(g - pi/2)) / W. With the angle r = t - g from the
// normal, cos(2t - g) = cos(2r + g) comes from q's coordinates without a
// cosine call: cos 2r = (h^2 - a^2) / |q|^2 and sin 2r = 2 h a / |q|^2.
fn vbao_fraction(q: vec3f, sl: Slice) -> f32 {
    let h = max(dot(q, sl.up), 0.0);
    let a = dot(q, sl.across);
    let inv = 1.0 / max(h * h + a * a, 1e-20);
    let c2 = (h * h - a * a) * inv;
    let s2 = 2.0 * h * a * inv;
    let t = sl.g + vbao_atan2(a, h);
    let v = 0.25 * (sl.cg - (c2 * sl.cg - s2 * sl.sg)) + 0.5 * t * sl.sg;
    return (select(-v, v, t >= 0.0) - sl.g_lo) / sl.w;
}

// `mask` with the sectors set that the segment from `e0` to `e1` (view-space
// offsets from the pixel's point) hides: the segment is clipped to the ball of
// radius^2 `r2` (the hard cutoff), moved into the slice plane and clipped to
// the part above the horizon; the sectors whose centres its angles cover are
// set.
fn vbao_mark(mask: u32, e0: vec3f, e1: vec3f, r2: f32, sl: Slice) -> u32 {
    // |e0 + s (e1 - e0)|^2 < r2 for s in [0, 1]
    let d = e1 - e0;
    let a = max(dot(d, d), 1e-12);
    let b = dot(e0, d);
    let disc = b * b - a * (dot(e0, e0) - r2);
    if (disc <= 0.0) {
        return mask;
    }
    let root = sqrt(disc);
    let s0 = max((-b - root) / a, 0.0);
    let s1 = min((-b + root) / a, 1.0);
    if (s0 >= s1) {
        return mask;
    }
    var c0 = e0 + d * s0;
    var c1 = e0 + d * s1;
    c0 -= sl.shear * dot(c0, sl.axis);
    c1 -= sl.shear * dot(c1, sl.axis);
    // a segment wholly below the horizon hides nothing
    let h0 = dot(c0, sl.up);
    let h1 = dot(c1, sl.up);
    if (max(h0, h1) <= 0.0) {
        return mask;
    }
    if (h0 < 0.0) {
        c0 = c0 + (c1 - c0) * (h0 / (h0 - h1));
    } else if (h1 < 0.0) {
        c1 = c1 + (c0 - c1) * (h1 / (h1 - h0));
    }
    // the fraction grows with the angle: its ends are the sectors' bounds
    let fa = vbao_fraction(c0, sl);
    let fb = vbao_fraction(c1, sl);
    let f0 = min(fa, fb);
    let f1 = max(fa, fb);
    let b0 = u32(clamp(round(f0 * SECTORS), 0.0, SECTORS));
    let b1 = u32(clamp(round(f1 * SECTORS), 0.0, SECTORS));
    if (b1 <= b0) {
        return mask;
    }
    return mask | insertBits(0u, 0xffffffffu, b0, b1 - b0);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let t = in.position.xy;
    let full = vec2i(floor(t * params.ao.z));
    let depth = ao_load_depth(full);
    if (ao_is_sky(depth)) {
        return vec4f(1.0, 0.0, 0.0, 1.0);
    }
    let n = ao_view_normal(full);
    if (dot(n, n) < 0.25) {
        return vec4f(1.0, 0.0, 0.0, 1.0);
    }
    let size = ao_frame_size();
    let uv = (vec2f(full) + 0.5) / size;
    let p = ao_view_position(uv, depth);
    let v = normalize(-p);
    let radius = params.ao.x;
    let thickness = params.ao.y;
    let radius2 = radius * radius;
    // the radius on screen at the pixel's depth, in full-resolution pixels
    let reach = radius * ao_pixels_per_unit(p.z);
    if (reach < 1.0) {
        // everything within the radius falls inside this pixel
        return vec4f(1.0, 0.0, 0.0, 1.0);
    }
    let xi = ao_noise2(t);
    var visible = 0.0;
    var weight = 0.0;
    for (var k = 0u; k < SLICES; k++) {
        let phi = (f32(k) + xi.x) * AO_PI / f32(SLICES);
        let dir = vec2f(cos(phi), sin(phi));
        // the slice plane holds V and the view-space line of that screen
        // direction through the point (exact for any pixel aspect and jitter)
        let along = ao_view_position(uv + dir / size, depth) - p;
        let tangent = normalize(along - dot(along, v) * v);
        let axis = cross(v, tangent);
        let np = n - dot(n, axis) * axis;
        let l = length(np);
        if (l < 1e-4) {
            continue;
        }
        // A sample snapped to a pixel centre lies a little off the slice
        // plane; it is brought into the plane along the surface's tangent
        // plane, d - shear (d . axis), which keeps its height over that plane,
        // so that a sample of a flat surface lies on the slice's horizon
        // exactly (an orthogonal projection would lift it above and occlude
        // the surface by itself). The tangent-plane vector axis - (axis . n) n
        // has the axis component 1 - (n . axis)^2 = l^2, hence the division.
        let shear = (axis - dot(axis, n) * n) / (l * l);
        let g = clamp(atan2(dot(np, tangent), dot(np, v)), -HALF_PI, HALF_PI);
        var sl: Slice;
        sl.axis = axis;
        sl.shear = shear;
        let cg = cos(g);
        let sg = sin(g);
        sl.up = cg * v + sg * tangent;
        sl.across = cg * tangent - sg * v;
        sl.g = g;
        sl.cg = cg;
        sl.sg = sg;
        sl.g_lo = vbao_measure(g - HALF_PI, g, cg, sg);
        sl.w = cg + g * sg;
        var mask = 0u;
        for (var s = 0; s < 2; s++) {
            let side = f32(2 * s - 1);
            for (var j = 0u; j < STEPS; j++) {
                // even spacing, the first a pixel away: with a hard cutoff the
                // far end of the radius matters as much as the near (the top
                // of a wall, nearest the zenith, carries the most weight), and
                // GTAO's quadratic spacing left 2x the error on a corner
                let u = (f32(j) + xi.y) / f32(STEPS);
                let dist = 1.0 + (reach - 1.0) * u;
                let sp = vec2f(full) + 0.5 + side * dir * dist;
                if (any(sp < vec2f(0.0)) || any(sp >= size)) {
                    break;
                }
                let texel = vec2i(floor(sp));
                let sd = ao_load_depth(texel);
                if (ao_is_sky(sd)) {
                    continue;
                }
                let front = ao_view_position((vec2f(texel) + 0.5) / size, sd) - p;
                // the sample's slab: from its surface to `thickness` behind
                mask = vbao_mark(mask, front, front - v * thickness, radius2, sl);
            }
        }
        let open = 1.0 - f32(countOneBits(mask)) / SECTORS;
        visible += l * sl.w * open;
        weight += l * sl.w;
    }
    let ao = select(1.0, visible / weight, weight > 1e-6);
    return vec4f(ao, 0.0, 0.0, 1.0);
}
