// G-buffer packing shared by the deferred resolves (deferred, tiled deferred).
// The layout and the reasons for it are documented in ember.paths.deferred
// (GBUFFER_LAYOUT); keep the two in step.
//
//   gb0 rgba8unorm-srgb  rgb base colour (sRGB-encoded by the target), a occlusion
//   gb1 rgb10a2unorm     rg octahedral shading normal (10:10), b perceptual
//                        roughness, a coverage flag (1 where a surface was written)
//   gb2 rgba8unorm       r metallic, gb octahedral geometric normal (8:8, for the
//                        shadow lookup's normal offset), a sqrt of the
//                        dielectric F0 (0.2 for the default ior 1.5, exact)
//   gb3 rg11b10ufloat    rgb emissive radiance (rgba16float where the format is
//                        not renderable)
//   depth32float         reversed Z (1 near, 0 far): world position
//
// Normals use the octahedral map of "A Survey of Efficient Representations for
// Independent Unit Vectors" (Cigolle, Donow, Evangelakos, Mara, McGuire and
// Meyer, JCGT 2014): the sphere is projected on the octahedron |x|+|y|+|z| = 1,
// whose lower half is folded over the upper half's diagonal edges onto the unit
// square. Storing it in 10-bit unorm quantizes the direction by at most
// sqrt(18)/1023 rad (about 0.24 degrees); the 8:8 geometric normal by about
// 0.95 degrees, which moves the shadow lookup by hundredths of a texel.
#include <common/brdf.wgsl>
#include <common/frame.wgsl>

// The four colour targets of the G-buffer pass, in layout order.
struct GBufferOut {
    @location(0) t0: vec4f,
    @location(1) t1: vec4f,
    @location(2) t2: vec4f,
    @location(3) t3: vec4f,
};

fn oct_sign(v: vec2f) -> vec2f {
    return select(vec2f(-1.0), vec2f(1.0), v >= vec2f(0.0));
}

// Unit vector -> point of [-1, 1]^2.
fn oct_encode(n: vec3f) -> vec2f {
    let p = n.xy / (abs(n.x) + abs(n.y) + abs(n.z));
    if (n.z >= 0.0) {
        return p;
    }
    return (1.0 - abs(p.yx)) * oct_sign(p);
}

// Point of [-1, 1]^2 -> unit vector.
fn oct_decode(e: vec2f) -> vec3f {
    let z = 1.0 - abs(e.x) - abs(e.y);
    var xy = e;
    if (z < 0.0) {
        xy = (1.0 - abs(e.yx)) * oct_sign(e);
    }
    return normalize(vec3f(xy, z));
}

// Rounds to the nearest of the `steps` + 1 values a unorm target holds. The
// target's own conversion then has nothing left to round: Vulkan lets it return
// either neighbour of an inexact value (lavapipe does for rgb10a2unorm), which
// would double the worst-case normal error.
fn unorm_quantize(x: vec4f, steps: f32) -> vec4f {
    return round(clamp(x, vec4f(0.0), vec4f(1.0)) * steps) / steps;
}

// The G-buffer texels of one surface point. `normal` is the shading normal
// (normal map applied), `geometric_normal` the interpolated vertex normal
// (mesh.wgsl geometric_normal) the forward path offsets shadow lookups along.
fn gbuffer_encode(base_color: vec3f, metallic: f32, roughness: f32, occlusion: f32,
                  emissive: vec3f, normal: vec3f, geometric_normal: vec3f,
                  dielectric_f0: f32) -> GBufferOut {
    var out: GBufferOut;
    out.t0 = vec4f(clamp(base_color, vec3f(0.0), vec3f(1.0)), clamp(occlusion, 0.0, 1.0));
    out.t1 = unorm_quantize(vec4f(oct_encode(normal) * 0.5 + 0.5, roughness, 1.0), 1023.0);
    out.t2 = unorm_quantize(vec4f(metallic, oct_encode(geometric_normal) * 0.5 + 0.5,
                                  sqrt(clamp(dielectric_f0, 0.0, 1.0))), 255.0);
    out.t3 = vec4f(max(emissive, vec3f(0.0)), 1.0);
    return out;
}

// Whether gb1 holds a surface (the clear value leaves the flag at 0).
fn gbuffer_covered(t1: vec4f) -> bool {
    return t1.a > 0.5;
}

fn gbuffer_normal(t1: vec4f) -> vec3f {
    return oct_decode(t1.xy * 2.0 - 1.0);
}

fn gbuffer_roughness(t1: vec4f) -> f32 {
    return t1.z;
}

// The interpolated vertex normal, for sun_shadow's normal offset.
fn gbuffer_geometric_normal(t2: vec4f) -> vec3f {
    return oct_decode(t2.yz * 2.0 - 1.0);
}

// World position of the pixel at `frag_xy` (@builtin(position).xy, y down) with
// reversed-Z `depth` > 0; depth 0 (nothing drawn) is at infinity.
fn gbuffer_position(depth: f32, frag_xy: vec2f) -> vec3f {
    let uv = frag_xy * frame.viewport.zw;
    let ndc = vec4f(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, depth, 1.0);
    let p = frame.inv_view_proj * ndc;
    return p.xyz / p.w;
}

// The shading surface of a covered pixel (depth > 0), as the forward path
// builds it from the same material inputs.
fn gbuffer_decode(t0: vec4f, t1: vec4f, t2: vec4f, t3: vec4f, depth: f32,
                  frag_xy: vec2f) -> Surface {
    let position = gbuffer_position(depth, frag_xy);
    let view = normalize(frame.camera_pos.xyz - position);
    return make_surface(position, gbuffer_normal(t1), view, t0.rgb, t2.r,
                        gbuffer_roughness(t1), t0.a, t3.rgb, 1.0, t2.a * t2.a);
}
