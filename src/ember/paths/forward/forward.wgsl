// Forward path: every light for every shaded fragment (the brute-force
// baseline), after a depth/normal prepass so that each pixel is shaded once.
// Template values: ALPHA_MASK (bool).
#include <common/mesh.wgsl>
#include <common/lighting.wgsl>
#include <common/shadow.wgsl>

struct ForwardOut {
    @location(0) color: vec4f,
};

fn shade_fragment(in: VertexOut, front: bool) -> vec4f {
    let m = sample_material(in.uv);
    let n = material_normal(in, front);
    let v = normalize(frame.camera_pos.xyz - in.world_pos);
    let s = make_surface(in.world_pos, n, v, m.base_color, m.metallic, m.roughness,
                         m.occlusion, m.emissive, m.alpha);
    let shadow = sun_shadow(in.world_pos, geometric_normal(in, front));
    var c = shade_sun(s, shadow) + shade_all_lights(s) + shade_ambient(s) + s.emissive;
    return vec4f(c, m.alpha);
}

@fragment
fn fs_opaque(in: VertexOut, @builtin(front_facing) front: bool) -> ForwardOut {
    alpha_test(in.uv);
    var out: ForwardOut;
    out.color = vec4f(shade_fragment(in, front).rgb, 1.0);
    return out;
}

// Transparent surfaces: premultiplied output, blended over the opaque image.
@fragment
fn fs_transparent(in: VertexOut, @builtin(front_facing) front: bool) -> ForwardOut {
    let c = shade_fragment(in, front);
    var out: ForwardOut;
    out.color = vec4f(c.rgb * c.a, c.a);
    return out;
}
