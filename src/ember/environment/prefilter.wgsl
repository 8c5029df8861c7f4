// GGX prefiltered radiance for one mip of the radiance cube.
//
// Split-sum approximation with N = V = R ("Real Shading in Unreal Engine 4",
// Karis 2013): each texel is the NoL-weighted mean of the radiance over
// SAMPLES GGX-distributed directions around its own direction. Filtered
// importance sampling ("GPU-Based Importance Sampling", Colbert and Krivanek,
// GPU Gems 3 ch. 20, 2007): each sample reads the source chain at the mip whose
// texel solid angle matches the solid angle the sample stands for,
// lod = 0.5 log2(omega_s / omega_p) + bias, so that few samples give a smooth
// result instead of aliasing.
#include "cube.wgsl"
#include <common/brdf.wgsl>
#include "sampling.wgsl"

const SAMPLES = {{SAMPLES}}u;

struct PrefilterParams {
    // perceptual roughness, solid angle of a mip-0 source texel, lod bias, last
    // source mip
    lobe: vec4f,
    // x: the cube face of the dispatch's first layer (a filter split into one
    // dispatch per face to show its progress)
    face: vec4u,
};

@group(0) @binding(0) var src: texture_cube<f32>;
@group(0) @binding(1) var src_sampler: sampler;
@group(0) @binding(2) var dst: texture_storage_2d_array<rgba16float, write>;
@group(0) @binding(3) var<uniform> params: PrefilterParams;

@compute @workgroup_size(8, 8, 1)
fn cs_main(@builtin(global_invocation_id) id: vec3u) {
    let size = textureDimensions(dst).x;
    if (id.x >= size || id.y >= size) {
        return;
    }
    let face = id.z + params.face.x;
    let n = normalize(cube_direction(face, texel_st(id.xy, vec2f(0.5), size)));
    let up = select(vec3f(0.0, 0.0, 1.0), vec3f(1.0, 0.0, 0.0), abs(n.z) > 0.999);
    let tx = normalize(cross(up, n));
    let ty = cross(n, tx);
    let roughness = params.lobe.x;
    let a = roughness * roughness;
    let omega_p = params.lobe.y;
    var sum = vec3f(0.0);
    var weight = 0.0;
    for (var i = 0u; i < SAMPLES; i++) {
        let ht = ggx_half_vector(hammersley(i, SAMPLES), a);
        let h = tx * ht.x + ty * ht.y + n * ht.z;
        let noh = ht.z;
        let l = 2.0 * noh * h - n;
        let nol = dot(n, l);
        if (nol > 0.0) {
            // pdf of l: D(h) NoH / (4 VoH), and VoH = NoH when V = N
            let pdf = d_ggx(noh, a) * 0.25;
            let omega_s = 1.0 / (f32(SAMPLES) * pdf + 1e-6);
            let lod = clamp(0.5 * log2(omega_s / omega_p) + params.lobe.z, 0.0,
                            params.lobe.w);
            sum += textureSampleLevel(src, src_sampler, l, lod).rgb * nol;
            weight += nol;
        }
    }
    textureStore(dst, id.xy, face, vec4f(sum / max(weight, 1e-6), 1.0));
}
