// SSAO (Mittring, "Finding Next Gen: CryEngine 2", SIGGRAPH 2007 course) and
// its normal-oriented variant, SSAO+ (the hemisphere kernel of e.g. Chapman's
// and LearnOpenGL's write-ups), as one shader with a pipeline variant:
//   SSAO   SAMPLES points of a kernel in a view-space sphere of `radius` around
//          the pixel, the kernel rotated per pixel (random rotation about the
//          view axis), each point occluded when the depth buffer holds a
//          surface in front of it whose depth is within `radius` of the
//          pixel's (the range check). Half of a sphere lies under any surface,
//          so the open fraction is doubled: a flat floor reads 1.
//   SSAO+  the same kernel cosine-distributed on the hemisphere around the
//          normal (tangent frame rotated per pixel), so the open fraction
//          estimates the cosine-weighted visibility directly.
// The raw result is noisy with the per-pixel rotation; the depth-aware blur
// (denoise.wgsl) follows.
#include <common/fullscreen.wgsl>
#include "common.wgsl"

const SAMPLES: u32 = {{SAMPLES}}u;
const HEMISPHERE: bool = {{HEMISPHERE}};

struct SsaoParams {
    // x: radius (view units), y: depth bias (view units), z: full pixels per
    // AO texel, w: unused
    ao: vec4f,
    // kernel offsets in units of the radius: sphere (SSAO) or +z hemisphere
    // (SSAO+, cosine-distributed); w unused
    kernel: array<vec4f, SAMPLES>,
};

@group(0) @binding(3) var<uniform> params: SsaoParams;

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let t = in.position.xy;
    let full = vec2i(floor(t * params.ao.z));
    let depth = ao_load_depth(full);
    if (ao_is_sky(depth)) {
        return vec4f(1.0, 0.0, 0.0, 1.0);
    }
    let n = ao_view_normal(full);
    let radius = params.ao.x;
    let bias = params.ao.y;
    // SSAO+ starts a bias above the surface, so that samples near its tangent
    // plane do not fall under the depth of the neighbouring pixels
    let p0 = ao_view_position_at(full);
    let p = p0 + select(vec3f(0.0), n * bias, HEMISPHERE);
    let xi = ao_noise2(t);
    let angle = 2.0 * AO_PI * xi.x;
    let ca = cos(angle);
    let sa = sin(angle);
    // SSAO+: a tangent frame around the normal, turned by the pixel's angle
    let helper = select(vec3f(1.0, 0.0, 0.0), vec3f(0.0, 1.0, 0.0), abs(n.x) > 0.9);
    let tx0 = normalize(cross(helper, n));
    let ty0 = cross(n, tx0);
    let tx = ca * tx0 + sa * ty0;
    let ty = cross(n, tx);
    var open = 0.0;
    for (var i = 0u; i < SAMPLES; i++) {
        let k = params.kernel[i].xyz;
        var offset: vec3f;
        if (HEMISPHERE) {
            offset = tx * k.x + ty * k.y + n * k.z;
        } else {
            // the sphere kernel turned about the view axis
            offset = vec3f(ca * k.x - sa * k.y, sa * k.x + ca * k.y, k.z);
        }
        let s = p + offset * radius;
        let uv = ao_project(s);
        let inside = all(uv >= vec2f(0.0)) && all(uv <= vec2f(1.0));
        let q = vec2i(floor(uv * ao_frame_size()));
        let sd = ao_load_depth(q);
        // the visible surface at that pixel, at the pixel's centre, where its
        // depth was written
        let scene = ao_view_position_at(q);
        // occluded: that surface is in front of the sample point ...
        var in_front = scene.z > s.z + bias && !ao_is_sky(sd);
        if (HEMISPHERE) {
            // ... and above the pixel's tangent plane (a plane never occludes
            // itself, however grazing the view)
            in_front = in_front && dot(scene - p0, n) > bias;
        }
        // ... and within the radius of the pixel (a hard range check)
        let near = length(scene - p0) < radius;
        open += select(1.0, 0.0, in_front && near && inside);
    }
    var ao = open / f32(SAMPLES);
    if (!HEMISPHERE) {
        ao = min(1.0, 2.0 * ao);
    }
    return vec4f(ao, 0.0, 0.0, 1.0);
}
