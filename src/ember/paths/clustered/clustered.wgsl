// Clustered forward shading: each fragment loops over the unbounded lights and
// the bounded lights of its froxel only ("Clustered Deferred and Forward
// Shading", Olsson, Billeter & Assarsson, HPG 2012; "Practical Clustered
// Shading", Persson, 2013). The surface, BRDF, shadow and ambient terms are the
// forward path's (paths/forward/forward.wgsl), so that the two agree.
// Template values: ALPHA_MASK (bool).
#include <common/mesh.wgsl>
#include <common/light_grid.wgsl>
#include <common/shadow.wgsl>

struct ClusteredOut {
    @location(0) color: vec4f,
};

fn shade_fragment(in: VertexOut, front: bool) -> vec4f {
    let m = sample_material(in.uv);
    let n = material_normal(in, front);
    let v = normalize(frame.camera_pos.xyz - in.world_pos);
    let s = make_surface(in.world_pos, n, v, m.base_color, m.metallic, m.roughness,
                         m.occlusion, m.emissive, m.alpha);
    let shadow = sun_shadow(in.world_pos, geometric_normal(in, front));
    // The froxel lists cover every depth, so blended surfaces use them too.
    let view_z = -(frame.view * vec4f(in.world_pos, 1.0)).z;
    let cell = light_cell(in.clip.xy, view_z, false);
    var c = shade_sun(s, shadow) + shade_grid_lights(s, cell) + shade_ambient(s)
        + s.emissive;
    return vec4f(c, m.alpha);
}

@fragment
fn fs_opaque(in: VertexOut, @builtin(front_facing) front: bool) -> ClusteredOut {
    alpha_test(in.uv);
    var out: ClusteredOut;
    out.color = vec4f(shade_fragment(in, front).rgb, 1.0);
    return out;
}

// Transparent surfaces: premultiplied output, blended over the opaque image.
@fragment
fn fs_transparent(in: VertexOut, @builtin(front_facing) front: bool) -> ClusteredOut {
    let c = shade_fragment(in, front);
    var out: ClusteredOut;
    out.color = vec4f(c.rgb * c.a, c.a);
    return out;
}
