// Equirectangular map -> cube face texels (mip 0 of the source chain).
// Each cube texel averages SS x SS bilinear reads of the equirect spread over
// the texel, about four reads per equirect texel along each axis, so that a
// map finer than the cube keeps its energy (a small, bright sun would
// otherwise be hit or missed by a single read).
#include "cube.wgsl"

const SS = {{SS}}u;

struct CubeParams {
    size: vec4u,     // face size, equirect width, equirect height, unused
};

@group(0) @binding(0) var equirect: texture_2d<f32>;
@group(0) @binding(1) var face_out: texture_storage_2d_array<rgba16float, write>;
@group(0) @binding(2) var<uniform> params: CubeParams;

fn equirect_bilinear(uv: vec2f) -> vec3f {
    let w = i32(params.size.y);
    let h = i32(params.size.z);
    // texel centres sit at (i + 0.5) / w: u wraps around, v stops at the poles
    let p = uv * vec2f(f32(w), f32(h)) - 0.5;
    let f = fract(p);
    let i0 = vec2i(floor(p));
    let x0 = ((i0.x % w) + w) % w;
    let x1 = (x0 + 1) % w;
    let y0 = clamp(i0.y, 0, h - 1);
    let y1 = clamp(i0.y + 1, 0, h - 1);
    let a = textureLoad(equirect, vec2i(x0, y0), 0).rgb;
    let b = textureLoad(equirect, vec2i(x1, y0), 0).rgb;
    let c = textureLoad(equirect, vec2i(x0, y1), 0).rgb;
    let d = textureLoad(equirect, vec2i(x1, y1), 0).rgb;
    return mix(mix(a, b, f.x), mix(c, d, f.x), f.y);
}

@compute @workgroup_size(8, 8, 1)
fn cs_main(@builtin(global_invocation_id) id: vec3u) {
    let size = params.size.x;
    if (id.x >= size || id.y >= size) {
        return;
    }
    var sum = vec3f(0.0);
    for (var j = 0u; j < SS; j++) {
        for (var i = 0u; i < SS; i++) {
            let o = (vec2f(f32(i), f32(j)) + 0.5) / f32(SS);
            let d = cube_direction(id.z, texel_st(id.xy, o, size));
            sum += equirect_bilinear(direction_to_equirect(d));
        }
    }
    textureStore(face_out, id.xy, id.z, vec4f(sum / f32(SS * SS), 1.0));
}
