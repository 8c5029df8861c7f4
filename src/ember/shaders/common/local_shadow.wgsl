// Shadows of the local (spot and point) lights, read from one depth atlas:
// percentage-closer filtering ("Rendering Antialiased Shadows with Depth Maps",
// Reeves et al. 1987) over hardware-bilinear comparison taps, as for the sun,
// in perspective tiles. A spot light has one tile; a point light six, the
// faces of a cube, chosen by the major axis of the light-to-surface vector.
// Every tile's projection is a little wider than its face or cone (a guard
// band), so the filter's taps next to a face's edge still read that face's own
// texels; the taps are also clamped inside the tile.
#include <common/frame_types.wgsl>
#include <common/local_shadow_types.wgsl>

@group(0) @binding(9) var local_shadow_atlas: texture_depth_2d;
@group(0) @binding(10) var<storage, read> local_shadows: array<LocalShadow>;
@group(0) @binding(11) var local_shadow_sampler: sampler_comparison;

// The geometric normal of the surface being shaded, which offsets the lookup
// (set by shade_surface; zero leaves the position as it is).
var<private> local_shadow_normal: vec3f;

// The record of `light`'s tile that holds the direction `from_light`.
fn local_shadow_record(light: Light, from_light: vec3f) -> u32 {
    var index = u32(light.spot_offset.y);
    if (light.spot_offset.z > 0.5) {
        // Cube faces in the order +X, -X, +Y, -Y, +Z, -Z.
        let a = abs(from_light);
        if (a.x >= a.y && a.x >= a.z) {
            index += select(1u, 0u, from_light.x > 0.0);
        } else if (a.y >= a.z) {
            index += select(3u, 2u, from_light.y > 0.0);
        } else {
            index += select(5u, 4u, from_light.z > 0.0);
        }
    }
    return index;
}

// Light from `light` reaching world position `p` (1 lit, 0 shadowed).
fn local_shadow(light: Light, p: vec3f) -> f32 {
    if (light.spot_offset.y < 0.0) {
        return 1.0;
    }
    let to_light = light.position_range.xyz - p;
    let dist = length(to_light);
    let rec = local_shadows[local_shadow_record(light, -to_light)];
    let atlas_texel = 1.0 / f32(textureDimensions(local_shadow_atlas).x);
    // One texel of the tile measured on a surface at this distance.
    let texel_world = rec.params.x * dist;
    let n = local_shadow_normal;
    let nol = clamp(dot(n, to_light / max(dist, 1e-6)), 0.0, 1.0);
    let q = p + n * (rec.params.z * texel_world * (1.0 - nol));
    let clip = rec.view_proj * vec4f(q, 1.0);
    if (clip.w <= 0.0) {
        return 1.0;
    }
    let ndc = clip.xyz / clip.w;
    if (ndc.z > 1.0) {
        return 1.0;
    }
    let uv = rec.rect.xy + vec2f(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5) * rec.rect.zw;
    let lo = rec.rect.xy + vec2f(0.5 * atlas_texel);
    let hi = rec.rect.xy + rec.rect.zw - vec2f(0.5 * atlas_texel);
    let depth = ndc.z - rec.params.y / clip.w;
    let step = atlas_texel * rec.params.w;
    var sum = 0.0;
    for (var y = -1; y <= 1; y++) {
        for (var x = -1; x <= 1; x++) {
            let t = clamp(uv + vec2f(f32(x), f32(y)) * step, lo, hi);
            sum += textureSampleCompareLevel(local_shadow_atlas, local_shadow_sampler,
                                             t, depth);
        }
    }
    return sum / 9.0;
}
