// GPU frustum culling into indexed-indirect draws, one compute pass of three
// dispatches (the GPU-driven pipeline of "GPU-Driven Rendering Pipelines",
// Haar & Aaltonen, SIGGRAPH 2015, without the occlusion stage):
//   cs_count   one workgroup per (batch, view): visible instances of the batch;
//   cs_scan    one invocation: exclusive prefix sum over batches -> draw args;
//   cs_compact one workgroup per (batch, view): visible item indices, in item
//              order (a workgroup prefix sum), so the lists are deterministic.
// Views: 0 is the camera, 1 the sun's shadow map.

const WG = 64u;

struct CullParams {
    planes: array<vec4f, 12>,  // view v uses rows 6v..6v+5 (left, right, bottom, top, near, far)
    counts: vec4u,             // x: batches, y: views (1 or 2), z: items
};

struct Item {
    center: vec4f,
    extent: vec4f,
};

struct Batch {
    first_item: u32,
    item_count: u32,
    index_count: u32,
    first_index: u32,
    base_vertex: i32,
    blend: u32,   // blended batches are sorted and culled on the CPU
    pad0: u32,
    pad1: u32,
};

@group(0) @binding(0) var<uniform> params: CullParams;
@group(0) @binding(1) var<storage, read> items: array<Item>;
@group(0) @binding(2) var<storage, read> batches: array<Batch>;
@group(0) @binding(3) var<storage, read_write> counts: array<u32>;
@group(0) @binding(4) var<storage, read_write> firsts: array<u32>;
@group(0) @binding(5) var<storage, read_write> draw_args: array<u32>;
@group(0) @binding(6) var<storage, read_write> visible: array<u32>;

var<workgroup> wg_total: atomic<u32>;
var<workgroup> wg_n: u32;
var<workgroup> wg_scan: array<u32, WG>;

fn is_visible(item: Item, view: u32) -> bool {
    for (var p = 0u; p < 6u; p++) {
        let plane = params.planes[6u * view + p];
        let d = dot(plane.xyz, item.center.xyz) + plane.w;
        let r = dot(abs(plane.xyz), item.extent.xyz);
        if (d + r < 0.0) {
            return false;
        }
    }
    return true;
}

@compute @workgroup_size(64)
fn cs_count(@builtin(workgroup_id) wid: vec3u, @builtin(local_invocation_index) lid: u32) {
    let b = batches[wid.x];
    if (lid == 0u) {
        atomicStore(&wg_total, 0u);
    }
    workgroupBarrier();
    var n = 0u;
    if (b.blend == 0u) {
        for (var i = lid; i < b.item_count; i += WG) {
            if (is_visible(items[b.first_item + i], wid.y)) {
                n += 1u;
            }
        }
    }
    atomicAdd(&wg_total, n);
    workgroupBarrier();
    if (lid == 0u) {
        counts[wid.y * params.counts.x + wid.x] = atomicLoad(&wg_total);
    }
}

@compute @workgroup_size(1)
fn cs_scan() {
    let nb = params.counts.x;
    var offset = 0u;
    for (var v = 0u; v < params.counts.y; v++) {
        for (var i = 0u; i < nb; i++) {
            let k = v * nb + i;
            let b = batches[i];
            let c = counts[k];
            draw_args[5u * k + 0u] = b.index_count;
            draw_args[5u * k + 1u] = c;
            draw_args[5u * k + 2u] = b.first_index;
            draw_args[5u * k + 3u] = bitcast<u32>(b.base_vertex);
            draw_args[5u * k + 4u] = offset;
            firsts[k] = offset;
            offset += c;
        }
    }
}

@compute @workgroup_size(64)
fn cs_compact(@builtin(workgroup_id) wid: vec3u, @builtin(local_invocation_index) lid: u32) {
    let k = wid.y * params.counts.x + wid.x;
    let b = batches[wid.x];
    if (lid == 0u) {
        wg_n = select(b.item_count, 0u, b.blend != 0u);
    }
    // A workgroup-uniform bound, so the barriers below stay in uniform control flow.
    let n = workgroupUniformLoad(&wg_n);
    var base = firsts[k];
    for (var start = 0u; start < n; start += WG) {
        let i = start + lid;
        var v = 0u;
        if (i < n && is_visible(items[b.first_item + i], wid.y)) {
            v = 1u;
        }
        wg_scan[lid] = v;
        workgroupBarrier();
        // Hillis-Steele inclusive scan over the workgroup.
        for (var off = 1u; off < WG; off <<= 1u) {
            var t = 0u;
            if (lid >= off) {
                t = wg_scan[lid - off];
            }
            workgroupBarrier();
            wg_scan[lid] += t;
            workgroupBarrier();
        }
        if (v == 1u) {
            visible[base + wg_scan[lid] - 1u] = b.first_item + i;
        }
        base += wg_scan[WG - 1u];
        workgroupBarrier();
    }
}
