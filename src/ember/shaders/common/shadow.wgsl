// Directional shadow map lookup: percentage-closer filtering ("Rendering
// Antialiased Shadows with Depth Maps", Reeves et al. 1987) over a grid of
// hardware-bilinear comparison taps, with normal-offset biasing. The map is a
// layered texture, one cascade a layer ("Parallel-Split Shadow Maps", Zhang et
// al. 2006): a fragment takes the first cascade whose far split lies beyond
// its view depth, faded into the next over the last `blend` of its range.
#include <common/frame.wgsl>

@group(0) @binding(2) var shadow_map: texture_depth_2d_array;
@group(0) @binding(3) var shadow_sampler: sampler_comparison;

// Where the point lands in cascade `c`'s map: xy its uv, z its biased depth,
// w 1 inside the map and 0 outside it.
fn cascade_coord(c: u32, world_pos: vec3f, normal: vec3f, nol: f32) -> vec4f {
    let offset = normal * frame.shadow_normal_bias[c] * (1.0 - nol);
    let p = frame.shadow_cascades[c] * vec4f(world_pos + offset, 1.0);
    let ndc = p.xyz / p.w;
    let uv = vec2f(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
    let inside = all(uv >= vec2f(0.0)) && all(uv <= vec2f(1.0)) && ndc.z <= 1.0;
    return vec4f(uv, ndc.z - frame.shadow_depth_bias[c], select(0.0, 1.0, inside));
}

// Sun visibility from cascade `c` at map coordinates `q` (from cascade_coord).
fn cascade_filter(c: u32, q: vec4f) -> f32 {
    let uv = q.xy;
    let depth = q.z;
    let texel = frame.shadow_params.x;
    // Pipeline variants, not uniforms, for the same reason as below.
    let h = {{SHADOW_TAPS}};
    var radius = frame.shadow_params.w;
#if SHADOW_PCSS
    let soft = pcss_spacing(c, uv, depth, h);
    if (soft < 0.0) {
        return 1.0;  // no blocker near: fully lit
    }
    radius = max(radius, soft);
#endif
    var sum = 0.0;
    for (var y = -h; y <= h; y++) {
        for (var x = -h; x <= h; x++) {
            let o = vec2f(f32(x), f32(y)) * texel * radius;
            sum += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + o, c, depth);
        }
    }
    let k = f32(2 * h + 1);
    return sum / (k * k);
}

// Percentage-closer soft shadows (Fernando, "Percentage-Closer Soft
// Shadows", SIGGRAPH 2005 sketch), for the sun's disc: search the map around
// `uv` for blockers nearer the sun than the receiver, over the region the
// farthest possible blocker's penumbra would cover; the average blocker's
// distance then sets the penumbra's width, w = d * spread (d metres from
// receiver to blocker along the light). Returns the filter's tap spacing in
// texels that spreads the (2h+1)^2 taps over that width, or -1 without blockers.
fn pcss_spacing(c: u32, uv: vec2f, depth: f32, h: i32) -> f32 {
    let to_texels = frame.shadow_depth_range[c] * frame.shadow_pcss.y / frame.shadow_texel[c];
    let dims = vec2i(textureDimensions(shadow_map));
    let centre = uv * vec2f(dims);
    // A 5 x 5 search grid, at most 16 texels either side.
    let step = clamp(depth * to_texels, 1.0, 32.0) / 4.0;
    var sum = 0.0;
    var count = 0.0;
    for (var y = -2; y <= 2; y++) {
        for (var x = -2; x <= 2; x++) {
            let q = vec2i(floor(centre + vec2f(f32(x), f32(y)) * step));
            let z = textureLoad(shadow_map, clamp(q, vec2i(0), dims - 1), c, 0);
            if (z < depth) {
                sum += z;
                count += 1.0;
            }
        }
    }
    if (count == 0.0) {
        return -1.0;
    }
    let penumbra = (depth - sum / count) * to_texels;  // texels across
    return min(penumbra / f32(2 * h + 1), 8.0);
}

// The cascade that shades a point at `world_pos` (the first whose far split
// lies beyond its view depth; the last beyond every split): the count of the
// first n - 1 splits it lies beyond, without a loop. Lavapipe (Mesa 22.3)
// inlines the uniforms that end a loop or decide an if ("inlinable
// uniforms") and, where that changes enough of the shader, compiles a fresh
// copy at every bind and keeps it: a loop over the splits made it do so to
// the deferred resolve at every frame.
fn shadow_cascade_index(world_pos: vec3f) -> u32 {
    let depth = -(frame.view * vec4f(world_pos, 1.0)).z;
    let beyond = select(vec4f(0.0), vec4f(1.0), vec4f(depth) > frame.shadow_splits);
    return u32(dot(beyond, {{SHADOW_SPLIT_MASK}}));
}

fn sun_shadow(world_pos: vec3f, normal: vec3f) -> f32 {
    if (frame.sun_color.w < 0.5) {
        return 1.0;
    }
    let nol = clamp(dot(normal, frame.sun_dir.xyz), 0.0, 1.0);
    let n = {{SHADOW_CASCADES}}u;
    var c = shadow_cascade_index(world_pos);
    var q = cascade_coord(c, world_pos, normal, nol);
    // A normal offset can leave a slice's map: the next cascade covers it.
    if (q.w < 0.5 && c + 1u < n) {
        c++;
        q = cascade_coord(c, world_pos, normal, nol);
    }
    if (q.w < 0.5) {
        return 1.0;
    }
    // The weight of the next cascade, over the last `blend` of this one's range.
    var t = 0.0;
    var q2 = q;
    if (c + 1u < n) {
        let depth = -(frame.view * vec4f(world_pos, 1.0)).z;
        let far = frame.shadow_splits[c];
        let near = select(0.0, frame.shadow_splits[max(c, 1u) - 1u], c > 0u);
        let band = frame.shadow_cascade.y * (far - near);
        t = select(0.0, clamp((depth - (far - band)) / band, 0.0, 1.0), band > 0.0);
        q2 = cascade_coord(c + 1u, world_pos, normal, nol);
        t = select(0.0, t, q2.w > 0.5);
    }
    var s = cascade_filter(c, q);
    if (t > 0.0) {
        s = mix(s, cascade_filter(c + 1u, q2), t);
    }
    return s;
}

// The debug tint of the cascade that shades `world_pos` (white when the view
// does not ask for it).
fn shadow_cascade_tint(world_pos: vec3f) -> vec3f {
#if SHADOW_DEBUG
    let tints = array<vec3f, 4>(
        vec3f(1.0, 0.25, 0.25), vec3f(0.25, 1.0, 0.25),
        vec3f(0.25, 0.25, 1.0), vec3f(1.0, 1.0, 0.25),
    );
    return select(vec3f(1.0), tints[shadow_cascade_index(world_pos)],
                  frame.sun_color.w > 0.5);
#else
    return vec3f(1.0);
#endif
}
