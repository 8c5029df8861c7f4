// Motion vectors: where each pixel's surface was in the previous frame, in uv
// units (this frame's uv minus the previous frame's), without either frame's
// projection jitter. Meshes are drawn where the depth equals the geometry
// stage's, with the same transform (so the depth test passes exactly) and
// their previous model matrix; the sky moves with the camera's rotation only.
// Template values: ALPHA_MASK (bool).
#include <common/mesh.wgsl>
#include <common/far_triangle.wgsl>

struct MotionOut {
    @builtin(position) @invariant clip: vec4f,
    @location(0) current: vec3f,   // clip xyw, unjittered
    @location(1) previous: vec3f,  // clip xyw of the previous frame
    @location(2) uv: vec4f,
};

// NDC -> uv (y down).

@vertex
fn vs_motion(v: VertexIn, @builtin(instance_index) ii: u32) -> MotionOut {
    let t = transform_vertex(v, ii, frame.view_proj);
    let inst = instances[visible[ii]];
    let prev = frame.prev_view_proj * (inst.prev_model * vec4f(v.position, 1.0));
    var out: MotionOut;
    out.clip = t.clip;
    out.current = vec3f(t.clip.xy - frame.jitter.xy * t.clip.w, t.clip.w);
    out.previous = prev.xyw;
    out.uv = t.uv;
    return out;
}

@fragment
fn fs_motion(in: MotionOut) -> @location(0) vec4f {
    alpha_test(in.uv);
    let cur = ndc_to_uv(in.current.xy / in.current.z);
    let prev = ndc_to_uv(in.previous.xy / in.previous.z);
    return vec4f(cur - prev, 0.0, 0.0);
}

// The sky is at infinity: its previous position is the view direction seen
// through the previous view-projection with w = 0 (no translation).
@fragment
fn fs_sky(in: FarOut) -> @location(0) vec4f {
    let ndc = in.ndc - frame.jitter.xy;
    let prev = frame.prev_view_proj * vec4f(view_ray(in.ndc), 0.0);
    if (prev.w <= 0.0) {
        return vec4f(0.0);  // behind the previous camera: no history to find
    }
    return vec4f(ndc_to_uv(ndc) - ndc_to_uv(prev.xy / prev.w), 0.0, 0.0);
}
