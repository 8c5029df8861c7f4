// Depth of field, pass 1 (full resolution): the signed circle of confusion.
//
// Thin lens of focal length f focused at S with aperture diameter A = f / N:
// a point at view distance z images as a disk of diameter
//     c = A * f * |z - S| / (z * (S - f))   on the sensor,
// so c = k * (1 - S / z) signed (near < 0 < far) with k = f^2 / (N (S - f)),
// the CoC of a point at infinity. f follows from the vertical field of view
// and the sensor height h: f = h / (2 tan(yfov / 2)) = h * proj[1][1] / 2;
// in pixels c_px = c / h * image_height. 1 / z comes straight from the
// reversed-Z depth, 1 / z = (depth + proj[2][2]) / proj[3][2], and is 0 where
// nothing was drawn (depth 0: the sky, infinitely far).
#include <common/frame_types.wgsl>
#include <common/fullscreen.wgsl>
#include "common.wgsl"

@group(0) @binding(0) var<uniform> params: DofParams;
@group(0) @binding(1) var<uniform> frame: FrameUniforms;
@group(0) @binding(2) var depth_tex: texture_depth_2d;

fn signed_coc(depth: f32) -> f32 {
    var inv_z = 0.0;
    if depth > 0.0 {
        inv_z = (depth + frame.proj[2][2]) / frame.proj[3][2];
    }
    let n = params.lens.x;
    let s = params.lens.y;
    let sensor = params.lens.z;
    let focal = 0.5 * sensor * frame.proj[1][1];
    let k = focal * focal / (n * max(s - focal, 1e-4));
    let c = k * (1.0 - s * inv_z) / sensor * params.image.y;
    return clamp(c, -params.lens.w, params.lens.w);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let dims = vec2i(textureDimensions(depth_tex));
    let q = min(p * dims / vec2i(params.image.xy), dims - 1);
    return vec4f(signed_coc(textureLoad(depth_tex, q, 0)), 0.0, 0.0, 1.0);
}
