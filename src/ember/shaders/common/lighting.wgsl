// Light evaluation shared by every rendering path: punctual lights per
// KHR_lights_punctual (inverse-square falloff with the smooth range window of
// "Real Shading in Unreal Engine 4", Karis 2013), a shadowed sun, and an ambient
// sky hemisphere attenuated by ambient occlusion.
// The ambient term is the view's environment map where it has one (IBL, a
// pipeline variant: common/environment.wgsl), else the sky hemisphere.
// Template values: IBL, CLEARCOAT (bool: the surfaces have a
// KHR_materials_clearcoat coat, whose lobe is added to every light's),
// AO_MULTI_BOUNCE (bool: GTAO's multi-bounce fit on the diffuse ambient),
// AO_BENT (bool: the AO buffer holds GTAO's bent normal, for specular occlusion).
#include <common/brdf.wgsl>
#include <common/occlusion.wgsl>
#include <common/frame.wgsl>
#if IBL
#include <common/environment.wgsl>
#endif
#include <common/local_shadow.wgsl>

// The surface's reflection of unit irradiance from direction l: the base BRDF
// under what the coat lets through, plus the coat's lobe in the coated variant.
fn surface_direct(s: Surface, l: vec3f) -> vec3f {
#if CLEARCOAT
    return brdf_direct(s, l) * s.coat_transmit + coat_direct(s, l);
#else
    return brdf_direct(s, l);
#endif
}

fn range_window(d2: f32, range: f32) -> f32 {
    if (range <= 0.0) {
        return 1.0;
    }
    let r = d2 / (range * range);
    let w = clamp(1.0 - r * r, 0.0, 1.0);
    return w * w;
}

// One punctual light at point `p`: xyz the unit direction toward it, w its
// attenuation (the inverse square with the range window, the spot's cone and
// the local shadow; 1 for a directional light). Surfaces and the volumetric
// fog's froxels share it.
fn light_incidence(light: Light, p: vec3f) -> vec4f {
    let kind = u32(light.color_kind.w);
    var l: vec3f;
    var atten = 1.0;
    if (kind == 0u) {
        l = -light.direction_scale.xyz;
    } else {
        let to_light = light.position_range.xyz - p;
        let d2 = max(dot(to_light, to_light), 1e-8);
        l = to_light * inverseSqrt(d2);
        atten = range_window(d2, light.position_range.w) / max(d2, 1e-4);
        if (kind == 2u) {
            let cd = dot(light.direction_scale.xyz, -l);
            let t = clamp(cd * light.direction_scale.w + light.spot_offset.x, 0.0, 1.0);
            atten *= t * t;
        }
        if (atten > 0.0) {
            atten *= local_shadow(light, p);
        }
    }
    return vec4f(l, atten);
}

// Radiance reflected toward the eye from one punctual light.
fn shade_light(s: Surface, light: Light) -> vec3f {
    let li = light_incidence(light, s.position);
    if (li.w <= 0.0) {
        return vec3f(0.0);
    }
    return surface_direct(s, li.xyz) * light.color_kind.rgb * li.w;
}

fn sky_radiance(dir: vec3f) -> vec3f {
    // Zenith to horizon to ground; the horizon is brighter, as in a clear sky.
    let y = dir.y;
    let sky = frame.sky_color.rgb;
    let horizon = mix(sky, vec3f(max(sky.r, max(sky.g, sky.b))), 0.6) * 1.2;
    if (y >= 0.0) {
        return mix(horizon, frame.sky_color.rgb, pow(clamp(y, 0.0, 1.0), 0.5));
    }
    return mix(horizon * 0.5, frame.ground_color.rgb, clamp(-y * 4.0, 0.0, 1.0));
}

// The background seen through normalized device coordinates `ndc` where nothing
// was drawn: the sky hemisphere plus a sun disc of about half a degree with a
// soft rim. The sky pass and the compute resolves share it.
fn sky_background(ndc: vec2f) -> vec3f {
    let dir = view_ray(ndc);
#if IBL
    return env_background(dir);
#else
    var c = sky_radiance(dir);
    if (frame.sun_dir.w > 0.5) {
        let cos_sun = dot(dir, frame.sun_dir.xyz);
        let disc = smoothstep(0.99996, 0.99999, cos_sun);
        c += frame.sun_color.rgb * disc * 20.0;
    }
    return c;
#endif
}

// Hemisphere ambient: irradiance blends ground and sky by the normal's
// elevation; specular reads the same hemisphere along the reflection, widened
// toward the irradiance as roughness grows.
fn shade_ambient(s: Surface) -> vec3f {
#if IBL
    return shade_environment(s);
#else
    let n = s.normal;
    let up = n.y * 0.5 + 0.5;
    let irradiance = mix(frame.ground_color.rgb, frame.sky_color.rgb, up);
    let diffuse = s.diffuse_color * irradiance;
    let nov = max(dot(n, s.view), 1e-4);
    let r = reflect(-s.view, n);
    let sharp = sky_radiance(r);
    let spec_light = mix(sharp, irradiance, s.roughness * s.roughness);
    let spec = spec_light * env_brdf_approx(s.f0, s.f90, s.roughness, nov);
#if CLEARCOAT
    // The coat reflects the hemisphere along its own normal at its roughness.
    let nc = s.coat_normal;
    let coat_nov = max(dot(nc, s.view), 1e-4);
    let coat_light = mix(sky_radiance(reflect(-s.view, nc)),
                         mix(frame.ground_color.rgb, frame.sky_color.rgb, nc.y * 0.5 + 0.5),
                         s.coat_roughness * s.coat_roughness);
    let coat = coat_light * env_brdf_approx(vec3f(COAT_F0), 1.0, s.coat_roughness, coat_nov)
        * s.coat;
    return ((diffuse * diffuse_occlusion(s) + spec * s.occlusion) * s.coat_transmit
        + coat * s.occlusion);
#else
    return diffuse * diffuse_occlusion(s) + spec * s.occlusion;
#endif
#endif
}

fn shade_sun(s: Surface, shadow: f32) -> vec3f {
    if (frame.sun_dir.w < 0.5) {
        return vec3f(0.0);
    }
    return surface_direct(s, frame.sun_dir.xyz) * frame.sun_color.rgb * shadow;
}
