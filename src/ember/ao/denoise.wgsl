// The AO methods' shared spatial filters, at the AO buffer's resolution:
//   fs_blur      a separable depth- and normal-aware Gaussian (a bilateral
//                filter, Tomasi and Manduchi 1998): each tap's weight falls
//                with its view-depth difference relative to the centre's and
//                with the angle between normals, so occlusion does not bleed
//                across silhouettes. With HISTORY (the ray-traced AO's
//                accumulated buffer: r the AO, g the frames averaged) its
//                width follows each texel's history: sigma times n^(-1/3), so
//                a fresh texel is blurred as one frame of a method without
//                accumulation and a converged one far less. The blurred
//                noise (variance about 1 / (n sigma^2), n^(-1/3)) and the
//                blur's bias on curved AO (about sigma^2, n^(-2/3)) both keep
//                falling as frames come, so detail a fixed blur would smear
//                (creases, normal-mapped relief) comes back; with 1/sqrt(n)
//                the blurred noise stopped falling (measured on a corner);
//   fs_upsample  a half-resolution buffer to full size: the four nearest
//                texels, bilinear weights times depth similarity (joint
//                bilateral upsampling, Kopf et al. 2007).
// With VECTOR both filter every channel alike (GTAO's AO with its bent
// normal in gba: the normal is blurred as a vector and normalized where it
// is read).
#include <common/fullscreen.wgsl>
#include "common.wgsl"

// Taps on each side of the centre: a pipeline constant, as a loop bound from a
// uniform would have lavapipe compile the shader again at every bind.
const RADIUS: i32 = {{RADIUS}};
const HISTORY: bool = {{HISTORY}};
const VECTOR: bool = {{VECTOR}};

struct DenoiseParams {
    // xy: step in AO texels (1,0) or (0,1), z: unused, w: Gaussian sigma
    blur: vec4f,
    // x: relative depth tolerance, y: unused, z: full pixels per AO texel
    edge: vec4f,
};

@group(0) @binding(3) var<uniform> params: DenoiseParams;
@group(0) @binding(4) var ao_in: texture_2d<f32>;

fn ao_texel_to_full(t: vec2i) -> vec2i {
    let s = params.edge.z;
    return vec2i(floor((vec2f(t) + 0.5) * s));
}

// The weight of a tap at full-resolution pixel p against the centre's view
// depth z0 and world normal n0: Gaussian in the relative depth difference,
// the normals' cosine to the 8th power (NORMAL_POWER in common.py).
fn edge_weight(z0: f32, n0: vec3f, p: vec2i) -> f32 {
    let z = ao_view_z(ao_load_depth(p));
    let dz = (z - z0) / (max(abs(z0), 1e-4) * params.edge.x);
    let c = max(dot(ao_world_normal(p), n0), 0.0);
    let c2 = c * c;
    let c4 = c2 * c2;
    return exp(-dz * dz) * c4 * c4;
}

@fragment
fn fs_blur(in: FullscreenOut) -> @location(0) vec4f {
    let t = vec2i(in.position.xy);
    let dims = vec2i(textureDimensions(ao_in));
    let c = ao_texel_to_full(t);
    let d0 = ao_load_depth(c);
    let centre = textureLoad(ao_in, t, 0);
    if (ao_is_sky(d0)) {
        return vec4f(1.0, 0.0, 0.0, 1.0);
    }
    let z0 = ao_view_z(d0);
    let n0 = ao_world_normal(c);
    let r = RADIUS;
    let step = vec2i(params.blur.xy);
    var sigma = params.blur.w;
    if (HISTORY) {
        sigma *= pow(max(centre.g, 1.0), -1.0 / 3.0);
    }
    let inv2s2 = 0.5 / (sigma * sigma);
    var sum = centre;
    var weight = 1.0;
    for (var i = -r; i <= r; i++) {
        let q = clamp(t + step * i, vec2i(0), dims - 1);
        let pq = ao_texel_to_full(q);
        let dq = ao_load_depth(pq);
        let w = exp(-f32(i * i) * inv2s2) * edge_weight(z0, n0, pq)
            * select(1.0, 0.0, ao_is_sky(dq) || i == 0);
        sum += w * textureLoad(ao_in, q, 0);
        weight += w;
    }
    if (VECTOR) {
        return sum / weight;
    }
    // the history's frame count goes on to the second pass
    return vec4f(sum.r / weight, select(0.0, centre.g, HISTORY), 0.0, 1.0);
}

@fragment
fn fs_upsample(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let d0 = ao_load_depth(p);
    if (ao_is_sky(d0)) {
        return vec4f(1.0, 0.0, 0.0, 1.0);
    }
    let s = params.edge.z;
    let dims = vec2i(textureDimensions(ao_in));
    let h = (vec2f(p) + 0.5) / s - 0.5;
    let base = vec2i(floor(h));
    let f = h - vec2f(base);
    let z0 = ao_view_z(d0);
    let n0 = ao_world_normal(p);
    var sum = vec4f(0.0);
    var weight = 0.0;
    var nearest = vec4f(1.0, 0.0, 0.0, 0.0);
    var best = -1.0;
    for (var j = 0; j < 4; j++) {
        let o = vec2i(j & 1, j >> 1u);
        let q = clamp(base + o, vec2i(0), dims - 1);
        let bw = select(1.0 - f.x, f.x, o.x == 1) * select(1.0 - f.y, f.y, o.y == 1);
        let e = edge_weight(z0, n0, ao_texel_to_full(q));
        let v = textureLoad(ao_in, q, 0);
        sum += bw * e * v;
        weight += bw * e;
        // the most similar texel, for when every weight vanishes
        let better = e > best;
        nearest = select(nearest, v, better);
        best = select(best, e, better);
    }
    let out = select(nearest, sum / weight, weight > 1e-4);
    if (VECTOR) {
        return out;
    }
    return vec4f(out.r, 0.0, 0.0, 1.0);
}
