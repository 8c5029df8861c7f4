// Pixelate and posterize (ember.effects.pixelate): every pixel of a
// `block` x `block` cell takes the colour at the centre of the cell's part
// inside the image, each colour channel then rounded to `levels` evenly
// spaced values in [0, 1] (optionally on sRGB-encoded values), the classic
// mosaic and posterize filters of image editors.

// Bilinear from the four nearest pixels at pixel position q (centres at
// k + 0.5), clamped to the edge; done by hand so that any input format
// filters the same, exactly.
fn bilinear(q: vec2f) -> vec4f {
    let p = q - 0.5;
    let p0 = floor(p);
    let f = p - p0;
    let i = vec2i(p0);
    let top = mix(load_color(i), load_color(i + vec2i(1, 0)), f.x);
    let bottom = mix(load_color(i + vec2i(0, 1)), load_color(i + vec2i(1, 1)), f.x);
    return mix(top, bottom, f.y);
}

fn posterize(rgb: vec3f) -> vec3f {
    if (params.levels < 2) {
        return rgb;
    }
    let srgb = params.srgb != 0u;
    var v = clamp(rgb, vec3f(0.0), vec3f(1.0));
    if (srgb) {
        v = srgb_encode(v);
    }
    let n = f32(params.levels - 1);
    let q = floor(v * n + 0.5) / n;
    return select(q, srgb_decode(q), srgb);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let b = max(params.block, 1);
    let size = vec2i(pass_info.size.xy);
    let start = vec2i(in.position.xy) / b * b;
    let end = min(start + b, size);
    let c = bilinear(0.5 * vec2f(start + end));
    return vec4f(posterize(c.rgb), c.a);
}
