// Lit mesh surfaces of the forward family (forward, forward+, clustered) and
// the transparent surfaces of every path: the material is sampled here and
// shaded by common/surface.wgsl. Opaque surfaces are drawn after a prepass,
// where the depth equals it, so that each pixel is shaded once.
// Template values: ALPHA_MASK (bool), LIGHT_GRID (bool: the local lights come
// from the tile or cluster lists of bind group 3; otherwise every light),
// CLEARCOAT (bool: the material's KHR_materials_clearcoat coat is shaded),
// REACTIVE (bool: transparent surfaces also write their alpha to a second
// target, TAA's reactive mask, blended by max).
#include <common/mesh.wgsl>
#include <common/surface.wgsl>
#include <common/fog.wgsl>
#if LIGHT_GRID
#include <common/light_grid.wgsl>
#else
#include <common/lights_all.wgsl>
#endif

struct LitOut {
    @location(0) color: vec4f,
};

fn shade_fragment(in: VertexOut, front: bool, transparent: bool) -> vec4f {
    let m = sample_material(in.uv);
    let n = material_normal(in, front);
    let v = normalize(frame.camera_pos.xyz - in.world_pos);
    var s = make_surface(in.world_pos, n, v, m.base_color, m.metallic, m.roughness,
                         m.occlusion, m.emissive, m.alpha, m.dielectric_f0,
                         m.dielectric_f90);
#if CLEARCOAT
    let coat = sample_coat(in, front);
    s = with_coat(s, coat.factor, coat.roughness, coat.normal);
#endif
    let c = shade_surface(s, geometric_normal(in, front), in.clip.xy, transparent);
    return vec4f(c, m.alpha);
}

@fragment
fn fs_opaque(in: VertexOut, @builtin(front_facing) front: bool) -> LitOut {
    alpha_test(in.uv);
    var out: LitOut;
    out.color = vec4f(shade_fragment(in, front, false).rgb, 1.0);
    return out;
}

// Transparent surfaces: premultiplied output, blended over the opaque image
// (already fogged to its own depth). Fogging the surface's own colour to its
// distance makes the blend exact: T * c + a * fog + (1 - a) * fogged background.
fn shade_transparent(in: VertexOut, front: bool) -> vec4f {
    let c = shade_fragment(in, front, true);
    return vec4f(apply_fog(c.rgb, in.world_pos, in.clip.xy), c.a);
}

#if REACTIVE
struct TransparentOut {
    @location(0) color: vec4f,
    // how much this surface covers the pixel: the history behind it is not
    // where the motion vectors (the opaque surface's) say
    @location(1) reactive: vec4f,
};

@fragment
fn fs_transparent(in: VertexOut, @builtin(front_facing) front: bool) -> TransparentOut {
    let c = shade_transparent(in, front);
    var out: TransparentOut;
    out.color = vec4f(c.rgb * c.a, c.a);
    out.reactive = vec4f(c.a, 0.0, 0.0, c.a);
    return out;
}
#else
@fragment
fn fs_transparent(in: VertexOut, @builtin(front_facing) front: bool) -> LitOut {
    let c = shade_transparent(in, front);
    var out: LitOut;
    out.color = vec4f(c.rgb * c.a, c.a);
    return out;
}
#endif
