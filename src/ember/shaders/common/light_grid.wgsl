// Light lists per screen tile or per froxel (cluster), read by the tiled,
// forward+, clustered and visibility-buffer paths (bind group 3).
// A tile grid is a cluster grid with one depth slice. Cells hold up to
// `capacity` light indices at cell * capacity; lights that did not fit are
// counted by the culling pass and reported, never dropped silently.
// Depth slices are exponential in view depth ("Clustered Deferred and Forward
// Shading", Olsson, Billeter & Assarsson, HPG 2012):
//   slice = floor(log(z / z_near) * log_scale), clamped to [0, slices).
#include <common/lighting.wgsl>

struct LightGridParams {
    dims: vec4u,    // tiles_x, tiles_y, slices, capacity
    tile: vec4f,    // tile width and height in pixels, z_near (m), log_scale
    lists: vec4u,   // x: cell offset of the transparent lists (0 = shared with opaque)
};

@group(3) @binding(0) var<uniform> grid: LightGridParams;
@group(3) @binding(1) var<storage, read> cell_counts: array<u32>;
@group(3) @binding(2) var<storage, read> cell_lights: array<u32>;

// The cell holding a fragment at pixel `frag_xy` and view depth `view_z` (m, > 0).
fn light_cell(frag_xy: vec2f, view_z: f32, transparent: bool) -> u32 {
    let tx = min(u32(frag_xy.x / grid.tile.x), grid.dims.x - 1u);
    let ty = min(u32(frag_xy.y / grid.tile.y), grid.dims.y - 1u);
    // Selects and loop bounds that are not uniforms alone: lavapipe compiles
    // a shader again at every bind where a branch or a loop's end tests
    // uniforms only (and keeps each copy), once per material drawn.
    let near = max(grid.tile.z, 1e-6);
    let s = floor(log(max(view_z, near) / near) * grid.tile.w);
    let slice = select(0u, u32(clamp(s, 0.0, f32(max(grid.dims.z, 1u) - 1u))),
                       grid.dims.z > 1u);
    var cell = (slice * grid.dims.y + ty) * grid.dims.x + tx;
    if (transparent) {
        cell += grid.lists.x;
    }
    return cell;
}

// The unbounded lights, which no grid culls.
fn shade_global_lights(s: Surface) -> vec3f {
    var sum = vec3f(0.0);
    let n = min(frame.counts.y, arrayLength(&lights));
    for (var i = 0u; i < n; i++) {
        sum += shade_light(s, lights[i]);
    }
    return sum;
}

// Every light that reaches the fragment: the unbounded ones plus the cell's list.
fn shade_grid_lights(s: Surface, cell: u32) -> vec3f {
    var sum = shade_global_lights(s);
    let n = min(cell_counts[cell], grid.dims.w);
    let base = cell * grid.dims.w;
    for (var i = 0u; i < n; i++) {
        sum += shade_light(s, lights[cell_lights[base + i]]);
    }
    return sum;
}

// The local lights of common/surface.wgsl: the cell of the fragment at pixel
// `frag_xy` (transparent surfaces use the transparent lists where the grid
// has them).
fn shade_local_lights(s: Surface, frag_xy: vec2f, transparent: bool) -> vec3f {
    let view_z = -(frame.view * vec4f(s.position, 1.0)).z;
    return shade_grid_lights(s, light_cell(frag_xy, view_z, transparent));
}
