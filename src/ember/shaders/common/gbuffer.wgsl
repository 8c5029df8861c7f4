// G-buffer packing shared by the deferred resolves (deferred, tiled deferred).
// The layout and the reasons for it are documented in ember.paths.deferred
// (GBUFFER_LAYOUT); keep the two in step.
//
//   gb0 rgba8unorm-srgb  rgb base colour (sRGB-encoded by the target), a occlusion
//   gb1 rg32uint         x: octahedral shading normal (10:10), perceptual
//                        roughness (10), coverage flag (2 bits: 1 where a
//                        surface was written); y: the same for the
//                        KHR_materials_clearcoat coat: its normal (10:10) and
//                        roughness (10)
//   gb2 rg32uint         x: unorm 8:8:8:8 metallic, octahedral geometric normal
//                        (8:8, for the shadow lookup's normal offset), coat
//                        strength; y: unorm 8:8:8:8 sqrt of the dielectric F0
//                        rgb (0.2 for the default ior 1.5, exact) and its F90
//                        (KHR_materials_specular; 1 by default, exact)
//   gb3 rg11b10ufloat    rgb emissive radiance (rgba16float where the format is
//                        not renderable)
//   depth32float         reversed Z (1 near, 0 far): world position
//
// gb1 and gb2 are two 32-bit words each, packed here: WebGPU charges 8 bytes
// of its 32-byte maxColorAttachmentBytesPerSample for every 8-bit RGBA or
// 10:10:10:2 target, and the same 8 for rg32uint, so the two words carry
// twice the bits of the rgb10a2unorm and rgba8unorm targets they replace.
//
// Normals use the octahedral map of "A Survey of Efficient Representations for
// Independent Unit Vectors" (Cigolle, Donow, Evangelakos, Mara, McGuire and
// Meyer, JCGT 2014): the sphere is projected on the octahedron |x|+|y|+|z| = 1,
// whose lower half is folded over the upper half's diagonal edges onto the unit
// square. Storing it in 10 bits quantizes the direction by at most
// sqrt(18)/1023 rad (about 0.24 degrees); the 8:8 geometric normal by about
// 0.95 degrees, which moves the shadow lookup by hundredths of a texel.
#include <common/brdf.wgsl>
#include <common/frame.wgsl>

// The four colour targets of the G-buffer pass, in layout order.
struct GBufferOut {
    @location(0) t0: vec4f,
    @location(1) t1: vec2u,
    @location(2) t2: vec2u,
    @location(3) t3: vec4f,
};

// The G-buffer texels of one pixel, as the resolves load them.
struct GBufferTexels {
    t0: vec4f,
    t1: vec2u,
    t2: vec2u,
    t3: vec4f,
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

// Three values in [0, 1] as 10-bit unorm codes (rounded to nearest, so the
// worst-case normal error is half a code) in bits 0-29, and a 2-bit `top`.
fn pack_unorm10x3(x: vec3f, top: u32) -> u32 {
    let c = vec3u(round(clamp(x, vec3f(0.0), vec3f(1.0)) * 1023.0));
    return c.x | (c.y << 10u) | (c.z << 20u) | (top << 30u);
}

fn unpack_unorm10x3(b: u32) -> vec3f {
    return vec3f(vec3u(b, b >> 10u, b >> 20u) & vec3u(1023u)) / 1023.0;
}

// The G-buffer texels of one surface point. `normal` is the shading normal
// (normal map applied), `geometric_normal` the interpolated vertex normal
// (mesh.wgsl geometric_normal) the forward path offsets shadow lookups along.
// `dielectric_f0`, `dielectric_f90` are the dielectric's reflectance (ior and
// KHR_materials_specular); `coat`, `coat_roughness`, `coat_normal` the
// KHR_materials_clearcoat layer (strength 0: none).
fn gbuffer_encode(base_color: vec3f, metallic: f32, roughness: f32, occlusion: f32,
                  emissive: vec3f, normal: vec3f, geometric_normal: vec3f,
                  dielectric_f0: vec3f, dielectric_f90: f32, coat: f32,
                  coat_roughness: f32, coat_normal: vec3f) -> GBufferOut {
    var out: GBufferOut;
    out.t0 = vec4f(clamp(base_color, vec3f(0.0), vec3f(1.0)), clamp(occlusion, 0.0, 1.0));
    out.t1 = vec2u(
        pack_unorm10x3(vec3f(oct_encode(normal) * 0.5 + 0.5, roughness), 1u),
        pack_unorm10x3(vec3f(oct_encode(coat_normal) * 0.5 + 0.5, coat_roughness), 0u));
    // pack4x8unorm rounds to the nearest code (WGSL), clamping to [0, 1].
    out.t2 = vec2u(
        pack4x8unorm(vec4f(metallic, oct_encode(geometric_normal) * 0.5 + 0.5, coat)),
        pack4x8unorm(vec4f(sqrt(clamp(dielectric_f0, vec3f(0.0), vec3f(1.0))),
                           dielectric_f90)));
    out.t3 = vec4f(max(emissive, vec3f(0.0)), 1.0);
    return out;
}

// Whether gb1 holds a surface (the clear value leaves the flag at 0).
fn gbuffer_covered(t1: vec2u) -> bool {
    return (t1.x >> 30u) != 0u;
}

fn gbuffer_normal(t1: vec2u) -> vec3f {
    return oct_decode(unpack_unorm10x3(t1.x).xy * 2.0 - 1.0);
}

fn gbuffer_roughness(t1: vec2u) -> f32 {
    return unpack_unorm10x3(t1.x).z;
}

// The interpolated vertex normal, for sun_shadow's normal offset.
fn gbuffer_geometric_normal(t2: vec2u) -> vec3f {
    return oct_decode(unpack4x8unorm(t2.x).yz * 2.0 - 1.0);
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
// builds it from the same material inputs. Without a coat (strength 0) the
// coat fields leave the surface as make_surface builds it.
fn gbuffer_decode(g: GBufferTexels, depth: f32, frag_xy: vec2f) -> Surface {
    let position = gbuffer_position(depth, frag_xy);
    let view = normalize(frame.camera_pos.xyz - position);
    let m = unpack4x8unorm(g.t2.x);
    let spec = unpack4x8unorm(g.t2.y);
    let s = make_surface(position, gbuffer_normal(g.t1), view, g.t0.rgb, m.r,
                         gbuffer_roughness(g.t1), g.t0.a, g.t3.rgb, 1.0,
                         spec.rgb * spec.rgb, spec.a);
    let coat = unpack_unorm10x3(g.t1.y);
    return with_coat(s, m.a, coat.z, oct_decode(coat.xy * 2.0 - 1.0));
}
