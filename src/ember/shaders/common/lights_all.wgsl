// The local lights of common/surface.wgsl without a light grid: every light in
// the list for every fragment (the forward and deferred paths' brute force).
#include <common/lighting.wgsl>

fn shade_local_lights(s: Surface, frag_xy: vec2f, transparent: bool) -> vec3f {
    var sum = vec3f(0.0);
    // Bounded by the list's length too, so the loop's end is no uniform alone
    // (see common/light_grid.wgsl).
    let n = min(frame.counts.x, arrayLength(&lights));
    for (var i = 0u; i < n; i++) {
        sum += shade_light(s, lights[i]);
    }
    return sum;
}
