// Visibility buffer, pass 1: rasterize the opaque and alpha-masked batches and
// keep only which triangle of which instance is nearest at each pixel, so the
// costly attribute and material work runs once per pixel in the resolve
// ("The Visibility Buffer: A Cache-Friendly Approach to Deferred Shading",
// Burns & Hunt, JCGT 2013). Depth is reversed Z, as in every path.
// Template values: PRIMITIVE_INDEX (bool: the triangle comes from
// @builtin(primitive_index); otherwise the draw is non-indexed and pulls its
// vertices from the pool, so that vertex_index gives the triangle),
// ALPHA_MASK (bool), WIDE_IDS (bool: rg32uint target), GEOMETRY_GROUP.
#if PRIMITIVE_INDEX
enable primitive_index;
#endif
#include <common/mesh.wgsl>
#include "geometry.wgsl"

struct VisOut {
    @builtin(position) @invariant clip: vec4f,
    @location(0) uv: vec4f,
    @location(1) @interpolate(flat) slot: u32,
    @location(2) @interpolate(flat) triangle: u32,
};

// The same transform as every other path's mesh passes, so that coverage and
// depth match theirs exactly.
fn vis_vertex(v: VertexIn, slot: u32, triangle: u32) -> VisOut {
    let t = transform_vertex(v, slot, frame.view_proj);
    var out: VisOut;
    out.clip = t.clip;
    out.uv = t.uv;
    out.slot = slot;
    out.triangle = triangle;
    return out;
}

#if WIDE_IDS
fn id_output(slot: u32, triangle: u32) -> vec2u {
    return pack_id(slot, triangle);
}
#else
fn id_output(slot: u32, triangle: u32) -> u32 {
    return pack_id(slot, triangle).x;
}
#endif

#if PRIMITIVE_INDEX
@vertex
fn vs_vis(v: VertexIn, @builtin(instance_index) ii: u32) -> VisOut {
    return vis_vertex(v, ii, 0u);
}

@fragment
fn fs_vis(in: VisOut, @builtin(primitive_index) triangle: u32)
    -> @location(0) {{ID_TYPE}} {
    alpha_test(in.uv);
    return id_output(in.slot, triangle);
}
#else
// Indexed draw through an identity index buffer: vertex_index is the position
// in the index pool plus the batch's base vertex, so the vertex is pulled from
// the pool here and (position - first index) / 3 is the triangle.
@vertex
fn vs_vis(@builtin(vertex_index) vi: u32, @builtin(instance_index) ii: u32) -> VisOut {
    let info = item_info[visible[ii]];
    let position = vi - info.y;
    let pv = pool_vertex(index_pool[position] + info.y);
    var v: VertexIn;
    v.position = pv.position;
    v.normal = pv.normal;
    v.tangent = pv.tangent;
    v.uv = pv.uv;
    return vis_vertex(v, ii, (position - info.x) / 3u);
}

@fragment
fn fs_vis(in: VisOut) -> @location(0) {{ID_TYPE}} {
    alpha_test(in.uv);
    return id_output(in.slot, in.triangle);
}
#endif
