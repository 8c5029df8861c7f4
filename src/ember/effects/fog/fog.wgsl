// The fog pass of the before-transparent stage: each pixel's opaque surface
// (or, where the depth holds the far plane, the sky at the fog's sky
// distance) fogged by common/fog.wgsl: analytic fog's closed forms or the
// volumetric fog's integrated grid. The pass writes the in-scattered light
// and the transmittance; the blend (one, src-alpha) does colour *
// transmittance + light in place, so the HDR colour is not read.
// Template values: MSAA (bool: the colour and depth are multisampled; the
// shader runs per sample), VOLUMETRIC (bool: read the froxels' integration,
// else evaluate depth or height fog), and common/lighting.wgsl's (IBL, CLEARCOAT,
// AO_MULTI_BOUNCE, AO_BENT).
#include <common/fog.wgsl>
#include <common/fullscreen.wgsl>

#if MSAA
@group(1) @binding(0) var scene_depth: texture_depth_multisampled_2d;
#else
@group(1) @binding(0) var scene_depth: texture_depth_2d;
#endif

fn fog_at(pixel: vec2f, z: f32) -> vec4f {
    let uv = pixel * frame.viewport.zw;
    let ndc = uv_to_ndc(uv);
    var dir: vec3f;
    var dist: f32;
    var depth: f32;
    if (z <= 0.0) {
        // The sky: reversed Z's far plane (at infinity) holds nothing.
        dir = view_ray(ndc);
        dist = frame.fog_extra.y;
        depth = 1e30;
    } else {
        let h = frame.inv_view_proj * vec4f(ndc, z, 1.0);
        let to_p = h.xyz / h.w - frame.camera_pos.xyz;
        dist = length(to_p);
        dir = to_p / max(dist, 1e-6);
        depth = dot(to_p, fog_forward());
    }
    // One kind a view: the integrated froxels, or the closed forms (what
    // common/fog.wgsl's fog_transfer combines for the transparent surfaces).
#if VOLUMETRIC
    return fog_volume_at(uv, depth);
#else
    return fog_analytic(dir, dist);
#endif
}

#if MSAA
@fragment
fn fs_fog(in: FullscreenOut, @builtin(sample_index) s: u32) -> @location(0) vec4f {
    return fog_at(in.position.xy, textureLoad(scene_depth, vec2i(in.position.xy), i32(s)));
}
#else
@fragment
fn fs_fog(in: FullscreenOut) -> @location(0) vec4f {
    return fog_at(in.position.xy, textureLoad(scene_depth, vec2i(in.position.xy), 0));
}
#endif
