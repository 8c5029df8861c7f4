// The G-buffer as the deferred resolves read it (bind group 1), in layout order.
#include <common/gbuffer.wgsl>
@group(1) @binding(0) var gb0: texture_2d<f32>;
@group(1) @binding(1) var gb1: texture_2d<u32>;
@group(1) @binding(2) var gb2: texture_2d<u32>;
@group(1) @binding(3) var gb3: texture_2d<f32>;
@group(1) @binding(4) var gb_depth: texture_depth_2d;

fn gbuffer_load(p: vec2i) -> GBufferTexels {
    return GBufferTexels(textureLoad(gb0, p, 0), textureLoad(gb1, p, 0).xy,
                         textureLoad(gb2, p, 0).xy, textureLoad(gb3, p, 0));
}
