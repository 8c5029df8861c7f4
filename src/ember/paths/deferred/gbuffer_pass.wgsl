// G-buffer pass of the deferred paths: the material inputs of the nearest
// opaque surface, packed by common/gbuffer.wgsl; depth is written here too.
// Template values: ALPHA_MASK (bool).
#include <common/mesh.wgsl>
#include <common/gbuffer.wgsl>

@fragment
fn fs_gbuffer(in: VertexOut, @builtin(front_facing) front: bool) -> GBufferOut {
    alpha_test(in.uv);
    let m = sample_material(in.uv);
    let n = material_normal(in, front);
    return gbuffer_encode(m.base_color, m.metallic, m.roughness, m.occlusion,
                          m.emissive, n, geometric_normal(in, front), m.dielectric_f0);
}
