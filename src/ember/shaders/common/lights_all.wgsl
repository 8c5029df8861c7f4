// The local lights of common/surface.wgsl without a light grid: every light in
// the list for every fragment (the forward and deferred paths' brute force).
#include <common/lighting.wgsl>

fn shade_local_lights(s: Surface, frag_xy: vec2f, transparent: bool) -> vec3f {
    var sum = vec3f(0.0);
    let n = frame.counts.x;
    for (var i = 0u; i < n; i++) {
        sum += shade_light(s, lights[i]);
    }
    return sum;
}
