// Reads a cube view the way a shader does, textureSampleLevel along world
// directions at given levels, into a buffer (checks and tools).
struct Query {
    dir_lod: vec4f,   // direction (any length), level of detail
};

@group(0) @binding(0) var cube: texture_cube<f32>;
@group(0) @binding(1) var cube_sampler: sampler;
@group(0) @binding(2) var<storage, read> queries: array<Query>;
@group(0) @binding(3) var<storage, read_write> results: array<vec4f>;

@compute @workgroup_size(64, 1, 1)
fn cs_main(@builtin(global_invocation_id) id: vec3u) {
    if (id.x >= arrayLength(&queries)) {
        return;
    }
    let q = queries[id.x].dir_lod;
    results[id.x] = textureSampleLevel(cube, cube_sampler, q.xyz, q.w);
}
