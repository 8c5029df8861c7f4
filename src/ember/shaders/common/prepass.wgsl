// Depth/normal prepass and shadow-caster fragments shared by every path.
// Template values: ALPHA_MASK (bool), WRITE_NORMALS (bool), ALPHA_COVERAGE
// (bool: MSAA's prepass of an alpha-masked material, whose pipeline sets the
// SAMPLES override to its samples a pixel).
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
#if ALPHA_COVERAGE
// Alpha to coverage, sharpened: the alpha's distance to the cutoff in
// screen pixels (over its screen-space rate, fwidth) gives the fraction of
// the pixel inside the mask's edge, which keeps that many of its samples, so
// the edge of a leaf or a fence is smooth at any distance instead of cut
// whole pixels at the cutoff (Golus, "Anti-aliased Alpha Test", 2017).
override SAMPLES: u32 = 4u;

@fragment
fn fs_prepass(in: VertexOut) -> @builtin(sample_mask) u32 {
    let a = material_alpha(in.uv) - material.alpha.x;
    let inside = clamp(a / max(fwidth(a), 1e-4) + 0.5, 0.0, 1.0);
    let n = u32(round(inside * f32(SAMPLES)));
    if (n == 0u) {
        discard;
    }
    return (1u << n) - 1u;
}
#else
@fragment
fn fs_prepass(in: VertexOut) {
    alpha_test(in.uv);
}
#endif
#endif
