// What every screen-space AO pass shares: its first three bindings, view-space
// positions and normals from the depth and normals every path provides, the
// projection back to the screen, and per-pixel noise.
//
// Bindings (group 0): 0 the frame's depth (depth32float, reversed Z: 1 near,
// 0 far), 1 the world-space normals (rgba16float, xyz, zero where nothing was
// drawn), 2 the frame uniforms. A method's own uniforms and inputs follow from
// binding 3.
//
// AO is defined the same way for every method and the reference: the
// cosine-weighted fraction of the hemisphere around the shading normal that is
// unoccluded within the world-space distance `radius`, 1 = open.
#include <common/frame_types.wgsl>

@group(0) @binding(0) var ao_depth: texture_depth_2d;
@group(0) @binding(1) var ao_normals: texture_2d<f32>;
@group(0) @binding(2) var<uniform> frame: FrameUniforms;

const AO_PI: f32 = 3.14159265358979;

// The full-resolution frame's size in pixels.
fn ao_frame_size() -> vec2f {
    return vec2f(textureDimensions(ao_depth));
}

// Depth at a full-resolution pixel (clamped to the frame).
fn ao_load_depth(p: vec2i) -> f32 {
    let last = vec2i(textureDimensions(ao_depth)) - 1;
    return textureLoad(ao_depth, clamp(p, vec2i(0), last), 0);
}

// Whether a depth is the far plane (nothing drawn: the sky).
fn ao_is_sky(depth: f32) -> bool {
    return depth <= 0.0;
}

// View-space position (camera looks down -Z) of the point at screen `uv`
// (0,0 top-left) and reversed-Z `depth`, from the perspective projection:
// clip.z = A z + B and clip.w = -z, so z = -B / (depth + A); x and y follow
// the projection's scale and offset (a jitter, for instance).
fn ao_view_position(uv: vec2f, depth: f32) -> vec3f {
    let p = frame.proj;
    let z = -p[3][2] / (depth + p[2][2]);
    let ndc = vec2f(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0);
    let x = -z * (ndc.x + p[2][0]) / p[0][0];
    let y = -z * (ndc.y + p[2][1]) / p[1][1];
    return vec3f(x, y, z);
}

// View-space z (negative) of a reversed-Z depth: the cheap part of
// ao_view_position, for filters that only compare depths.
fn ao_view_z(depth: f32) -> f32 {
    return -frame.proj[3][2] / (depth + frame.proj[2][2]);
}

// World-space unit normal at a full-resolution pixel (zero where nothing was
// drawn): for filters that only compare normals, no transform needed.
fn ao_world_normal(p: vec2i) -> vec3f {
    let last = vec2i(textureDimensions(ao_normals)) - 1;
    let n = textureLoad(ao_normals, clamp(p, vec2i(0), last), 0).xyz;
    return n * inverseSqrt(max(dot(n, n), 1e-12));
}

// View-space position at a full-resolution pixel centre.
fn ao_view_position_at(p: vec2i) -> vec3f {
    let uv = (vec2f(p) + 0.5) / ao_frame_size();
    return ao_view_position(uv, ao_load_depth(p));
}

// Screen uv of a view-space point.
fn ao_project(v: vec3f) -> vec2f {
    let c = frame.proj * vec4f(v, 1.0);
    let ndc = c.xy / c.w;
    return vec2f(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
}

// View-space unit normal at a full-resolution pixel (zero where nothing was
// drawn).
fn ao_view_normal(p: vec2i) -> vec3f {
    let last = vec2i(textureDimensions(ao_normals)) - 1;
    let n = textureLoad(ao_normals, clamp(p, vec2i(0), last), 0).xyz;
    let l = length(n);
    let nv = (frame.view * vec4f(n, 0.0)).xyz;
    return select(vec3f(0.0), nv / max(length(nv), 1e-8), l > 0.5);
}

// Interleaved gradient noise in [0, 1) (Jimenez, "Next Generation Post
// Processing in Call of Duty: Advanced Warfare", 2014), offset per frame so
// that a temporal filter sees fresh samples.
fn ao_noise(p: vec2f, salt: f32) -> f32 {
    let q = p + salt * vec2f(5.588238, 5.588238);
    return fract(52.9829189 * fract(dot(q, vec2f(0.06711056, 0.00583715))));
}

// Two decorrelated noise values for a pixel and this frame.
fn ao_noise2(p: vec2f) -> vec2f {
    let f = f32(frame.counts.z % 64u);
    return vec2f(ao_noise(p, f), ao_noise(p + vec2f(47.0, 17.0), f + 23.0));
}

// Pixels a view-space length spans at view depth z (negative): how far the
// world-space radius reaches on screen.
fn ao_pixels_per_unit(z: f32) -> f32 {
    return 0.5 * ao_frame_size().y * frame.proj[1][1] / max(-z, 1e-6);
}
