// G-buffer pass of the deferred paths: the material inputs of the nearest
// opaque surface, packed by common/gbuffer.wgsl; depth is written here too.
// Template values: ALPHA_MASK (bool), CLEARCOAT (bool: the material's coat is
// sampled; otherwise its strength is written 0).
#include <common/mesh.wgsl>
#include <common/gbuffer.wgsl>

@fragment
fn fs_gbuffer(in: VertexOut, @builtin(front_facing) front: bool) -> GBufferOut {
    alpha_test(in.uv);
    let m = sample_material(in.uv);
    let n = material_normal(in, front);
    let gn = geometric_normal(in, front);
#if CLEARCOAT
    let coat = sample_coat(in, front);
#else
    let coat = CoatSample(0.0, 0.0, gn);
#endif
    return gbuffer_encode(m.base_color, m.metallic, m.roughness, m.occlusion,
                          m.emissive, n, gn, m.dielectric_f0, m.dielectric_f90,
                          coat.factor, coat.roughness, coat.normal);
}
