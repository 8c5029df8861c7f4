// Low-discrepancy GGX sampling shared by the prefilter and the DFG table.
#include <common/brdf.wgsl>

fn hammersley(i: u32, n: u32) -> vec2f {
    // radical inverse in base 2 by reversing the bits
    return vec2f(f32(i) / f32(n), f32(reverseBits(i)) * 2.3283064365386963e-10);
}

// Half vector of a GGX sample, in the tangent frame of +Z (Walter et al. 2007,
// "Microfacet Models for Refraction through Rough Surfaces", eq. 35-36).
fn ggx_half_vector(xi: vec2f, a: f32) -> vec3f {
    let phi = 2.0 * PI * xi.x;
    let cos_t = sqrt((1.0 - xi.y) / (1.0 + (a * a - 1.0) * xi.y));
    let sin_t = sqrt(max(1.0 - cos_t * cos_t, 0.0));
    return vec3f(sin_t * cos(phi), sin_t * sin(phi), cos_t);
}
