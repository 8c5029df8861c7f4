// Deferred lighting resolve: one full-screen pass that decodes the G-buffer and
// shades every covered pixel with every light (the brute-force deferred
// baseline of "Deferred Shading", Hargreaves and Harris, NVIDIA 2004) through
// the surface shading every path shares. The pass's read-only depth attachment
// (the G-buffer depth) rejects sky pixels before shading: the triangle lies on
// the far plane (reversed Z 0) and passes only in front of it.
#include <common/fullscreen.wgsl>
#include <common/surface.wgsl>
#include <common/lights_all.wgsl>
#include <common/gbuffer.wgsl>
#include "gbuffer_textures.wgsl"

@fragment
fn fs_resolve(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let g = gbuffer_load(p);
    let s = gbuffer_decode(g, textureLoad(gb_depth, p, 0), in.position.xy);
    let c = shade_surface(s, gbuffer_geometric_normal(g.t2), in.position.xy, false);
    return vec4f(c, 1.0);
}
