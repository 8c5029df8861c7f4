// Image-based lighting from a prefiltered environment, for the ambient term
// every path shares. The split-sum approximation of "Real Shading in Unreal
// Engine 4" (Karis 2013): specular is the GGX-prefiltered radiance along the
// reflection (one mip a roughness) times the DFG table's directional albedo,
// with the multiple-scattering energy compensation of Fdez-Aguera, "A
// Multiple-Scattering Microfacet Model for Real-Time Image-based Lighting"
// (2019), as "Physically Based Rendering in Filament" (sec. 5.3.4.7) applies
// it. Diffuse is the cosine-convolved irradiance cube (E / pi a texel).
#include <common/brdf.wgsl>
#include <common/occlusion.wgsl>
#include <common/frame.wgsl>

@group(0) @binding(5) var env_radiance: texture_cube<f32>;
@group(0) @binding(6) var env_irradiance: texture_cube<f32>;
@group(0) @binding(7) var env_dfg: texture_2d<f32>;
@group(0) @binding(8) var env_sampler: sampler;

// The map's direction for world direction `d`: the map is turned about +Y by
// the environment's rotation, so it is looked up turned back.
fn env_dir(d: vec3f) -> vec3f {
    let c = frame.env_params.y;
    let s = frame.env_params.z;
    return vec3f(c * d.x - s * d.z, d.y, s * d.x + c * d.z);
}

// Radiance of the environment along world direction `d`, from the mip that
// holds perceptual roughness `roughness`, scaled by its intensity.
fn env_radiance_at(d: vec3f, roughness: f32) -> vec3f {
    let lod = roughness * frame.env_params.w;
    return textureSampleLevel(env_radiance, env_sampler, env_dir(d), lod).rgb
        * frame.env_params.x;
}

// Specular occlusion from ambient occlusion `ao` (Lagarde & de Rousiers,
// "Moving Frostbite to Physically Based Rendering", 2014, sec. 4.10.2): the
// reflected lobe is occluded less than the cosine lobe at grazing angles and
// for smooth surfaces. Screen-space AO arrives through the same `ao` (the
// surface's occlusion is material AO times the screen-space stage's).
fn specular_occlusion(nov: f32, ao: f32, roughness: f32) -> f32 {
    let a = roughness * roughness;
    return clamp(pow(nov + ao, exp2(-16.0 * a - 1.0)) - 1.0 + ao, 0.0, 1.0);
}

// The solid angle (over 2 pi) where two spherical caps overlap, of cosine
// half-angles `cos_a` and `cos_b` with cosine `cos_d` between their axes:
// exact when one lies inside the other or they are apart, and between those
// the smoothstep of Oat and Sander, "Ambient aperture lighting" (2007).
fn caps_overlap(cos_a: f32, cos_b: f32, cos_d: f32) -> f32 {
    let ra = acos(clamp(cos_a, -1.0, 1.0));
    let rb = acos(clamp(cos_b, -1.0, 1.0));
    let d = acos(clamp(cos_d, -1.0, 1.0));
    let lo = abs(ra - rb);
    let hi = ra + rb;
    let t = clamp((d - lo) / max(hi - lo, 1e-4), 0.0, 1.0);
    return (1.0 - cos(min(ra, rb))) * (1.0 - smoothstep(0.0, 1.0, t));
}

// Specular occlusion from a bent normal: the cone of open directions about
// `bent` whose cosine-weighted measure is the visibility `ao` (cos = sqrt(1 -
// ao)) against a cone holding the specular lobe about `dir` (cos = 2^(-3.32
// alpha^2), alpha = roughness^2), as in Jimenez, Wu, Pesce and Jarabo 2016
// (sec. 6, "GTSO"), the overlap by caps_overlap. It is divided by the same
// overlap for the open hemisphere about the normal `n`, so an open surface
// keeps all of its specular light at any angle (the lobe's part below the
// horizon is the split sum's already).
fn bent_specular_occlusion(bent: vec3f, n: vec3f, dir: vec3f, ao: f32, roughness: f32) -> f32 {
    let a = roughness * roughness;
    let cos_s = exp2(-3.32193 * a * a);
    let cos_v = sqrt(clamp(1.0 - ao, 0.0, 1.0));
    let seen = caps_overlap(cos_v, cos_s, dot(bent, dir));
    let open = caps_overlap(0.0, cos_s, dot(n, dir));
    return clamp(seen / max(open, 1e-6), 0.0, 1.0);
}

// The specular occlusion of ambient light along `dir` for surface `s`: from
// its bent normal where the AO gives one (AO_HAS_BENT), else from its AO
// alone.
fn ambient_specular_occlusion(s: Surface, n: vec3f, dir: vec3f, nov: f32, roughness: f32) -> f32 {
    if (AO_HAS_BENT && dot(s.bent_normal, s.bent_normal) > 0.25) {
        return bent_specular_occlusion(s.bent_normal, n, dir, s.occlusion, roughness);
    }
    return specular_occlusion(nov, s.occlusion, roughness);
}

// Ambient light reflected by `s` from the environment. The diffuse lobe takes
// what the specular one does not reflect (1 - its directional albedo), so a
// white surface in a white environment returns exactly what it receives.
fn shade_environment(s: Surface) -> vec3f {
    let n = s.normal;
    let nov = max(dot(n, s.view), 1e-4);
    let a = s.roughness * s.roughness;
    let r = reflect(-s.view, n);
    // The lobe's dominant direction leans toward the normal as roughness grows
    // (Lagarde & de Rousiers 2014, sec. 4.9.3).
    let dominant = normalize(mix(n, r, (1.0 - a) * (sqrt(1.0 - a) + a)));
    let dfg = textureSampleLevel(env_dfg, env_sampler, vec2f(nov, s.roughness), 0.0).rg;
    // The table holds r = integral of G Fc and g = integral of G over the lobe,
    // so Schlick's F0 + (F90 - F0) Fc integrates to F0 g + (F90 - F0) r: the
    // mix for F90 = 1, less (1 - F90) r (KHR_materials_specular's F90).
    let albedo = mix(vec3f(dfg.x), vec3f(dfg.y), s.f0) - (1.0 - s.f90) * dfg.x;
#if IBL_COMPENSATION
    let compensation = vec3f(1.0) + s.f0 * (1.0 / max(dfg.y, 1e-4) - 1.0);
#else
    let compensation = vec3f(1.0);
#endif
    let spec_albedo = albedo * compensation;
    let spec = env_radiance_at(dominant, s.roughness) * spec_albedo
        * ambient_specular_occlusion(s, n, dominant, nov, s.roughness);
    let irradiance = textureSampleLevel(env_irradiance, env_sampler, env_dir(n), 0.0).rgb
        * frame.env_params.x;
    let diffuse = s.diffuse_color * irradiance * (vec3f(1.0) - spec_albedo)
        * diffuse_occlusion(s);
#if CLEARCOAT
    return (diffuse + spec) * s.coat_transmit + env_coat(s);
#else
    return diffuse + spec;
#endif
}

// The coat's image-based lobe (KHR_materials_clearcoat): the prefiltered
// radiance along the coat's reflection at its roughness, times the coat's
// directional albedo from the DFG table (F0 0.04, F90 1), its strength and
// specular occlusion; the layers below it are weighted by s.coat_transmit.
fn env_coat(s: Surface) -> vec3f {
    let n = s.coat_normal;
    let nov = max(dot(n, s.view), 1e-4);
    let a = s.coat_roughness * s.coat_roughness;
    let r = reflect(-s.view, n);
    let dominant = normalize(mix(n, r, (1.0 - a) * (sqrt(1.0 - a) + a)));
    let dfg = textureSampleLevel(env_dfg, env_sampler, vec2f(nov, s.coat_roughness), 0.0).rg;
    let albedo = mix(dfg.x, dfg.y, COAT_F0);
    return env_radiance_at(dominant, s.coat_roughness) * albedo * s.coat
        * ambient_specular_occlusion(s, n, dominant, nov, s.coat_roughness);
}

// The background along world direction `dir`: the map at the background's mip
// (0 for the map itself, more for a blurred one), or a flat colour.
fn env_background(dir: vec3f) -> vec3f {
    let lod = frame.env_background.w;
    let map = textureSampleLevel(env_radiance, env_sampler, env_dir(dir), max(lod, 0.0)).rgb
        * frame.env_params.x;
    // The procedural sky's sun disc (left out of its map, which the sun light
    // already lights with), with a soft rim of a fortieth of its radius.
    let cos_r = frame.env_sun_dir.w;
    let rim = (1.0 - cos_r) * 0.05;
    let disc = smoothstep(cos_r - rim, cos_r + rim, dot(dir, frame.env_sun_dir.xyz));
    // Below the half-float limit once pre-exposed (a 100,000 lux sun's disc is
    // 1.5e9 cd/m^2: it saturates the display either way).
    let sun = min(frame.env_sun.rgb * disc * frame.env_params.x,
                  vec3f(6e4 / max(frame.camera_pos.w, 1e-30)));
    return select(map + sun, frame.env_background.rgb, lod < 0.0);
}
