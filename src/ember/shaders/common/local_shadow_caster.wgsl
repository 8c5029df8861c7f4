// The local lights' shadow casters: the opaque and cut-out meshes drawn into
// the atlas tile by tile. Each entry of this pass's visible-instance list has
// its tile (caster_tile), whose record holds the light's view-projection.
// Template values: ALPHA_MASK (bool).
#include <common/prepass.wgsl>
#include <common/local_shadow_types.wgsl>

@group(3) @binding(0) var<storage, read> caster_tile: array<u32>;
@group(3) @binding(1) var<storage, read> caster_records: array<LocalShadow>;

@vertex
fn vs_local_shadow(v: VertexIn, @builtin(instance_index) ii: u32) -> VertexOut {
    return transform_vertex(v, ii, caster_records[caster_tile[ii]].view_proj);
}
