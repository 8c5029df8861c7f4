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

// Schlick's Fresnel from F0 at normal incidence to F90 at grazing angles (1
// for plain dielectrics and metals; KHR_materials_specular lowers it).
fn f_schlick(f0: vec3f, f90: f32, voh: f32) -> vec3f {
    let f = pow(1.0 - voh, 5.0);
    return f0 + (vec3f(f90) - f0) * f;
}

// KHR_materials_clearcoat's coat: a dielectric of ior 1.5 (F0 0.04, F90 1).
const COAT_F0 = 0.04;

struct Surface {
    position: vec3f,
    normal: vec3f,
    view: vec3f,          // unit vector from the surface toward the eye
    diffuse_color: vec3f, // base colour * (1 - metallic)
    f0: vec3f,            // specular reflectance at normal incidence
    f90: f32,             // specular reflectance at grazing angles
    roughness: f32,       // perceptual roughness, clamped
    occlusion: f32,       // ambient occlusion (material and screen-space)
    bent_normal: vec3f,   // GTAO's bent normal, unit (zero where there is none)
    emissive: vec3f,
    alpha: f32,
    // KHR_materials_clearcoat (set by with_coat; no coat by default): the
    // coat's strength, clamped perceptual roughness and normal, and what the
    // coat lets through of the layers below it, 1 - strength * Fc(n_c.v).
    coat: f32,
    coat_roughness: f32,
    coat_normal: vec3f,
    coat_transmit: f32,
};

fn make_surface(position: vec3f, normal: vec3f, view: vec3f, base_color: vec3f,
                metallic: f32, roughness: f32, occlusion: f32, emissive: vec3f,
                alpha: f32, dielectric_f0: vec3f, dielectric_f90: f32) -> Surface {
    var s: Surface;
    s.position = position;
    s.normal = normal;
    s.view = view;
    s.diffuse_color = base_color * (1.0 - metallic);
    // The dielectric's F0 comes from its ior (KHR_materials_ior; 0.04 at the
    // default 1.5), tinted and scaled by KHR_materials_specular, which scales
    // its F90 too; metals reflect their base colour, up to 1 at grazing angles.
    s.f0 = mix(dielectric_f0, base_color, metallic);
    s.f90 = mix(dielectric_f90, 1.0, metallic);
    s.roughness = clamp(roughness, MIN_ROUGHNESS, 1.0);
    s.occlusion = occlusion;
    s.bent_normal = vec3f(0.0);
    s.emissive = emissive;
    s.alpha = alpha;
    s.coat = 0.0;
    s.coat_roughness = 1.0;
    s.coat_normal = normal;
    s.coat_transmit = 1.0;
    return s;
}

// `s` under a clear coat of strength `factor`, perceptual roughness
// `roughness` and unit normal `normal` (KHR_materials_clearcoat). The layers
// below are weighted by 1 - factor * Fc with the coat's Schlick Fresnel at
// n_c.v, as the extension's "fresnel_coat" layering and the Khronos sample
// viewer do.
fn with_coat(s_in: Surface, factor: f32, roughness: f32, normal: vec3f) -> Surface {
    var s = s_in;
    s.coat = clamp(factor, 0.0, 1.0);
    s.coat_roughness = clamp(roughness, MIN_ROUGHNESS, 1.0);
    s.coat_normal = normal;
    let nov = clamp(abs(dot(normal, s.view)), 1e-4, 1.0);
    s.coat_transmit = 1.0 - s.coat * f_schlick(vec3f(COAT_F0), 1.0, nov).x;
    return s;
}

// One GGX specular lobe (normal n, perceptual roughness, Schlick Fresnel from
// f0 to f90) for unit irradiance from direction l, scaled by n.l: the base's
// and the clear coat's share it.
fn ggx_lobe(n: vec3f, v: vec3f, l: vec3f, roughness: f32, f0: vec3f,
            f90: f32) -> vec3f {
    let h = normalize(l + v);
    let nov = max(abs(dot(n, v)), 1e-4);
    let nol = clamp(dot(n, l), 0.0, 1.0);
    let noh = clamp(dot(n, h), 0.0, 1.0);
    let voh = clamp(dot(v, h), 0.0, 1.0);
    let a = roughness * roughness;
    return d_ggx(noh, a) * v_smith_ggx_correlated(nov, nol, a)
        * f_schlick(f0, f90, voh) * nol;
}

// The coat's specular lobe for unit irradiance from direction l (scaled by
// n_c.l and by the coat's strength): GGX with its own normal and roughness.
fn coat_direct(s: Surface, l: vec3f) -> vec3f {
    return ggx_lobe(s.coat_normal, s.view, l, s.coat_roughness, vec3f(COAT_F0), 1.0)
        * s.coat;
}

// Outgoing radiance for unit irradiance from direction l (scaled by n.l).
fn brdf_direct(s: Surface, l: vec3f) -> vec3f {
    let nol = clamp(dot(s.normal, l), 0.0, 1.0);
    return ggx_lobe(s.normal, s.view, l, s.roughness, s.f0, s.f90)
        + s.diffuse_color / PI * nol;
}

fn env_brdf_approx(f0: vec3f, f90: f32, roughness: f32, nov: f32) -> vec3f {
    let c0 = vec4f(-1.0, -0.0275, -0.572, 0.022);
    let c1 = vec4f(1.0, 0.0425, 1.04, -0.04);
    let r = roughness * c0 + c1;
    let a004 = min(r.x * r.x, exp2(-9.28 * nov)) * r.x + r.y;
    let ab = vec2f(-1.04, 1.04) * a004 + r.zw;
    // Karis's fit is f0 * A + B with B the part of the Fresnel that F90 scales
    // (B = integral of G Fc over the lobe); F90 < 1 scales it. The fit's B dips
    // below 0 for rough surfaces (-0.0024 at roughness 1), which F0 covers
    // unless KHR_materials_specular sets it to 0: the sum is kept >= 0.
    return max(f0 * ab.x + ab.y * f90, vec3f(0.0));
}
