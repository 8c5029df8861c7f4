// Mesh vertex input, per-instance transforms (group 2) and the glTF
// metallic-roughness material (group 1), shared by every pass that draws meshes.
// Template values: ALPHA_MASK (bool) selects the cut-out variant.
#include <common/frame.wgsl>
#include <common/color.wgsl>

// One drawn instance (Python: ember.paths.scene_gpu.INSTANCE).
struct Instance {
    model: mat4x4f,
    normal0: vec4f,  // rows of the inverse-transpose of the model's 3x3;
                     // normal0.w: -1 when the model mirrors (det < 0), else 1
    normal1: vec4f,
    normal2: vec4f,
    prev_model: mat4x4f,  // the model matrix of the previous frame (motion)
};

@group(2) @binding(0) var<storage, read> instances: array<Instance>;
// Visible instances of this frame, grouped per draw; instance_index indexes it.
@group(2) @binding(1) var<storage, read> visible: array<u32>;

struct MaterialUniforms {
    base_color: vec4f,
    emissive: vec4f,        // rgb: factor * strength; w: dielectric F0 from the
                            // ior (KHR_materials_ior)
    params: vec4f,          // metallic, roughness, normal scale, occlusion strength
    alpha: vec4f,           // x: cutoff, y: 1 for BLEND, z: 1 when double-sided,
                            // w: bit mask of the texture slots (bit i: binding i + 1)
                            //    that the *_grad functions filter anisotropically
    specular: vec4f,        // KHR_materials_specular: rgb colour factor, w factor
    clearcoat: vec4f,       // KHR_materials_clearcoat: factor, roughness, normal scale
    // Per texture slot i, rows 2i and 2i + 1 of the KHR_texture_transform
    // affine map (xyz); row 2i's w picks the UV set (0: TEXCOORD_0, 1: _1).
    uv_transform: array<vec4f, 20>,
};

@group(1) @binding(0) var<uniform> material: MaterialUniforms;
@group(1) @binding(1) var base_color_tex: texture_2d<f32>;
@group(1) @binding(2) var metallic_roughness_tex: texture_2d<f32>;
@group(1) @binding(3) var normal_tex: texture_2d<f32>;
@group(1) @binding(4) var occlusion_tex: texture_2d<f32>;
@group(1) @binding(5) var emissive_tex: texture_2d<f32>;
@group(1) @binding(6) var base_color_smp: sampler;
@group(1) @binding(7) var metallic_roughness_smp: sampler;
@group(1) @binding(8) var normal_smp: sampler;
@group(1) @binding(9) var occlusion_smp: sampler;
@group(1) @binding(10) var emissive_smp: sampler;
// Slots 5-9 (ember.paths.scene_gpu.MATERIAL_SLOTS): KHR_materials_specular's
// strength (A) and colour (sRGB RGB), KHR_materials_clearcoat's strength (R),
// roughness (G) and normal map.
@group(1) @binding(11) var specular_tex: texture_2d<f32>;
@group(1) @binding(12) var specular_color_tex: texture_2d<f32>;
@group(1) @binding(13) var clearcoat_tex: texture_2d<f32>;
@group(1) @binding(14) var clearcoat_roughness_tex: texture_2d<f32>;
@group(1) @binding(15) var clearcoat_normal_tex: texture_2d<f32>;
@group(1) @binding(16) var specular_smp: sampler;
@group(1) @binding(17) var specular_color_smp: sampler;
@group(1) @binding(18) var clearcoat_smp: sampler;
@group(1) @binding(19) var clearcoat_roughness_smp: sampler;
@group(1) @binding(20) var clearcoat_normal_smp: sampler;

struct VertexIn {
    @location(0) position: vec3f,
    @location(1) normal: vec3f,
    @location(2) tangent: vec4f,
    @location(3) uv: vec4f,  // xy: TEXCOORD_0, zw: TEXCOORD_1
};

struct VertexOut {
    @builtin(position) @invariant clip: vec4f,
    @location(0) world_pos: vec3f,
    @location(1) normal: vec3f,
    @location(2) tangent: vec4f,
    @location(3) uv: vec4f,
};

fn transform_vertex(v: VertexIn, instance_index: u32, view_proj: mat4x4f) -> VertexOut {
    let inst = instances[visible[instance_index]];
    let world = inst.model * vec4f(v.position, 1.0);
    let nm = mat3x3f(inst.normal0.xyz, inst.normal1.xyz, inst.normal2.xyz);
    var out: VertexOut;
    out.clip = view_proj * world;
    out.world_pos = world.xyz;
    // nm holds rows; v * nm multiplies by the transpose, i.e. the normal matrix.
    out.normal = v.normal * nm;
    // normal0.w is -1 for mirroring transforms, whose bitangent flips.
    out.tangent = vec4f((inst.model * vec4f(v.tangent.xyz, 0.0)).xyz,
                        v.tangent.w * inst.normal0.w);
    out.uv = v.uv;
    return out;
}

@vertex
fn vs_main(v: VertexIn, @builtin(instance_index) ii: u32) -> VertexOut {
    return transform_vertex(v, ii, frame.view_proj);
}

// The shadow casters, one entry point a cascade (a layer of the shadow map).
@vertex
fn vs_shadow(v: VertexIn, @builtin(instance_index) ii: u32) -> VertexOut {
    return transform_vertex(v, ii, frame.shadow_cascades[0]);
}

@vertex
fn vs_shadow1(v: VertexIn, @builtin(instance_index) ii: u32) -> VertexOut {
    return transform_vertex(v, ii, frame.shadow_cascades[1]);
}

@vertex
fn vs_shadow2(v: VertexIn, @builtin(instance_index) ii: u32) -> VertexOut {
    return transform_vertex(v, ii, frame.shadow_cascades[2]);
}

@vertex
fn vs_shadow3(v: VertexIn, @builtin(instance_index) ii: u32) -> VertexOut {
    return transform_vertex(v, ii, frame.shadow_cascades[3]);
}

// Every material texture is read through texture_grad, with the uv derivatives
// per pixel: the rasterized passes take them from the quad (dpdxFine, dpdyFine),
// the visibility buffer's resolve rebuilds them analytically. Slots flagged in
// material.alpha.w (the trilinear ones) are filtered anisotropically here, with
// the footprint of EXT_texture_filter_anisotropic (N = min(ceil(Pmax / Pmin), 8)
// trilinear taps along the major axis at the LOD of Pmax / N), over isotropic
// samplers. Filtering in the shader rather than with the device's anisotropic
// sampler gives every path, and every device, the same texels: devices'
// anisotropic filters differ (lavapipe's is blurrier, and 16x16 supersampling
// of the demo puts this footprint closer to it), and some (lavapipe) ignore
// explicit gradients on anisotropic samplers, which the resolve needs.
const MAX_ANISOTROPY = 8.0;

// The slot's texture coordinate from both UV sets (uv4.xy, uv4.zw): its set,
// then its KHR_texture_transform map. `affine` is 0 for derivatives, which
// take the linear part only. Chosen by select, so every slot runs the same code.
fn slot_uv(uv4: vec4f, slot: u32, affine: f32) -> vec2f {
    let r0 = material.uv_transform[2u * slot];
    let r1 = material.uv_transform[2u * slot + 1u];
    let p = vec3f(select(uv4.xy, uv4.zw, r0.w > 0.5), affine);
    return vec2f(dot(r0.xyz, p), dot(r1.xyz, p));
}

// A material texture at mesh UVs uv4 (both sets) with their derivatives per
// pixel dx4, dy4.
fn texture_grad(t: texture_2d<f32>, s: sampler, uv4: vec4f, dx4: vec4f, dy4: vec4f,
                slot: u32) -> vec4f {
    let uv = slot_uv(uv4, slot, 1.0);
    // The frame's texture LOD bias as a scale of the footprint (TAA's
    // negative bias: its frames average to a pixel's area themselves).
    let lod_scale = select(1.0, frame.time.z, frame.time.z > 0.0);
    let dx = slot_uv(dx4, slot, 0.0) * lod_scale;
    let dy = slot_uv(dy4, slot, 0.0) * lod_scale;
    // Isotropic slots take one tap with the derivatives as they are. The
    // choice is a select into the loop's bound, never a branch on the
    // material's bit alone: lavapipe inlines a uniform that alone decides a
    // branch or loop bound, and compiles a fresh copy of the shader at each
    // material's bind, growing resident memory by megabytes a frame.
    let aniso = (u32(material.alpha.w) & (1u << slot)) != 0u;
    let size = vec2f(textureDimensions(t, 0));
    let px = length(dx * size);
    let py = length(dy * size);
    let x_major = px >= py || !aniso;
    let major = select(dy, dx, x_major);
    let minor = select(dx, dy, x_major);
    let n = select(1.0, clamp(ceil(max(px, py) / max(min(px, py), 1e-6)), 1.0,
                                   MAX_ANISOTROPY), aniso);
    var sum = vec4f(0.0);
    for (var i = 0.0; i < n; i += 1.0) {
        let o = major * ((i + 0.5) / n - 0.5);
        sum += textureSampleGrad(t, s, uv + o, major / n, minor);
    }
    return sum / n;
}

fn material_alpha(uv: vec4f) -> f32 {
    return material.base_color.a
        * texture_grad(base_color_tex, base_color_smp, uv, dpdxFine(uv), dpdyFine(uv), 0u).a;
}

// Discards fragments below the cut-off in the MASK variant.
fn alpha_test(uv: vec4f) {
#if ALPHA_MASK
    if (material_alpha(uv) < material.alpha.x) {
        discard;
    }
#endif
}

// The interpolated vertex normal, facing the viewer on back faces of
// double-sided materials (glTF 2.0: back faces use the reversed normal).
fn geometric_normal(in: VertexOut, front: bool) -> vec3f {
    let n = normalize(in.normal);
    return select(n, -n, !front & (material.alpha.z > 0.5));
}

// material_normal_grad with the quad's uv derivatives.
fn material_normal(in: VertexOut, front: bool) -> vec3f {
    return material_normal_grad(in, front, dpdxFine(in.uv), dpdyFine(in.uv));
}

struct MaterialSample {
    base_color: vec3f,
    alpha: f32,
    metallic: f32,
    roughness: f32,
    occlusion: f32,
    emissive: vec3f,
    // The dielectric's reflectance at normal incidence (from the ior, tinted
    // and scaled by KHR_materials_specular) and at grazing angles.
    dielectric_f0: vec3f,
    dielectric_f90: f32,
};

// sample_material_grad with the quad's uv derivatives.
fn sample_material(uv: vec4f) -> MaterialSample {
    return sample_material_grad(uv, dpdxFine(uv), dpdyFine(uv));
}

// The material at uv with explicit derivatives duv_dx, duv_dy per pixel.
fn sample_material_grad(uv: vec4f, duv_dx: vec4f, duv_dy: vec4f) -> MaterialSample {
    var m: MaterialSample;
    let bc = material.base_color
        * texture_grad(base_color_tex, base_color_smp, uv, duv_dx, duv_dy, 0u);
    let mr = texture_grad(metallic_roughness_tex, metallic_roughness_smp, uv,
                          duv_dx, duv_dy, 1u);
    let ao = texture_grad(occlusion_tex, occlusion_smp, uv, duv_dx, duv_dy, 3u).r;
    let em = texture_grad(emissive_tex, emissive_smp, uv, duv_dx, duv_dy, 4u).rgb;
    m.base_color = bc.rgb;
    m.alpha = bc.a;
    m.roughness = material.params.y * mr.g;
    m.metallic = material.params.x * mr.b;
    m.occlusion = 1.0 + material.params.w * (ao - 1.0);
    m.emissive = material.emissive.rgb * em;
    // KHR_materials_specular: F0 = min(F0(ior) * colour, 1) * strength and
    // F90 = strength (github.com/KhronosGroup/glTF, extensions/2.0/Khronos/
    // KHR_materials_specular, "Implementation").
    let strength = material.specular.w
        * texture_grad(specular_tex, specular_smp, uv, duv_dx, duv_dy, 5u).a;
    let tint = material.specular.rgb
        * texture_grad(specular_color_tex, specular_color_smp, uv, duv_dx, duv_dy, 6u).rgb;
    m.dielectric_f0 = min(vec3f(material.emissive.w) * tint, vec3f(1.0)) * strength;
    m.dielectric_f90 = strength;
    return m;
}

// KHR_materials_clearcoat: the coat's strength, perceptual roughness and
// normal. Only the coated pipelines (CLEARCOAT) call these.
struct CoatSample {
    factor: f32,
    roughness: f32,
    normal: vec3f,
};

fn sample_coat_grad(in: VertexOut, front: bool, duv_dx: vec4f, duv_dy: vec4f) -> CoatSample {
    var c: CoatSample;
    c.factor = material.clearcoat.x
        * texture_grad(clearcoat_tex, clearcoat_smp, in.uv, duv_dx, duv_dy, 7u).r;
    c.roughness = material.clearcoat.y
        * texture_grad(clearcoat_roughness_tex, clearcoat_roughness_smp, in.uv, duv_dx,
                       duv_dy, 8u).g;
    let map = texture_grad(clearcoat_normal_tex, clearcoat_normal_smp, in.uv, duv_dx,
                           duv_dy, 9u).xyz;
    c.normal = tangent_normal(in, front, map, material.clearcoat.z);
    return c;
}

fn sample_coat(in: VertexOut, front: bool) -> CoatSample {
    return sample_coat_grad(in, front, dpdxFine(in.uv), dpdyFine(in.uv));
}

// Shading normal with the tangent-space normal map applied. On back faces of
// double-sided materials the whole tangent frame is reversed, as the Khronos
// sample viewer does, so the map tilts the reversed normal the mirrored way.
fn material_normal_grad(in: VertexOut, front: bool, duv_dx: vec4f,
                        duv_dy: vec4f) -> vec3f {
    let map = texture_grad(normal_tex, normal_smp, in.uv, duv_dx, duv_dy, 2u).xyz;
    return tangent_normal(in, front, map, material.params.z);
}

// The interpolated normal tilted by the tangent-space normal map texel `map`
// (unorm) at normal scale `scale`.
fn tangent_normal(in: VertexOut, front: bool, map: vec3f, scale: f32) -> vec3f {
    var n = normalize(in.normal);
    var t = in.tangent.xyz - n * dot(n, in.tangent.xyz);
    let tl = length(t);
    // A select, not a branch on the material's flag: lavapipe recompiles a
    // shader at every bind for branches that test a uniform alone.
    let flip = !front & (material.alpha.z > 0.5);
    n = select(n, -n, flip);
    t = select(t, -t, flip);
    let sample = map * 2.0 - 1.0;
    if (tl > 1e-6) {
        t = t / tl;
        let b = cross(n, t) * in.tangent.w;
        let ts = vec3f(sample.xy * scale, sample.z);
        n = normalize(t * ts.x + b * ts.y + n * ts.z);
    }
    return n;
}
