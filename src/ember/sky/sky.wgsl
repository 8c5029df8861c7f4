// Clear daylight sky into an equirectangular texture, physical units (cd/m^2
// per Rec.709 channel). The sky is Preetham, Shirley & Smits, "A Practical
// Analytic Model for Daylight" (SIGGRAPH 1999): the Perez et al. (1993)
// distribution of Y, x and y with the paper's turbidity-linear coefficients
// (appendix A.2), normalised by its value at the zenith, times the paper's
// zenith luminance and chromaticity. Yxy -> XYZ -> linear Rec.709 through the
// matrix in the uniforms. The numpy twin is ember/reference/sky.py.
//
// What needs an integral (the sun's illuminance through the atmosphere, the
// ground's radiance from the sky's irradiance, the disc kernel's normalisation)
// comes in the uniforms, computed once per render on the CPU.
//
// Texel (x, y) of a W x H texture has centre (u, v) = ((x + 0.5) / W,
// (y + 0.5) / H), azimuth phi = (u - 0.5) * 2 pi and polar angle theta = v pi
// from +Y: d = (sin(theta) sin(phi), cos(theta), -sin(theta) cos(phi)).
//
// Variant: SUN_DISC adds the sun's disc as an energy-preserving bump.

const PI: f32 = 3.14159265358979;
// The view cosine's floor in the Perez gradation term (exp(B / cos) is zero
// in float32 below it anyway); the same as MIN_COS in the numpy twin.
const MIN_COS: f32 = 1e-3;

struct SkyParams {
    sun: vec4f,          // xyz: the sun the model is evaluated for (on the horizon
                         // when the real one is below), w: turbidity
    shape: vec4f,        // x: the sky's twilight fade, y: sine of the horizon blend
                         // depth, z: the disc kernel's squared chord radius, w: unused
    ground: vec4f,       // rgb: the ground's radiance, cd/m^2
    disc_dir: vec4f,     // xyz: the true sun direction, w: unused
    disc_amp: vec4f,     // rgb: the disc kernel's peak radiance, cd/m^2
    xyz_to_rgb: mat3x3f, // CIE XYZ -> linear Rec.709 (D65, no adaptation)
};

@group(0) @binding(0) var sky_out: texture_storage_2d<rgba32float, write>;
@group(0) @binding(1) var<uniform> params: SkyParams;

// Perez et al.'s F(theta, gamma) for Y, x and y at once (one lane each).
fn perez(a: vec3f, b: vec3f, c: vec3f, d: vec3f, e: vec3f,
         cos_theta: f32, gamma: f32, cos_gamma: f32) -> vec3f {
    let ct = max(cos_theta, MIN_COS);
    return (1.0 + a * exp(b / ct)) * (1.0 + c * exp(d * gamma) + e * cos_gamma * cos_gamma);
}

// Sky radiance (rgb cd/m^2) toward unit d with d.y >= 0, no disc.
fn sky_rgb(d: vec3f) -> vec3f {
    let s = params.sun.xyz;
    let t = params.sun.w;
    // Coefficients A..E, lanes (Y, x, y): Preetham et al. appendix A.2.
    let a = vec3f(0.1787, -0.0193, -0.0167) * t + vec3f(-1.4630, -0.2592, -0.2608);
    let b = vec3f(-0.3554, -0.0665, -0.0950) * t + vec3f(0.4275, 0.0008, 0.0092);
    let c = vec3f(-0.0227, -0.0004, -0.0079) * t + vec3f(5.3251, 0.2125, 0.2102);
    let dd = vec3f(0.1206, -0.0641, -0.0441) * t + vec3f(-2.5771, -0.8989, -1.6537);
    let e = vec3f(-0.0670, -0.0033, -0.0109) * t + vec3f(0.3703, 0.0452, 0.0529);

    let theta_s = acos(clamp(s.y, -1.0, 1.0));
    // Zenith luminance (kcd/m^2 in the paper) and chromaticity.
    let chi = (4.0 / 9.0 - t / 120.0) * (PI - 2.0 * theta_s);
    let yz = 1000.0 * ((4.0453 * t - 4.9710) * tan(chi) - 0.2155 * t + 2.4192);
    let tv = vec3f(t * t, t, 1.0);
    let th = vec4f(theta_s * theta_s * theta_s, theta_s * theta_s, theta_s, 1.0);
    let xz = dot(tv, vec3f(
        dot(vec4f(0.00166, -0.00375, 0.00209, 0.0), th),
        dot(vec4f(-0.02903, 0.06377, -0.03202, 0.00394), th),
        dot(vec4f(0.11693, -0.21196, 0.06052, 0.25886), th)));
    let yzc = dot(tv, vec3f(
        dot(vec4f(0.00275, -0.00610, 0.00317, 0.0), th),
        dot(vec4f(-0.04214, 0.08970, -0.04153, 0.00516), th),
        dot(vec4f(0.15346, -0.26756, 0.06670, 0.26688), th)));

    let cos_g = dot(d, s);
    // atan2 of |d x s| and d . s keeps gamma accurate next to the sun, where
    // acos of a cosine near 1 loses half its digits.
    let gamma = atan2(length(cross(d, s)), cos_g);
    let f = perez(a, b, c, dd, e, d.y, gamma, cos_g);
    let f0 = perez(a, b, c, dd, e, 1.0, theta_s, cos(theta_s));
    let yxy = vec3f(yz, xz, yzc) * f / f0;
    let xyz = vec3f(yxy.y / yxy.z * yxy.x, yxy.x, (1.0 - yxy.y - yxy.z) / yxy.z * yxy.x);
    // Out-of-gamut chromaticities clip at zero rather than give negative light.
    return max(params.xyz_to_rgb * xyz, vec3f(0.0)) * params.shape.x;
}

@compute @workgroup_size(8, 8)
fn cs_sky(@builtin(global_invocation_id) id: vec3u) {
    let size = textureDimensions(sky_out);
    if (id.x >= size.x || id.y >= size.y) {
        return;
    }
    let uv = (vec2f(id.xy) + 0.5) / vec2f(size);
    let phi = (uv.x - 0.5) * 2.0 * PI;
    let theta = uv.y * PI;
    let st = sin(theta);
    let d = vec3f(st * sin(phi), cos(theta), -st * cos(phi));

    // Below the horizon: the sky at the horizon above, blended into the ground
    // over a smoothstep of depth (the nadir has no horizon point; it is all
    // ground, so any direction does).
    let flat_len = length(d.xz);
    var look = d;
    if (d.y < 0.0) {
        look = select(vec3f(0.0, 0.0, -1.0), vec3f(d.x, 0.0, d.z) / max(flat_len, 1e-6),
                      flat_len > 1e-6);
    }
    var rgb = sky_rgb(look);
    let k = smoothstep(0.0, 1.0, clamp(-d.y / params.shape.y, 0.0, 1.0));
    rgb = rgb + k * (params.ground.rgb - rgb);

#if SUN_DISC
    let dc = d - params.disc_dir.xyz;
    let w = max(1.0 - dot(dc, dc) / params.shape.z, 0.0);
    rgb = rgb + params.disc_amp.rgb * (w * w);
#endif
    textureStore(sky_out, vec2i(id.xy), vec4f(rgb, 1.0));
}
