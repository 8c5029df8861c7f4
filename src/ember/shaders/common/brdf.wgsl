// The BRDF every rendering path shares, so that the paths agree pixel for pixel.
// Specular: GGX / Trowbridge-Reitz distribution, height-correlated Smith
// visibility and Schlick Fresnel, as in "Real Shading in Unreal Engine 4"
// (Karis, 2013) and Filament's "Physically Based Rendering in Filament" (2018).
// Diffuse: Lambert. Ambient specular uses the analytic environment-BRDF fit of
// "Physically Based Shading on Mobile" (Karis, 2014).

const PI = 3.14159265358979;
const MIN_ROUGHNESS = 0.045;

fn d_ggx(noh: f32, a: f32) -> f32 {
    let a2 = a * a;
    let f = (noh * a2 - noh) * noh + 1.0;
    return a2 / (PI * f * f + 1e-7);
}

fn v_smith_ggx_correlated(nov: f32, nol: f32, a: f32) -> f32 {
    let a2 = a * a;
    let gv = nol * sqrt(nov * nov * (1.0 - a2) + a2);
    let gl = nov * sqrt(nol * nol * (1.0 - a2) + a2);
    return 0.5 / max(gv + gl, 1e-7);
}

fn f_schlick(f0: vec3f, voh: f32) -> vec3f {
    let f = pow(1.0 - voh, 5.0);
    return f0 + (vec3f(1.0) - f0) * f;
}

struct Surface {
    position: vec3f,
    normal: vec3f,
    view: vec3f,          // unit vector from the surface toward the eye
    diffuse_color: vec3f, // base colour * (1 - metallic)
    f0: vec3f,            // specular reflectance at normal incidence
    roughness: f32,       // perceptual roughness, clamped
    occlusion: f32,       // ambient occlusion (material and screen-space)
    emissive: vec3f,
    alpha: f32,
};

fn make_surface(position: vec3f, normal: vec3f, view: vec3f, base_color: vec3f,
                metallic: f32, roughness: f32, occlusion: f32, emissive: vec3f,
                alpha: f32, dielectric_f0: f32) -> Surface {
    var s: Surface;
    s.position = position;
    s.normal = normal;
    s.view = view;
    s.diffuse_color = base_color * (1.0 - metallic);
    // The dielectric's F0 comes from its ior (KHR_materials_ior; 0.04 at the
    // default 1.5); metals reflect their base colour.
    s.f0 = mix(vec3f(dielectric_f0), base_color, metallic);
    s.roughness = clamp(roughness, MIN_ROUGHNESS, 1.0);
    s.occlusion = occlusion;
    s.emissive = emissive;
    s.alpha = alpha;
    return s;
}

// Outgoing radiance for unit irradiance from direction l (scaled by n.l).
fn brdf_direct(s: Surface, l: vec3f) -> vec3f {
    let n = s.normal;
    let v = s.view;
    let h = normalize(l + v);
    let nov = max(abs(dot(n, v)), 1e-4);
    let nol = clamp(dot(n, l), 0.0, 1.0);
    let noh = clamp(dot(n, h), 0.0, 1.0);
    let voh = clamp(dot(v, h), 0.0, 1.0);
    let a = s.roughness * s.roughness;
    let spec = d_ggx(noh, a) * v_smith_ggx_correlated(nov, nol, a) * f_schlick(s.f0, voh);
    let diff = s.diffuse_color / PI;
    return (diff + spec) * nol;
}

fn env_brdf_approx(f0: vec3f, roughness: f32, nov: f32) -> vec3f {
    let c0 = vec4f(-1.0, -0.0275, -0.572, 0.022);
    let c1 = vec4f(1.0, 0.0425, 1.04, -0.04);
    let r = roughness * c0 + c1;
    let a004 = min(r.x * r.x, exp2(-9.28 * nov)) * r.x + r.y;
    let ab = vec2f(-1.04, 1.04) * a004 + r.zw;
    return f0 * ab.x + ab.y;
}
