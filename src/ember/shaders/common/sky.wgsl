// Sky background: the same hemisphere the ambient term integrates, plus a sun
// disc, drawn at the far plane (reversed Z: depth 0) where nothing was drawn.
#include <common/lighting.wgsl>

struct SkyOut {
    @builtin(position) @invariant position: vec4f,
    @location(0) ndc: vec2f,
};

@vertex
fn vs_sky(@builtin(vertex_index) i: u32) -> SkyOut {
    let p = vec2f(f32((i << 1u) & 2u), f32(i & 2u)) * 2.0 - 1.0;
    var out: SkyOut;
    out.position = vec4f(p, 0.0, 1.0);
    out.ndc = p;
    return out;
}

@fragment
fn fs_sky(in: SkyOut) -> @location(0) vec4f {
    return vec4f(sky_background(in.ndc), 1.0);
}
