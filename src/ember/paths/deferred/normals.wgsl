// Normals AOV of the deferred paths: the G-buffer's shading normal and
// perceptual roughness, as the forward path's prepass writes them (zero where
// no surface was drawn).
#include <common/fullscreen.wgsl>
#include <common/gbuffer.wgsl>
#include "gbuffer_textures.wgsl"

@fragment
fn fs_normals(in: FullscreenOut) -> @location(0) vec4f {
    let t1 = textureLoad(gb1, vec2i(in.position.xy), 0).xy;
    if (!gbuffer_covered(t1)) {
        return vec4f(0.0);
    }
    return vec4f(gbuffer_normal(t1), gbuffer_roughness(t1));
}
