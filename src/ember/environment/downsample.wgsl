// One mip of the source chain from the one above: each texel is the mean of
// the 2 x 2 texels it covers, weighted by their solid angles so that the
// chain keeps the map's energy on every level.
#include "cube.wgsl"

@group(0) @binding(0) var src: texture_2d_array<f32>;
@group(0) @binding(1) var dst: texture_storage_2d_array<rgba16float, write>;

@compute @workgroup_size(8, 8, 1)
fn cs_main(@builtin(global_invocation_id) id: vec3u) {
    let size = textureDimensions(dst).x;
    if (id.x >= size || id.y >= size) {
        return;
    }
    var sum = vec3f(0.0);
    var weight = 0.0;
    for (var j = 0u; j < 2u; j++) {
        for (var i = 0u; i < 2u; i++) {
            let xy = id.xy * 2u + vec2u(i, j);
            let w = texel_solid_angle(xy, size * 2u);
            sum += w * textureLoad(src, xy, id.z, 0).rgb;
            weight += w;
        }
    }
    textureStore(dst, id.xy, id.z, vec4f(sum / weight, 1.0));
}
