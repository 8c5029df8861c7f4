// Ray-traced AO: from each pixel's depth and world-space normal, RAYS rays
// cosine-distributed about the normal (fresh per pixel and per frame), each
// open when it meets no triangle of the scene's BVH within `radius`. The
// open fraction of the rays estimates the cosine-weighted visibility the AO
// is defined as, with no screen-space approximation: occluders off screen or
// behind others count. Temporal accumulation (accumulate.wgsl) and the
// shared blur take the noise out.
#include <common/fullscreen.wgsl>
#include "common.wgsl"
#include "rtao_trace.wgsl"

const RAYS: u32 = {{RAYS}}u;
// Hits nearer than this many origin offsets do not count.
const TMIN_OFFSETS: f32 = {{TMIN_OFFSETS}};

struct RtaoParams {
    // x: radius (m), y: full pixels per AO texel, z: origin offset along the
    // normal per metre from the camera, w: its minimum (m)
    ao: vec4f,
};

@group(0) @binding(3) var<uniform> params: RtaoParams;

// pcg3d (Jarzynski and Olano, "Hash functions for GPU rendering", JCGT 2020):
// three well-mixed 32-bit values from three.
fn rtao_pcg3d(seed: vec3u) -> vec3u {
    var v = seed * 1664525u + 1013904223u;
    v.x += v.y * v.z;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v ^= v >> vec3u(16u);
    v.x += v.y * v.z;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    return v;
}

// World-space position of a full-resolution pixel centre at `depth`.
fn rtao_world_position(p: vec2i, depth: f32) -> vec3f {
    let uv = (vec2f(p) + 0.5) / ao_frame_size();
    let clip = vec4f(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, depth, 1.0);
    let w = frame.inv_view_proj * clip;
    return w.xyz / w.w;
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let full = vec2i(floor(in.position.xy * params.ao.y));
    let depth = ao_load_depth(full);
    let last = vec2i(textureDimensions(ao_normals)) - 1;
    let raw_n = textureLoad(ao_normals, clamp(full, vec2i(0), last), 0).xyz;
    if (ao_is_sky(depth) || length(raw_n) < 0.5) {
        return vec4f(1.0, 0.0, 0.0, 1.0);
    }
    let n = normalize(raw_n);
    let p = rtao_world_position(full, depth);
    let dist = length(p - frame.camera_pos.xyz);
    // off the surface by more than the depth's reconstruction error; hits
    // nearer than a few such offsets are the surface itself, found by a ray
    // that leaves it at a grazing angle through the rounding of the
    // intersection test
    let offset = max(params.ao.z * dist, params.ao.w);
    let origin = p + n * offset;
    let tmin = TMIN_OFFSETS * offset;
    let helper = select(vec3f(1.0, 0.0, 0.0), vec3f(0.0, 1.0, 0.0), abs(n.x) > 0.9);
    let tx = normalize(cross(helper, n));
    let ty = cross(n, tx);
    let radius = params.ao.x;
    var open = 0u;
    for (var i = 0u; i < RAYS; i++) {
        let h = rtao_pcg3d(vec3u(vec2u(full), frame.counts.z * RAYS + i));
        let u = vec2f(h.xy >> vec2u(8u)) * (1.0 / 16777216.0);
        // cosine-distributed (Malley's method): uniform on the disc, lifted
        let r = sqrt(u.x);
        let phi = 2.0 * AO_PI * u.y;
        let dir = tx * (r * cos(phi)) + ty * (r * sin(phi)) + n * sqrt(max(0.0, 1.0 - u.x));
        if (!bvh_occluded(origin, dir, tmin, radius)) {
            open += 1u;
        }
    }
    return vec4f(f32(open) / f32(RAYS), 0.0, 0.0, 1.0);
}
