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
    let far = frame.inv_view_proj * vec4f(in.ndc, 1e-4, 1.0);
    let dir = normalize(far.xyz / far.w - frame.camera_pos.xyz);
    var c = sky_radiance(dir);
    if (frame.sun_dir.w > 0.5) {
        // A disc of about half a degree, with a soft rim.
        let cos_sun = dot(dir, frame.sun_dir.xyz);
        let disc = smoothstep(0.99996, 0.99999, cos_sun);
        c += frame.sun_color.rgb * disc * 20.0;
    }
    return vec4f(c, 1.0);
}
