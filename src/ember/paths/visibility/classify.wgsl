// Visibility buffer, pass 2: for every material, the list of screen tiles that
// show it, and the indirect draw that shades those tiles. The resolve then binds
// one material at a time (WGSL has no bindless texture arrays) and touches only
// the tiles where that material is visible; "Deferred Attribute Interpolation
// for Memory-Efficient Deferred Shading" (Schied & Dachsbacher, HPG 2015) bins
// its shading work per material the same way.
// One workgroup per tile: each invocation marks its pixel's material in a
// workgroup bit mask, then the set bits append the tile to their materials'
// lists. List m holds up to `tiles` entries from m * tiles; its draw arguments
// (vertex count, instance count, first vertex, first instance) at 4 * m are
// zero when the material is nowhere on screen.
// Template values: MASK_WORDS (u32 words of a tile's material mask), TILE.
#include "geometry.wgsl"

const TILE = {{TILE}}u;
const MASK_WORDS = {{MASK_WORDS}}u;

@group(0) @binding(1) var ids: texture_2d<u32>;
@group(0) @binding(5) var<storage, read_write> tile_lists: array<u32>;
@group(0) @binding(6) var<storage, read_write> draw_args: array<atomic<u32>>;
@group(0) @binding(8) var<storage, read> visible: array<u32>;

var<workgroup> tile_mask: array<atomic<u32>, MASK_WORDS>;

// Pooled buffers keep old contents: the draw arguments start from zero.
@compute @workgroup_size(64)
fn cs_clear(@builtin(global_invocation_id) gid: vec3u) {
    if (gid.x < arrayLength(&draw_args)) {
        atomicStore(&draw_args[gid.x], 0u);
    }
}

@compute @workgroup_size({{TILE}}, {{TILE}})
fn cs_classify(
    @builtin(workgroup_id) wid: vec3u,
    @builtin(local_invocation_id) lid: vec3u,
    @builtin(local_invocation_index) li: u32,
) {
    for (var w = li; w < MASK_WORDS; w += TILE * TILE) {
        atomicStore(&tile_mask[w], 0u);
    }
    workgroupBarrier();
    let p = wid.xy * TILE + lid.xy;
    if (all(p < vis.size.xy)) {
        let id = unpack_id(textureLoad(ids, p, 0).xy);
        if (id.x != NO_SLOT) {
            let m = item_info[visible[id.x]].z;
            atomicOr(&tile_mask[m >> 5u], 1u << (m & 31u));
        }
    }
    workgroupBarrier();
    let tile = wid.y * vis.ids.z + wid.x;
    let tiles = vis.ids.w;
    for (var w = li; w < MASK_WORDS; w += TILE * TILE) {
        var bits = atomicLoad(&tile_mask[w]);
        while (bits != 0u) {
            let m = w * 32u + firstTrailingBit(bits);
            bits &= bits - 1u;
            // Six vertices (two triangles) per tile, drawn as one instance.
            let k = atomicAdd(&draw_args[4u * m], 6u) / 6u;
            atomicStore(&draw_args[4u * m + 1u], 1u);
            atomicStore(&draw_args[4u * m + 2u], 6u * m * tiles);
            tile_lists[m * tiles + k] = tile;
        }
    }
}
