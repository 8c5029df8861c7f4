// Cluster (froxel) light assignment in compute, without a depth buffer:
// "Clustered Deferred and Forward Shading" (Olsson, Billeter & Assarsson,
// HPG 2012), with the exponential depth slices and per-cluster light lists of
// "Practical Clustered Shading" (Persson, SIGGRAPH 2013 course).
//
// One workgroup per screen tile (tx, ty), ty counted from the top:
//   1. every invocation tests a run of bounded lights (sphere of radius =
//      range around the position, moved to view space with frame.view)
//      against the tile's four side planes and the slices' depth span; the
//      survivors of each chunk of CHUNK lights are compacted into workgroup
//      memory in light order;
//   2. invocation s (and s + WG, ...) then tests the chunk's survivors against
//      the view-space AABB of cluster (tx, ty, s), spanned by the tile's
//      frustum corners at the slice's near and far depths (closest-point
//      sphere-box distance), and appends them to the cluster's list.
// Lists are therefore in ascending light order, the same order the forward
// path sums lights in, and identical from run to run. A cluster's count may
// exceed the capacity; the references that did not fit are added to the
// overflow counter. The first slice reaches back to the eye and the last one
// out to infinity (FAR), so every fragment depth has a cluster.
// ember.paths.clustered.culling.cluster_lists_reference is the CPU twin.
#include <common/frame.wgsl>

const WG = 64u;
const PER_THREAD = 4u;
const CHUNK = 256u;       // WG * PER_THREAD lights tested per round
const MAX_SLICES = 256u;  // Clusters.slices is at most 256
const FAR = 1e30;         // stands for the unbounded far end of the last slice

struct ClusterCullParams {
    dims: vec4u,    // tiles_x, tiles_y, slices, capacity
    tile: vec4f,    // tile width, tile height (px), slice z_near (m), ln(far/near) / slices
    lights: vec4u,  // x: first bounded light, y: light count (end of the range)
};

@group(1) @binding(0) var<uniform> params: ClusterCullParams;
@group(1) @binding(1) var<storage, read_write> cell_counts: array<u32>;
@group(1) @binding(2) var<storage, read_write> cell_lights: array<u32>;
@group(1) @binding(3) var<storage, read_write> overflow: atomic<u32>;

var<workgroup> wg_sphere: array<vec4f, CHUNK>;  // view-space centre, radius
var<workgroup> wg_index: array<u32, CHUNK>;     // light-buffer index
var<workgroup> wg_offset: array<u32, WG>;
var<workgroup> wg_n: u32;
var<workgroup> wg_lo: array<vec4f, MAX_SLICES>;
var<workgroup> wg_hi: array<vec4f, MAX_SLICES>;
var<workgroup> wg_count: array<u32, MAX_SLICES>;

// View depth (m, > 0) where slice k begins.
fn slice_depth(k: u32) -> f32 {
    if (k == 0u) {
        return 0.0;
    }
    if (k >= params.dims.z) {
        return FAR;
    }
    return params.tile.z * exp(f32(k) * params.tile.w);
}

// Signed distance of a sphere centre from a side plane through the eye, > 0 inside.
fn plane_side(n: vec3f, c: vec3f) -> f32 {
    return dot(n, c) * inverseSqrt(dot(n, n));
}

@compute @workgroup_size(1)
fn cs_clear() {
    atomicStore(&overflow, 0u);
}

@compute @workgroup_size(64)
fn cs_assign(@builtin(workgroup_id) wid: vec3u,
             @builtin(local_invocation_index) lid: u32) {
    let tx = wid.x;
    let ty = wid.y;
    let size = frame.viewport.xy;
    let slices = params.dims.z;
    let capacity = params.dims.w;

    // The tile's edges as view-space slopes (x / depth, y / depth); pixels
    // beyond the image belong to no fragment, so the last tiles are clipped.
    let x0 = min(f32(tx) * params.tile.x, size.x);
    let x1 = min(f32(tx + 1u) * params.tile.x, size.x);
    let y0 = min(f32(ty) * params.tile.y, size.y);
    let y1 = min(f32(ty + 1u) * params.tile.y, size.y);
    let p = frame.proj;
    let sl = (2.0 * x0 / size.x - 1.0 + p[2][0]) / p[0][0];
    let sr = (2.0 * x1 / size.x - 1.0 + p[2][0]) / p[0][0];
    let st = (1.0 - 2.0 * y0 / size.y + p[2][1]) / p[1][1];
    let sb = (1.0 - 2.0 * y1 / size.y + p[2][1]) / p[1][1];
    // Inward normals of the side planes (view space looks down -Z).
    let n_left = vec3f(1.0, 0.0, sl);
    let n_right = vec3f(-1.0, 0.0, -sr);
    let n_bottom = vec3f(0.0, 1.0, sb);
    let n_top = vec3f(0.0, -1.0, -st);

    for (var s = lid; s < slices; s += WG) {
        let za = slice_depth(s);
        let zb = slice_depth(s + 1u);
        let xs = vec4f(sl * za, sl * zb, sr * za, sr * zb);
        let ys = vec4f(sb * za, sb * zb, st * za, st * zb);
        wg_lo[s] = vec4f(min(min(xs.x, xs.y), min(xs.z, xs.w)),
                         min(min(ys.x, ys.y), min(ys.z, ys.w)), -zb, 0.0);
        wg_hi[s] = vec4f(max(max(xs.x, xs.y), max(xs.z, xs.w)),
                         max(max(ys.x, ys.y), max(ys.z, ys.w)), -za, 0.0);
        wg_count[s] = 0u;
    }

    let first = params.lights.x;
    let total = params.lights.y - first;
    let rounds = (total + CHUNK - 1u) / CHUNK;
    for (var round = 0u; round < rounds; round++) {
        // 1. Lights that reach into the tile's frustum, in order.
        var kept: array<vec4f, PER_THREAD>;
        var kept_index: array<u32, PER_THREAD>;
        var n = 0u;
        for (var k = 0u; k < PER_THREAD; k++) {
            let i = round * CHUNK + lid * PER_THREAD + k;
            if (i < total) {
                let light = lights[first + i];
                let c = (frame.view * vec4f(light.position_range.xyz, 1.0)).xyz;
                let r = light.position_range.w;
                let inside = plane_side(n_left, c) >= -r
                    && plane_side(n_right, c) >= -r
                    && plane_side(n_bottom, c) >= -r
                    && plane_side(n_top, c) >= -r
                    && -c.z + r >= 0.0;
                if (inside) {
                    kept[n] = vec4f(c, r);
                    kept_index[n] = first + i;
                    n += 1u;
                }
            }
        }
        wg_offset[lid] = n;
        workgroupBarrier();
        if (lid == 0u) {
            var sum = 0u;
            for (var t = 0u; t < WG; t++) {
                let c = wg_offset[t];
                wg_offset[t] = sum;
                sum += c;
            }
            wg_n = sum;
        }
        workgroupBarrier();
        let base = wg_offset[lid];
        for (var k = 0u; k < n; k++) {
            wg_sphere[base + k] = kept[k];
            wg_index[base + k] = kept_index[k];
        }
        workgroupBarrier();

        // 2. Each slice's cluster: sphere against the cluster's AABB.
        let m = wg_n;
        for (var s = lid; s < slices; s += WG) {
            let lo = wg_lo[s].xyz;
            let hi = wg_hi[s].xyz;
            let cell = (s * params.dims.y + ty) * params.dims.x + tx;
            var count = wg_count[s];
            for (var j = 0u; j < m; j++) {
                let sphere = wg_sphere[j];
                let d = sphere.xyz - clamp(sphere.xyz, lo, hi);
                if (dot(d, d) <= sphere.w * sphere.w) {
                    if (count < capacity) {
                        cell_lights[cell * capacity + count] = wg_index[j];
                    }
                    count += 1u;
                }
            }
            wg_count[s] = count;
        }
        workgroupBarrier();
    }

    var lost = 0u;
    for (var s = lid; s < slices; s += WG) {
        let cell = (s * params.dims.y + ty) * params.dims.x + tx;
        let count = wg_count[s];
        cell_counts[cell] = count;
        lost += max(count, capacity) - capacity;
    }
    if (lost > 0u) {
        atomicAdd(&overflow, lost);
    }
}
