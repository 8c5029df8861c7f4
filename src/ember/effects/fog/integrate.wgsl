// Volumetric fog, pass 2 of 2: each column of froxels integrated front to
// back along its view ray, with the energy-conserving step of Hillaire
// ("Physically Based and Unified Volumetric Rendering in Frostbite",
// SIGGRAPH 2015): over a slice of length l, extinction sigma_t and
// in-scattered radiance per metre S, the light added is
// T * S * (1 - exp(-sigma_t * l)) / sigma_t (the slice's own extinction
// applied to its own light), and T falls by exp(-sigma_t * l). Texel k holds
// the light and transmittance from the camera to slice k's far end
// (common/fog.wgsl reads it).
#include <common/fog.wgsl>

@group(1) @binding(0) var scatter: texture_3d<f32>;
@group(1) @binding(1) var integrated: texture_storage_3d<rgba16float, write>;

@compute @workgroup_size(8, 8, 1)
fn cs_integrate(@builtin(global_invocation_id) id: vec3u) {
    let dims = textureDimensions(integrated);
    if (any(id.xy >= dims.xy)) {
        return;
    }
    let uv = (vec2f(id.xy) + 0.5) / vec2f(dims.xy);
    let dir = view_ray(uv_to_ndc(uv));
    // Metres along the ray per metre of view depth.
    let stretch = 1.0 / max(dot(dir, fog_forward()), 1e-4);
    var light = vec3f(0.0);
    var t = 1.0;
    var d0 = 0.0;
    for (var k = 0u; k < dims.z; k++) {
        let d1 = fog_slice_depth(f32(k) + 1.0);
        let len = (d1 - d0) * stretch;
        let v = textureLoad(scatter, vec3i(vec2i(id.xy), i32(k)), 0);
        let x = v.a * len;
        light += t * v.rgb * (len * fog_one_minus_exp_over(x));
        t *= exp(-x);
        textureStore(integrated, vec3i(vec2i(id.xy), i32(k)), vec4f(light, t));
        d0 = d1;
    }
}
