// The supersampled frame's resolve: each output pixel filters the K x K
// samples under it (and, for the wider filters, its neighbours') with a
// separable filter of radius RADIUS output pixels, in a tone-compressed space
// (the idea of Lottes, "Tone-mapping and anti-aliasing", 2013, and Karis,
// "High-Quality Temporal Supersampling", 2014), so that a single very bright
// sample does not outweigh its neighbours and the negative lobes of Mitchell
// and Lanczos do not ring around bright edges.
//
// The compression leaves the display range alone: each channel up to 1 (the
// pre-exposed value the display transform maps to about 0.8) is kept, above
// it v becomes 2 - 1/v (continuous with its slope at 1, below 2). Per
// channel, like the display transform, it desaturates what it compresses:
// compressing the largest channel alone kept the hue, and the edges of the
// demo's bright coloured panels came out as saturated rims the display
// never shows for the panel or the wall. Compressing all of it as
// c / (1 + max(c)) darkened every textured area against the linear average
// of the samples (by 0.0068 of the display range on the demo at 4x4), since
// that curve bends at every value. COMPRESS false filters linear values.
//
// Template values: K (samples per pixel along an axis), RADIUS (f32),
// TAPS (source texels per axis that can fall inside the radius), FILTER
// (0 box, 1 tent, 2 Mitchell-Netravali B = C = 1/3, 3 Lanczos-2), COMPRESS
// (bool).
#include <common/fullscreen.wgsl>

@group(0) @binding(0) var src: texture_2d<f32>;

const K: f32 = {{K}}.0;
const RADIUS: f32 = {{RADIUS}};
const TAPS: i32 = {{TAPS}};
const FILTER: i32 = {{FILTER}};
const COMPRESS: bool = {{COMPRESS}};
const PI: f32 = 3.14159265358979;

fn sinc(x: f32) -> f32 {
    let a = PI * x;
    return select(sin(a) / a, 1.0, abs(a) < 1e-5);
}

// The filter at x output pixels from the pixel's centre.
fn weight(x: f32) -> f32 {
    let t = abs(x);
    if (FILTER == 0) {
        return select(0.0, 1.0, t < 0.5);
    }
    if (FILTER == 1) {
        return max(1.0 - t, 0.0);
    }
    if (FILTER == 2) {
        // Mitchell & Netravali 1988 with B = C = 1/3
        let b = 1.0 / 3.0;
        let c = 1.0 / 3.0;
        let t2 = t * t;
        let t3 = t2 * t;
        let near = (12.0 - 9.0 * b - 6.0 * c) * t3 + (-18.0 + 12.0 * b + 6.0 * c) * t2
            + (6.0 - 2.0 * b);
        let far = (-b - 6.0 * c) * t3 + (6.0 * b + 30.0 * c) * t2
            + (-12.0 * b - 48.0 * c) * t + (8.0 * b + 24.0 * c);
        return select(select(0.0, far / 6.0, t < 2.0), near / 6.0, t < 1.0);
    }
    return select(0.0, sinc(t) * sinc(t * 0.5), t < 2.0);
}

#include "tone_compress.wgsl"

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let last = vec2i(textureDimensions(src)) - 1;
    // The pixel's centre in source pixels, and the first texel that can fall
    // inside the filter.
    let centre = (vec2f(p) + 0.5) * K;
    let first = vec2i(floor(centre - RADIUS * K));
    var wx: array<f32, TAPS>;
    var wy: array<f32, TAPS>;
    for (var i = 0; i < TAPS; i++) {
        let t = vec2f(first + i) + 0.5 - centre;
        wx[i] = weight(t.x / K);
        wy[i] = weight(t.y / K);
    }
    var sum = vec3f(0.0);
    var total = 0.0;
    for (var j = 0; j < TAPS; j++) {
        for (var i = 0; i < TAPS; i++) {
            let w = wx[i] * wy[j];
            let q = clamp(first + vec2i(i, j), vec2i(0), last);
            let c = max(textureLoad(src, q, 0).rgb, vec3f(0.0));
            sum += w * tone_compress_if(c, COMPRESS);
            total += w;
        }
    }
    let mean = clamp(sum / total, vec3f(0.0), select(vec3f(65504.0), vec3f(1.999), COMPRESS));
    return vec4f(tone_expand_if(mean, COMPRESS), 1.0);
}
