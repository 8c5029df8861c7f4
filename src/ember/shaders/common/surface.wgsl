// The one surface-shading function of every rendering path: the sun with its
// shadow, the local lights, the ambient term attenuated by material and
// screen-space occlusion, and emission. Each path only finds the surface (from
// a rasterized mesh, a G-buffer or a visibility ID); what it reflects is
// computed here, so that the paths agree.
// The including shader picks where the local lights come from by including one
// of common/light_grid.wgsl (the tile or cluster lists of bind group 3) and
// common/lights_all.wgsl (every light), which define shade_local_lights.
// Completed by: common/lights_all.wgsl
#include <common/lighting.wgsl>
#include <common/shadow.wgsl>

// Screen-space ambient occlusion (1 = open), written by the screen-space stage
// at any resolution: the pixel's texel is found by scaling its coordinates.
@group(0) @binding(4) var ao_map: texture_2d<f32>;

fn screen_ao_texel(frag_xy: vec2f) -> vec4f {
    let dims = textureDimensions(ao_map);
    let p = min(vec2u(frag_xy * vec2f(dims) * frame.viewport.zw), dims - 1u);
    return textureLoad(ao_map, p, 0);
}

fn screen_ao(frag_xy: vec2f) -> f32 {
    return screen_ao_texel(frag_xy).r;
}

// Outgoing radiance toward the eye of surface `s` seen at pixel `frag_xy`.
// `geometric_normal` (the interpolated vertex normal) offsets the shadow
// lookup. Transparent surfaces are not in the opaque depth that screen-space
// occlusion measures, so they take none.
fn shade_surface(s_in: Surface, geometric_normal: vec3f, frag_xy: vec2f,
                 transparent: bool) -> vec3f {
    var s = s_in;
    if (!transparent) {
        let t = screen_ao_texel(frag_xy);
        s.occlusion = s.occlusion * t.r;
        if (AO_HAS_BENT) {
            // GTAO's bent normal (the AO buffer holds it in gba), blurred as
            // a vector: unit again, or none where it vanished
            let bl = length(t.gba);
            s.bent_normal = select(vec3f(0.0), t.gba / max(bl, 1e-6), bl > 0.5);
        }
    }
    let shadow = sun_shadow(s.position, geometric_normal);
    local_shadow_normal = geometric_normal;
    // Emission lies under the coat too (KHR_materials_clearcoat); coat_transmit
    // is 1 without one.
    let color = shade_sun(s, shadow) + shade_local_lights(s, frag_xy, transparent)
        + shade_ambient(s) + s.emissive * s.coat_transmit;
    // Pre-exposed: the HDR targets hold radiance times the view's fixed
    // exposure (frame.camera_pos.w), so physical units fit half floats.
    return color * shadow_cascade_tint(s.position) * frame.camera_pos.w;
}
