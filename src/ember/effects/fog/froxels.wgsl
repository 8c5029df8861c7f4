// Volumetric fog, pass 1 of 2: the medium and its lighting in each froxel (a
// cell of the grid aligned with the view frustum: x, y across the screen, z
// in exponential depth slices; common/fog.wgsl's fog_slice_depth), written as
// the in-scattered radiance per metre (rgb, sigma_s * L_in, pre-exposed) and
// the extinction sigma_t (a). Wronski, "Volumetric Fog: Unified compute
// shader based solution to atmospheric scattering", SIGGRAPH 2014; Hillaire,
// "Physically Based and Unified Volumetric Rendering in Frostbite", SIGGRAPH
// 2015.
//
// The medium is a global exponential height fog plus local volumes (boxes and
// ellipsoids with a soft edge and optional 3D value noise). The light in a
// froxel is the sun's, through its shadow map (light shafts); each point and
// spot light of the froxel's clustered list, through the local shadows; and
// the sky's ambient light, isotropic. Henyey-Greenstein's phase function with
// anisotropy g weighs the directional ones. Each froxel's sample point is
// jittered inside it each frame, and the result blended with the previous
// frame's grid at the point's place in it (reprojected by the previous
// view-projection), so the jitter averages out over frames.
// Template values: LIGHTS (bool: the scene's lights other than the sun
// scatter: the unbounded ones from the light list), LIGHT_GRID (bool: and
// the bounded ones from the clustered lists of group 3), and
// common/surface.wgsl's (IBL, CLEARCOAT, SHADOW_*, ...).
#include <common/surface.wgsl>
#if LIGHT_GRID
#include <common/light_grid.wgsl>
#else
#include <common/lights_all.wgsl>
#endif
#include <common/fog.wgsl>

struct FroxelParams {
    medium: vec4f,    // global fog: x density (1/m), y falloff (1/m), z height (m), w anisotropy g
    albedo: vec4f,    // rgb single-scattering albedo, w ambient scale
    temporal: vec4f,  // xyz: this frame's sample offset in the cell (0-1), w: this frame's weight
    counts: vec4u,    // x: volumes, y: unused, z: 1 when the history is valid
};

// A local fog volume (ember.effects.fog.volumetric.pack_volumes).
struct FogVolumeRecord {
    center: vec4f,  // xyz centre (m), w shape (0 box, 1 ellipsoid)
    half: vec4f,    // xyz half size (m), w density (1/m)
    edge: vec4f,    // x falloff (fraction of the half size), y noise amount, z 1 / noise scale (1/m)
};

@group(1) @binding(0) var<uniform> fp: FroxelParams;
@group(1) @binding(1) var<storage, read> volumes: array<FogVolumeRecord>;
@group(1) @binding(2) var history: texture_3d<f32>;
@group(1) @binding(3) var history_sampler: sampler;
@group(2) @binding(0) var scatter_out: texture_storage_3d<rgba16float, write>;

const PHASE_PI: f32 = 3.14159265358979;

fn henyey_greenstein(cos_theta: f32, g: f32) -> f32 {
    let d = max(1.0 + g * g - 2.0 * g * cos_theta, 1e-6);
    return (1.0 - g * g) / (4.0 * PHASE_PI * d * sqrt(d));
}

fn hash3(p: vec3i) -> f32 {
    var h = u32(p.x) * 73856093u ^ u32(p.y) * 19349663u ^ u32(p.z) * 83492791u;
    h = (h ^ (h >> 13u)) * 1274126177u;
    h = h ^ (h >> 16u);
    return f32(h & 0xffffffu) / 16777215.0;
}

// Value noise in 0-1: trilinear between hashed lattice values, smoothstepped.
fn value_noise(p: vec3f) -> f32 {
    let i = vec3i(floor(p));
    let f = fract(p);
    let u = f * f * (3.0 - 2.0 * f);
    let a = mix(mix(hash3(i), hash3(i + vec3i(1, 0, 0)), u.x),
                mix(hash3(i + vec3i(0, 1, 0)), hash3(i + vec3i(1, 1, 0)), u.x), u.y);
    let b = mix(mix(hash3(i + vec3i(0, 0, 1)), hash3(i + vec3i(1, 0, 1)), u.x),
                mix(hash3(i + vec3i(0, 1, 1)), hash3(i + vec3i(1, 1, 1)), u.x), u.y);
    return mix(a, b, u.z);
}

// The medium's extinction (1/m) at world position `p`.
fn fog_density(p: vec3f) -> f32 {
    var d = fp.medium.x * exp(-fp.medium.y * max(p.y - fp.medium.z, 0.0));
    // Bounded by the buffer's length too, so the loop's end is no uniform
    // alone (see common/light_grid.wgsl).
    let n = min(fp.counts.x, arrayLength(&volumes));
    for (var i = 0u; i < n; i++) {
        let v = volumes[i];
        let q = (p - v.center.xyz) / v.half.xyz;
        let aq = abs(q);
        // 1 on the surface: the box's largest axis, the ellipsoid's radius.
        let m = select(max(aq.x, max(aq.y, aq.z)), length(q), v.center.w > 0.5);
        let inside = clamp((1.0 - m) / max(v.edge.x, 1e-4), 0.0, 1.0);
        let noise = mix(1.0, value_noise(p * v.edge.z), v.edge.y);
        d += v.half.w * inside * noise;
    }
    return d;
}

// The radiance one punctual light brings to `p`, times the phase toward the
// camera (which sees `p` along `dir`).
fn froxel_light(light: Light, p: vec3f, dir: vec3f, g: f32) -> vec3f {
    let li = light_incidence(light, p);
    // The light travels along -l and leaves toward the camera along -dir.
    return light.color_kind.rgb * (max(li.w, 0.0) * henyey_greenstein(dot(li.xyz, dir), g));
}

// The sky's light, as an isotropic radiance.
fn ambient_radiance() -> vec3f {
#if IBL
    let up = textureSampleLevel(env_irradiance, env_sampler, env_dir(vec3f(0.0, 1.0, 0.0)), 0.0).rgb;
    let down = textureSampleLevel(env_irradiance, env_sampler, env_dir(vec3f(0.0, -1.0, 0.0)), 0.0).rgb;
    // The cube holds E / pi a texel: the mean radiance of each hemisphere.
    return 0.5 * (up + down) * frame.env_params.x;
#else
    return 0.5 * (frame.sky_color.rgb + frame.ground_color.rgb);
#endif
}

// The point at view depth `depth` along the camera's unit ray `dir`.
fn fog_froxel_point(dir: vec3f, depth: f32) -> vec3f {
    return frame.camera_pos.xyz + dir * (depth / max(dot(dir, fog_forward()), 1e-4));
}

@compute @workgroup_size(8, 8, 1)
fn cs_scatter(@builtin(global_invocation_id) id: vec3u) {
    let dims = textureDimensions(scatter_out);
    if (any(id >= dims)) {
        return;
    }
    let fd = vec3f(dims);
    // This frame's sample point in the cell.
    let uv = (vec2f(id.xy) + fp.temporal.xy) / fd.xy;
    let s = f32(id.z) + fp.temporal.z;
    let depth = fog_slice_depth(s);
    let dir = view_ray(uv_to_ndc(uv));
    let p = fog_froxel_point(dir, depth);

    let sigma_t = fog_density(p);
    let g = fp.medium.w;
    var light = ambient_radiance() * fp.albedo.w;
    // The sun (frame.sun_color is 0 without one).
    let sun = sun_shadow(p, frame.sun_dir.xyz) * henyey_greenstein(dot(frame.sun_dir.xyz, dir), g);
    light += frame.sun_color.rgb * sun;
#if LIGHTS
    // The unbounded lights, then the cluster's list.
    let n_global = min(frame.counts.y, arrayLength(&lights));
    for (var i = 0u; i < n_global; i++) {
        light += froxel_light(lights[i], p, dir, g);
    }
#endif
#if LIGHT_GRID
    let cell = light_cell(uv * frame.viewport.xy, depth, false);
    let n_cell = min(cell_counts[cell], grid.dims.w);
    let base = cell * grid.dims.w;
    for (var i = 0u; i < n_cell; i++) {
        light += froxel_light(lights[cell_lights[base + i]], p, dir, g);
    }
#endif
    var out = vec4f(light * fp.albedo.rgb * sigma_t * frame.camera_pos.w, sigma_t);

    // The previous frame's grid at this cell's centre (where it has one: no
    // branch on the uniform alone, see common/light_grid.wgsl). The history's
    // texels are cells, not this frame's jittered point: looking up the
    // point would filter the history again every frame.
    let dir_c = view_ray(uv_to_ndc((vec2f(id.xy) + 0.5) / fd.xy));
    let p_c = fog_froxel_point(dir_c, fog_slice_depth(f32(id.z) + 0.5));
    let prev = frame.prev_view_proj * vec4f(p_c, 1.0);
    let weight = select(1.0, fp.temporal.w, fp.counts.z == 1u);
    if (prev.w > 1e-4) {
        let puv = ndc_to_uv(prev.xy / prev.w);
        // clip w is the view depth; cell k's centre is at slice coordinate k + 0.5.
        let pz = fog_slice_of(prev.w) / fd.z;
        let q = vec3f(puv, pz);
        if (all(q >= vec3f(0.0)) && all(q <= vec3f(1.0))) {
            let old = textureSampleLevel(history, history_sampler, q, 0.0);
            out = mix(old, out, weight);
        }
    }
    textureStore(scatter_out, vec3i(id), out);
}
