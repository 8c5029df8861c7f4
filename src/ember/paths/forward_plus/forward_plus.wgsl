// Forward+ path: after a depth prepass, screen tiles cull the bounded lights
// and each fragment shades only its tile's list ("Forward+: Bringing Deferred
// Lighting to the Next Level", Harada, McKee & Yang, Eurographics 2012), with
// the same surface, BRDF, shadow and ambient terms as the forward path.
// Template values: ALPHA_MASK (bool).
#include <common/mesh.wgsl>
#include <common/lighting.wgsl>
#include <common/shadow.wgsl>
#include <common/light_grid.wgsl>

struct ForwardPlusOut {
    @location(0) color: vec4f,
};

fn shade_fragment(in: VertexOut, front: bool, transparent: bool) -> vec4f {
    let m = sample_material(in.uv);
    let n = material_normal(in, front);
    let v = normalize(frame.camera_pos.xyz - in.world_pos);
    let s = make_surface(in.world_pos, n, v, m.base_color, m.metallic, m.roughness,
                         m.occlusion, m.emissive, m.alpha);
    let shadow = sun_shadow(in.world_pos, geometric_normal(in, front));
    let view_z = -(frame.view * vec4f(in.world_pos, 1.0)).z;
    let cell = light_cell(in.clip.xy, view_z, transparent);
    var c = shade_sun(s, shadow) + shade_grid_lights(s, cell) + shade_ambient(s)
        + s.emissive;
    return vec4f(c, m.alpha);
}

@fragment
fn fs_opaque(in: VertexOut, @builtin(front_facing) front: bool) -> ForwardPlusOut {
    alpha_test(in.uv);
    var out: ForwardPlusOut;
    out.color = vec4f(shade_fragment(in, front, false).rgb, 1.0);
    return out;
}

// Transparent surfaces: premultiplied output, blended over the opaque image,
// shaded from the tile's transparent list (lights in front of the opaque depth).
@fragment
fn fs_transparent(in: VertexOut, @builtin(front_facing) front: bool) -> ForwardPlusOut {
    let c = shade_fragment(in, front, true);
    var out: ForwardPlusOut;
    out.color = vec4f(c.rgb * c.a, c.a);
    return out;
}
