// SMAA's third pass: neighbourhood blending (Jimenez et al. 2012, section
// 3.3). Each pixel reads the fractions of it that the reconstructed
// silhouettes give its four neighbours' colours (its own top and left edges'
// from its own weights, its bottom and right edges' from the neighbours
// below and to the right), and mixes with them along the dominant
// direction only (horizontal edges or vertical ones), so a corner is not
// blended twice. Colours are mixed in linear light (the display image's
// sRGB encoding undone and redone), as the samples of a pixel's area mix.
//
// Template values: SRGB (bool: the image holds sRGB-encoded values; false
// mixes them as they are).
#include <common/fullscreen.wgsl>

const SRGB: bool = {{SRGB}};

@group(0) @binding(0) var color: texture_2d<f32>;
@group(0) @binding(1) var weights: texture_2d<f32>;

fn load_at(t: texture_2d<f32>, p: vec2i) -> vec4f {
    let last = vec2i(textureDimensions(t)) - 1;
    return textureLoad(t, clamp(p, vec2i(0), last), 0);
}

fn to_linear(c: vec3f) -> vec3f {
    if (!SRGB) {
        return c;
    }
    let c0 = clamp(c, vec3f(0.0), vec3f(1.0));
    return select(pow((c0 + 0.055) / 1.055, vec3f(2.4)), c0 / 12.92, c0 <= vec3f(0.04045));
}

fn to_display(c: vec3f) -> vec3f {
    if (!SRGB) {
        return c;
    }
    let c0 = clamp(c, vec3f(0.0), vec3f(1.0));
    return select(1.055 * pow(c0, vec3f(1.0 / 2.4)) - 0.055, c0 * 12.92, c0 <= vec3f(0.0031308));
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let w = load_at(weights, p);
    let up = w.r;                                   // toward the pixel above
    let down = load_at(weights, p + vec2i(0, 1)).g; // toward the pixel below
    let left = w.b;                                 // toward the pixel left
    let right = load_at(weights, p + vec2i(1, 0)).a; // toward the pixel right
    let centre = load_at(color, p);
    let horizontal = max(up, down);
    let vertical = max(left, right);
    if (max(horizontal, vertical) <= 0.0) {
        return centre;
    }
    var a: vec4f;
    var b: vec4f;
    var wa: f32;
    var wb: f32;
    if (horizontal >= vertical) {
        a = load_at(color, p + vec2i(0, -1));
        b = load_at(color, p + vec2i(0, 1));
        wa = up;
        wb = down;
    } else {
        a = load_at(color, p + vec2i(-1, 0));
        b = load_at(color, p + vec2i(1, 0));
        wa = left;
        wb = right;
    }
    let keep = max(1.0 - wa - wb, 0.0);
    let total = keep + wa + wb;
    let lin = (to_linear(centre.rgb) * keep + to_linear(a.rgb) * wa + to_linear(b.rgb) * wb) / total;
    return vec4f(to_display(lin), centre.a);
}
