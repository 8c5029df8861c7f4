// FFT convolution bloom, the passes around the transforms: pack the bright
// image into a zero-padded complex buffer, multiply by the kernel's spectrum
// (convolution theorem), and resolve the real part into a texture.
#include <common/color.wgsl>
#include <common/frame_types.wgsl>
#include "bright.wgsl"

struct C3 {
    r: vec2f,
    g: vec2f,
    b: vec2f,
};

struct FftParams {
    size: vec4u,    // x, y: bright image size; z, w: padded FFT size
    scale: vec4u,   // x: source pixels per bright pixel along each axis
    bright: vec4f,  // x: threshold, y: knee width
};

@group(0) @binding(0) var src: texture_2d<f32>;
@group(0) @binding(1) var<storage, read_write> data: array<C3>;
@group(0) @binding(2) var<uniform> params: FftParams;
@group(0) @binding(3) var<storage, read> spectrum: array<C3>;
@group(0) @binding(4) var dst: texture_storage_2d<{{FORMAT}}, write>;
// cs_pack's: the pre-exposure the HDR colour holds (camera_pos.w), which
// exposes the threshold (in scene units) with it.
@group(0) @binding(5) var<uniform> frame: FrameUniforms;

fn bright_pass(c: vec3f) -> vec3f {
    let pre = frame.camera_pos.w;
    return soft_threshold(c, params.bright.x * pre, params.bright.y * pre);
}

@compute @workgroup_size(8, 8)
fn cs_pack(@builtin(global_invocation_id) gid: vec3u) {
    if (gid.x >= params.size.z || gid.y >= params.size.w) {
        return;
    }
    var v = vec3f(0.0);
    if (gid.x < params.size.x && gid.y < params.size.y) {
        let s = i32(params.scale.x);
        let base = vec2i(gid.xy) * s;
        let last = vec2i(textureDimensions(src)) - 1;
        var acc = vec3f(0.0);
        for (var y = 0; y < s; y++) {
            for (var x = 0; x < s; x++) {
                acc += textureLoad(src, min(base + vec2i(x, y), last), 0).rgb;
            }
        }
        v = bright_pass(acc / f32(s * s));
    }
    let i = gid.y * params.size.z + gid.x;
    data[i] = C3(vec2f(v.r, 0.0), vec2f(v.g, 0.0), vec2f(v.b, 0.0));
}

fn cmul(a: vec2f, b: vec2f) -> vec2f {
    return vec2f(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x);
}

@compute @workgroup_size(256)
fn cs_multiply(@builtin(global_invocation_id) gid: vec3u) {
    let i = gid.x;
    if (i >= params.size.z * params.size.w) {
        return;
    }
    let a = data[i];
    let k = spectrum[i];
    data[i] = C3(cmul(a.r, k.r), cmul(a.g, k.g), cmul(a.b, k.b));
}

@compute @workgroup_size(8, 8)
fn cs_resolve(@builtin(global_invocation_id) gid: vec3u) {
    if (gid.x >= params.size.x || gid.y >= params.size.y) {
        return;
    }
    let c = data[gid.y * params.size.z + gid.x];
    textureStore(dst, vec2i(gid.xy), vec4f(max(vec3f(c.r.x, c.g.x, c.b.x), vec3f(0.0)), 1.0));
}
