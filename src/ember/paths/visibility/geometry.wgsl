// What the visibility-buffer passes share: the ID packing, the per-frame
// parameters and the scene's geometry pool read as storage buffers, all in one
// bind group whose number the including shader picks (GEOMETRY_GROUP).
//
// An ID names the visible-instance slot (the instance_index of the draw, which
// indexes the visible list) and the triangle within its batch. Packed (r32uint):
// (slot + 1) << triangle_bits | triangle; wide (rg32uint): (slot + 1, triangle).
// 0 in the first word means that nothing was drawn.
// Template values: GEOMETRY_GROUP (bind group number).

struct VisParams {
    ids: vec4u,     // x: triangle bits, y: 1 for two-word IDs, z: tiles across, w: tiles
    size: vec4u,    // x, y: target size in pixels, z: tile side in pixels, w: materials
};

@group({{GEOMETRY_GROUP}}) @binding(2) var<storage, read> vertex_pool: array<f32>;
@group({{GEOMETRY_GROUP}}) @binding(3) var<storage, read> index_pool: array<u32>;
// Per scene item: first index and base vertex of its batch, material, flags.
@group({{GEOMETRY_GROUP}}) @binding(4) var<storage, read> item_info: array<vec4u>;
@group({{GEOMETRY_GROUP}}) @binding(7) var<uniform> vis: VisParams;

const NO_SLOT = 0xffffffffu;

fn pack_id(slot: u32, triangle: u32) -> vec2u {
    if (vis.ids.y != 0u) {
        return vec2u(slot + 1u, triangle);
    }
    return vec2u(((slot + 1u) << vis.ids.x) | triangle, 0u);
}

// (slot, triangle); slot is NO_SLOT where nothing was drawn.
fn unpack_id(words: vec2u) -> vec2u {
    if (words.x == 0u) {
        return vec2u(NO_SLOT, 0u);
    }
    if (vis.ids.y != 0u) {
        return vec2u(words.x - 1u, words.y);
    }
    let mask = (1u << vis.ids.x) - 1u;
    return vec2u((words.x >> vis.ids.x) - 1u, words.x & mask);
}

struct PoolVertex {
    position: vec3f,
    normal: vec3f,
    tangent: vec4f,
    uv: vec4f,
};

// Vertex i of the pool: 14 floats, position, normal, tangent, uv (both sets).
fn pool_vertex(i: u32) -> PoolVertex {
    let o = 14u * i;
    var v: PoolVertex;
    v.position = vec3f(vertex_pool[o], vertex_pool[o + 1u], vertex_pool[o + 2u]);
    v.normal = vec3f(vertex_pool[o + 3u], vertex_pool[o + 4u], vertex_pool[o + 5u]);
    v.tangent = vec4f(vertex_pool[o + 6u], vertex_pool[o + 7u], vertex_pool[o + 8u],
                      vertex_pool[o + 9u]);
    v.uv = vec4f(vertex_pool[o + 10u], vertex_pool[o + 11u], vertex_pool[o + 12u],
                 vertex_pool[o + 13u]);
    return v;
}

// Pool indices of the three vertices of triangle `tri` of an item's batch.
fn triangle_vertices(info: vec4u, tri: u32) -> vec3u {
    let first = info.x + 3u * tri;
    return vec3u(index_pool[first], index_pool[first + 1u], index_pool[first + 2u])
        + vec3u(info.y);
}
