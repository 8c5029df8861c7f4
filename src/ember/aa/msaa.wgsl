// MSAA's resolve: each pixel's SAMPLES samples averaged in the tone-compressed
// space of tone_compress.wgsl (as the supersampling resolve; after Lottes,
// "Tone-mapping and anti-aliasing", 2013, and Karis, "High-Quality Temporal
// Supersampling", 2014), so that the edge of a highlight against a dark
// surface is as smooth after the display transform as any other edge. A
// plain average (COMPRESS false) is the exact area average in linear light,
// which the display transform then bends: a pixel half on a surface 20 times
// brighter than the display's white shows almost white, and the edge looks
// as stepped as without MSAA.
//
// Template values: SAMPLES (2, 4 or 8), COMPRESS (bool).
#include <common/fullscreen.wgsl>

@group(0) @binding(0) var src: texture_multisampled_2d<f32>;

const SAMPLES: i32 = {{SAMPLES}};
const COMPRESS: bool = {{COMPRESS}};

#include "tone_compress.wgsl"

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    var sum = vec4f(0.0);
    for (var s = 0; s < SAMPLES; s++) {
        let c = textureLoad(src, p, s);
        sum += vec4f(tone_compress_if(c.rgb, COMPRESS), c.a);
    }
    let mean = sum / f32(SAMPLES);
    return vec4f(tone_expand_if(mean.rgb, COMPRESS), mean.a);
}
