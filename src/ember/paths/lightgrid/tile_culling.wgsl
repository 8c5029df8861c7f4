// Screen-tile light culling for the tiled-deferred and forward+ paths.
// One workgroup per tile: a reduction over the tile's pixels finds the nearest
// and farthest opaque depth ("Tiled Shading", Olsson & Assarsson, JGT 2011),
// then every bounded light's sphere is tested against the tile's four side
// planes through the eye and its depth range, as in "Forward+: Bringing
// Deferred Lighting to the Next Level" (Harada, McKee & Yang, Eurographics
// 2012). Each tile gets two lists: opaque (the tile's [min, max] depth) and
// transparent ([camera near, max depth], or [near, inf) for sky-only tiles,
// because blended surfaces lie in front of the opaque depth).
//
// Lists are written in ascending light order (each accepted light counts the
// accepted lights before it in a workgroup bit mask), so a frame's lists, and
// the shading that sums over them, are deterministic.
#include <common/frame.wgsl>

// The LightGridParams block of common/light_grid.wgsl (same buffer).
struct TileParams {
    dims: vec4u,    // tiles_x, tiles_y, slices (1), capacity
    tile: vec4f,    // tile width and height in pixels, camera near (m), unused
    lists: vec4u,   // x: cell offset of the transparent lists
};

@group(1) @binding(0) var<uniform> grid: TileParams;
@group(1) @binding(1) var depth_tex: texture_depth_2d;
@group(1) @binding(2) var<storage, read_write> cell_counts: array<u32>;
@group(1) @binding(3) var<storage, read_write> cell_lights: array<u32>;
@group(1) @binding(4) var<storage, read_write> overflow: atomic<u32>;

const WG_SIDE = 16u;
const WG = 256u;  // lights tested per chunk, one per invocation
const MASK_WORDS = WG / 32u;
const NO_DEPTH = 0x7f800000u;  // +inf: no opaque pixel seen yet

// The tile's opaque depth range. Depth values are non-negative floats, whose bit
// patterns order like the values, so the reduction runs on u32 atomics.
var<workgroup> depth_lo: atomic<u32>;  // farthest opaque depth (reversed Z)
var<workgroup> depth_hi: atomic<u32>;  // nearest opaque depth
// Which lights of the current chunk passed each test, one bit per light.
var<workgroup> opaque_bits: array<atomic<u32>, MASK_WORDS>;
var<workgroup> transparent_bits: array<atomic<u32>, MASK_WORDS>;

// Positive view distance z of a reversed-Z depth value d, inverting the
// projection's d = P23 / z - P22 (finite or infinite far plane).
fn view_depth(d: f32) -> f32 {
    return frame.proj[3][2] / (d + frame.proj[2][2]);
}

// Side plane (a row combination of the projection, Gribb & Hartmann 2001),
// normalised so that dot(p.xyz, c) + p.w is a signed distance in view space.
fn unit_plane(p: vec4f) -> vec4f {
    return p / length(p.xyz);
}

@compute @workgroup_size(1)
fn cs_clear() {
    atomicStore(&overflow, 0u);
}

@compute @workgroup_size(16, 16)
fn cs_cull(
    @builtin(workgroup_id) wg: vec3u,
    @builtin(local_invocation_id) lid: vec3u,
    @builtin(local_invocation_index) li: u32,
) {
    if (li == 0u) {
        atomicStore(&depth_lo, NO_DEPTH);
        atomicStore(&depth_hi, 0u);
    }
    workgroupBarrier();

    let size = vec2u(grid.tile.xy);
    let screen = vec2u(frame.viewport.xy);
    let origin = wg.xy * size;
    let end_px = min(origin + size, screen);
    var lo = NO_DEPTH;
    var hi = 0u;
    for (var y = origin.y + lid.y; y < end_px.y; y += WG_SIDE) {
        for (var x = origin.x + lid.x; x < end_px.x; x += WG_SIDE) {
            let d = textureLoad(depth_tex, vec2u(x, y), 0);
            if (d > 0.0) {  // 0 is the far plane: sky
                let b = bitcast<u32>(d);
                lo = min(lo, b);
                hi = max(hi, b);
            }
        }
    }
    atomicMin(&depth_lo, lo);
    atomicMax(&depth_hi, hi);
    workgroupBarrier();
    let hi_bits = atomicLoad(&depth_hi);
    let has_opaque = hi_bits != 0u;
    let z_min = view_depth(bitcast<f32>(hi_bits));
    let z_max = view_depth(bitcast<f32>(atomicLoad(&depth_lo)));
    let z_near = grid.tile.z;

    // The tile's edges in NDC (y up; pixel rows count down from the top).
    let inv = frame.viewport.zw;
    let x0 = f32(origin.x) * inv.x * 2.0 - 1.0;
    let x1 = f32(end_px.x) * inv.x * 2.0 - 1.0;
    let y_top = 1.0 - f32(origin.y) * inv.y * 2.0;
    let y_bottom = 1.0 - f32(end_px.y) * inv.y * 2.0;
    let pt = transpose(frame.proj);
    var planes = array<vec4f, 4>(
        unit_plane(pt[0] - x0 * pt[3]),
        unit_plane(x1 * pt[3] - pt[0]),
        unit_plane(pt[1] - y_bottom * pt[3]),
        unit_plane(y_top * pt[3] - pt[1]),
    );

    let cell = wg.y * grid.dims.x + wg.x;
    let tcell = cell + grid.lists.x;
    let cap = grid.dims.w;
    var n_opaque = 0u;
    var n_transparent = 0u;
    let first = frame.counts.y;
    let count = frame.counts.x;
    for (var base = first; base < count; base += WG) {
        if (li < MASK_WORDS) {
            atomicStore(&opaque_bits[li], 0u);
            atomicStore(&transparent_bits[li], 0u);
        }
        workgroupBarrier();
        let i = base + li;
        var flag = 0u;
        if (i < count) {
            let light = lights[i].position_range;
            let c = (frame.view * vec4f(light.xyz, 1.0)).xyz;
            let r = light.w;
            var inside = true;
            for (var k = 0u; k < 4u; k++) {
                inside = inside && dot(planes[k].xyz, c) + planes[k].w >= -r;
            }
            let reach_near = -c.z + r;  // view distances the sphere spans
            let reach_far = -c.z - r;
            if (inside && reach_near >= z_near && (!has_opaque || reach_far <= z_max)) {
                flag = 2u;
            }
            if (inside && has_opaque && reach_near >= z_min && reach_far <= z_max) {
                flag |= 1u;
            }
        }
        // Each accepted light sets its bit; its slot is the number of set bits
        // before it (lower light indices), its chunk total all set bits.
        let word = li >> 5u;
        let bit = 1u << (li & 31u);
        if ((flag & 1u) != 0u) {
            atomicOr(&opaque_bits[word], bit);
        }
        if ((flag & 2u) != 0u) {
            atomicOr(&transparent_bits[word], bit);
        }
        workgroupBarrier();
        var opaque_before = 0u;
        var transparent_before = 0u;
        var opaque_chunk = 0u;
        var transparent_chunk = 0u;
        for (var k = 0u; k < MASK_WORDS; k++) {
            let om = atomicLoad(&opaque_bits[k]);
            let tm = atomicLoad(&transparent_bits[k]);
            if (k < word) {
                opaque_before += countOneBits(om);
                transparent_before += countOneBits(tm);
            } else if (k == word) {
                opaque_before += countOneBits(om & (bit - 1u));
                transparent_before += countOneBits(tm & (bit - 1u));
            }
            opaque_chunk += countOneBits(om);
            transparent_chunk += countOneBits(tm);
        }
        if ((flag & 1u) != 0u) {
            let slot = n_opaque + opaque_before;
            if (slot < cap) {
                cell_lights[cell * cap + slot] = i;
            }
        }
        if ((flag & 2u) != 0u) {
            let slot = n_transparent + transparent_before;
            if (slot < cap) {
                cell_lights[tcell * cap + slot] = i;
            }
        }
        n_opaque += opaque_chunk;
        n_transparent += transparent_chunk;
        // Everyone has read the masks before the next chunk clears them.
        workgroupBarrier();
    }
    if (li == 0u) {
        cell_counts[cell] = n_opaque;
        cell_counts[tcell] = n_transparent;
        let lost = max(n_opaque, cap) - cap + max(n_transparent, cap) - cap;
        if (lost > 0u) {
            atomicAdd(&overflow, lost);
        }
    }
}
