// The baked ambient occlusion term of each opaque surface, for the `ao`
// output: the material's occlusion texture times its strength, as
// common/mesh.wgsl's sample_material_grad computes MaterialSample.occlusion.
// Template values: ALPHA_MASK (bool) selects the cut-out variant.
#include <common/mesh.wgsl>

@fragment
fn fs_baked_ao(in: VertexOut) -> @location(0) vec4f {
    alpha_test(in.uv);
    let ao = texture_grad(occlusion_tex, occlusion_smp, in.uv, dpdxFine(in.uv),
                          dpdyFine(in.uv), 3u).r;
    return vec4f(1.0 + material.params.w * (ao - 1.0), 0.0, 0.0, 1.0);
}
