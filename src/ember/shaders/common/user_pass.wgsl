// What ember puts before a user's pass (group 0); the user's WGSL follows it.
//   frame     the frame's uniforms (common/frame_types.wgsl): matrices, camera,
//             viewport, jitter, frame index (frame.counts.z) and time
//   params    the pass's settings, one member per field of its dataclass
//   pass_info size of the output (w, h, 1/w, 1/h) and whether history is valid
//   smp       a linear, clamp-to-edge sampler
// and the inputs the pass declares, each with its helpers. Template values say
// which inputs are bound; PARAMS is the Params struct.
#include <common/frame_types.wgsl>
#include <common/color.wgsl>
#if FRAGMENT
#include <common/fullscreen.wgsl>
#endif

{{PARAMS}}

struct PassInfo {
    size: vec4f,   // the output's width, height, 1/width, 1/height
    flags: vec4u,  // x: 1 when `history` holds the previous frame's output
};

@group(0) @binding(0) var<uniform> frame: FrameUniforms;
@group(0) @binding(1) var<uniform> params: Params;
@group(0) @binding(2) var<uniform> pass_info: PassInfo;
@group(0) @binding(3) var smp: sampler;

fn clamp_pixel(p: vec2i, size: vec2u) -> vec2i {
    return clamp(p, vec2i(0), vec2i(size) - 1);
}

#if COLOR
// The colour at this point of the frame: scene-linear HDR before the display
// transform, display-referred (sRGB-encoded) after it.
@group(0) @binding(4) var color: texture_2d<f32>;
fn sample_color(uv: vec2f) -> vec4f {
    return textureSampleLevel(color, smp, uv, 0.0);
}
fn load_color(p: vec2i) -> vec4f {
    return textureLoad(color, clamp_pixel(p, textureDimensions(color)), 0);
}
#endif
#if DEPTH
// Reversed-Z depth (1 near, 0 where nothing was drawn).
@group(0) @binding(5) var depth: texture_depth_2d;
fn load_depth(p: vec2i) -> f32 {
    return textureLoad(depth, clamp_pixel(p, textureDimensions(depth)), 0);
}
// View distance along -Z in metres; 3e38 where nothing was drawn (whether the
// camera's far plane is finite or not).
fn linear_depth(p: vec2i) -> f32 {
    let z = load_depth(p);
    if (z <= 0.0) {
        return 3.0e38;
    }
    // Reversed Z: z = (m22 * vz + m23) / -vz for view-space depth vz < 0.
    return frame.proj[3][2] / (z + frame.proj[2][2]);
}
#endif
#if NORMALS
// World-space shading normal (xyz) and perceptual roughness (w); 0 where
// nothing was drawn.
@group(0) @binding(6) var normals: texture_2d<f32>;
fn load_normal(p: vec2i) -> vec4f {
    return textureLoad(normals, clamp_pixel(p, textureDimensions(normals)), 0);
}
#endif
#if AO
// Ambient occlusion, 1 = open.
@group(0) @binding(7) var ao: texture_2d<f32>;
fn sample_ao(uv: vec2f) -> f32 {
    return textureSampleLevel(ao, smp, uv, 0.0).r;
}
#endif
#if MOTION
// Screen motion in uv units: this frame's uv minus the previous frame's.
@group(0) @binding(8) var motion: texture_2d<f32>;
fn load_motion(p: vec2i) -> vec2f {
    return textureLoad(motion, clamp_pixel(p, textureDimensions(motion)), 0).xy;
}
#endif
#if HISTORY
// This pass's own output of the previous frame (valid when
// pass_info.flags.x == 1u; zero before the first frame).
@group(0) @binding(9) var history: texture_2d<f32>;
fn sample_history(uv: vec2f) -> vec4f {
    return textureSampleLevel(history, smp, uv, 0.0);
}
#endif
#if COMPUTE
@group(0) @binding(10) var output: texture_storage_2d<{{OUTPUT_FORMAT}}, write>;
#endif
