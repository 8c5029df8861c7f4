// Irradiance cube: E(n) / pi, the cosine-weighted integral of the radiance over
// the hemisphere around n divided by pi, so a Lambert surface of albedo rho
// reflects rho * texel. Brute force over every texel of one mip of the source
// chain (SRC texels a face side), each weighted by its exact solid angle.
#include "cube.wgsl"

const SRC = {{SRC}}u;

@group(0) @binding(0) var src: texture_2d_array<f32>;
@group(0) @binding(1) var dst: texture_storage_2d_array<rgba16float, write>;

@compute @workgroup_size(8, 8, 1)
fn cs_main(@builtin(global_invocation_id) id: vec3u) {
    let size = textureDimensions(dst).x;
    if (id.x >= size || id.y >= size) {
        return;
    }
    let n = normalize(cube_direction(id.z, texel_st(id.xy, vec2f(0.5), size)));
    var sum = vec3f(0.0);
    for (var face = 0u; face < 6u; face++) {
        for (var y = 0u; y < SRC; y++) {
            for (var x = 0u; x < SRC; x++) {
                let xy = vec2u(x, y);
                let d = normalize(cube_direction(face, texel_st(xy, vec2f(0.5), SRC)));
                let c = dot(n, d);
                if (c > 0.0) {
                    let w = c * texel_solid_angle(xy, SRC);
                    sum += w * textureLoad(src, xy, face, 0).rgb;
                }
            }
        }
    }
    textureStore(dst, id.xy, id.z, vec4f(sum / ENV_PI, 1.0));
}
