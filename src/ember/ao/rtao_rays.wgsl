// Any-hit queries of a batch of rays against a BVH (ember.ao.rtao.trace_rays):
// one invocation a ray, 1 where it hits.
#include "rtao_trace.wgsl"

struct Ray {
    // xyz origin, w: tmax
    origin: vec4f,
    // xyz unit direction
    dir: vec4f,
};

@group(0) @binding(2) var<storage, read> rays: array<Ray>;
@group(0) @binding(3) var<storage, read_write> hits: array<u32>;

@compute @workgroup_size(64)
fn cs_main(@builtin(global_invocation_id) id: vec3u) {
    let i = id.x;
    if (i >= arrayLength(&rays)) {
        return;
    }
    let r = rays[i];
    hits[i] = select(0u, 1u, bvh_occluded(r.origin.xyz, r.dir.xyz, 0.0, r.origin.w));
}
