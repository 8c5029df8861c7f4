// Depth/normal prepass and shadow-caster fragments shared by every path.
// Template values: ALPHA_MASK (bool), WRITE_NORMALS (bool).
#include <common/mesh.wgsl>

#if WRITE_NORMALS
struct PrepassOut {
    @location(0) normal: vec4f,  // world-space shading normal, w: perceptual roughness
};

@fragment
fn fs_prepass(in: VertexOut, @builtin(front_facing) front: bool) -> PrepassOut {
    alpha_test(in.uv);
    var out: PrepassOut;
    let mr = texture_grad(metallic_roughness_tex, metallic_roughness_smp, in.uv,
                          dpdxFine(in.uv), dpdyFine(in.uv), 1u);
    out.normal = vec4f(material_normal(in, front), material.params.y * mr.g);
    return out;
}
#else
@fragment
fn fs_prepass(in: VertexOut) {
    alpha_test(in.uv);
}
#endif
