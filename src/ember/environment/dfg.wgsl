// The DFG table of the split-sum approximation with multiple-scattering
// energy compensation ("Real Shading in Unreal Engine 4", Karis 2013;
// "A Multiple-Scattering Microfacet Model for Real-Time Image-based
// Lighting", Fdez-Aguera 2019; "Physically Based Rendering in Filament",
// sections 4.7.2 and 5.3.4.7). Texel (x, y) holds, for N.V = (x + 0.5) / size
// and perceptual roughness (y + 0.5) / size:
//   r = mean of Gv * Fc,  g = mean of Gv,
// over SAMPLES GGX-distributed half vectors, with Fc = (1 - V.H)^5 and
// Gv = V_smith(N.V, N.L) * 4 V.H N.L / N.H (the BRDF times N.L over the pdf
// of L, without D and F). Then the directional albedo with Schlick Fresnel is
// mix(r, g, f0) and 1 + f0 (1 / g - 1) compensates the energy that single
// scattering loses.
#include <common/brdf.wgsl>
#include "sampling.wgsl"

const SAMPLES = {{SAMPLES}}u;

@group(0) @binding(0) var dst: texture_storage_2d<rgba16float, write>;

@compute @workgroup_size(8, 8, 1)
fn cs_main(@builtin(global_invocation_id) id: vec3u) {
    let size = textureDimensions(dst);
    if (id.x >= size.x || id.y >= size.y) {
        return;
    }
    let nov = (f32(id.x) + 0.5) / f32(size.x);
    let roughness = (f32(id.y) + 0.5) / f32(size.y);
    let a = roughness * roughness;
    let v = vec3f(sqrt(1.0 - nov * nov), 0.0, nov);
    var r = 0.0;
    var g = 0.0;
    for (var i = 0u; i < SAMPLES; i++) {
        let h = ggx_half_vector(hammersley(i, SAMPLES), a);
        let voh = dot(v, h);
        let l = 2.0 * voh * h - v;
        let nol = l.z;
        let noh = h.z;
        if (nol > 0.0 && voh > 0.0) {
            let gv = v_smith_ggx_correlated(nov, nol, a) * 4.0 * voh * nol / noh;
            let fc = pow(1.0 - voh, 5.0);
            r += gv * fc;
            g += gv;
        }
    }
    let n = f32(SAMPLES);
    textureStore(dst, id.xy, vec4f(r / n, g / n, 0.0, 1.0));
}
