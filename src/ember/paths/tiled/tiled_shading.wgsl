// Tiled deferred shading: one compute workgroup per screen tile decodes the
// G-buffer of the tile's pixels and shades each with the unbounded lights and
// the tile's culled list ("Tiled Shading", Olsson & Assarsson, JGT 2011; the
// compute formulation of "DirectX 11 Rendering in Battlefield 3", Andersson,
// GDC 2011), through the surface shading every path shares. Pixels where
// nothing was drawn (depth 0) are left for the sky stage.
#include <common/surface.wgsl>
#include <common/light_grid.wgsl>
#include <common/gbuffer.wgsl>

// The G-buffer (ember.paths.deferred.gbuffer_bind_group_layout).
@group(1) @binding(0) var gb0: texture_2d<f32>;
@group(1) @binding(1) var gb1: texture_2d<u32>;
@group(1) @binding(2) var gb2: texture_2d<u32>;
@group(1) @binding(3) var gb3: texture_2d<f32>;
@group(1) @binding(4) var gb_depth: texture_depth_2d;

@group(2) @binding(0) var hdr_out: texture_storage_2d<rgba16float, write>;

const WG_SIDE = 16u;

@compute @workgroup_size(16, 16)
fn cs_shade(
    @builtin(workgroup_id) wg: vec3u,
    @builtin(local_invocation_id) lid: vec3u,
) {
    let size = vec2u(grid.tile.xy);
    let screen = vec2u(frame.viewport.xy);
    let origin = wg.xy * size;
    let end_px = min(origin + size, screen);
    for (var y = origin.y + lid.y; y < end_px.y; y += WG_SIDE) {
        for (var x = origin.x + lid.x; x < end_px.x; x += WG_SIDE) {
            let p = vec2u(x, y);
            let frag_xy = vec2f(p) + 0.5;
            let depth = textureLoad(gb_depth, p, 0);
            if (depth <= 0.0) {
                continue;
            }
            let g = GBufferTexels(textureLoad(gb0, p, 0), textureLoad(gb1, p, 0).xy,
                                  textureLoad(gb2, p, 0).xy, textureLoad(gb3, p, 0));
            let s = gbuffer_decode(g, depth, frag_xy);
            // The workgroup's tile is the fragment's cell (one slice).
            let c = shade_surface(s, gbuffer_geometric_normal(g.t2), frag_xy, false);
            textureStore(hdr_out, p, vec4f(c, 1.0));
        }
    }
}
